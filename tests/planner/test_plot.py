"""The planner figure: a real PNG, the band drawn in its k colour, atomic writes, any map size."""

from __future__ import annotations

import os
import stat
from types import SimpleNamespace

import numpy as np
import pytest
from matplotlib import colormaps
from PIL import Image

from planner.grid import DroneSpec, OccupancyGrid
from planner.plot import plot_plan

DRONE = DroneSpec(radius_m=1.0, safety_margin_m=1.5)  # k from 0.4 to 1


def _scene(h, w, band_k, mode="local"):
    """A pillar with a 3-cell band around it whose cells all carry coefficient `band_k`."""
    blocked = np.zeros((h, w), dtype=bool)
    cy, cx = h // 2, w // 2
    s = max(1, min(h, w) // 8)
    blocked[cy - s : cy + s, cx - s : cx + s] = True
    band = np.zeros_like(blocked)
    band[max(cy - s - 3, 0) : cy + s + 3, max(cx - s - 3, 0) : cx + s + 3] = True
    band &= ~blocked
    coefficient = np.where(band, band_k, 1.0)
    return SimpleNamespace(
        grid=OccupancyGrid(blocked=blocked),
        drone=DRONE,
        mode=mode,
        traversable=~blocked & ~band,
        coefficient=coefficient,
    )


def _path(h, w):
    cells = np.array([(x, 1) for x in range(1, w - 1)], dtype=np.int64)
    return SimpleNamespace(
        cells=cells,
        jump_points=cells[[0, len(cells) // 2, -1]],
        waypoints=cells[[0, -1]].astype(float),
        waypoints_length_m=float(len(cells) - 1),
    )


def _has_colour(png, rgb, tol=6):
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    target = np.array([round(255 * c) for c in rgb[:3]])
    close = np.all(np.abs(img - target) <= tol, axis=-1)
    return int(close.sum())


@pytest.mark.parametrize("band_k", [0.4, 0.7, 1.0])
def test_writes_a_png_with_the_band_in_its_k_colour(tmp_path, band_k):
    inf = _scene(60, 80, band_k)
    out = plot_plan(inf, _path(60, 80), tmp_path / "plan.png", trajectory=[[1, 2], [70, 3]])
    with Image.open(out) as img:
        assert img.format == "PNG"
        w, h = img.size
    assert 500 <= w <= 1400 and 400 <= h <= 1800
    # viridis over [r/D, 1] = [0.4, 1]: the band's pixels carry exactly its k's colour.
    rgb = colormaps["viridis"]((band_k - 0.4) / 0.6)
    assert _has_colour(out, rgb) > 200


def test_band_colour_tells_coefficients_apart(tmp_path):
    low = plot_plan(_scene(40, 40, 0.4), None, tmp_path / "low.png")
    high = plot_plan(_scene(40, 40, 1.0), None, tmp_path / "high.png")
    purple, yellow = colormaps["viridis"](0.0), colormaps["viridis"](1.0)
    assert _has_colour(low, purple) > 200
    assert _has_colour(high, yellow) > 200
    # The colorbar shows the whole scale in both, so compare the map area counts.
    assert _has_colour(low, purple) > 3 * _has_colour(high, purple)


def test_mode_none_draws_no_band(tmp_path):
    inf = _scene(40, 40, 0.4, mode="none")
    out = plot_plan(inf, _path(40, 40), tmp_path / "none.png")
    assert _has_colour(out, colormaps["viridis"](0.0)) == 0


def test_written_through_the_atomic_writer_a_figure_is_0644_and_leaves_no_temporary_files(
        tmp_path):
    # missionctl writes the figure with missions.formats.write_atomic, the one atomic writer.
    from missions import MissionFileError
    from missions.formats import write_atomic

    target = tmp_path / "plan.png"
    write_atomic(target, lambda fh: plot_plan(_scene(20, 30, 0.5), _path(20, 30), fh,
                                              title="custom"))
    assert Image.open(target).format == "PNG"
    assert stat.S_IMODE(target.stat().st_mode) == 0o644
    assert sorted(os.listdir(tmp_path)) == ["plan.png"]
    before = target.read_bytes()
    with pytest.raises(MissionFileError):
        write_atomic(tmp_path / "missing" / "plan.png",
                     lambda fh: plot_plan(_scene(20, 30, 0.5), None, fh))
    with pytest.raises(ValueError, match="trajectory"):
        write_atomic(target, lambda fh: plot_plan(_scene(20, 30, 0.5), None, fh,
                                                  trajectory=np.zeros((3, 3))))
    assert sorted(os.listdir(tmp_path)) == ["plan.png"]  # the failed writes left nothing
    assert target.read_bytes() == before


def test_one_cell_map(tmp_path):
    inf = SimpleNamespace(
        grid=OccupancyGrid(blocked=np.zeros((1, 1), dtype=bool)),
        drone=DRONE,
        mode="uniform",
        traversable=np.ones((1, 1), dtype=bool),
        coefficient=np.ones((1, 1)),
    )
    path = SimpleNamespace(cells=np.array([[0, 0]]), jump_points=np.array([[0, 0]]),
                           waypoints=np.array([[0.0, 0.0]]))
    out = plot_plan(inf, path, tmp_path / "one.png")
    assert Image.open(out).size[0] > 300


def test_huge_map_is_downsampled_for_the_raster(tmp_path):
    inf = _scene(4096, 4096, 0.55)
    cells = np.array([(i, i) for i in range(100, 4000)], dtype=np.int64)
    path = SimpleNamespace(cells=cells, jump_points=cells[[0, -1]],
                           waypoints=cells[[0, -1]].astype(float))
    out = plot_plan(inf, path, tmp_path / "huge.png", max_pixels=512, dpi=60)
    with Image.open(out) as img:
        w, h = img.size
    assert 250 < w < 1000 and 250 < h < 1000
    assert _has_colour(out, colormaps["viridis"]((0.55 - 0.4) / 0.6)) > 100


def test_plots_a_real_plan_in_every_mode(tmp_path, movingai_dir):
    from planner import inflate, plan_path
    from planner.movingai import read_movingai_map

    grid = read_movingai_map(movingai_dir / "den312d.map")
    for mode in ("none", "uniform", "obstacle", "local"):
        inflated = inflate(grid, DRONE, mode)
        path = plan_path(inflated, (10, 13), (51, 74)) if mode != "uniform" else None
        out = plot_plan(inflated, path, tmp_path / f"{mode}.png", dpi=60)
        with Image.open(out) as img:
            assert img.format == "PNG" and img.size[0] > 250
        if mode != "none":
            # The band around the walls carries the k = 1 colour in every inflating mode.
            assert _has_colour(out, colormaps["viridis"](1.0)) > 200
