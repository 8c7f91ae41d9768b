"""Obstacle inflation: one exact distance transform, then a per-cell clearance threshold.

Modes (D = r + m, k = inflation coefficient, a cell is traversable iff it is free, its
centre's clearance is >= required_m[y, x] = k * D, and - except for ``none`` - >= r):

- ``none``     : plain grid, every free cell traversable (the JPS baseline), required 0.
- ``uniform``  : k = 1 everywhere (costmap-style); may close passages the drone fits through.
- ``obstacle`` : the paper: one k_i per obstacle (8-connected blocked component), 1 unless
                 k = 1 makes passing impossible; then lowered to the bottleneck of the
                 widest way through. A cell's requirement is k of its *nearest* obstacle
                 times D.
- ``local``    : ours: k varies along free space. Full D wherever the clearance allows it
                 (the core), and through every narrower passage the drone fits, only its
                 widest line (the centre line) opened, at the passage's own bottleneck
                 clearance. One doorway does not strip the margin off the whole wall.

Guarantees (tested on random grids): no mode but ``none`` has a traversable cell with
clearance < r. Let C be a 4-connected component of {clearance >= r} (where the drone fits,
k = r/D; 4-connectivity is exactly that of the 8-move, no-corner-cutting graph JPS
searches). ``local``: the traversable cells of C are non-empty and 4-connected. ``obstacle``:
they are 4-connected (empty when no cell of C has the full margin D: a pocket, which
`plan_path` serves by its band lead-in), they include every cell uniform mode keeps, and if
k = 1 leaves no C in several pieces then every k_i is 1 (a dead end the drone fits into but
cannot pass through lowers nothing). So with either mode `plan_path` finds a route between
any two cells C connects.

How ``obstacle`` works: obstacles are the 8-connected blocked components, each free cell
belongs to its nearest obstacle (the exact transform's nearest-square indices), and every
k_i starts at 1. A connectivity check against k = r/D (the merge tree below, run without
opening loops or pockets) finds the components C whose traversable cells are in several
pieces, and the widest path joining them; each obstacle nearest to a cell of that path gets
k lowered to the lowest clearance / D among its cells there, the largest k that opens the
path. One k per obstacle lowers it all around, so cells can open elsewhere too; a piece
opened that way is joined in the next round, until the check passes. The repair never looks
at a component without traversable cells (nothing to connect) nor at passages that join
nothing (a corridor closed further on by a slit the drone cannot pass).

How ``local`` works: a watershed / merge tree on the clearance field, one compiled pass.
The core (clearance >= D) is traversable. The remaining cells with clearance >= r are
added in descending clearance order (a counting sort on the exact integer keys); a cell
that joins two regions both holding traversable cells is the saddle of the widest passage
between them, and it plus the tree paths from it uphill to the traversable cells on both
sides are opened - the passage's centre line, held to the saddle's clearance. A cell that
closes a loop around an obstacle (a gap beside a pillar) is opened the same way, so routes
do not detour. A component with no core opens its single clearest cell, so every
component stays plannable. Nothing else is lowered: one doorway keeps its wall's margin.
Under ``edge="open"`` the outside of the map counts as joined to every region it touches in
the loop test: a gap between an obstacle and the map edge is not a passage between obstacles
and closes no loop (it still opens where it is the only way between two regions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from planner import _aot
from planner._graph import (
    descending_order,
    merge_tree_finish,
    merge_tree_init,
    merge_tree_roots,
    merge_tree_seed,
    merge_tree_steps,
    nearest_labels,
    requirement_field,
)
from planner._progress import Progress, run_sliced, span
from planner.distance import EDGES, ClearanceField, clearance_field
from planner.errors import PlannerArgumentError, PlannerTypeError
from planner.grid import DerivedCache, DroneSpec, OccupancyGrid
from planner.motion import MotionChecker

# Compiled at install when the extension was built (`planner._aot`), else the JIT kernels.
(descending_order, merge_tree_finish, merge_tree_init, merge_tree_roots, merge_tree_seed,
 merge_tree_steps, nearest_labels, requirement_field) = _aot.kernels(
    descending_order, merge_tree_finish, merge_tree_init, merge_tree_roots, merge_tree_seed,
    merge_tree_steps, nearest_labels, requirement_field)

__all__ = ["MODES", "InflatedGrid", "inflate"]

MODES = ("none", "uniform", "obstacle", "local")

# The paper's repair loop converges in one or two rounds on real maps; past this many the
# obstacles still involved drop straight to r/D, which connects by construction.
_MAX_REPAIR_ROUNDS = 8
_EIGHT = np.ones((3, 3), dtype=bool)
_FOUR = ndimage.generate_binary_structure(2, 1)


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, kw_only=True)
class InflatedGrid:
    """An occupancy grid with the drone's safety inflation applied.

    All arrays are indexed ``[y, x]`` and read-only.

    Attributes
    ----------
    grid : OccupancyGrid
    drone : DroneSpec
    mode : str
        One of `MODES`.
    edge : str
        ``"open"`` (map edge is not an obstacle) or ``"wall"``.
    clearance_m : ndarray of float64
        Clearance of each cell centre: exact distance to the nearest point of a blocked
        cell's square (0 on blocked cells; ``inf`` on a map without obstacles and an open
        edge). See `planner.distance`.
    required_m : ndarray of float64
        Clearance required at each cell centre (k * D for that cell; 0 for mode ``none``).
    traversable : ndarray of bool
        ``clearance_m >= required_m`` and not blocked (and, except for ``none``, clearance >= r).
    coefficient : ndarray of float64
        The coefficient k in force at each cell (``required_m / D``; 1 where D is 0).
    obstacle_labels : ndarray of int32
        0 on free cells, 1..n for the n obstacles (8-connected blocked components).
    obstacle_coefficients : ndarray of float64, shape (n + 1,)
        k_i per obstacle label (index 0 unused); for modes other than ``obstacle`` it holds
        the mode's effective value (0 for ``none``, 1 for ``uniform``, the smallest k used
        on a traversable cell whose nearest obstacle it is for ``local``).
    body_fits : ndarray of bool
        The physical free space: free cells with clearance >= r (k = r/D).
    edge_coefficient : float
        Under ``edge="wall"`` the map's outside is one more obstacle; its coefficient
        (same meaning as `obstacle_coefficients`). NaN for ``edge="open"``.
    derived : DerivedCache
        What queries on this inflated grid reuse, built on first use: the search engines
        and sub-cell passages of `planner.plan_path`.
    """

    grid: OccupancyGrid
    drone: DroneSpec
    mode: str
    edge: str
    clearance_m: np.ndarray
    required_m: np.ndarray
    traversable: np.ndarray
    coefficient: np.ndarray
    obstacle_labels: np.ndarray
    obstacle_coefficients: np.ndarray
    body_fits: np.ndarray
    edge_coefficient: float = math.nan
    derived: DerivedCache = field(
        default_factory=DerivedCache, init=False, repr=False, compare=False
    )

    @property
    def resolution_m(self) -> float:
        """Cell side in metres (that of `grid`)."""
        return self.grid.resolution_m

    @property
    def motion(self) -> MotionChecker:
        """The exact continuous-clearance checker of `grid` under `edge` (`planner.motion`).

        Built from `clearance_m` - the very field the inflation computed - and kept by the
        grid (one per grid and edge rule, shared by its inflations), so no query pays a
        second transform.
        """
        grid, edge = self.grid, self.edge

        def build() -> MotionChecker:
            res = grid.resolution_m
            centre = self.clearance_m if res == 1.0 else self.clearance_m / res
            return MotionChecker(grid, edge, centre_cells=centre)

        return grid.derived.get(("motion", edge), build)


def inflate(
    grid: OccupancyGrid, drone: DroneSpec, mode: str = "local", edge: str = "open", *,
    progress: Progress | None = None,
) -> InflatedGrid:
    """Inflate the obstacles of `grid` by the drone's size.

    Parameters
    ----------
    grid : OccupancyGrid
    drone : DroneSpec
        Radius r and safety margin m; D = r + m.
    mode : {"local", "obstacle", "uniform", "none"}
        How the required clearance is chosen (see the module docstring).
    edge : {"open", "wall"}
        ``"open"``: the map edge is not an obstacle (inflation never extends past it).
        ``"wall"``: everything outside the map counts as blocked.
    progress : callable(fraction), optional
        Called with the completed fraction of the work (0..1, rising) about every 0.25 s
        while the long compiled passes run (the distance transform, the merge tree), and
        with 1.0 at the end. The passes then run in slices (`planner._progress`); without
        it each is one compiled call.

    Returns
    -------
    InflatedGrid

    Raises
    ------
    TypeError
        `grid` is not an OccupancyGrid or `drone` not a DroneSpec.
    ValueError
        Unknown `mode` or `edge`.

    Examples
    --------
    >>> import numpy as np
    >>> from planner.grid import OccupancyGrid, DroneSpec
    >>> b = np.zeros((5, 9), dtype=bool); b[:, 4] = True; b[2, 4] = False  # wall, one gap
    >>> g = inflate(OccupancyGrid(blocked=b), DroneSpec(radius_m=0.4, safety_margin_m=1.0))
    >>> bool(g.traversable[2, 4]), bool(g.traversable[0, 1])  # the doorway stays open
    (True, True)
    """
    if not isinstance(grid, OccupancyGrid):
        raise PlannerTypeError(f"grid must be an OccupancyGrid, got {type(grid).__name__}")
    if not isinstance(drone, DroneSpec):
        raise PlannerTypeError(f"drone must be a DroneSpec, got {type(drone).__name__}")
    if mode not in MODES:
        raise PlannerArgumentError(f"mode must be one of {MODES}, got {mode!r}")
    if edge not in EDGES:
        raise PlannerArgumentError(f"edge must be one of {EDGES}, got {edge!r}")
    free = ~grid.blocked
    need_nearest = mode in ("obstacle", "local")
    # Shares of the work (measured on 4000^2 and 10000^2 cities, mode local): the transform
    # about half, the merge tree about two fifths, the labelling and masks the rest.
    field = clearance_field(grid.blocked, grid.resolution_m, edge, nearest=need_nearest,
                            progress=span(progress, 0.0, 0.5))
    clearance = field.clearance_m
    r = float(drone.radius_m)
    d = drone.inflation_m
    body_fits = free & (clearance >= r)
    labels, n = ndimage.label(grid.blocked, structure=_EIGHT)
    labels = labels.astype(np.int32, copy=False)
    if progress is not None:
        progress(0.55)
    edge_k = math.nan
    if mode == "none":
        required = np.zeros(grid.shape)
        traversable = free.copy()
        coefficient = np.zeros(grid.shape) if d > 0 else np.ones(grid.shape)
        obstacle_k = np.zeros(n + 1)
        if edge == "wall":
            edge_k = 0.0
    elif mode == "uniform":
        required = np.full(grid.shape, d)
        traversable = body_fits & (clearance >= d)
        coefficient = np.ones(grid.shape)
        obstacle_k = np.ones(n + 1)
        if edge == "wall":
            edge_k = 1.0
    elif mode == "obstacle":
        required, obstacle_k = _obstacle_mode(field, labels, n, body_fits, drone,
                                              span(progress, 0.55, 0.95))
        traversable = body_fits & (clearance >= required)
        coefficient = required / d if d > 0 else np.ones(grid.shape)
    else:
        required, traversable, obstacle_k = _local_mode(field, labels, n, body_fits, drone, edge,
                                                        span(progress, 0.55, 0.95))
        coefficient = required / d if d > 0 else np.ones(grid.shape)
    if mode in ("obstacle", "local"):
        # Slot n + 1 is the outside of the map (only ever nearest under edge="wall").
        if edge == "wall":
            edge_k = float(obstacle_k[n + 1])
        obstacle_k = obstacle_k[: n + 1]
    obstacle_k = obstacle_k.astype(np.float64, copy=True)
    if progress is not None:
        progress(1.0)
    return InflatedGrid(
        grid=grid,
        drone=drone,
        mode=mode,
        edge=edge,
        clearance_m=clearance,
        required_m=_readonly(required),
        traversable=_readonly(traversable),
        coefficient=_readonly(coefficient),
        obstacle_labels=_readonly(labels),
        obstacle_coefficients=_readonly(obstacle_k),
        body_fits=_readonly(body_fits),
        edge_coefficient=edge_k,
    )


def _nearest_label(field: ClearanceField, labels: np.ndarray, n: int) -> np.ndarray:
    """Label of each cell's nearest obstacle: 1..n, n + 1 for the outside wall, 0 for none."""
    return nearest_labels(field.nearest_x, field.nearest_y, labels, n)


def _nearest_label_at(field, labels, n, idx):
    """`_nearest_label` at flat indices `idx` only (all cells when None)."""
    near_x = field.nearest_x.ravel()
    near_y = field.nearest_y.ravel()
    if idx is not None:
        near_x = near_x[idx]
        near_y = near_y[idx]
    height, width = labels.shape
    inside = (near_x >= 0) & (near_x < width) & (near_y >= 0) & (near_y < height)
    out = np.where(near_x == -2, 0, n + 1).astype(np.int32)
    out[inside] = labels[near_y[inside], near_x[inside]]
    return out


def _ordered(key: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Flat indices of `mask` cells, clearest first."""
    flat_key = key.ravel()
    flat_mask = mask.ravel()
    order, ok = descending_order(flat_key, flat_mask)
    if ok:
        return order
    idx = np.flatnonzero(flat_mask)
    return idx[np.argsort(-flat_key[idx].astype(np.int64), kind="stable")]


def _open(field, seed, band, loops, base, edge_open=False, progress=None):
    """Run the merge tree (`planner._graph.merge_tree_open`, in slices when `progress`
    is given); returns (traversable, required-or-base), both 2-D."""
    height, width = seed.shape
    order = _ordered(field.key, band)
    if progress is not None:
        progress(0.1)
    clearance = field.clearance_m.ravel()
    flat_seed = seed.ravel()
    uf, tree, has_trav, peak, trav, required = merge_tree_init(width, height)
    # Shares measured on a 4000^2 city (mode local): the order a tenth, filling and seeding
    # the state half, the roots a tenth, adding the band the rest.
    run_sliced(flat_seed.size, lambda lo, hi: merge_tree_seed(
        width, flat_seed, base, uf, tree, has_trav, peak, trav, required, lo, hi),
        span(progress, 0.1, 0.6))
    run_sliced(flat_seed.size,
               lambda lo, hi: merge_tree_roots(flat_seed, uf, has_trav, peak, lo, hi),
               span(progress, 0.6, 0.7))
    run_sliced(order.size, lambda lo, hi: merge_tree_steps(
        width, height, clearance, order, lo, hi, loops, edge_open, uf, tree, has_trav, peak,
        trav, required), span(progress, 0.7, 1.0))
    merge_tree_finish(width, height, clearance, order, uf, has_trav, peak, trav, required)
    return trav.reshape(seed.shape), required.reshape(seed.shape)


def _local_mode(field, labels, n, body_fits, drone, edge, progress=None):
    clearance = field.clearance_m
    d = drone.inflation_m
    core = body_fits & (clearance >= d)
    band = body_fits & ~core
    # The passage's own bottleneck is what an opened cell is held to; it is never below r,
    # since every opened cell is in body_fits. Everything else needs the full D.
    # Under edge="open" the map edge is no obstacle: a gap between an obstacle and the edge
    # is not a passage, so it closes no loop (it still opens where it is the only way).
    traversable, required = _open(
        field, core, band, loops=True, base=d, edge_open=edge == "open", progress=progress
    )
    obstacle_k = np.ones(n + 2)
    if d > 0:
        idx = np.flatnonzero(traversable & band)
        if idx.size:
            near = _nearest_label_at(field, labels, n, idx)
            np.minimum.at(obstacle_k, near, required.ravel()[idx] / d)
    return required, traversable, obstacle_k


def _obstacle_mode(field, labels, n, body_fits, drone, progress=None):
    clearance = field.clearance_m
    r = float(drone.radius_m)
    d = drone.inflation_m
    count = n + 2  # labels 0 (none), 1..n, n + 1 (outside wall)
    k = np.ones(count)
    if d == 0:
        return np.zeros(clearance.shape), k
    k_min = drone.min_coefficient

    def mark(done: float) -> None:
        # The steps between the merge trees are whole-map passes (labelling, the requirement
        # field): say when each is over, so the display moves between them too.
        if progress is not None:
            progress(done)

    near = _nearest_label(field, labels, n)
    mark(0.03)
    # The paper lowers a coefficient only where k = 1 would make passing impossible. Start
    # from k = 1 everywhere; the merge tree without loop opening then opens cells exactly
    # where a component of body_fits (the drone fits, k = r/D) holds several traversable
    # pieces: the widest path between them. A piece is somewhere to go (it holds cells with
    # the full margin), so a passage that ends in a dead end - a corridor closed further on
    # by a slit the drone cannot pass - joins no second piece and lowers nothing. Components
    # with no traversable cell at all lower nothing either: an endpoint there is reached by
    # the band lead-in of `plan_path`, not by stripping an obstacle's margin.
    components, n_components = ndimage.label(body_fits, structure=_FOUR)
    mark(0.06)

    def requirement():
        # max(., r): k_min * D can round a hair below r.
        return requirement_field(near, k, d, r)

    required = requirement()
    mark(0.08)
    rounds = 0
    while True:
        # Progress: the rounds share [0.1, 1]; each round's merge tree fills half of what is
        # left of it.
        left = 0.1 + 0.9 * (1.0 - 0.5 ** rounds)
        traversable = body_fits & (clearance >= required)
        # Only components whose traversable cells are in two or more pieces need the merge
        # tree (one label pass finds them); the others are left as they are.
        pieces, n_pieces = ndimage.label(traversable, structure=_FOUR)
        mark(left)
        piece_component = np.zeros(n_pieces + 1, dtype=np.int64)
        piece_component[pieces[traversable]] = components[traversable]
        split = np.bincount(piece_component[1:], minlength=n_components + 1) >= 2
        split[0] = False
        if not split.any():
            break
        band = body_fits & ~traversable & split[components]
        # In a split component every region reaches a traversable cell, so the merge tree
        # opens no pocket peak there: every cell it opens is on a path between pieces.
        reconnected, _ = _open(field, traversable, band, loops=False, base=np.inf,
                               progress=span(progress, left, left + 0.9 * 0.5 ** (rounds + 1)))
        fix = reconnected & band
        if not fix.any():
            break
        rounds += 1
        if rounds <= _MAX_REPAIR_ROUNDS:
            # Lower the coefficient of the obstacle nearest to each cell of the reconnecting
            # path to the lowest clearance / D among its cells there: the largest k that
            # opens them (never below the path's bottleneck / D). Lowering an
            # obstacle lowers it all around (the paper's one k per obstacle); a piece that
            # opens elsewhere as a side effect is joined in the next round.
            np.minimum.at(k, near[fix], clearance[fix] / d)
            np.maximum(k, k_min, out=k)
        else:
            # Each such round drops at least one more obstacle to r/D (a fix cell is never
            # next to an obstacle already at r/D), so this ends within n rounds.
            k[np.unique(near[fix])] = k_min
        required = requirement()
    k[0] = 1.0
    return required, k
