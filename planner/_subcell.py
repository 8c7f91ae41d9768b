"""Sub-cell passages: gaps the drone fits through although no cell centre in them does.

Cell centres sample free space once per cell. A passage an even number of cells wide has its
centre line on cell *edges*: a 4-cell door (2.0 m at 0.5 m) has clearance 0.75 m at its two
middle cell centres and 1.0 m on its centre line, so read from centres a 1.7 m drone does not
fit through it, and it does.

The half-cell lattice is the set of points ``(i / 2, j / 2)`` in cell coordinates: the cell
centres, the midpoints of cell edges and the cell corners. Node ``(i, j)`` of a box whose first
cell is ``(x0, y0)`` is the point ``(x0 + i / 2, y0 + j / 2)``; cell ``(x, y)`` is node
``(2 (x - x0), 2 (y - y0))`` and its closed square holds the 3 x 3 nodes around it. Two facts make
the lattice exact to plan on:

1. **Its clearance is an exact lattice distance transform.** The point of a blocked square
   ``[q - 1/2, q + 1/2]^2`` nearest to a lattice point is its clamp, again a lattice point. So the
   distance to the union of blocked squares is the distance, on the doubled lattice, to the
   lattice points that lie in a blocked square (a 3 x 3 dilation of the blocked centres), which
   `scipy.ndimage.distance_transform_edt` computes exactly.
2. **A lattice path keeps its nodes' clearance continuously.** No square edge crosses the inside
   of a lattice box (side 1/2), so there the offset from each square is affine per axis and the
   distance to it is smallest at a box corner. An axis half-step is a box side (its minimum is
   at an end); a diagonal half-step that cuts no corner (both axis neighbours kept too) is
   bounded by the box's four corners. A route over lattice nodes with clearance >= c, moving
   like the planner's 8-connected search, therefore keeps >= c everywhere: no sampling.

The centre line of every axis-aligned passage, of odd or even width, lies on the lattice.

The search itself keeps cell centres. `find_passages` runs the merge tree of the inflation
(`planner._graph.merge_tree_open`) on the lattice, seeded with the traversable cells, and keeps
the widest lattice paths that join traversable pieces the cell centres leave apart; the cells
those paths cross are opened for the search. `thread_run` then replaces each stretch of a
searched cell path through opened cells by the shortest lattice path that keeps the drone
radius r. Modes ``local`` and ``obstacle`` only: ``uniform`` stays the cell-centre costmap
baseline it is compared against.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from planner import _aot
from planner._graph import bottleneck_between, descending_order, dijkstra_path, merge_tree_open

# Compiled at install when the extension was built (`planner._aot`), else the JIT kernels.
bottleneck_between, descending_order, dijkstra_path, merge_tree_open = _aot.kernels(
    bottleneck_between, descending_order, dijkstra_path, merge_tree_open)

_FOUR = ndimage.generate_binary_structure(2, 1)
_EIGHT = np.ones((3, 3), dtype=bool)
# Cells whose centre is within half a cell diagonal below the threshold may hold a lattice
# node that meets it (clearance is 1-Lipschitz and every node is that close to a centre).
HALF_DIAGONAL = _HALF_DIAGONAL = math.sqrt(0.5)
# Thresholds compare exactly, as the cell-centre test `clearance >= r` does.
_TOL = 0.0
# Extra cells of obstacles read around a box: nodes clearer than this are only known to be
# at least that clear, which is all the threshold test needs.
_PAD = 3
# A stretch is first threaded inside its own cells' box grown by this many cells.
_THREAD_MARGIN = 2
# Largest lattice held at once (nodes; a 2048 x 2048-cell box): its distance transform takes
# about 40 bytes a node. Beyond it passages are not looked for (`find_passages` returns None,
# `continuous_fit` None) and the planner reads passages from cell centres as before.
MAX_NODES = 1 << 24


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


def threshold_cells(inflated) -> float:
    """Clearance (cells) a lattice node needs: r in modes ``local`` and ``obstacle``, the modes
    that keep every passage the drone fits; 0 (no sub-cell passages) in ``uniform``, the
    cell-centre costmap baseline, and ``none``."""
    if inflated.mode not in ("local", "obstacle"):
        return 0.0
    return float(inflated.drone.radius_m) / float(inflated.resolution_m)


def lattice_clearance(blocked: np.ndarray, wall: bool, box, pad: int | None = None) -> np.ndarray:
    """Exact clearance (cells) of the lattice nodes of the cells ``box = (x0, y0, x1, y1)``.

    Shape ``(2 (y1 - y0) - 1, 2 (x1 - x0) - 1)``, indexed ``[j, i]``. With `pad` only the
    obstacles within `pad` cells of the box are read: a node's value is exact when below `pad`
    and at least `pad` otherwise. ``inf`` where nothing is blocked (open edge).
    """
    height, width = blocked.shape
    x0, y0, x1, y1 = box
    if pad is None:
        ex0, ey0, ex1, ey1 = 0, 0, width, height
    else:
        ex0, ey0 = max(0, x0 - pad), max(0, y0 - pad)
        ex1, ey1 = min(width, x1 + pad), min(height, y1 + pad)
    sub = blocked[ey0:ey1, ex0:ex1]
    eh, ew = sub.shape
    inside = np.zeros((2 * eh + 1, 2 * ew + 1), dtype=bool)
    inside[1::2, 1::2] = sub
    inside = ndimage.binary_dilation(inside, structure=_EIGHT)
    if wall:
        # The outside of the map is blocked: its nearest points are on the map's edge lines.
        if ex0 == 0:
            inside[:, 0] = True
        if ex1 == width:
            inside[:, -1] = True
        if ey0 == 0:
            inside[0, :] = True
        if ey1 == height:
            inside[-1, :] = True
    if inside.any():
        dist = ndimage.distance_transform_edt(~inside) / 2.0
    else:
        dist = np.full(inside.shape, np.inf)
    ox = 2 * (x0 - ex0) + 1
    oy = 2 * (y0 - ey0) + 1
    return np.ascontiguousarray(dist[oy : oy + 2 * (y1 - y0) - 1, ox : ox + 2 * (x1 - x0) - 1])


def _cells_to_nodes(mask: np.ndarray) -> np.ndarray:
    """Nodes any of whose containing cells (1, 2 or 4 closed squares) is in `mask`."""
    h, w = mask.shape
    out = np.zeros((2 * h - 1, 2 * w - 1), dtype=bool)
    out[0::2, 0::2] = mask
    out[0::2, 1::2] = mask[:, :-1] | mask[:, 1:]
    out[1::2, 0::2] = mask[:-1] | mask[1:]
    out[1::2, 1::2] = mask[:-1, :-1] | mask[:-1, 1:] | mask[1:, :-1] | mask[1:, 1:]
    return out


def _nodes_to_cells(nodes: np.ndarray) -> np.ndarray:
    """Cells whose closed square holds a node of `nodes`."""
    return ndimage.binary_dilation(nodes, structure=_EIGHT)[0::2, 0::2]


def _descending(clear: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Flat indices of `mask` nodes, clearest first (exact integer keys (2 c)^2)."""
    finite = np.isfinite(clear)
    key = np.rint((2.0 * np.where(finite, clear, 0.0)) ** 2).astype(np.int64)
    if not finite.all():
        key[~finite] = int(key.max()) + 1
    flat_key = key.ravel()
    flat_mask = mask.ravel()
    order, ok = descending_order(flat_key, flat_mask)
    if ok:
        return order
    idx = np.flatnonzero(flat_mask)
    return idx[np.argsort(-flat_key[idx], kind="stable")]


@dataclass(frozen=True, kw_only=True)
class Passages:
    """The sub-cell passages of one InflatedGrid. Arrays are read-only.

    Attributes
    ----------
    threshold_cells : float
        Clearance every flown point through them keeps (cells).
    box : tuple[int, int, int, int]
        ``(x0, y0, x1, y1)``: the cells whose lattice nodes are held below.
    clearance : ndarray of float64
        Lattice clearance of the box's nodes (cells), indexed ``[j, i]``.
    corridor : ndarray of bool
        The opened widest lattice paths (nodes).
    corridor_cells : ndarray of float64
        On corridor nodes the bottleneck clearance (cells) of the passage they were opened
        through, the clearance a route along them is held to (as mode ``local`` holds an
        opened passage to its bottleneck); the threshold elsewhere.
    trav_nodes : ndarray of bool
        Nodes in the closed squares of traversable cells.
    open_cells : ndarray of bool, shape of the grid
        Cells added to the search graph (not traversable, crossed by a corridor).
    """

    threshold_cells: float
    box: tuple[int, int, int, int]
    clearance: np.ndarray
    corridor: np.ndarray
    corridor_cells: np.ndarray
    trav_nodes: np.ndarray
    open_cells: np.ndarray


def find_passages(inflated) -> Passages | None:
    """The passages the drone fits through between cell centres, or None if there are none.

    Only the components of (cells within half a cell diagonal of the threshold) that join two
    or more pieces of {centre clearance >= threshold} are examined, inside their bounding box;
    a map with no such component costs two labellings.
    """
    thr = threshold_cells(inflated)
    if thr <= 0.0:
        return None
    grid = inflated.grid
    res = float(grid.resolution_m)
    blocked = grid.blocked
    free = ~blocked
    centre = np.asarray(inflated.clearance_m) / res
    fits = free & (centre >= thr - _TOL)
    near = free & ~fits & (centre >= thr - _HALF_DIAGONAL - _TOL)
    if not near.any():
        return None
    trav = np.asarray(inflated.traversable) & fits
    if not trav.any():
        return None
    pieces, n_pieces = ndimage.label(fits, structure=_FOUR)
    # 8-connected: two cells sharing only a corner share that corner node.
    reach, n_reach = ndimage.label(fits | near, structure=_EIGHT)
    # Each piece lies in one reach component: count the pieces with traversable cells.
    with_trav = np.zeros(n_pieces + 1, dtype=bool)
    with_trav[pieces[trav]] = True
    piece_reach = np.zeros(n_pieces + 1, dtype=np.int64)
    piece_reach[pieces.ravel()] = reach.ravel()
    count = np.bincount(piece_reach[1:][with_trav[1:]], minlength=n_reach + 1)
    relevant = count >= 2
    relevant[0] = False
    if not relevant.any():
        return None
    region = relevant[reach]
    ys, xs = np.nonzero(region)
    x0, y0, x1, y1 = int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1
    if 4 * (x1 - x0) * (y1 - y0) > MAX_NODES:
        return None
    wall = inflated.edge == "wall"
    clear = lattice_clearance(blocked, wall, (x0, y0, x1, y1), math.ceil(thr) + _PAD)
    reg = region[y0:y1, x0:x1]
    tw = trav[y0:y1, x0:x1] & reg
    # Seeds: the traversable centres, linked along the steps between 4-adjacent ones, so the
    # seeded regions of the merge tree are exactly the traversable pieces.
    seed = np.zeros(clear.shape, dtype=bool)
    seed[0::2, 0::2] = tw
    seed[0::2, 1::2] = tw[:, :-1] & tw[:, 1:]
    seed[1::2, 0::2] = tw[:-1] & tw[1:]
    ok = _cells_to_nodes(reg) & (clear >= thr - _TOL) & ~seed
    order = _descending(clear, ok)
    h2, w2 = clear.shape
    value = np.where(np.isfinite(clear), clear, np.finfo(np.float64).max)
    opened, held = merge_tree_open(w2, h2, value.ravel(), seed.ravel(), order, False, np.inf)
    opened = opened.reshape(clear.shape)
    held = held.reshape(clear.shape)
    # A region that never met a seed opens its peak plateau: no route can use it.
    labels, n_labels = ndimage.label(opened, structure=_FOUR)
    seeded = np.zeros(n_labels + 1, dtype=bool)
    seeded[labels[seed]] = True
    seeded[0] = False
    corridor = opened & ~seed & seeded[labels]
    if not corridor.any():
        return None
    cells = _nodes_to_cells(corridor) & free[y0:y1, x0:x1] & ~tw
    open_cells = np.zeros(grid.shape, dtype=bool)
    open_cells[y0:y1, x0:x1] = cells
    return Passages(
        threshold_cells=thr,
        box=(x0, y0, x1, y1),
        clearance=_readonly(clear),
        corridor=_readonly(corridor),
        corridor_cells=_readonly(np.where(corridor, np.minimum(held, clear), thr)),
        trav_nodes=_readonly(_cells_to_nodes(tw)),
        open_cells=_readonly(open_cells),
    )


def _lattice_path(passable: np.ndarray, start: tuple[int, int], goal: tuple[int, int], window):
    """Shortest octile node path (no corner cutting) inside `window` = (i0, j0, i1, j1)."""
    i0, j0, i1, j1 = window
    crop = np.ascontiguousarray(passable[j0:j1, i0:i1]).ravel()
    w = i1 - i0
    s = (start[1] - j0) * w + (start[0] - i0)
    g = (goal[1] - j0) * w + (goal[0] - i0)
    if not (crop[s] and crop[g]):
        return None
    dummy = np.zeros(1, dtype=np.bool_)
    path, _ = dijkstra_path(crop, w, j1 - j0, s, g, dummy, -1, np.zeros(1, dtype=np.int32))
    if path.size == 0:
        return None
    return np.stack([path % w + i0, path // w + j0], axis=1)


def thread_run(passages: Passages, a, b, run_cells: np.ndarray):
    """The lattice path from cell centre `a` to cell centre `b` replacing a stretch of cells.

    Tried along the corridor (and the traversable cells) near the stretch first, then over
    every node that keeps the threshold near it, then anywhere in the box. Returns the points
    in cell coordinates, shape (K, 2), from `a` to `b` inclusive, and the clearance (cells)
    each is held to (`Passages.corridor_cells`), or None if no lattice path keeps the
    threshold.
    """
    x0, y0, x1, y1 = passages.box
    ends = np.array([a, b], dtype=np.int64)
    cells = np.vstack([np.asarray(run_cells, dtype=np.int64).reshape(-1, 2), ends])
    if (cells[:, 0].min() < x0 or cells[:, 0].max() >= x1
            or cells[:, 1].min() < y0 or cells[:, 1].max() >= y1):
        return None
    clear = passages.clearance
    h2, w2 = clear.shape
    keep = clear >= passages.threshold_cells - _TOL
    start = (2 * (int(a[0]) - x0), 2 * (int(a[1]) - y0))
    goal = (2 * (int(b[0]) - x0), 2 * (int(b[1]) - y0))
    lo = (cells.min(axis=0) - _THREAD_MARGIN - np.array([x0, y0])) * 2
    hi = (cells.max(axis=0) + _THREAD_MARGIN - np.array([x0, y0])) * 2 + 1
    near = (max(int(lo[0]), 0), max(int(lo[1]), 0), min(int(hi[0]), w2), min(int(hi[1]), h2))
    along = keep & (passages.corridor | passages.trav_nodes)
    for passable, window in ((along, near), (keep, near), (keep, (0, 0, w2, h2))):
        nodes = _lattice_path(passable, start, goal, window)
        if nodes is not None:
            points = np.column_stack([x0 + nodes[:, 0] / 2.0, y0 + nodes[:, 1] / 2.0])
            return points, passages.corridor_cells[nodes[:, 1], nodes[:, 0]]
    return None


def continuous_fit(inflated, start, goal) -> tuple[bool, float] | None:
    """Whether the drone's body (clearance >= r) can get from `start` to `goal` anywhere in
    the plane, judged on the lattice, and the widest point-robot route's narrowest clearance
    (metres) on it: for an axis-aligned passage, half its true width. None for a map too
    large for the lattice (`MAX_NODES`)."""
    grid = inflated.grid
    h, w = grid.shape
    if 4 * h * w > MAX_NODES:
        return None
    res = float(grid.resolution_m)
    clear = lattice_clearance(grid.blocked, inflated.edge == "wall", (0, 0, w, h))
    h2, w2 = clear.shape
    a = 2 * start[1] * w2 + 2 * start[0]
    b = 2 * goal[1] * w2 + 2 * goal[0]
    r = float(inflated.drone.radius_m) / res
    body, _ = ndimage.label(clear >= r - _TOL, structure=_FOUR)
    flat = body.ravel()
    fits = bool(flat[a] > 0 and flat[a] == flat[b])
    order = _descending(clear, clear > 0.0)
    t = bottleneck_between(w2, h2, order, a, b)
    bottleneck = 0.0 if t < 0 else float(clear.ravel()[order[t]]) * res
    return fits, bottleneck


def centre_run(blocked: np.ndarray, wall: bool, thr: float, a, b, run_cells: np.ndarray,
               current_cells: float):
    """The widest lattice path from cell centre `a` to `b` near a stretch of cells, if it is
    clearer than the stretch's own `current_cells` (cells).

    A route through a passage an even number of cells wide runs half a cell off its centre
    line; here it is moved onto the line. The lattice is read in a small window around the
    stretch; the path found is the shortest among the widest (every node at least the
    widest path's bottleneck). Returns ``(points, bottleneck_cells)`` or None.
    """
    height, width = blocked.shape
    ends = np.array([a, b], dtype=np.int64)
    cells = np.vstack([np.asarray(run_cells, dtype=np.int64).reshape(-1, 2), ends])
    x0 = max(int(cells[:, 0].min()) - _THREAD_MARGIN, 0)
    y0 = max(int(cells[:, 1].min()) - _THREAD_MARGIN, 0)
    x1 = min(int(cells[:, 0].max()) + _THREAD_MARGIN + 1, width)
    y1 = min(int(cells[:, 1].max()) + _THREAD_MARGIN + 1, height)
    clear = lattice_clearance(blocked, wall, (x0, y0, x1, y1), math.ceil(thr) + _PAD)
    h2, w2 = clear.shape
    s = 2 * (int(a[1]) - y0) * w2 + 2 * (int(a[0]) - x0)
    g = 2 * (int(b[1]) - y0) * w2 + 2 * (int(b[0]) - x0)
    order = _descending(clear, clear >= thr - _TOL)
    t = bottleneck_between(w2, h2, order, s, g)
    if t < 0:
        return None
    level = float(clear.ravel()[order[t]])
    if level <= current_cells + 1e-9:
        return None
    start = (2 * (int(a[0]) - x0), 2 * (int(a[1]) - y0))
    goal = (2 * (int(b[0]) - x0), 2 * (int(b[1]) - y0))
    nodes = _lattice_path(clear >= level, start, goal, (0, 0, w2, h2))
    if nodes is None:
        return None
    return np.column_stack([x0 + nodes[:, 0] / 2.0, y0 + nodes[:, 1] / 2.0]), level
