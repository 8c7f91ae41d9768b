"""Clearance field: the exact distance from every cell centre to the nearest blocked square.

This is the one distance transform the inflation modes threshold (scikit-image / nav2
style: the transform is its own function, the modes only decide thresholds).

Why not ``scipy.ndimage.distance_transform_edt``: it measures centre-to-centre distances.
The drone cares about the distance to the nearest *point* of an obstacle square, and the
nearest square is not always the one with the nearest centre (offsets (7, 0) vs (5, 5): the
centre at (7, 0) is nearer, the square at (5, 5) is nearer). Correcting scipy's answer from
its nearest-centre indices leaves errors of up to ~0.2 cell in the unsafe direction. So we
compute the exact field directly with the same separable lower-envelope algorithm scipy
uses (Felzenszwalb & Huttenlocher), on the squared point-to-square distance

    d^2 = h(x - bx) + h(y - by),   h(u) = max(|u| - 1/2, 0)^2,

which is separable because h depends on one axis only. In quarter units (2 d)^2 every value
is an integer: h4(u) = (2|u| - 1)^2 for u != 0 and 0 for u == 0. The row pass splits h into
the blocked cell's own column (h = 0) and two shifted parabolas (sites at bx +/- 1/2), each a
standard 1-D lower envelope, so the whole field costs three linear scans per row - about
the price of one scipy EDT - and is exact (integer arithmetic on the values).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from planner import _aot
from planner._progress import Progress, run_sliced, span
from planner.errors import PlannerArgumentError

__all__ = ["EDGES", "ClearanceField", "clearance_field"]

EDGES = ("open", "wall")


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, kw_only=True)
class ClearanceField:
    """Exact clearance of every cell centre. Arrays are indexed ``[y, x]`` and read-only.

    Attributes
    ----------
    clearance_m : ndarray of float64
        Distance from the cell centre to the nearest point of a blocked square (0 on blocked
        cells; ``inf`` everywhere when the map has no obstacle and the edge is open).
    key : ndarray of int32 or int64
        ``(2 * clearance in cells) ** 2``: an exact integer, used as a sort key and for exact
        comparisons (``-1`` stands for infinity).
    nearest_x, nearest_y : ndarray of int32 or None
        The blocked cell whose square is nearest (``-1`` or ``width`` / ``height`` when it is
        the outside of the map under ``edge="wall"``; ``-2`` where there is no obstacle at
        all). Ties are broken arbitrarily. None unless requested.
    resolution_m : float
    edge : str
    """

    clearance_m: np.ndarray
    key: np.ndarray
    nearest_x: np.ndarray | None
    nearest_y: np.ndarray | None
    resolution_m: float
    edge: str


def clearance_field(
    blocked: np.ndarray, resolution_m: float = 1.0, edge: str = "open", *, nearest: bool = False,
    progress: Progress | None = None,
) -> ClearanceField:
    """Exact distance from each cell centre to the nearest blocked square.

    Parameters
    ----------
    blocked : ndarray of bool, shape (height, width)
        ``blocked[y, x]`` for cell ``(x, y)``.
    resolution_m : float
        Cell side in metres.
    edge : {"open", "wall"}
        ``"open"``: the map edge is not an obstacle. ``"wall"``: everything outside the map
        counts as blocked, so clearance never exceeds the distance to the edge.
    nearest : bool
        Also return the nearest blocked cell of every cell.
    progress : callable(fraction), optional
        Called with the completed fraction (0..1] while the transform runs, about every
        0.25 s (see `planner._progress`); without it the transform is one compiled call.

    Returns
    -------
    ClearanceField

    Examples
    --------
    >>> import numpy as np
    >>> b = np.zeros((1, 4), dtype=bool); b[0, 0] = True
    >>> clearance_field(b).clearance_m.tolist()
    [[0.0, 0.5, 1.5, 2.5]]
    >>> clearance_field(np.zeros((3, 3), dtype=bool), edge="wall").clearance_m[1].tolist()
    [0.5, 1.5, 0.5]
    """
    if edge not in EDGES:
        raise PlannerArgumentError(f"edge must be one of {EDGES}, got {edge!r}")
    if not (math.isfinite(resolution_m) and resolution_m > 0):
        raise PlannerArgumentError(f"resolution_m must be a positive number, got {resolution_m!r}")
    blocked = np.ascontiguousarray(blocked, dtype=bool)
    if blocked.ndim != 2:
        raise PlannerArgumentError(f"blocked must be 2-D, got shape {blocked.shape}")
    pad = 1 if edge == "wall" else 0
    if pad:
        # A ring of blocked cells is exactly "outside is blocked": the nearest point of the
        # outside region is on the map edge, which is the inner side of the ring's squares.
        blocked = np.pad(blocked, 1, constant_values=True)
    height, width = blocked.shape
    # Quarter-unit squared distances reach 2 * (2 * side)^2; int32 holds them up to 16k cells.
    wide = 2 * (2 * max(height, width)) ** 2 >= np.iinfo(np.int32).max
    dtype = np.int64 if wide else np.int32
    key = np.empty((height, width), dtype=dtype)
    near_x = np.empty((height, width), dtype=np.int32)
    near_y = np.empty((height, width), dtype=np.int32)
    clearance = np.empty((height, width), dtype=np.float64)
    # Columns first (about a sixth of the work), then rows; both split into slices when
    # `progress` wants to hear how far they got.
    col_row = np.empty((height, width), dtype=np.int32)
    half_res = 0.5 * float(resolution_m)
    columns, rows = _aot.kernels(_edt_columns, _edt_rows)  # compiled at install if built
    run_sliced(width, lambda lo, hi: columns(blocked, col_row, lo, hi),
               span(progress, 0.0, 0.15), unit=height)
    run_sliced(height, lambda lo, hi: rows(col_row, key, near_x, near_y, clearance,
                                           half_res, lo, hi),
               span(progress, 0.15, 1.0), unit=width)
    if pad:
        key = key[1:-1, 1:-1]
        near_x = near_x[1:-1, 1:-1]
        near_y = near_y[1:-1, 1:-1]
        clearance = clearance[1:-1, 1:-1]
        # Back to unpadded cell indices; the ring becomes -1 / width / height.
        present = near_x != -2
        near_x = np.where(present, near_x - 1, near_x)
        near_y = np.where(present, near_y - 1, near_y)
    return ClearanceField(
        clearance_m=_readonly(clearance),
        key=_readonly(key),
        nearest_x=_readonly(near_x) if nearest else None,
        nearest_y=_readonly(near_y) if nearest else None,
        resolution_m=float(resolution_m),
        edge=edge,
    )


@njit(cache=True)
def _envelope(g, g_col, sites, width, best, best_site, v, z):
    """1-D lower envelope of parabolas ``g[j] + (q - (2j - 1))**2``, evaluated at ``q = 2x``.

    ``g[j] < 0`` means "no site". Updates ``best`` / ``best_site`` (the blocked column
    ``g_col[j]``) where the envelope is lower. ``v`` (int) and ``z`` (float) are scratch
    arrays of length ``sites + 1``.
    """
    k = -1
    for j in range(sites):
        gj = g[j]
        if gj < 0:
            continue
        s = 2 * j - 1
        fs = gj + s * s
        while k >= 0:
            sv = 2 * v[k] - 1
            # Where parabola j overtakes the envelope's last parabola v[k].
            zz = (fs - (g[v[k]] + sv * sv)) / (2.0 * (s - sv))
            if zz <= z[k]:
                k -= 1
            else:
                break
        k += 1
        v[k] = j
        if k == 0:
            z[k] = -np.inf
        else:
            sv = 2 * v[k - 1] - 1
            z[k] = (fs - (g[v[k - 1]] + sv * sv)) / (2.0 * (s - sv))
    if k < 0:
        return
    z[k + 1] = np.inf
    i = 0
    for x in range(width):
        q = 2 * x
        while z[i + 1] < q:
            i += 1
        j = v[i]
        d = q - (2 * j - 1)
        val = g[j] + d * d
        if best[x] < 0 or val < best[x]:
            best[x] = val
            best_site[x] = g_col[j]


@njit(cache=True)
def _edt_columns(blocked, col_row, x0, x1):
    """Column pass over columns ``[x0, x1)``: the nearest blocked row in the same column,
    from above and from below (-1: none). Columns are independent, so any split works."""
    height = blocked.shape[0]
    span = x1 - x0
    last = np.full(span, -1, dtype=np.int64)
    for y in range(height):
        for i in range(span):
            x = x0 + i
            if blocked[y, x]:
                last[i] = y
            col_row[y, x] = last[i]
    last[:] = -1
    for y in range(height - 1, -1, -1):
        for i in range(span):
            x = x0 + i
            if blocked[y, x]:
                last[i] = y
            if last[i] >= 0 and (col_row[y, x] < 0 or last[i] - y < y - col_row[y, x]):
                col_row[y, x] = last[i]


@njit(cache=True)
def _edt_rows(col_row, key, near_x, near_y, clearance, half_res, y0, y1):
    """Row pass over rows ``[y0, y1)`` (after `_edt_columns` over every column). Rows are
    independent, so any split works."""
    width = col_row.shape[1]
    f = np.empty(width, dtype=np.int64)
    g = np.empty(width + 1, dtype=np.int64)
    g_col = np.empty(width + 1, dtype=np.int64)
    best = np.empty(width, dtype=np.int64)
    best_site = np.empty(width, dtype=np.int64)
    v = np.empty(width + 2, dtype=np.int64)
    z = np.empty(width + 2, dtype=np.float64)
    for y in range(y0, y1):
        for x in range(width):
            r = col_row[y, x]
            if r < 0:
                f[x] = -1
            else:
                dv = abs(y - r)
                f[x] = 0 if dv == 0 else (2 * dv - 1) * (2 * dv - 1)
            # The cell's own column: h(0) = 0, so the vertical term alone.
            best[x] = f[x]
            best_site[x] = x
        # Sites left of x are nearest at their right side (bx + 1/2), sites right of x at
        # their left side (bx - 1/2). Using both shifted parabolas for every site only ever
        # over-estimates the wrong side, so with the own-column term the minimum is exact.
        # Column b's right-side parabola and column b + 1's left-side one share the vertex
        # 2b + 1 (half units): one envelope over the W + 1 vertices 2j - 1 serves both, each
        # vertex keeping the lower of its two columns.
        for j in range(width + 1):
            lo = f[j - 1] if j >= 1 else -1
            hi = f[j] if j < width else -1
            if lo < 0 or (hi >= 0 and hi < lo):
                g[j] = hi
                g_col[j] = j
            else:
                g[j] = lo
                g_col[j] = j - 1
        _envelope(g, g_col, width + 1, width, best, best_site, v, z)
        for x in range(width):
            key[y, x] = best[x]
            if best[x] < 0:
                near_x[y, x] = -2
                near_y[y, x] = -2
                clearance[y, x] = np.inf
            else:
                clearance[y, x] = np.sqrt(np.float64(best[x])) * half_res
                near_x[y, x] = best_site[x]
                near_y[y, x] = col_row[y, best_site[x]]
