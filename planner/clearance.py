"""Continuous clearance: exact distance from points, segments and polylines to the obstacles.

The clearance of a point is the Euclidean distance from it to the nearest point of any blocked
cell's square (cell ``(x, y)`` is the square ``[x-0.5, x+0.5] x [y-0.5, y+0.5]`` in cell
coordinates), 0 inside one. With ``edge="wall"`` the outside of the map counts as blocked too;
with ``edge="open"`` it does not. Points are given in cell coordinates ``(x, y)``; results are in
metres (cells times ``resolution_m``).

These are exact, not sampled: a drone whose centre follows a segment with clearance c never comes
closer than c to an obstacle square anywhere along it - the property cell-centre checks cannot
give (a step between two safe cell centres can pass closer to an obstacle corner than either).

The exact cell-centre clearance field a query needs is computed once per (grid, edge) in O(cells)
and kept by the grid (`planner.motion`: an InflatedGrid brings the one its inflation computed).
"""

from __future__ import annotations

import numpy as np

from planner.distance import EDGES
from planner.errors import PlannerArgumentError, PlannerTypeError
from planner.grid import OccupancyGrid
from planner.motion import MotionChecker, motion_checker

__all__ = [
    "EDGES",
    "centre_clearance_m",
    "point_clearance_m",
    "polyline_clearance_m",
    "segment_clearance_m",
    "segment_clears",
]


def _resolve(grid, edge: str | None) -> MotionChecker:
    """The motion checker for an OccupancyGrid, or for anything with ``.grid`` and ``.edge``
    (an InflatedGrid: its own checker, `InflatedGrid.motion`, unless another edge is asked
    for)."""
    if not isinstance(grid, OccupancyGrid):
        inner = getattr(grid, "grid", None)
        if not isinstance(inner, OccupancyGrid):
            raise PlannerTypeError(
                f"expected an OccupancyGrid or InflatedGrid, got {type(grid).__name__}"
            )
        own = getattr(grid, "edge", "open")
        if edge is None:
            edge = own
        if edge == own and isinstance(getattr(type(grid), "motion", None), property):
            return grid.motion
        grid = inner
    if edge is None:
        edge = "open"
    if edge not in EDGES:
        raise PlannerArgumentError(f"edge must be one of {EDGES}, got {edge!r}")
    return motion_checker(grid, edge)


def _points(points_xy, name: str) -> np.ndarray:
    pts = np.asarray(points_xy, dtype=np.float64)
    if pts.ndim == 1 and pts.shape[0] == 2:
        pts = pts.reshape(1, 2)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise PlannerArgumentError(f"{name} must have shape (N, 2), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise PlannerArgumentError(f"{name} must be finite")
    return np.ascontiguousarray(pts)


def _point(p, name: str) -> tuple[float, float]:
    arr = np.asarray(p, dtype=np.float64).reshape(-1)
    if arr.shape != (2,) or not np.all(np.isfinite(arr)):
        raise PlannerArgumentError(f"{name} must be a finite (x, y) pair, got {p!r}")
    return float(arr[0]), float(arr[1])


def centre_clearance_m(grid, edge: str | None = None) -> np.ndarray:
    """Exact clearance of every cell centre, metres, indexed ``[y, x]`` (read-only).

    Parameters
    ----------
    grid : OccupancyGrid or InflatedGrid
    edge : {"open", "wall"}, optional
        Default: the InflatedGrid's edge, else ``"open"``.

    Returns
    -------
    ndarray of float64, shape (height, width)
        0 on blocked cells; ``inf`` everywhere if nothing is blocked and the edge is open.
    """
    checker = _resolve(grid, edge)
    out = checker.centre_cells * checker.resolution_m
    out.setflags(write=False)
    return out


def point_clearance_m(grid, points_xy, edge: str | None = None) -> np.ndarray:
    """Exact clearance of points, metres.

    Parameters
    ----------
    grid : OccupancyGrid or InflatedGrid
    points_xy : array_like, shape (N, 2) or (2,)
        Points in cell coordinates ``(x, y)``; the centre of cell (x, y) is (x, y).
    edge : {"open", "wall"}, optional
        Default: the InflatedGrid's edge, else ``"open"``.

    Returns
    -------
    ndarray of float64, shape (N,)

    Examples
    --------
    >>> import numpy as np
    >>> from planner.grid import OccupancyGrid
    >>> g = OccupancyGrid(blocked=np.array([[0, 0, 1]], dtype=bool), resolution_m=2.0)
    >>> point_clearance_m(g, [[0.0, 0.0], [1.25, 0.0]]).tolist()
    [3.0, 0.5]
    """
    checker = _resolve(grid, edge)
    pts = _points(points_xy, "points_xy")
    return checker.point_clearance_cells(pts) * checker.resolution_m


def segment_clearance_m(grid, a_xy, b_xy, edge: str | None = None) -> float:
    """Exact minimum clearance over the segment from `a_xy` to `b_xy`, metres.

    Parameters
    ----------
    grid : OccupancyGrid or InflatedGrid
    a_xy, b_xy : (float, float)
        Endpoints in cell coordinates.
    edge : {"open", "wall"}, optional

    Returns
    -------
    float
        ``inf`` when nothing is blocked and the edge is open.
    """
    checker = _resolve(grid, edge)
    ax, ay = _point(a_xy, "a_xy")
    bx, by = _point(b_xy, "b_xy")
    return checker.segment_clearance_cells(ax, ay, bx, by) * checker.resolution_m


def segment_clears(grid, a_xy, b_xy, required_m: float, edge: str | None = None) -> bool:
    """Whether every point of the segment keeps at least `required_m` of clearance.

    The line-of-sight test of path reduction: decided from the cell-centre field wherever the
    segment is clearly safe or clearly not, with exact square geometry only where it is close,
    and stopping at the first violation. Values within 1e-9 cells below `required_m` count as
    clear, so a segment exactly at the required distance passes.

    Parameters
    ----------
    grid : OccupancyGrid or InflatedGrid
    a_xy, b_xy : (float, float)
        Endpoints in cell coordinates.
    required_m : float
        Clearance needed, metres (>= 0; 0 accepts anything, even touching).
    edge : {"open", "wall"}, optional

    Returns
    -------
    bool
    """
    checker = _resolve(grid, edge)
    ax, ay = _point(a_xy, "a_xy")
    bx, by = _point(b_xy, "b_xy")
    required = float(required_m)
    if not np.isfinite(required) or required < 0:
        raise PlannerArgumentError(f"required_m must be a finite number >= 0, got {required_m!r}")
    return checker.segment_clears(ax, ay, bx, by, required / checker.resolution_m)


def polyline_clearance_m(grid, points_xy, edge: str | None = None) -> float:
    """Exact minimum clearance over a polyline, metres (a single point: its clearance).

    Parameters
    ----------
    grid : OccupancyGrid or InflatedGrid
    points_xy : array_like, shape (N, 2), N >= 1
        Vertices in cell coordinates.
    edge : {"open", "wall"}, optional

    Returns
    -------
    float
    """
    checker = _resolve(grid, edge)
    pts = _points(points_xy, "points_xy")
    if pts.shape[0] == 0:
        raise PlannerArgumentError("points_xy must hold at least one point")
    return checker.polyline_clearance_cells(pts) * checker.resolution_m
