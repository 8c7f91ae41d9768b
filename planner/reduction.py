"""Waypoint reduction: from a grid path to the few straight legs a drone flies.

The grid path visits cell centres and the inflation only checked those centres. The flown
polyline is checked continuously instead. A cell's clearance target is its ``required_m`` (the
mode's k * D) - or its own clearance where that is lower (an endpoint inside the safety band) -
and never less than the drone radius r (mode ``none`` plans a point robot: the target is only
"do not touch an obstacle"). A shortcut replacing the grid sub-path P is taken only if every
point of the straight segment keeps

- at least ``min over P of the target`` (the sub-path's own weakest requirement), and
- at least the target of the cells it passes over (relaxed by at most half a cell diagonal,
  the slack a grid step between two safe centres has too), so a chord that ends in a narrow
  passage (low target) still keeps the full margin while it crosses the open space and the
  safety bands before it. Band cells of the path itself (an endpoint's lead-in) target their
  own clearance.

Guarantees (mode other than ``none``):

- every shortcut keeps its target continuously, so the polyline keeps >= r everywhere except
  on kept grid steps that themselves dip below r (a diagonal step between two safe centres can
  pass sqrt(2)-multiples closer to a corner); those are repaired with a sideways detour point
  where possible, and any left are reported in `Reduction.segments_below_radius`;
- the first / last waypoint are the start / goal cell centres;
- without repairs the polyline is never longer than the grid path (each shortcut is a chord).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner import _aot, _reduction_kernels
from planner.errors import PlannerArgumentError
from planner.motion import motion_checker

_rk = _aot.namespace(_reduction_kernels)  # compiled at install when built (`planner._aot`)

__all__ = ["Reduction", "candidate_indices", "reduce_path", "reduce_points", "reduce_waypoints"]

# Mode "none" flies a point robot: a leg may pass anywhere that does not touch an obstacle.
_NONE_TARGET_CELLS = 1e-6
# Failed candidates tolerated past the first blocked run before the anchor stops looking.
_LOOKAHEAD = 6
_PULL_CHECKS = 8
# Chords the dynamic programme may try span at most this many candidate points.
_DP_WINDOW = 12
_DP_STRIDE = 3
_PULL_PASSES = 1
# Shared placeholders (never written; writable so the kernels see one array type).
_NO_TARGETS = np.zeros(0, dtype=np.float64)
_FIRST_ONLY = np.zeros(1, dtype=np.int64)


def _chord_top(inflated, required_m) -> float:
    """An upper bound (metres) of the field chords are held to, for `leg_clears`' clear
    disks: the largest requirement of an inflated grid, computed once and kept in its
    `derived` cache (the grid is read-only); inf (the disks never fire) for a field given
    per call or an object without that cache."""
    derived = getattr(inflated, "derived", None)
    if required_m is not None or derived is None:
        return math.inf

    def build() -> float:
        req = inflated.required_m
        top = float(np.max(req)) if req.size else 0.0
        return top if math.isfinite(top) else math.inf

    return derived.get("required_top", build)


def _readonly(a: np.ndarray) -> np.ndarray:
    if not a.flags.c_contiguous:
        a = np.ascontiguousarray(a)
    if a.flags.writeable:
        a.setflags(write=False)
    return a


@dataclass(frozen=True, kw_only=True)
class Reduction:
    """A reduced path and its clearance audit. Arrays are read-only.

    Attributes
    ----------
    waypoints : ndarray of float64, shape (K, 2)
        Cell coordinates ``(x, y)``; first is the start, last the goal.
    path_index : ndarray of int64, shape (K,)
        Index of each waypoint in the grid path, -1 for a detour point added by a repair.
    waypoint_clearance_m : ndarray of float64, shape (K,)
        Exact clearance of each waypoint.
    segment_clearance_m : ndarray of float64, shape (K - 1,)
        Exact minimum clearance along each leg.
    segment_target_m : ndarray of float64, shape (K - 1,)
        The clearance each leg had to keep (min target over the grid cells it replaces).
    min_clearance_m : float
        Minimum continuous clearance of the whole polyline.
    length_m, grid_length_m : float
        Euclidean length of the polyline and of the grid path.
    grid_steps : int
        Steps of the grid path.
    grid_steps_below_target : int
        Grid steps whose own segment dips below min(target) of their two cells.
    grid_steps_below_radius : int
        Grid steps that dip below the drone radius (0 for mode ``none``).
    repaired : int
        Kept grid steps that dipped below target and got a detour point.
    segments_below_target : ndarray of int64
        Legs (index into segments) still below their target.
    segments_below_radius : ndarray of int64
        Legs still below the drone radius: the operator must know (empty for ``none``).
    """

    waypoints: np.ndarray
    path_index: np.ndarray
    waypoint_clearance_m: np.ndarray
    segment_clearance_m: np.ndarray
    segment_target_m: np.ndarray
    min_clearance_m: float
    length_m: float
    grid_length_m: float
    grid_steps: int
    grid_steps_below_target: int
    grid_steps_below_radius: int
    repaired: int
    segments_below_target: np.ndarray
    segments_below_radius: np.ndarray


def _validate_cells(cells, grid) -> np.ndarray:
    arr = np.asarray(cells)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] < 1:
        raise PlannerArgumentError(f"cells must have shape (N, 2) with N >= 1, got {arr.shape}")
    if arr.dtype != np.int64:
        if not np.issubdtype(arr.dtype, np.integer) and (
            not np.all(np.isfinite(arr)) or not np.all(arr == np.round(arr))
        ):
            raise PlannerArgumentError("cells must hold integer cell coordinates")
        arr = arr.astype(np.int64)
    arr = np.ascontiguousarray(arr)
    code, k = _rk.check_cells(arr, grid.width, grid.height)
    if code == 1:
        bad = tuple(int(v) for v in arr[k])
        raise PlannerArgumentError(f"cell {bad} lies outside the {grid.width}x{grid.height} map")
    if code == 2:
        raise PlannerArgumentError(
            f"cells {tuple(arr[k])} -> {tuple(arr[k + 1])} is not a step to an 8-neighbour"
        )
    return arr


def candidate_indices(cells: np.ndarray, jump_points) -> np.ndarray:
    """Indices into `cells` of the points that may become waypoints: the turning points of
    the path (direction changes), its ends, and the jump points."""
    pts = np.ascontiguousarray(cells, dtype=np.float64)
    if jump_points is None:
        jp = np.zeros((0, 2), dtype=np.float64)
    else:
        jp = np.ascontiguousarray(
            np.asarray(jump_points, dtype=np.int64).reshape(-1, 2), dtype=np.float64
        )
    cand, bad = _rk.candidates(pts, jp)
    if bad >= 0:
        x, y = (int(v) for v in jp[bad])
        raise PlannerArgumentError(f"jump point {(x, y)} is not on the cell path")
    return cand


def reduce_path(inflated, cells, jump_points=None) -> Reduction:
    """Reduce a grid path to straight legs that keep their clearance continuously.

    Parameters
    ----------
    inflated : InflatedGrid
        The grid the path was planned on (its ``grid``, ``drone``, ``mode``, ``edge`` and
        ``required_m`` are used).
    cells : array_like of int, shape (N, 2)
        The full cell path ``(x, y)``, each step to an 8-neighbour.
    jump_points : array_like of int, shape (M, 2), optional
        JPS jump points on the path; extra candidate waypoints (turning points are always
        candidates).

    Returns
    -------
    Reduction
    """
    grid = inflated.grid
    cells = _validate_cells(cells, grid)
    pts = np.ascontiguousarray(cells.astype(np.float64))
    cand = candidate_indices(cells, jump_points) if len(cells) > 1 else np.zeros(1, dtype=np.int64)
    return reduce_points(inflated, pts, None, cells, cand)


def reduce_points(inflated, pts, q_cells, own_cells, cand, required_m=None) -> Reduction:
    """`reduce_path` on any polyline of points the caller already knows is legal.

    For `planner.planning`: a route through a sub-cell passage runs on the half-cell lattice
    there (`planner._subcell`), so its points are not all cell centres.

    Parameters
    ----------
    inflated : InflatedGrid
    pts : ndarray of float64, shape (N, 2)
        Consecutive points in cell coordinates (cell-centre steps or half-lattice steps).
    q_cells : ndarray of float64, shape (N,), or None
        Clearance target of each point in cells; NaN (or None for all) means "the cell's
        own": its requirement, or its clearance where lower, never below r.
    own_cells : ndarray of int64, shape (M, 2)
        Cells the route itself occupies: a chord over one of them may come as close as the
        cell's own clearance (band lead-ins, passage cells), never below r.
    cand : ndarray of int64
        Indices of `pts` that may become waypoints (turning points and jump points), sorted,
        first and last included.
    required_m : ndarray of float64, optional
        The requirement field chords are held to, instead of ``inflated.required_m`` (a
        route moved onto a passage's centre line is held to that line's clearance there).
    """
    grid = inflated.grid
    # An InflatedGrid brings its checker; anything else with its fields uses the grid's.
    motion = getattr(inflated, "motion", None) or motion_checker(grid, inflated.edge)
    wall = motion.wall
    res = float(grid.resolution_m)
    centre = motion.centre_cells
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    required = inflated.required_m
    if required.dtype != np.float64 or not required.flags.c_contiguous:
        required = np.ascontiguousarray(required, dtype=np.float64)
    if required_m is None:
        chord_req = required
    else:
        # Pointwise targets for chords: the given field instead of the mode's requirement.
        chord_req = np.ascontiguousarray(required_m, dtype=np.float64)
        if chord_req.shape != grid.shape:
            raise PlannerArgumentError(
                f"required_m has shape {chord_req.shape}, the grid {grid.shape}"
            )
    q_given = _NO_TARGETS if q_cells is None else np.ascontiguousarray(q_cells, dtype=np.float64)
    own = np.ascontiguousarray(np.asarray(own_cells, dtype=np.int64).reshape(-1, 2))
    cand = np.ascontiguousarray(cand, dtype=np.int64) if len(pts) > 1 else _FIRST_ONLY
    none_mode = inflated.mode == "none"
    # One compiled call: targets, step audit, both-direction reduction, repairs, leg audit.
    (waypoints, pidx, target_arr, seg, wpc, n_below_q, n_below_r, repaired, below_target,
     below_radius, length, grid_length) = _rk.reduce_points(
        grid.blocked, centre, wall, required, chord_req, _chord_top(inflated, required_m), res,
        pts, q_given, own, cand, none_mode, float(inflated.drone.radius_m) / res,
        _NONE_TARGET_CELLS, _DP_STRIDE, _LOOKAHEAD, _DP_WINDOW, _PULL_CHECKS, _PULL_PASSES,
    )
    # x * 1.0 is x: on 1 m cells (most maps) the unit change is skipped, not approximated.
    seg_m = seg if res == 1.0 else seg * res
    wpc_m = wpc if res == 1.0 else wpc * res
    return Reduction(
        waypoints=_readonly(waypoints),
        path_index=_readonly(pidx),
        waypoint_clearance_m=_readonly(wpc_m),
        segment_clearance_m=_readonly(seg_m),
        segment_target_m=_readonly(target_arr if res == 1.0 else target_arr * res),
        min_clearance_m=float(seg_m.min()) if len(seg) else float(wpc_m[0]),
        length_m=length * res,
        grid_length_m=grid_length * res,
        grid_steps=len(pts) - 1,
        grid_steps_below_target=int(n_below_q),
        grid_steps_below_radius=int(n_below_r),
        repaired=int(repaired),
        segments_below_target=_readonly(below_target),
        segments_below_radius=_readonly(below_radius),
    )


def reduce_waypoints(inflated, cells, jump_points=None) -> np.ndarray:
    """The reduced waypoints of `reduce_path`, shape (K, 2), cell coordinates (read-only).

    Parameters
    ----------
    inflated : InflatedGrid
    cells : array_like of int, shape (N, 2)
    jump_points : array_like of int, shape (M, 2), optional

    Returns
    -------
    ndarray of float64, shape (K, 2)
        First is the start cell centre, last the goal's.

    Examples
    --------
    On an empty map the path collapses to the straight line:

    >>> import numpy as np
    >>> from planner.grid import DroneSpec, OccupancyGrid
    >>> from types import SimpleNamespace
    >>> g = OccupancyGrid(blocked=np.zeros((5, 5), dtype=bool))
    >>> inf = SimpleNamespace(grid=g, drone=DroneSpec(radius_m=0.5), mode="uniform",
    ...                       edge="open", required_m=np.full((5, 5), 0.5))
    >>> reduce_waypoints(inf, [(0, 0), (1, 1), (2, 2), (3, 2), (4, 2)]).tolist()
    [[0.0, 0.0], [4.0, 2.0]]
    """
    return reduce_path(inflated, cells, jump_points).waypoints
