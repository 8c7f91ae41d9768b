"""load_map: every format, every error path, and fuzzed bytes."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from planner import MapFormatError, MapTooLargeError, OccupancyGrid, PlannerError, load_map

PATTERN = np.array(
    [
        [0, 0, 1, 0],
        [0, 1, 1, 0],
        [0, 0, 0, 0],
    ],
    dtype=bool,
)


def write_pgm(path: Path, pixels: np.ndarray) -> None:
    h, w = pixels.shape
    path.write_bytes(f"P5\n{w} {h}\n255\n".encode() + pixels.astype(np.uint8).tobytes())


def ros_yaml(tmp_path: Path, image: str = "map.pgm", **fields) -> Path:
    doc = {
        "image": image,
        "resolution": 0.05,
        "origin": "[-1.5, 2.0, 0.0]",
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }
    doc.update(fields)
    text = "".join(f"{k}: {v}\n" for k, v in doc.items() if v is not None)
    path = tmp_path / "map.yaml"
    path.write_text(text)
    return path


def map_saver_pixels() -> np.ndarray:
    # map_saver colours: free 254, occupied 0, unknown 205.
    pixels = np.where(PATTERN, 0, 254).astype(np.uint8)
    pixels[2, 3] = 205
    return pixels


# -- MovingAI ---------------------------------------------------------------------------------


def test_movingai_map_loads_with_resolution(movingai_dir):
    grid = load_map(movingai_dir / "den312d.map", resolution_m=0.5)
    assert isinstance(grid, OccupancyGrid) and grid.resolution_m == 0.5
    assert grid.shape == (81, 65) and grid.blocked.any() and not grid.blocked.all()
    assert load_map(movingai_dir / "den312d.map").resolution_m == 1.0


def test_movingai_too_large_is_refused(movingai_dir):
    with pytest.raises(MapTooLargeError) as info:
        load_map(movingai_dir / "den312d.map", max_cells=100)
    assert info.value.cells == 81 * 65 and info.value.limit == 100


# -- ROS yaml ---------------------------------------------------------------------------------


def test_ros_yaml_trinary_unknown_is_blocked_and_origin_kept(tmp_path):
    write_pgm(tmp_path / "map.pgm", map_saver_pixels())
    grid = load_map(ros_yaml(tmp_path))
    expect = PATTERN.copy()
    expect[2, 3] = True  # unknown -> blocked
    np.testing.assert_array_equal(grid.blocked, expect)
    assert grid.resolution_m == 0.05 and grid.origin_m == (-1.5, 2.0)
    assert grid.source == str(tmp_path / "map.yaml")


def test_ros_yaml_resolution_argument_wins(tmp_path):
    write_pgm(tmp_path / "map.pgm", map_saver_pixels())
    assert load_map(ros_yaml(tmp_path), resolution_m=0.2).resolution_m == 0.2


def test_ros_yaml_negate_scale_and_raw_modes(tmp_path):
    pixels = np.array([[0, 100, 200, 255]], dtype=np.uint8)
    write_pgm(tmp_path / "map.pgm", pixels)
    # trinary: p = (255 - v) / 255 = 1, .61, .22, 0 -> occ, unknown, unknown, free (free < .196)
    grid = load_map(ros_yaml(tmp_path))
    assert grid.blocked.tolist() == [[True, True, True, False]]
    # negate: v -> 255 - v, so p = 0, .39, .78, 1 -> free, unknown, occ, occ
    grid = load_map(ros_yaml(tmp_path, negate=1))
    assert grid.blocked.tolist() == [[False, True, True, True]]
    # scale: intermediate values are costs, still not free
    grid = load_map(ros_yaml(tmp_path, mode="scale", free_thresh=0.5))
    assert grid.blocked.tolist() == [[True, True, False, False]]
    # raw: the value is the occupancy; only 0 is free
    grid = load_map(ros_yaml(tmp_path, mode="raw"))
    assert grid.blocked.tolist() == [[False, True, True, True]]


def test_ros_yaml_scale_mode_transparent_is_unknown(tmp_path):
    rgba = np.zeros((1, 2, 4), dtype=np.uint8)
    rgba[..., :3] = 255
    rgba[0, 0, 3] = 255
    rgba[0, 1, 3] = 0
    Image.fromarray(rgba, "RGBA").save(tmp_path / "map.png")
    grid = load_map(ros_yaml(tmp_path, image="map.png", mode="scale"))
    assert grid.blocked.tolist() == [[False, True]]
    # trinary ignores alpha, as map_server does
    grid = load_map(ros_yaml(tmp_path, image="map.png"))
    assert grid.blocked.tolist() == [[False, False]]


def test_ros_yaml_absolute_image_path(tmp_path):
    sub = tmp_path / "elsewhere"
    sub.mkdir()
    write_pgm(sub / "m.pgm", map_saver_pixels())
    grid = load_map(ros_yaml(tmp_path, image=str(sub / "m.pgm")))
    assert grid.shape == PATTERN.shape


@pytest.mark.parametrize(
    "fields, field",
    [
        ({"image": None}, "image"),
        ({"resolution": None}, "resolution"),
        ({"origin": None}, "origin"),
        ({"negate": None}, "negate"),
        ({"occupied_thresh": None}, "occupied_thresh"),
        ({"free_thresh": None}, "free_thresh"),
        ({"resolution": ".nan"}, "resolution"),
        ({"resolution": "-0.1"}, "resolution"),
        ({"resolution": "fast"}, "resolution"),
        ({"origin": "[1, 2]"}, "origin"),
        ({"origin": "[1, two, 0]"}, "origin"),
        ({"origin": "[1, .inf, 0]"}, "origin"),
        ({"origin": "[0, 0, 0.5]"}, "origin"),
        ({"negate": "2"}, "negate"),
        ({"occupied_thresh": "1.5"}, "occupied_thresh"),
        ({"free_thresh": "0.9"}, "free_thresh"),
        ({"mode": "fancy"}, "mode"),
        ({"image": "missing.pgm"}, "image"),
        ({"image": "[]"}, "image"),
    ],
)
def test_ros_yaml_errors_name_file_and_field(tmp_path, fields, field):
    write_pgm(tmp_path / "map.pgm", map_saver_pixels())
    path = ros_yaml(tmp_path, **fields)
    with pytest.raises(MapFormatError) as info:
        load_map(path)
    assert info.value.field == field
    assert info.value.path == str(path)
    assert str(path) in str(info.value)
    if fields.get(field) is not None:
        # Present but wrong: the message names its line too.
        lines = path.read_text().splitlines()
        assert lines[info.value.line - 1].startswith(f"{field}:")


def test_ros_yaml_syntax_error_names_line(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("image: map.pgm\nresolution: [0.05\norigin: [0, 0, 0]\n")
    with pytest.raises(MapFormatError) as info:
        load_map(path)
    assert info.value.line is not None and info.value.line >= 2


@pytest.mark.parametrize("text", ["- a\n- b\n", "just text\n", ""])
def test_ros_yaml_not_a_mapping(tmp_path, text):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(MapFormatError):
        load_map(path)


def test_ros_yaml_image_too_large_refused_before_decoding(tmp_path):
    # A valid header claiming 5000 x 5000 pixels with no pixel data at all.
    (tmp_path / "map.pgm").write_bytes(b"P5\n5000 5000\n255\n")
    with pytest.raises(MapTooLargeError) as info:
        load_map(ros_yaml(tmp_path), max_cells=1_000_000)
    assert info.value.cells == 25_000_000


def test_ros_yaml_truncated_image_is_format_error(tmp_path):
    (tmp_path / "map.pgm").write_bytes(b"P5\n50 50\n255\n" + b"\x00" * 100)
    with pytest.raises(MapFormatError):
        load_map(ros_yaml(tmp_path))


# -- plain images -----------------------------------------------------------------------------


def test_png_dark_and_grey_are_blocked_rgb_and_rgba(tmp_path):
    rgb = np.full((3, 4, 3), 255, dtype=np.uint8)
    rgb[PATTERN] = (10, 20, 30)
    rgb[2, 0] = (205, 205, 205)  # map_saver's unknown grey: blocked
    rgb[2, 1] = (250, 200, 240)  # mean 230: free
    Image.fromarray(rgb, "RGB").save(tmp_path / "a.png")
    grid = load_map(tmp_path / "a.png", resolution_m=0.1)
    expect = PATTERN.copy()
    expect[2, 0] = True
    np.testing.assert_array_equal(grid.blocked, expect)
    assert grid.resolution_m == 0.1
    rgba = np.dstack([rgb, np.full((3, 4), 255, dtype=np.uint8)])
    rgba[0, 0, 3] = 0  # transparent: unknown, blocked
    Image.fromarray(rgba, "RGBA").save(tmp_path / "b.png")
    expect[0, 0] = True
    np.testing.assert_array_equal(load_map(tmp_path / "b.png").blocked, expect)


@pytest.mark.parametrize("mode", ["1", "L", "P", "LA", "I;16"])
def test_png_other_modes(tmp_path, mode):
    grey = np.where(PATTERN, 0, 255).astype(np.uint8)
    if mode == "I;16":
        image = Image.fromarray(grey.astype(np.uint16) * 257)
    else:
        image = Image.fromarray(grey, "L").convert(mode)
    image.save(tmp_path / "m.png")
    np.testing.assert_array_equal(load_map(tmp_path / "m.png").blocked, PATTERN)


def test_pgm_plain_and_16_bit(tmp_path):
    write_pgm(tmp_path / "m.pgm", np.where(PATTERN, 0, 255))
    np.testing.assert_array_equal(load_map(tmp_path / "m.pgm").blocked, PATTERN)
    h, w = PATTERN.shape
    data = np.where(PATTERN, 0, 1000).astype(">u2").tobytes()
    (tmp_path / "w.pgm").write_bytes(f"P5\n{w} {h}\n1000\n".encode() + data)
    np.testing.assert_array_equal(load_map(tmp_path / "w.pgm").blocked, PATTERN)


def test_png_too_large_refused_from_header(tmp_path):
    Image.new("L", (300, 200), 255).save(tmp_path / "big.png")
    with pytest.raises(MapTooLargeError) as info:
        load_map(tmp_path / "big.png", max_cells=300 * 200 - 1)
    assert info.value.cells == 60000


def test_png_with_wrong_content_is_format_error(tmp_path):
    path = tmp_path / "x.png"
    write_pgm(path, np.zeros((2, 2)))  # a PGM named .png
    with pytest.raises(MapFormatError) as info:
        load_map(path)
    assert info.value.path == str(path)


# -- npy --------------------------------------------------------------------------------------


@pytest.mark.parametrize("dtype", [bool, np.uint8, np.int64])
def test_npy_bool_and_integer(tmp_path, dtype):
    np.save(tmp_path / "m.npy", PATTERN.astype(dtype))
    np.testing.assert_array_equal(load_map(tmp_path / "m.npy").blocked, PATTERN)


@pytest.mark.parametrize(
    "array, field",
    [
        (np.zeros((2, 2, 2), dtype=bool), "shape"),
        (np.zeros((0, 3), dtype=bool), "shape"),
        (np.zeros((2, 2), dtype=np.float64), "dtype"),
        (np.array([[0, 2], [1, 0]], dtype=np.int32), "data"),
    ],
)
def test_npy_errors(tmp_path, array, field):
    np.save(tmp_path / "m.npy", array)
    with pytest.raises(MapFormatError) as info:
        load_map(tmp_path / "m.npy")
    assert info.value.field == field


def test_npy_object_array_refused_without_unpickling(tmp_path):
    np.save(tmp_path / "m.npy", np.array([[None, 1]], dtype=object), allow_pickle=True)
    with pytest.raises(MapFormatError):
        load_map(tmp_path / "m.npy")


def test_npy_too_large_and_truncated(tmp_path):
    np.save(tmp_path / "m.npy", np.zeros((40, 50), dtype=bool))
    with pytest.raises(MapTooLargeError):
        load_map(tmp_path / "m.npy", max_cells=1999)
    data = (tmp_path / "m.npy").read_bytes()
    (tmp_path / "t.npy").write_bytes(data[:-10])
    with pytest.raises(MapFormatError):
        load_map(tmp_path / "t.npy")


# -- dispatch ---------------------------------------------------------------------------------


def test_unknown_extension_missing_file_and_bad_resolution(tmp_path):
    with pytest.raises(MapFormatError, match="unsupported"):
        load_map(tmp_path / "m.bmp")
    with pytest.raises(MapFormatError) as info:
        load_map(tmp_path / "nope.map")
    assert info.value.path == str(tmp_path / "nope.map")
    np.save(tmp_path / "m.npy", PATTERN)
    for bad in (0.0, -1.0, float("nan"), float("inf"), True, "1"):
        with pytest.raises(MapFormatError) as info:
            load_map(tmp_path / "m.npy", resolution_m=bad)
        assert info.value.field == "resolution_m"


_FUZZ_DIR = Path(tempfile.mkdtemp(prefix="fuzz-maps-"))
_VALID_PGM = b"P5\n3 2\n255\n" + bytes(6)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    data=st.one_of(
        st.binary(max_size=300),
        # Mutations of valid files reach deeper into each parser than random bytes do.
        st.builds(
            lambda base, i, b: base[:i] + bytes([b]) + base[i + 1 :],
            st.sampled_from([_VALID_PGM, b"type octile\nheight 1\nwidth 2\nmap\n.@\n"]),
            st.integers(0, 30),
            st.integers(0, 255),
        ),
    ),
    suffix=st.sampled_from([".map", ".yaml", ".png", ".pgm", ".npy"]),
)
def test_any_bytes_give_a_grid_or_a_planner_error(data, suffix):
    path = _FUZZ_DIR / f"fuzz{suffix}"
    path.write_bytes(data)
    # The yaml's image, for yaml inputs that happen to name one.
    (_FUZZ_DIR / "map.pgm").write_bytes(data)
    try:
        grid = load_map(path, max_cells=10_000)
    except PlannerError:
        return
    assert isinstance(grid, OccupancyGrid)


@settings(max_examples=40, deadline=None)
@given(data=st.binary(max_size=200))
def test_fuzzed_image_behind_a_valid_yaml(tmp_path_factory, data):
    tmp = tmp_path_factory.mktemp("y")
    (tmp / "map.pgm").write_bytes(data)
    try:
        grid = load_map(ros_yaml(tmp), max_cells=10_000)
    except PlannerError:
        return
    assert isinstance(grid, OccupancyGrid) and grid.resolution_m == 0.05
