"""MovingAI grid benchmark files: ``.map`` occupancy grids and ``.scen`` query lists.

Format (https://movingai.com/benchmarks/formats.html)::

    type octile
    height H
    width W
    map
    <H rows of exactly W characters>

``.`` ``G`` ``S`` are passable; ``@`` ``O`` ``T`` ``W`` are obstacles (``T`` trees and ``W``
water are impassable for the no-corner-cutting octile benchmarks whose optimal lengths the
``.scen`` files record). Row 0 is the top of the file, which is our north edge, so a file
row is array row ``y`` and a column is ``x``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import MapFormatError, MapTooLargeError
from planner.grid import OccupancyGrid

__all__ = [
    "DEFAULT_MAX_CELLS",
    "Scenario",
    "read_movingai_map",
    "read_scenarios",
]

DEFAULT_MAX_CELLS = 100_000_000
"""Largest map :func:`read_movingai_map` accepts unless told otherwise (about 100 MB as bool)."""

_HEADER_LINES = 4
# A header line longer than this is not a header: stop before reading a huge garbage line.
_MAX_HEADER_LINE = 256

# Byte -> class lookup used to classify every map character at once.
_FREE, _BLOCKED, _INVALID = 0, 1, 2
_CLASS = np.full(256, _INVALID, dtype=np.uint8)
_CLASS[np.frombuffer(b".GS", dtype=np.uint8)] = _FREE
_CLASS[np.frombuffer(b"@OTW", dtype=np.uint8)] = _BLOCKED
_CLASS.setflags(write=False)


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """One query of a MovingAI ``.scen`` file.

    Attributes
    ----------
    bucket : int
        Difficulty bucket (roughly ``optimal_length // 4``).
    map_name : str
        The map file the query is for, as written in the file (e.g. ``maps/dao/den312d.map``).
    map_width, map_height : int
        The map's size, for a consistency check against the loaded map.
    start, goal : tuple[int, int]
        Cells ``(x, y)``.
    optimal_length : float
        Optimal octile path length (no corner cutting), as printed (5 decimals usually).
    optimal_length_tolerance : float
        How far the exact optimum may lie from `optimal_length`: 1e-4 for sets printed with
        8 decimals; the older ``%g`` sets (6 significant digits, trailing zeros dropped, so
        ``146.853`` may be 146.85281) were also computed with sqrt 2 ~ 1.41421, which drifts
        by up to 2.6e-6 per unit of length, so their tolerance adds both.
    line : int
        1-based line number in the file, for messages.
    """

    bucket: int
    map_name: str
    map_width: int
    map_height: int
    start: tuple[int, int]
    goal: tuple[int, int]
    optimal_length: float
    optimal_length_tolerance: float
    line: int


def _header_value(line: bytes, name: str, path: str, lineno: int) -> int:
    parts = line.split()
    if len(parts) != 2 or parts[0].decode("ascii", "replace").lower() != name:
        raise MapFormatError(
            f"expected '{name} <positive integer>', got {line[:60]!r}",
            path=path,
            line=lineno,
            field=name,
        )
    try:
        value = int(parts[1])
    except ValueError:
        value = 0
    if value < 1:
        raise MapFormatError(
            f"{name} must be a positive integer, got {parts[1][:30]!r}",
            path=path,
            line=lineno,
            field=name,
        )
    return value


def _read_header(stream, path: str) -> tuple[int, int]:
    """Read the 4 header lines; return ``(height, width)``. The stream is left at the grid."""
    lines = []
    for lineno in range(1, _HEADER_LINES + 1):
        raw = stream.readline(_MAX_HEADER_LINE + 1)
        if not raw:
            raise MapFormatError("file ends inside the header", path=path, line=lineno)
        if len(raw) > _MAX_HEADER_LINE and not raw.endswith(b"\n"):
            raise MapFormatError("header line too long", path=path, line=lineno)
        lines.append(raw.rstrip(b"\r\n"))
    type_line = lines[0].split()
    if len(type_line) != 2 or type_line[0].lower() != b"type":
        raise MapFormatError(
            f"expected 'type octile', got {lines[0][:60]!r}", path=path, line=1, field="type"
        )
    if type_line[1].lower() != b"octile":
        raise MapFormatError(
            f"unsupported map type {type_line[1][:30]!r} (only 'octile')",
            path=path,
            line=1,
            field="type",
        )
    # The format fixes the order height, width; a swapped pair is accepted because both are
    # named, so nothing is ambiguous.
    first = lines[1].split()[:1]
    if first == [b"width"]:
        width = _header_value(lines[1], "width", path, 2)
        height = _header_value(lines[2], "height", path, 3)
    else:
        height = _header_value(lines[1], "height", path, 2)
        width = _header_value(lines[2], "width", path, 3)
    if lines[3].strip().lower() != b"map":
        raise MapFormatError(
            f"expected 'map', got {lines[3][:60]!r}", path=path, line=4, field="map"
        )
    return height, width


def read_movingai_map(
    path: str | os.PathLike[str],
    *,
    max_cells: int = DEFAULT_MAX_CELLS,
    resolution_m: float = 1.0,
) -> OccupancyGrid:
    """Read a MovingAI ``.map`` file.

    Parameters
    ----------
    path : path-like
        The ``.map`` file.
    max_cells : int
        Refuse maps with more cells than this (checked from the header, before the grid is
        read or allocated).
    resolution_m : float
        Cell size to record in the grid (MovingAI maps carry none).

    Returns
    -------
    OccupancyGrid
        ``blocked[y, x]`` is True for ``@ O T W``; ``source`` is `path`.

    Raises
    ------
    MapFormatError
        Bad header, a row shorter or longer than ``width``, too few or too many rows, or a
        character outside ``. G S @ O T W``; names the file and 1-based line.
    MapTooLargeError
        ``height * width > max_cells``.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "tiny.map"
    >>> _ = p.write_text("type octile\\nheight 2\\nwidth 3\\nmap\\n.@.\\n...\\n")
    >>> read_movingai_map(p).blocked.astype(int).tolist()
    [[0, 1, 0], [0, 0, 0]]
    """
    name = os.fspath(path)
    with open(name, "rb") as stream:
        height, width = _read_header(stream, name)
        cells = height * width
        if cells > max_cells:
            raise MapTooLargeError(path=name, cells=cells, limit=max_cells)
        # Each row is W chars plus "\n" or "\r\n"; a file much longer than that is garbage
        # (or trailing junk) and is refused without reading it all.
        limit = height * (width + 2) + 4096
        # read(n) reserves n bytes up front: a 50-byte file whose header claims 10^8 cells
        # must not cost 100 MB, so read no more than the file holds.
        size = os.fstat(stream.fileno()).st_size
        remaining = size - stream.tell() if size > 0 else limit + 1
        body = stream.read(max(0, min(limit + 1, remaining)))
    if len(body) > limit:
        raise MapFormatError(
            f"grid section longer than {height} rows of {width} characters",
            path=name,
            line=_HEADER_LINES + height + 1,
        )
    blocked = _parse_grid(body, height, width, name)
    return OccupancyGrid(blocked=blocked, resolution_m=resolution_m, source=name)


def _parse_grid(body: bytes, height: int, width: int, path: str) -> np.ndarray:
    """Vectorised parse of the grid rows: returns ``blocked`` of shape (height, width)."""
    data = np.frombuffer(body, dtype=np.uint8)
    first_line = _HEADER_LINES + 1
    if data.size == 0:
        raise MapFormatError(f"no map rows, expected {height}", path=path, line=first_line)
    # Line ends: "\n" splits rows; a "\r" directly before it belongs to the line end.
    newlines = np.flatnonzero(data == 10)
    starts = np.concatenate(([0], newlines + 1))
    ends = np.concatenate((newlines, [data.size]))
    cr = (ends > starts) & (data[np.maximum(ends - 1, 0)] == 13)
    ends = ends - cr
    lengths = ends - starts
    # Trailing blank lines (and the empty piece after the final newline) are allowed.
    nonblank = np.flatnonzero(lengths > 0)
    last = int(nonblank[-1]) + 1 if nonblank.size else 0
    rows = last
    if rows < height:
        # Short rows are the likelier mistake than a missing row; report them first.
        bad = np.flatnonzero(lengths[:rows] != width)
        if bad.size:
            i = int(bad[0])
            raise MapFormatError(
                f"row {i} has {int(lengths[i])} characters, expected {width}",
                path=path,
                line=first_line + i,
            )
        raise MapFormatError(
            f"only {rows} map rows, expected {height}", path=path, line=first_line + rows
        )
    if rows > height:
        raise MapFormatError(f"more than {height} map rows", path=path, line=first_line + height)
    bad = np.flatnonzero(lengths[:height] != width)
    if bad.size:
        i = int(bad[0])
        raise MapFormatError(
            f"row {i} has {int(lengths[i])} characters, expected {width}",
            path=path,
            line=first_line + i,
        )
    # Every row has exactly `width` chars, so the rows sit at starts[i] .. starts[i] + width.
    stride = int(starts[1] - starts[0]) if height > 1 else width
    if height == 1 or np.all(np.diff(starts[:height]) == stride):
        # Uniform line ends (the normal case): a strided view, no index array.
        chars = np.lib.stride_tricks.as_strided(
            data[int(starts[0]) :], shape=(height, width), strides=(stride, 1), writeable=False
        )
    else:
        chars = data[starts[:height, None] + np.arange(width)[None, :]]
    classes = _CLASS[chars]
    invalid = np.flatnonzero(classes.ravel() == _INVALID)
    if invalid.size:
        y, x = divmod(int(invalid[0]), width)
        char = bytes([int(data[starts[y] + x])])
        raise MapFormatError(
            f"unknown map character {char!r} at column {x} (x={x}, y={y})",
            path=path,
            line=first_line + y,
        )
    return classes == _BLOCKED


def _print_tolerance(text: str, value: float) -> float:
    """How far the exact optimum may be from the printed `text` (see `Scenario`)."""
    digits = text.lstrip("+-").lower().split("e")[0]
    significant = len(digits.replace(".", "").lstrip("0"))
    if value == 0 or significant > 6:
        return 1e-4
    # A %g-printed set: half a unit in the 6th significant digit, plus the drift of the
    # 5-decimal sqrt(2) those sets were computed with (|1.41421 - sqrt 2| = 3.6e-6 per
    # diagonal step; at most length / sqrt 2 diagonal steps).
    exponent = math.floor(math.log10(value))
    printing = 0.5 * 10.0 ** (exponent - 5)
    return max(1e-4, printing + 2.6e-6 * value)


def read_scenarios(path: str | os.PathLike[str]) -> list[Scenario]:
    """Read a MovingAI ``.scen`` file.

    Parameters
    ----------
    path : path-like
        The file: a ``version 1`` line, then one query per line with 9 tab-separated fields
        ``bucket map width height start_x start_y goal_x goal_y optimal_length``.

    Returns
    -------
    list of Scenario
        In file order.

    Raises
    ------
    MapFormatError
        Missing version line, a line with the wrong number of fields or a non-number;
        names the file and line (and the field).
    """
    name = os.fspath(path)
    text = Path(name).read_bytes().decode("utf-8", "replace")
    lines = text.splitlines()
    if not lines or lines[0].split()[:1] != ["version"]:
        raise MapFormatError("expected a 'version 1' line", path=name, line=1, field="version")
    version = lines[0].split()
    if len(version) != 2 or version[1] not in ("1", "1.0"):
        raise MapFormatError(
            f"unsupported scenario version {lines[0][:40]!r}", path=name, line=1, field="version"
        )
    fields = ("bucket", "map", "width", "height", "start_x", "start_y", "goal_x", "goal_y")
    out: list[Scenario] = []
    for lineno, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        # Tabs separate fields (map names may hold spaces); fall back to whitespace.
        parts = line.split("\t")
        if len(parts) != 9:
            parts = line.split()
        if len(parts) != 9:
            raise MapFormatError(f"expected 9 fields, got {len(parts)}", path=name, line=lineno)
        ints = []
        for i in (0, 2, 3, 4, 5, 6, 7):
            try:
                ints.append(int(parts[i]))
            except ValueError:
                raise MapFormatError(
                    f"{fields[i]} must be an integer, got {parts[i][:30]!r}",
                    path=name,
                    line=lineno,
                    field=fields[i],
                ) from None
        try:
            optimal = float(parts[8])
        except ValueError:
            optimal = math.nan
        if not (math.isfinite(optimal) and optimal >= 0):
            raise MapFormatError(
                f"optimal_length must be a number >= 0, got {parts[8][:30]!r}",
                path=name,
                line=lineno,
                field="optimal_length",
            )
        bucket, width, height, sx, sy, gx, gy = ints
        if (
            width < 1
            or height < 1
            or min(sx, sy, gx, gy) < 0
            or max(sx, gx) >= width
            or max(sy, gy) >= height
        ):
            raise MapFormatError(
                f"start ({sx}, {sy}) or goal ({gx}, {gy}) outside the {width} x {height} map",
                path=name,
                line=lineno,
            )
        out.append(
            Scenario(
                bucket=bucket,
                map_name=parts[1].strip(),
                map_width=width,
                map_height=height,
                start=(sx, sy),
                goal=(gx, gy),
                optimal_length=optimal,
                optimal_length_tolerance=_print_tolerance(parts[8].strip(), optimal),
                line=lineno,
            )
        )
    return out
