"""`plan_path`: validate the endpoints, leave / enter the safety band, search, reduce, audit.

The query pipeline:

1. Endpoints are checked: on the map, free, and - except for mode ``none`` - with the drone's
   body fitting (clearance >= r). ``snap_within_m`` optionally moves an unusable endpoint to
   the nearest usable cell within that distance.
2. An endpoint inside the safety band (clearance >= r but below the mode's requirement) is
   allowed: a Dijkstra over {clearance >= r} leads it by the shortest way to the nearest
   traversable cell; a component of {clearance >= r} without any traversable cell (a pocket
   narrower than the margin) is planned inside itself the same way.
3. Jump Point Search on the traversable cells (one cached engine per InflatedGrid); if they
   do not connect the query, on them plus the cells of the sub-cell passages
   (`planner._subcell`: gaps the drone fits through although no cell centre in them does),
   whose stretches are then flown on the half-cell lattice. Stretches squeezing past
   obstacles move onto the lattice's widest line where that is clearer.
4. The route is reduced to the flown polyline (`planner.reduction`) whose continuous
   clearance is audited (`planner.clearance`).
5. No route: `NoPathError` says why - ``disconnected``, ``drone_too_wide`` (with the
   narrowest passage of the widest point-robot route) or ``safety_margin``.
"""

from __future__ import annotations

import math
import threading
from typing import Any

import numpy as np
from scipy import ndimage

from planner import _aot, _subcell
from planner._graph import bottleneck_between, descending_order, dijkstra_path
from planner.clearance import polyline_clearance_m
from planner.errors import EndpointError, NoPathError, PlannerArgumentError, PlannerTypeError
from planner.grid import DroneSpec, OccupancyGrid
from planner.inflation import InflatedGrid, inflate
from planner.jps import JumpPointSearch
from planner.path import GridPath
from planner.reduction import candidate_indices, reduce_path, reduce_points

# Compiled at install when the extension was built (`planner._aot`), else the JIT kernels.
bottleneck_between, descending_order, dijkstra_path = _aot.kernels(
    bottleneck_between, descending_order, dijkstra_path)

__all__ = ["plan_path"]

_FOUR = ndimage.generate_binary_structure(2, 1)
_SQRT2 = math.sqrt(2.0)
# A stretch is moved onto the lattice only if its own clearance is less than this above r
# (cells): the lattice adds at most half a cell, and a stretch with more slack is left as the
# search made it (each move costs a small distance transform).
_CENTRE_BELOW_CELLS = 0.25

# What queries reuse lives with the object it is computed from (`DerivedCache`): on the
# InflatedGrid its sub-cell passages and search engines (they own big reusable state arrays,
# so repeated queries must not rebuild them); on a bare OccupancyGrid its mode-"none"
# inflation.


def _passages(inflated: InflatedGrid) -> _subcell.Passages | None:
    """The grid's sub-cell passages (`planner._subcell`), found once per InflatedGrid."""
    return inflated.derived.get("passages", lambda: _subcell.find_passages(inflated))


def _engine(
    inflated: InflatedGrid, subcell: bool = False
) -> tuple[JumpPointSearch, threading.Lock]:
    """The search engine over the traversable cells, plus (`subcell`) the cells of the
    sub-cell passages, and the lock its queries hold (an engine runs one at a time)."""
    passages = _passages(inflated) if subcell else None

    def build() -> tuple[JumpPointSearch, threading.Lock]:
        graph = inflated.traversable
        if passages is not None:
            graph = graph | passages.open_cells
        return JumpPointSearch(graph), threading.Lock()

    return inflated.derived.get(("engine", passages is not None), build)


def _as_inflated(inflated_or_grid: Any) -> InflatedGrid:
    if isinstance(inflated_or_grid, InflatedGrid):
        return inflated_or_grid
    if isinstance(inflated_or_grid, OccupancyGrid):
        grid = inflated_or_grid
        return grid.derived.get(
            "point_robot", lambda: inflate(grid, DroneSpec(radius_m=0.0), mode="none")
        )
    raise PlannerTypeError(
        f"plan_path needs an InflatedGrid or OccupancyGrid, got {type(inflated_or_grid).__name__}"
    )


def plan_path(
    inflated_or_grid: InflatedGrid | OccupancyGrid,
    start: tuple[int, int],
    goal: tuple[int, int],
    *,
    snap_within_m: float | None = None,
) -> GridPath:
    """Plan a safe route from `start` to `goal`.

    Parameters
    ----------
    inflated_or_grid : InflatedGrid or OccupancyGrid
        The inflated grid to plan on; a bare OccupancyGrid plans a point robot (mode
        ``none``, no inflation).
    start, goal : tuple[int, int]
        Cells ``(x, y)``.
    snap_within_m : float, optional
        If an endpoint is unusable (outside, blocked or too tight for the drone), move it to
        the nearest usable cell whose centre lies within this many metres of the asked-for
        cell's centre (ties: the clearer cell). The result records the move
        (`GridPath.start_snapped_from` / `goal_snapped_from`). Off by default: an operator
        should know their waypoint moved.

    Returns
    -------
    GridPath

    Raises
    ------
    EndpointError
        An endpoint off the map, blocked, or with clearance below the drone radius; says
        which, its clearance and the clearance needed.
    NoPathError
        No route; ``cause`` is ``"disconnected"``, ``"drone_too_wide"`` or
        ``"safety_margin"`` (see `planner.errors.NoPathError`). ``narrowest_passage_m`` is
        twice the bottleneck clearance of the widest route for a point robot, measured on
        the half-cell lattice (`planner._subcell`): the true width of an axis-aligned gap,
        of odd or even width in cells (for mode ``uniform``'s ``safety_margin``: between cell
        centres, what that mode judges by).

    Examples
    --------
    >>> import numpy as np
    >>> from planner.grid import OccupancyGrid
    >>> g = OccupancyGrid(blocked=np.zeros((3, 5), dtype=bool))
    >>> p = plan_path(g, (0, 1), (4, 1))
    >>> p.waypoints.tolist(), p.length_cells
    ([[0.0, 1.0], [4.0, 1.0]], 4.0)
    """
    inflated = _as_inflated(inflated_or_grid)
    if snap_within_m is not None and not (
        isinstance(snap_within_m, (int, float)) and not isinstance(snap_within_m, bool)
        and math.isfinite(snap_within_m) and snap_within_m >= 0
    ):
        raise PlannerArgumentError(
            f"snap_within_m must be a finite number >= 0, got {snap_within_m!r}"
        )
    start, start_from = _endpoint(inflated, "start", start, snap_within_m)
    goal, goal_from = _endpoint(inflated, "goal", goal, snap_within_m)
    parts, expansions, start_in_band, goal_in_band = _route(inflated, start, goal)
    return _finish(
        inflated, parts, expansions, start_in_band, goal_in_band,
        start, goal, start_from, goal_from,
    )


# -- endpoints --------------------------------------------------------------------------------


def _usable(inflated: InflatedGrid, rows=slice(None), cols=slice(None)) -> np.ndarray:
    """Cells an endpoint may be on: free, and the body fits unless mode is none. Only the
    window ``[rows, cols]`` is built (mode none negates the blocked mask: a whole-map copy
    per call would cost more than a short search)."""
    if inflated.mode == "none":
        return ~inflated.grid.blocked[rows, cols]
    return inflated.body_fits[rows, cols]


def _as_cell(which: str, cell: Any) -> tuple[int, int]:
    try:
        x, y = cell
    except (TypeError, ValueError):
        raise EndpointError(
            which=which, cell=cell, reason="invalid", detail="expected (x, y)"
        ) from None
    ok = (type(x) is int and type(y) is int) or all(
        isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_)) for v in (x, y)
    )
    if not ok:
        raise EndpointError(
            which=which, cell=cell, reason="invalid", detail="x and y must be integers"
        )
    return int(x), int(y)


def _endpoint_error(inflated: InflatedGrid, which: str, cell: tuple[int, int]):
    """The error for an unusable cell, or None if it is usable."""
    grid = inflated.grid
    if not grid.contains(cell):
        return EndpointError(
            which=which, cell=cell, reason="outside",
            detail=f"the map is {grid.width} x {grid.height} cells",
        )
    x, y = cell
    if grid.blocked[y, x]:
        return EndpointError(which=which, cell=cell, reason="blocked", clearance_m=0.0,
                             required_m=float(inflated.drone.radius_m))
    if not _usable(inflated, slice(y, y + 1), slice(x, x + 1))[0, 0]:
        return EndpointError(
            which=which, cell=cell, reason="too_tight",
            clearance_m=float(inflated.clearance_m[y, x]),
            required_m=float(inflated.drone.radius_m),
            detail="the drone's body does not fit there",
        )
    return None


def _endpoint(inflated, which, cell, snap_within_m):
    cell = _as_cell(which, cell)
    x, y = cell
    h, w = inflated.traversable.shape
    if 0 <= x < w and 0 <= y < h and inflated.traversable[y, x]:
        return cell, None  # traversable cells are free and (except mode none) fit the body
    error = _endpoint_error(inflated, which, cell)
    if error is None:
        return cell, None
    if snap_within_m is None:
        raise error
    snapped = _snap(inflated, cell, snap_within_m)
    if snapped is None:
        raise EndpointError(
            which=which, cell=cell, reason=error.reason, clearance_m=error.clearance_m,
            required_m=error.required_m,
            detail=f"no usable cell within {snap_within_m:g} m to snap to",
        ) from error
    return snapped, cell


def _snap(inflated, cell, within_m):
    """Nearest usable cell whose centre is within `within_m` of `cell`'s (ties: clearer)."""
    res = inflated.resolution_m
    reach = math.floor(within_m / res)
    x, y = cell
    h, w = inflated.grid.shape
    x0, x1 = max(x - reach, 0), min(x + reach, w - 1)
    y0, y1 = max(y - reach, 0), min(y + reach, h - 1)
    if x0 > x1 or y0 > y1:
        return None
    usable = _usable(inflated, slice(y0, y1 + 1), slice(x0, x1 + 1))
    yy, xx = np.mgrid[y0 : y1 + 1, x0 : x1 + 1]
    dist = np.hypot(xx - x, yy - y) * res
    ok = usable & (dist <= within_m + 1e-9)
    if not ok.any():
        return None
    clearance = np.where(ok, inflated.clearance_m[y0 : y1 + 1, x0 : x1 + 1], -np.inf)
    # Lexicographic: nearest first, then clearest.
    order = np.lexsort((-clearance.ravel(), np.where(ok, dist, np.inf).ravel()))
    best = order[0]
    return int(xx.ravel()[best]), int(yy.ravel()[best])


# -- search -----------------------------------------------------------------------------------


def _band_path(inflated, passable, src, target_label=-1, labels=None, goal=None):
    """Shortest octile path over `passable` from `src` to a traversable cell (or `goal`)."""
    h, w = passable.shape
    flat_labels = labels.ravel() if labels is not None else np.zeros(1, dtype=np.int32)
    path, _length = dijkstra_path(
        passable.ravel(), w, h, src[1] * w + src[0],
        -1 if goal is None else goal[1] * w + goal[0],
        inflated.traversable.ravel(), target_label, flat_labels,
    )
    if path.size == 0:
        return None
    return np.stack([path % w, path // w], axis=1).astype(np.int64)


def _route(inflated, start, goal):
    """The route as consecutive parts (band lead-in, search, band lead-out), each
    ``(cells, jump_points, threaded, fallback, uses)``; consecutive parts share their joining
    cell; ``uses`` counts the stretches through sub-cell passages (`_passage_stretches`).
    ``threaded`` is None, or the search part's points with stretches on the half-cell
    lattice (`_thread`, `_centre`); ``fallback`` (or None) the same with every stretch off
    the traversable cells on the lattice, flown if `threaded` leaves a leg below r."""
    trav = inflated.traversable
    start_in_band = not trav[start[1], start[0]]
    goal_in_band = not trav[goal[1], goal[0]]
    if start == goal:
        cell = np.array([start], dtype=np.int64)
        return [(cell, cell.copy(), None, None, 0)], 0, start_in_band, goal_in_band
    # Only a band endpoint needs the passable mask (a whole-map array).
    passable = _usable(inflated) if (start_in_band or goal_in_band) else None
    lead_in = lead_out = None
    entry, exit_ = start, goal
    if start_in_band:
        lead_in = _band_path(inflated, passable, start)
        if lead_in is None:
            return _pocket(inflated, passable, start, goal, start_in_band, goal_in_band)
        entry = (int(lead_in[-1, 0]), int(lead_in[-1, 1]))
    if goal_in_band:
        lead_out = _band_path(inflated, passable, goal)
        if lead_out is None:
            return _pocket(inflated, passable, start, goal, start_in_band, goal_in_band)
        lead_out = lead_out[::-1]
        exit_ = (int(lead_out[0, 0]), int(lead_out[0, 1]))
    result = _search(inflated, entry, exit_)
    if result is None and (start_in_band or goal_in_band):
        # The nearest traversable cell may belong to another piece than the other end's
        # (possible in mode uniform): aim each band exit at the other end's piece.
        labels, _ = ndimage.label(trav, structure=_FOUR)
        if start_in_band:
            redo = _band_path(inflated, passable, start, int(labels[exit_[1], exit_[0]]), labels)
            if redo is not None:
                lead_in = redo
                entry = (int(redo[-1, 0]), int(redo[-1, 1]))
                result = _search(inflated, entry, exit_)
        if result is None and goal_in_band:
            redo = _band_path(inflated, passable, goal, int(labels[entry[1], entry[0]]), labels)
            if redo is not None:
                lead_out = redo[::-1]
                exit_ = (int(lead_out[0, 0]), int(lead_out[0, 1]))
                result = _search(inflated, entry, exit_)
    if result is None:
        raise _diagnose(inflated, start, goal)
    result, threaded, fallback, uses = result
    parts = [
        (np.asarray(result.cells, dtype=np.int64), np.asarray(result.jump_points), threaded,
         fallback, uses)
    ]
    if lead_in is not None:
        parts.insert(0, (lead_in, _turns(lead_in), None, None, 0))
    if lead_out is not None:
        parts.append((lead_out, _turns(lead_out), None, None, 0))
    return parts, int(result.expansions), start_in_band, goal_in_band


def _pocket(inflated, passable, start, goal, start_in_band, goal_in_band):
    """No traversable cell is reachable from an endpoint: plan inside {clearance >= r}."""
    path = _band_path(inflated, passable, start, goal=goal)
    if path is None:
        raise _diagnose(inflated, start, goal)
    return [(path, _turns(path), None, None, 0)], 0, start_in_band, goal_in_band


def _search(inflated, entry, exit_):
    """JPS over the traversable cells, else over them and the sub-cell passages:
    ``(result, threaded, fallback, uses)`` (see `_route`) or None.

    The passages are looked for only when the traversable cells do not connect the query
    (they join traversable pieces that are apart, widest path per pair, no loops, so they
    could not shorten a route inside one piece anyway), which keeps their cost, about a
    second on a 512 x 512 map, off every query that does not need them.
    """
    engine, lock = _engine(inflated)
    with lock:
        result = engine.search(entry, exit_)
    if result is not None:
        cells = np.asarray(result.cells, dtype=np.int64)
        jumps = np.asarray(result.jump_points, dtype=np.int64)
        return result, _centre(inflated, cells, jumps), None, 0
    if _passages(inflated) is None:
        return None
    engine, lock = _engine(inflated, subcell=True)
    with lock:
        result = engine.search(entry, exit_)
    if result is None:
        return None
    cells = np.asarray(result.cells, dtype=np.int64)
    jumps = np.asarray(result.jump_points, dtype=np.int64)
    # A stretch through passage cells that cannot be threaded is not expected (corridors are
    # lattice paths that keep r); were it to happen, the query stays unplanned.
    full = _thread(inflated, cells, jumps)
    if full is False:
        return None
    uses = _passage_stretches(inflated, cells)
    narrow = _thread(inflated, cells, jumps, band=False)
    if narrow is False or narrow is full:
        return result, full, None, uses
    return result, narrow, full, uses


def _passage_stretches(inflated, cells) -> int:
    """Stretches of steps that use sub-cell passage cells: as a cell of the path, or as a
    side cell a diagonal step squeezes past."""
    passages = _passages(inflated)
    if passages is None or len(cells) < 2:
        return 0
    opened = passages.open_cells
    a, b = cells[:-1], cells[1:]
    used = opened[a[:, 1], a[:, 0]] | opened[b[:, 1], b[:, 0]]
    used |= opened[a[:, 1], b[:, 0]] | opened[b[:, 1], a[:, 0]]
    return int(np.count_nonzero(np.diff(np.r_[0, used.astype(np.int8)]) == 1))


def _centre(inflated, cells, jumps):
    """Move the stretches of a cell route that squeeze past obstacles (centre clearance
    within half a cell diagonal of r, flown clearance within a quarter cell of it) onto the
    clearest line of the half-cell lattice, where that is clearer than the cells: a route
    through a door an even number of cells wide then flies the door's centre line, not half
    a cell off it. None when nothing moves, else the same tuple as `_thread`."""
    thr = _subcell.threshold_cells(inflated)
    if thr <= 0.0 or len(cells) < 2:
        return None
    res = inflated.resolution_m
    tight = inflated.clearance_m[cells[:, 1], cells[:, 0]] / res < thr + _subcell.HALF_DIAGONAL
    if not tight.any():
        return None
    edges = np.diff(np.r_[0, tight.astype(np.int8), 0])
    first = np.flatnonzero(edges == 1)
    last = np.flatnonzero(edges == -1) - 1
    n = len(cells)
    pieces = []
    targets = []
    kept = np.zeros(n, dtype=bool)
    at = 0
    moved = False
    raised = None
    held: set[tuple[int, int]] = set()
    blocked = inflated.grid.blocked
    wall = inflated.edge == "wall"
    for s, e in zip(first.tolist(), last.tolist(), strict=True):
        ia, ib = max(s - 1, 0), min(e + 1, n - 1)
        if ib <= ia or ia < at:
            continue
        current = polyline_clearance_m(inflated, cells[ia : ib + 1].astype(np.float64)) / res
        if current >= thr + _CENTRE_BELOW_CELLS:
            continue
        better = _subcell.centre_run(blocked, wall, thr, cells[ia], cells[ib], cells[s : e + 1],
                                     current)
        if better is None:
            continue
        line, level = better
        if raised is None:
            raised = np.array(inflated.required_m, dtype=np.float64)
        # Chords over the stretch keep the line's clearance (less the usual allowance for
        # the distance from a cell centre), so shortcuts cannot slide it off the line again.
        for x, y in _lattice_cells(line).tolist() + cells[s : e + 1].tolist():
            raised[y, x] = max(raised[y, x], level * res)
            held.add((x, y))
        pieces.append(cells[at:ia].astype(np.float64))
        targets.append(np.full(ia - at, np.nan))
        kept[at:ia + 1] = True
        pieces.append(line[:-1])
        targets.append(np.r_[np.nan, np.full(len(line) - 2, level)])
        at = ib
        moved = True
    if not moved:
        return None
    pieces.append(cells[at:].astype(np.float64))
    targets.append(np.full(n - at, np.nan))
    kept[at:] = True
    return _threaded(np.concatenate(pieces), np.concatenate(targets), cells, kept, jumps, 0,
                     raised, held)


def _lattice_cells(points: np.ndarray) -> np.ndarray:
    """Every cell a point lies in (on an edge or a corner: all of them)."""
    lo = np.floor(points).astype(np.int64)
    hi = np.ceil(points).astype(np.int64)
    return np.unique(np.concatenate([lo, hi, np.column_stack([lo[:, 0], hi[:, 1]]),
                                     np.column_stack([hi[:, 0], lo[:, 1]])]), axis=0)


def _threaded(points, q, cells, kept, jumps, count, required_m=None, held=frozenset()):
    """The `_thread` tuple: the cells the lattice points lie in are the route's own (a chord
    over them may come as close as their own clearance), except the `held` ones, whose raised
    requirement holds; jump points count where the route still visits them."""
    points = np.ascontiguousarray(points)
    own = np.unique(np.concatenate([cells, _lattice_cells(points)]), axis=0)
    if held:
        own = np.array([c for c in own.tolist() if tuple(c) not in held], dtype=np.int64)
    on_path = {tuple(c) for c in cells[kept].tolist()}
    jumps = np.asarray([j for j in jumps.tolist() if tuple(j) in on_path], dtype=np.int64)
    cand = candidate_indices(points, jumps.reshape(-1, 2))
    return points, q, own, cand, count, required_m


def _thread(inflated, cells, jumps, band=True):
    """Put the stretches of `cells` through sub-cell passage cells on the half-cell lattice.

    With `band` every stretch off the traversable cells goes on the lattice; without, only
    the cells the drone does not fit at the centre, and the rest stays on cell centres for
    the reduction to audit and repair like any route (across a diagonal gap that can be
    clearer than the lattice's best line).

    Returns None when the path stays on traversable cells, False when a stretch cannot be
    threaded, else ``(points, q, own, cand, stretches, required_m)`` for
    `planner.reduction`: the points
    (cell centres outside the passages, lattice nodes inside), their clearance targets in
    cells (NaN: the cell's own; the bottleneck on lattice nodes), the cells the route
    occupies, the candidate waypoints and the number of stretches.
    """
    off = ~inflated.traversable[cells[:, 1], cells[:, 0]]
    if not band:
        off &= ~inflated.body_fits[cells[:, 1], cells[:, 0]]
    if not off.any():
        return None
    passages = _passages(inflated)
    if passages is None:
        return False
    edges = np.diff(np.r_[0, off.astype(np.int8), 0])
    first = np.flatnonzero(edges == 1)
    last = np.flatnonzero(edges == -1) - 1
    pieces = []
    targets = []
    kept = np.zeros(len(cells), dtype=bool)
    at = 0
    for s, e in zip(first.tolist(), last.tolist(), strict=True):
        if s == 0 or e == len(cells) - 1:
            return False
        threaded = _subcell.thread_run(passages, cells[s - 1], cells[e + 1], cells[s : e + 1])
        if threaded is None:
            return False
        line, held = threaded
        pieces.append(cells[at:s].astype(np.float64))
        targets.append(np.full(s - at, np.nan))
        kept[at:s] = True
        pieces.append(line[1:-1])
        targets.append(held[1:-1])
        at = e + 1
    pieces.append(cells[at:].astype(np.float64))
    targets.append(np.full(len(cells) - at, np.nan))
    kept[at:] = True
    return _threaded(np.concatenate(pieces), np.concatenate(targets), cells, kept, jumps,
                     len(first))


def _turns(cells: np.ndarray) -> np.ndarray:
    """The cells of a path where its direction changes, ends included."""
    if len(cells) <= 2:
        return cells.copy()
    step = np.diff(cells, axis=0)
    change = np.any(step[1:] != step[:-1], axis=1)
    keep = np.r_[True, change, True]
    return cells[keep]


# -- diagnosis --------------------------------------------------------------------------------


def _widest_bottleneck_m(inflated, start, goal, mask) -> float:
    """Bottleneck clearance of the widest 4-connected route over `mask` (a maximin path)."""
    h, w = mask.shape
    res = inflated.resolution_m
    clearance = inflated.clearance_m
    # Exact integer keys (2 * clearance in cells)^2 rebuilt from the field; inf sorts first.
    finite = np.where(np.isfinite(clearance), clearance, 0.0)
    key = np.rint((2.0 * finite / res) ** 2).astype(np.int64)
    key[~np.isfinite(clearance)] = int(key.max()) + 1
    flat_mask = mask.ravel()
    order, ok = descending_order(key.ravel(), flat_mask)
    if not ok:
        idx = np.flatnonzero(flat_mask)
        order = idx[np.argsort(-key.ravel()[idx], kind="stable")]
    t = bottleneck_between(w, h, order, start[1] * w + start[0], goal[1] * w + goal[0])
    if t < 0:
        return 0.0
    return float(clearance.ravel()[order[t]])


def _diagnose(inflated: InflatedGrid, start, goal) -> NoPathError:
    free = ~inflated.grid.blocked
    labels, _ = ndimage.label(free, structure=_FOUR)
    s = (start[1], start[0])
    g = (goal[1], goal[0])
    drone = inflated.drone
    if labels[s] != labels[g]:
        return NoPathError(
            f"no route from {start} to {goal}: they are not connected even for a point robot "
            "(no inflation)",
            start=start, goal=goal, cause="disconnected",
        )
    judged = None
    if inflated.mode != "none" and drone.radius_m > 0:
        # Judged on the half-cell lattice: the true width of a passage an even number of
        # cells wide, not the cell centres' (one cell less).
        judged = _subcell.continuous_fit(inflated, start, goal)
    if judged is not None:
        body_fits, bottleneck = judged
    else:
        bottleneck = _widest_bottleneck_m(inflated, start, goal, free)
        fits, _ = ndimage.label(inflated.body_fits, structure=_FOUR)
        body_fits = bool(fits[s] == fits[g])
    width = 2.0 * bottleneck
    if not body_fits:
        return NoPathError(
            f"no route from {start} to {goal} for a drone {drone.diameter_m:.3f} m wide: the "
            f"narrowest passage on the widest route is {width:.3f} m",
            start=start, goal=goal, cause="drone_too_wide",
            narrowest_passage_m=width, drone_diameter_m=drone.diameter_m,
        )
    d = drone.inflation_m
    where = ""
    if inflated.mode == "uniform":
        # uniform is the cell-centre costmap baseline: report the width it judges by.
        width = 2.0 * _widest_bottleneck_m(inflated, start, goal, free)
        where = " between cell centres"
    return NoPathError(
        f"no route from {start} to {goal} in mode {inflated.mode!r}: the drone "
        f"({drone.diameter_m:.3f} m) fits, but the narrowest passage on the widest route is "
        f"{width:.3f} m{where} and this mode needs {2.0 * d:.3f} m "
        "(2 x D = 2 x (radius + margin)); modes 'obstacle' and 'local' keep every passage "
        "the drone fits",
        start=start, goal=goal, cause="safety_margin",
        narrowest_passage_m=width, drone_diameter_m=drone.diameter_m,
    )


# -- result -----------------------------------------------------------------------------------


def _route_clearance_m(inflated: InflatedGrid, points: np.ndarray) -> float:
    """`polyline_clearance_m` for a route the planner built (float64 points it made itself):
    the same exact audit, on the grid's motion checker, without re-validating its inputs."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    return inflated.motion.polyline_clearance_cells(pts) * inflated.resolution_m


def _octile_length(cells: np.ndarray) -> float:
    if len(cells) < 2:
        return 0.0
    step = cells[1:] - cells[:-1]
    # Steps are to 8-neighbours: diagonal exactly where both components are non-zero.
    diagonal = int(np.count_nonzero(step[:, 0] * step[:, 1]))
    return float((len(step) - diagonal) + diagonal * _SQRT2)


def _readonly(array: np.ndarray) -> np.ndarray:
    if not array.flags.c_contiguous:
        array = np.ascontiguousarray(array)
    if array.flags.writeable:
        array.setflags(write=False)
    return array


def _finish(inflated, parts, expansions, start_in_band, goal_in_band,
            start, goal, start_from, goal_from) -> GridPath:
    res = inflated.resolution_m
    # Each part is reduced on its own: a band lead-in may only keep the clearance its cells
    # have, and a shortcut spanning it and the main route would drag that low target along
    # the whole chord (flying the band instead of the core the search chose).
    cell_parts = [parts[0][0]]
    jump_parts = [parts[0][1]]
    waypoint_parts = []
    clearance_parts = []
    below = 0
    stretches = 0
    for number, (part_cells, part_jumps, threaded, fallback, uses) in enumerate(parts):
        tried = []
        for attempt in (threaded, fallback) if fallback is not None else (threaded,):
            if attempt is None:
                found = reduce_path(inflated, part_cells, part_jumps)
            else:
                points, q, own, cand, _count, required_m = attempt
                found = reduce_points(inflated, points, q, own, cand, required_m)
            tried.append(found)
        # Through a sub-cell passage: band stretches on cell centres (repaired like any
        # route; clearer across a diagonal gap) or all on the lattice (clearer in an axis-
        # aligned one): fly the clearer, never one with a leg below r if the other has none.
        reduction = tried[0] if len(tried) == 1 else max(
            tried, key=lambda t: (len(t.segments_below_radius) == 0, t.min_clearance_m)
        )
        stretches += uses
        skip = 1 if number else 0
        if number:
            cell_parts.append(part_cells[1:])
            jump_parts.append(part_jumps[1:])
        waypoint_parts.append(reduction.waypoints[skip:] if skip else reduction.waypoints)
        clearance_parts.append(
            reduction.waypoint_clearance_m[skip:] if skip else reduction.waypoint_clearance_m
        )
        below += len(reduction.segments_below_radius)
    if len(parts) == 1:
        cells, waypoints = cell_parts[0], waypoint_parts[0]
        jumps, clearances = jump_parts[0], clearance_parts[0]
    else:
        cells = np.concatenate(cell_parts)
        waypoints = np.concatenate(waypoint_parts)
        jumps, clearances = np.concatenate(jump_parts), np.concatenate(clearance_parts)
    legs = waypoints[1:] - waypoints[:-1]
    length_cells = _octile_length(cells)
    return GridPath(
        cells=_readonly(cells),
        jump_points=_readonly(np.asarray(jumps, dtype=np.int64)),
        waypoints=_readonly(waypoints),
        waypoint_clearance_m=_readonly(clearances),
        length_cells=length_cells,
        length_m=length_cells * res,
        waypoints_length_m=float(np.hypot(legs[:, 0], legs[:, 1]).sum() * res),
        expansions=int(expansions),
        # Audited independently of the reduction: exact, continuous, along the flown legs.
        min_clearance_m=_route_clearance_m(inflated, waypoints),
        resolution_m=float(res),
        mode=inflated.mode,
        start_in_band=bool(start_in_band),
        goal_in_band=bool(goal_in_band),
        start=start,
        goal=goal,
        start_snapped_from=start_from,
        goal_snapped_from=goal_from,
        legs_below_radius=int(below),
        subcell_passages=int(stretches),
    )
