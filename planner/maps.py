"""Map loading: one entry point, `load_map`, dispatching on the file extension.

Formats
-------
``.map``
    MovingAI benchmark grid (`planner.movingai.read_movingai_map`).
``.yaml`` / ``.yml``
    ROS ``map_server`` metadata plus its image, read the way map_server reads it (below).
``.png`` / ``.pgm``
    A plain image: a pixel is free iff its brightness (mean of its colour channels, 0-255)
    is above 205 and it is not transparent (alpha < 128); everything else is blocked. 205
    is the grey ``map_saver`` writes for unknown space, so saved maps load with unknown =
    blocked, and anti-aliased grey edges count as obstacles (the safe side).
``.npy``
    A 2-D boolean array, or integers that are all 0 or 1 (1 = blocked), read with
    ``allow_pickle=False``.

ROS map_server semantics
------------------------
Keys (all but ``mode`` required, as map_server requires them): ``image`` (relative to the
YAML file's directory unless absolute), ``resolution`` (m/pixel), ``origin`` ``[x, y, yaw]``
(the outer corner of the bottom-left pixel; yaw must be 0 - a rotated map would put the
obstacles in the wrong place once geo-referenced), ``negate`` (0/1), ``occupied_thresh``,
``free_thresh`` (0 <= free < occupied <= 1), ``mode`` (``trinary`` default, ``scale``,
``raw``). For each pixel, ``v`` = mean of the colour channels (alpha excluded),
``v = 255 - v`` if negate; then

- trinary / scale: ``p = (255 - v) / 255``; ``p > occupied_thresh`` is occupied,
  ``p < free_thresh`` is free, anything between is unknown (trinary) or a scaled cost
  (scale); in scale mode a pixel with alpha < 255 is unknown.
- raw: the value itself is the occupancy; only 0 is free.

Only cells map_server would publish as free (0) are free here: **unknown and intermediate
cells are blocked**. The planner never flies through space nobody has seen.

Every loader checks the cell count against ``max_cells`` from the header before allocating
(`MapTooLargeError`), names the file and the line or field at fault (`MapFormatError`),
and builds the grid only once everything has been read and checked.
"""

from __future__ import annotations

import math
import os
import re
import struct
import tokenize
import warnings
import zlib
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from planner.errors import MapFormatError, MapTooLargeError, PlannerArgumentError
from planner.grid import OccupancyGrid
from planner.movingai import DEFAULT_MAX_CELLS, read_movingai_map

__all__ = ["DEFAULT_MAX_CELLS", "IMAGE_FREE_ABOVE", "load_map"]

IMAGE_FREE_ABOVE = 205
"""Plain images: a pixel brighter than this (0-255) and opaque is free."""

_ROS_REQUIRED = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")
_ROS_MODES = ("trinary", "scale", "raw")
# What Pillow raises on corrupt input varies by codec; these are the types it uses.
_IMAGE_ERRORS = (
    OSError,
    SyntaxError,
    ValueError,
    EOFError,
    struct.error,
    IndexError,
    TypeError,
    zlib.error,
    Image.DecompressionBombError,
)
# numpy parses the header as a Python literal; garbage surfaces as any of these.
_NPY_HEADER_ERRORS = (ValueError, EOFError, SyntaxError, struct.error, tokenize.TokenError,
                      TypeError, KeyError)


def load_map(
    path: str | os.PathLike[str],
    resolution_m: float | None = None,
    *,
    max_cells: int = DEFAULT_MAX_CELLS,
) -> OccupancyGrid:
    """Load an occupancy grid from a ``.map``, ROS ``.yaml``, ``.png``/``.pgm`` or ``.npy`` file.

    Parameters
    ----------
    path : path-like
        The map file; the format is chosen by its extension (see the module docstring).
    resolution_m : float, optional
        Cell size in metres. Formats without one (MovingAI, images, npy) default to 1.0. A
        ROS yaml carries its own; when both are given **the argument wins** (so a map can be
        rescaled without editing it).
    max_cells : int
        Refuse maps with more cells than this, checked from the header before allocating.

    Returns
    -------
    OccupancyGrid
        ``blocked[y, x]``, row 0 = top of the file/image = north; ``source`` is the path.

    Raises
    ------
    MapFormatError
        Unknown extension, unreadable or malformed file (names the file and line or field).
    MapTooLargeError
        More than `max_cells` cells.

    Examples
    --------
    >>> import tempfile, pathlib, numpy as np
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "tiny.npy"
    >>> np.save(p, np.array([[0, 1], [0, 0]], dtype=np.uint8))
    >>> load_map(p, resolution_m=0.5).blocked.tolist()
    [[False, True], [False, False]]
    """
    name = os.fspath(path)
    if resolution_m is not None and not (
        isinstance(resolution_m, (int, float))
        and not isinstance(resolution_m, bool)
        and math.isfinite(resolution_m)
        and resolution_m > 0
    ):
        raise MapFormatError(
            f"resolution_m must be a positive number, got {resolution_m!r}",
            path=name,
            field="resolution_m",
        )
    suffix = Path(name).suffix.lower()
    loaders = {
        ".map": _load_movingai,
        ".yaml": _load_ros_yaml,
        ".yml": _load_ros_yaml,
        ".png": _load_plain_image,
        ".pgm": _load_plain_image,
        ".npy": _load_npy,
    }
    loader = loaders.get(suffix)
    if loader is None:
        raise MapFormatError(
            f"unsupported map format {suffix or '(no extension)'!r}; "
            "expected .map, .yaml, .png, .pgm or .npy",
            path=name,
        )
    try:
        return loader(name, resolution_m, max_cells)
    except (MapFormatError, MapTooLargeError):
        raise
    except OSError as exc:
        # Missing or unreadable file: one boundary turns it into our error.
        raise MapFormatError(f"cannot read map: {exc.strerror or exc}", path=name) from exc


def _load_movingai(name: str, resolution_m: float | None, max_cells: int) -> OccupancyGrid:
    return read_movingai_map(
        name, max_cells=max_cells, resolution_m=1.0 if resolution_m is None else resolution_m
    )


# -- images -----------------------------------------------------------------------------------


def _open_image(name: str, max_cells: int, formats: list[str] | None, shown: str):
    """Open an image lazily and check its size from the header before decoding pixels."""
    try:
        with warnings.catch_warnings():
            # We enforce our own cell limit below; Pillow's warning would only be noise.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            image = Image.open(name, formats=formats)
    except FileNotFoundError as exc:
        raise MapFormatError("image not found", path=shown) from exc
    except UnidentifiedImageError as exc:
        raise MapFormatError("not a readable image", path=shown) from exc
    except Image.DecompressionBombError as exc:
        # Pillow refuses headers over 2 x MAX_IMAGE_PIXELS before our own check runs; it is
        # the same refusal (nothing allocated), so report it as one, with the cell count.
        found = re.search(r"\((\d+) pixels\)", str(exc))
        cells = int(found.group(1)) if found else 2 * (Image.MAX_IMAGE_PIXELS or 0) + 1
        limit = min(max_cells, 2 * Image.MAX_IMAGE_PIXELS) if Image.MAX_IMAGE_PIXELS else max_cells
        raise MapTooLargeError(path=shown, cells=cells, limit=limit) from exc
    except _IMAGE_ERRORS as exc:
        raise MapFormatError(f"corrupt image header: {exc}", path=shown) from exc
    width, height = image.size
    if width < 1 or height < 1:
        image.close()
        raise MapFormatError(f"image has no pixels ({width} x {height})", path=shown)
    if width * height > max_cells:
        image.close()
        raise MapTooLargeError(path=shown, cells=width * height, limit=max_cells)
    return image


def _pixels(image, shown: str) -> tuple[np.ndarray, np.ndarray | None]:
    """Decode to (channel mean on 0-255 as float32, alpha 0-255 or None)."""
    try:
        with image:
            image.load()
            mode = image.mode
            if mode == "P":
                image = image.convert("RGBA" if "transparency" in image.info else "RGB")
                mode = image.mode
            elif mode == "PA":
                image = image.convert("RGBA")
                mode = "RGBA"
            data = np.asarray(image)
    except _IMAGE_ERRORS as exc:
        raise MapFormatError(f"corrupt image data: {exc}", path=shown) from exc
    alpha = None
    if mode == "1":
        value = data.astype(np.float32) * 255.0
    elif mode == "L":
        value = data.astype(np.float32)
    elif mode == "LA":
        value = data[..., 0].astype(np.float32)
        alpha = data[..., 1]
    elif mode in ("RGB", "RGBA"):
        value = data[..., :3].astype(np.float32).mean(axis=2)
        if mode == "RGBA":
            alpha = data[..., 3]
    elif mode.startswith("I;16"):
        value = data.astype(np.float32) * np.float32(255.0 / 65535.0)
    elif mode == "I":
        # Pillow opens 16-bit PGM as "I", already rescaled from its maxval to 0..65535.
        value = data.astype(np.float32) * np.float32(255.0 / 65535.0)
    else:
        raise MapFormatError(f"unsupported image mode {mode!r}", path=shown)
    if value.ndim != 2:
        raise MapFormatError(f"unexpected image shape {data.shape}", path=shown)
    return value, alpha


def _load_plain_image(name: str, resolution_m: float | None, max_cells: int) -> OccupancyGrid:
    formats = ["PNG"] if name.lower().endswith(".png") else ["PPM"]
    value, alpha = _pixels(_open_image(name, max_cells, formats, name), name)
    blocked = value <= IMAGE_FREE_ABOVE
    if alpha is not None:
        blocked |= alpha < 128
    return OccupancyGrid(
        blocked=blocked, resolution_m=1.0 if resolution_m is None else resolution_m, source=name
    )


# -- ROS map_server yaml ----------------------------------------------------------------------


def _key_lines(text: str) -> dict[str, int]:
    """1-based line of each top-level key, for messages."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return {}
    lines: dict[str, int] = {}
    if isinstance(node, yaml.MappingNode):
        for key, _value in node.value:
            if isinstance(key, yaml.ScalarNode):
                lines[str(key.value)] = key.start_mark.line + 1
    return lines


def _number(doc: dict[str, Any], key: str, name: str, lines: dict[str, int]) -> float:
    value = doc[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MapFormatError(
            f"{key} must be a finite number, got {value!r}", path=name, line=lines.get(key),
            field=key,
        )
    return float(value)


def _load_ros_yaml(name: str, resolution_m: float | None, max_cells: int) -> OccupancyGrid:
    with open(name, "rb") as stream:
        raw = stream.read(1 << 20)
        if stream.read(1):
            raise MapFormatError("metadata file larger than 1 MiB", path=name)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MapFormatError(f"not UTF-8 text (byte {exc.start})", path=name) from exc
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        problem = getattr(exc, "problem", None) or str(exc)
        raise MapFormatError(f"invalid YAML: {problem}", path=name, line=line) from exc
    if not isinstance(doc, dict):
        raise MapFormatError("expected a mapping of map_server keys", path=name, line=1)
    lines = _key_lines(text)
    for key in _ROS_REQUIRED:
        if key not in doc:
            raise MapFormatError(f"missing required key {key!r}", path=name, field=key)

    def bad(key: str, message: str) -> MapFormatError:
        return MapFormatError(message, path=name, line=lines.get(key), field=key)

    image_name = doc["image"]
    if not isinstance(image_name, str) or not image_name.strip():
        raise bad("image", f"image must be a file name, got {image_name!r}")
    resolution = _number(doc, "resolution", name, lines)
    if resolution <= 0:
        raise bad("resolution", f"resolution must be > 0, got {resolution!r}")
    origin = doc["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise bad("origin", f"origin must be [x, y, yaw], got {origin!r}")
    for value in origin:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad("origin", f"origin entries must be numbers, got {origin!r}")
        if not math.isfinite(value):
            raise bad("origin", f"origin entries must be finite, got {origin!r}")
    if origin[2] != 0:
        raise bad("origin", f"rotated maps (yaw {origin[2]!r}) are not supported")
    negate = doc["negate"]
    if negate not in (0, 1) or isinstance(negate, float):
        raise bad("negate", f"negate must be 0 or 1, got {negate!r}")
    occupied = _number(doc, "occupied_thresh", name, lines)
    free = _number(doc, "free_thresh", name, lines)
    if not 0.0 <= occupied <= 1.0:
        raise bad("occupied_thresh", f"occupied_thresh must be in [0, 1], got {occupied!r}")
    if not 0.0 <= free <= 1.0:
        raise bad("free_thresh", f"free_thresh must be in [0, 1], got {free!r}")
    if not free < occupied:
        raise bad("free_thresh", f"free_thresh {free} must be below occupied_thresh {occupied}")
    mode = doc.get("mode", "trinary")
    if mode not in _ROS_MODES:
        raise bad("mode", f"mode must be one of {_ROS_MODES}, got {mode!r}")

    image_path = Path(image_name)
    if not image_path.is_absolute():
        image_path = Path(name).parent / image_path
    shown = f"{name} -> {image_path}"
    if not image_path.is_file():
        raise bad("image", f"image {str(image_path)!r} not found")
    value, alpha = _pixels(_open_image(str(image_path), max_cells, None, shown), shown)
    if negate:
        value = 255.0 - value
    if mode == "raw":
        blocked = value != 0
    else:
        p = (255.0 - value) / 255.0
        # Free only where map_server publishes 0; occupied, unknown and scaled costs block.
        blocked = ~(p < free)
        if mode == "scale" and alpha is not None:
            blocked |= alpha < 255
    return OccupancyGrid(
        blocked=blocked,
        resolution_m=resolution if resolution_m is None else resolution_m,
        source=name,
        origin_m=(float(origin[0]), float(origin[1])),
    )


# -- npy --------------------------------------------------------------------------------------


def _load_npy(name: str, resolution_m: float | None, max_cells: int) -> OccupancyGrid:
    with open(name, "rb") as stream:
        try:
            version = np.lib.format.read_magic(stream)
            if version == (1, 0):
                shape, _fortran, dtype = np.lib.format.read_array_header_1_0(stream)
            elif version in ((2, 0), (3, 0)):
                shape, _fortran, dtype = np.lib.format.read_array_header_2_0(stream)
            else:
                raise PlannerArgumentError(f"unsupported .npy version {version}")
        except _NPY_HEADER_ERRORS as exc:
            raise MapFormatError(f"bad .npy header: {exc}", path=name, field="header") from exc
        if len(shape) != 2 or shape[0] < 1 or shape[1] < 1:
            raise MapFormatError(
                f"expected a non-empty 2-D array, got shape {shape}", path=name, field="shape"
            )
        if dtype.kind not in "biu" or dtype.hasobject:
            raise MapFormatError(
                f"expected bool or integer cells, got dtype {dtype}", path=name, field="dtype"
            )
        cells = int(shape[0]) * int(shape[1])
        if cells > max_cells:
            raise MapTooLargeError(path=name, cells=cells, limit=max_cells)
        # np.load allocates the whole array before reading: a short file whose header claims
        # 9 x 10^7 int64 cells would reserve 720 MB only to fail. Check the data is there.
        needed = cells * dtype.itemsize
        available = os.fstat(stream.fileno()).st_size - stream.tell()
        if available < needed:
            raise MapFormatError(
                f"the header needs {needed} bytes of cell data, the file holds {available}",
                path=name,
                field="data",
            )
        stream.seek(0)
        try:
            array = np.load(stream, allow_pickle=False)
        except (ValueError, EOFError, OSError) as exc:
            raise MapFormatError(f"corrupt .npy data: {exc}", path=name, field="data") from exc
    if array.shape != tuple(shape):
        raise MapFormatError("array shape does not match its header", path=name, field="shape")
    if array.dtype.kind != "b":
        bad = (array != 0) & (array != 1)
        if bad.any():
            y, x = (int(v) for v in np.argwhere(bad)[0])
            raise MapFormatError(
                f"integer cells must be 0 or 1; cell ({x}, {y}) is {array[y, x]}",
                path=name,
                field="data",
            )
    return OccupancyGrid(
        blocked=array.astype(bool),
        resolution_m=1.0 if resolution_m is None else resolution_m,
        source=name,
    )
