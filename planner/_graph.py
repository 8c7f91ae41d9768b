"""Compiled grid-graph helpers for inflation and planning (private).

Everything works on flat cell indices ``i = y * width + x`` of C-ordered ``[y, x]`` arrays.

Neighbour tables, computed once: the 4-neighbours in cyclic order N, E, S, W, and the
diagonal between each consecutive pair (NE, SE, SW, NW). Two consecutive 4-neighbours are
*locally joined* when both and their shared diagonal are in the set: that is how a cell
tells whether the neighbours it touches are already connected around it or only around a
hole (the loop-closure test of the merge tree).
"""

from __future__ import annotations

import numpy as np
from numba import njit

# N, E, S, W as (dx, dy); DIAG[k] sits between ORTHO[k] and ORTHO[(k + 1) % 4].
_ORTHO = np.array([[0, -1], [1, 0], [0, 1], [-1, 0]], dtype=np.int64)
_DIAG = np.array([[1, -1], [1, 1], [-1, 1], [-1, -1]], dtype=np.int64)
# 8-moves for Dijkstra: the four straight moves, then the diagonals (each needs its two
# straight components free: no corner cutting).
_MOVES = np.array(
    [[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=np.int64
)
_SQRT2 = np.sqrt(2.0)
# Clearances closer than this count as equal when a peak's plateau is opened (the exact
# transform gives bit-identical values on a plateau; this only absorbs rounding).
_PLATEAU_TOLERANCE = 1e-9


@njit(cache=True)
def _find(uf, i):
    # Path halving: keeps trees shallow without recursion.
    while uf[i] != i:
        uf[i] = uf[uf[i]]
        i = uf[i]
    return i


@njit(cache=True)
def descending_order(key, mask):
    """Flat indices of ``mask`` cells sorted by descending integer ``key`` (counting sort).

    Returns None-equivalent (an empty array with ``ok = False``) when the key range is too
    wide for a counting array; the caller then falls back to ``np.argsort``.
    """
    n = key.size
    kmin = np.int64(1) << 62
    kmax = np.int64(-1)
    count = 0
    for i in range(n):
        if mask[i]:
            k = np.int64(key[i])
            count += 1
            if k < kmin:
                kmin = k
            if k > kmax:
                kmax = k
    if count == 0:
        return np.empty(0, dtype=np.int64), True
    span = kmax - kmin + 1
    if span > 4 * n + 1024:
        return np.empty(0, dtype=np.int64), False
    start = np.zeros(span + 1, dtype=np.int64)
    for i in range(n):
        if mask[i]:
            start[kmax - np.int64(key[i]) + 1] += 1
    for b in range(span):
        start[b + 1] += start[b]
    out = np.empty(count, dtype=np.int64)
    for i in range(n):
        if mask[i]:
            b = kmax - np.int64(key[i])
            out[start[b]] = i
            start[b] += 1
    return out, True


@njit(cache=True)
def merge_tree_open(width, height, clearance, seed, order, open_loops, base, edge_open=False):
    """Connect the seed cells of every component of the processed set by widest paths.

    Parameters
    ----------
    width, height : int
    clearance : float64[:] (flat)
    seed : bool[:] (flat)
        Cells already traversable (their clearance is at least that of every cell in
        `order`).
    order : int64[:]
        The other cells of the region of interest (the drone's body fits there), in
        descending clearance order.
    open_loops : bool
        Also open loop-closing saddles (a cell whose neighbours in one region are joined only
        around a hole: a passage beside a pillar).
    base : float
        Value of `required` where nothing is opened.
    edge_open : bool
        The map edge is not an obstacle (``edge="open"``): for the loop test, the outside
        of the map counts as part of every region it touches, so a gap between an obstacle
        and the map edge - which is not a passage between obstacles - closes no loop.

    Returns
    -------
    trav : bool[:] (flat)
        `seed` plus the opened cells.
    required : float64[:] (flat)
        `base` where nothing was opened; elsewhere the bottleneck clearance of the narrowest
        passage through which the cell was opened (the cell's own clearance is >= it).

    Notes
    -----
    A watershed / merge tree on the clearance field. Cells are added highest first; a cell
    with no processed 4-neighbour is a peak; otherwise it hangs (tree pointer) off its
    highest neighbour. Union-find tracks regions and whether each holds a traversable
    cell. When a cell touches two regions that both hold traversable cells it is the saddle
    of the widest passage between them: it and the tree paths from it up to the nearest
    traversable cell on each side are opened (every cell on them is at least as clear as
    the saddle). A region without traversable cells that joins another is re-rooted at the
    joining neighbour, so tree pointers in a region with traversable cells always lead to
    one. At the end every region still without a traversable cell opens its peak.
    """
    uf, tree, has_trav, peak, trav, opened = merge_tree_init(width, height)
    merge_tree_seed(width, seed, base, uf, tree, has_trav, peak, trav, opened, 0, seed.size)
    merge_tree_roots(seed, uf, has_trav, peak, 0, seed.size)
    merge_tree_steps(width, height, clearance, order, 0, order.size, open_loops, edge_open,
                     uf, tree, has_trav, peak, trav, opened)
    merge_tree_finish(width, height, clearance, order, uf, has_trav, peak, trav, opened)
    return trav, opened


@njit(cache=True)
def merge_tree_init(width, height):
    """The merge tree's state arrays (`merge_tree_open`), unfilled: ``(uf, tree, has_trav,
    peak, trav, opened)``. `merge_tree_seed` fills them, then `merge_tree_roots`."""
    n = width * height
    uf = np.empty(n, dtype=np.int32)
    tree = np.empty(n, dtype=np.int32)
    has_trav = np.empty(n, dtype=np.bool_)
    peak = np.empty(n, dtype=np.int32)
    trav = np.empty(n, dtype=np.bool_)
    opened = np.empty(n, dtype=np.float64)
    return uf, tree, has_trav, peak, trav, opened


@njit(cache=True)
def merge_tree_seed(width, seed, base, uf, tree, has_trav, peak, trav, opened, lo, hi):
    """Fill the state of cells ``lo..hi-1`` (flat) and join the seed cells among them into
    their regions (4-connected), all traversable, tree roots. Run over consecutive ranges
    in order: a cell joins its left and upper neighbours, already placed."""
    for i in range(lo, hi):
        has_trav[i] = False
        peak[i] = -1
        trav[i] = seed[i]
        opened[i] = base
        if not seed[i]:
            uf[i] = -1
            tree[i] = -1
            continue
        uf[i] = i
        tree[i] = i
        x = i % width
        if x > 0 and seed[i - 1]:
            a = _find(uf, i)
            b = _find(uf, i - 1)
            if a != b:
                uf[a] = b
        if i >= width and seed[i - width]:
            a = _find(uf, i)
            b = _find(uf, i - width)
            if a != b:
                uf[a] = b


@njit(cache=True)
def merge_tree_roots(seed, uf, has_trav, peak, lo, hi):
    """After `merge_tree_seed` over every cell: mark the seed regions' roots among cells
    ``lo..hi-1`` as traversable regions (their own peaks)."""
    for i in range(lo, hi):
        if seed[i] and uf[i] == i:
            has_trav[i] = True
            peak[i] = i


@njit(cache=True)
def merge_tree_steps(width, height, clearance, order, lo, hi, open_loops, edge_open, uf, tree,
                     has_trav, peak, trav, opened):
    """Add ``order[lo:hi]`` to the merge tree (`merge_tree_open`), updating its state in
    place. Consecutive ranges give exactly the one-call result."""
    nb = np.empty(4, dtype=np.int64)
    nb_ok = np.zeros(4, dtype=np.bool_)
    comp = np.empty(4, dtype=np.int64)
    roots = np.empty(4, dtype=np.int64)
    nb_root = np.empty(4, dtype=np.int64)
    reps = np.empty(4, dtype=np.int64)
    for p in order[lo:hi]:
        x = p % width
        y = p // width
        cp = clearance[p]
        for k in range(4):
            nx = x + _ORTHO[k, 0]
            ny = y + _ORTHO[k, 1]
            nb_ok[k] = False
            if 0 <= nx < width and 0 <= ny < height:
                q = ny * width + nx
                if uf[q] >= 0:
                    nb[k] = q
                    nb_ok[k] = True
        # Distinct regions touched, each with its clearest neighbour as representative.
        m = 0
        for k in range(4):
            if not nb_ok[k]:
                continue
            rk = _find(uf, nb[k])
            nb_root[k] = rk
            j = 0
            while j < m and roots[j] != rk:
                j += 1
            if j == m:
                roots[m] = rk
                reps[m] = nb[k]
                m += 1
            elif clearance[nb[k]] > clearance[reps[j]]:
                reps[j] = nb[k]
        # Loop closure: the same region reached through two ring components.
        loop_root = -1
        if open_loops and m >= 1:
            for k in range(4):
                comp[k] = k
            for k in range(4):
                j = (k + 1) % 4
                ok_k = nb_ok[k]
                ok_j = nb_ok[j]
                if edge_open:
                    ok_k = ok_k or not _inside(x + _ORTHO[k, 0], y + _ORTHO[k, 1], width, height)
                    ok_j = ok_j or not _inside(x + _ORTHO[j, 0], y + _ORTHO[j, 1], width, height)
                if not (ok_k and ok_j):
                    continue
                dx = x + _DIAG[k, 0]
                dy = y + _DIAG[k, 1]
                if not _inside(dx, dy, width, height):
                    joined = edge_open
                else:
                    joined = uf[dy * width + dx] >= 0
                if joined:
                    old = comp[j]
                    new = comp[k]
                    for t in range(4):
                        if comp[t] == old:
                            comp[t] = new
            for k in range(4):
                if not nb_ok[k]:
                    continue
                for j in range(k + 1, 4):
                    if nb_ok[j] and comp[j] != comp[k]:
                        rk = nb_root[k]
                        if rk == nb_root[j] and has_trav[rk]:
                            loop_root = rk
        n_trav = 0
        best_t = -1
        for j in range(m):
            if has_trav[roots[j]]:
                n_trav += 1
                if best_t < 0 or clearance[reps[j]] > clearance[reps[best_t]]:
                    best_t = j
        uf[p] = p
        if n_trav >= 2 or loop_root >= 0:
            trav[p] = True
            opened[p] = cp
            tree[p] = p
            for j in range(m):
                if has_trav[roots[j]]:
                    _walk_open(tree, trav, opened, reps[j], cp)
                else:
                    _reroot(tree, reps[j])
                    tree[reps[j]] = p
            if loop_root >= 0:
                # Both sides of the loop: every neighbour of that region walks up.
                for k in range(4):
                    if nb_ok[k] and nb_root[k] == loop_root:
                        _walk_open(tree, trav, opened, nb[k], cp)
        elif n_trav == 1:
            tree[p] = reps[best_t]
            for j in range(m):
                if j != best_t:
                    _reroot(tree, reps[j])
                    tree[reps[j]] = p
        elif m == 0:
            tree[p] = p
            peak[p] = p
        else:
            top = 0
            for j in range(1, m):
                if clearance[reps[j]] > clearance[reps[top]]:
                    top = j
            tree[p] = reps[top]
            for j in range(m):
                if j != top:
                    _reroot(tree, reps[j])
                    tree[reps[j]] = p
            peak[p] = peak[roots[top]]
        any_trav = n_trav > 0 or trav[p]
        new_peak = peak[p]
        # p becomes the root of everything it touched (the roots are distinct and current).
        for j in range(m):
            uf[roots[j]] = p
        has_trav[p] = any_trav
        peak[p] = new_peak


@njit(cache=True)
def merge_tree_finish(width, height, clearance, order, uf, has_trav, peak, trav, opened):
    """After every cell of `order` was added: open the peak plateau of every region that
    never met a traversable cell (`merge_tree_open`)."""
    # Regions that never met a traversable cell (nowhere in them is the full margin): open
    # the plateau around their peak, i.e. the 4-connected cells of the region as clear as
    # the peak. In a corridor of constant width narrower than 2 D that is its whole centre
    # line, so a route along it does not detour through one arbitrary anchor cell. The
    # plateau is connected by construction, which keeps one traversable piece per region.
    stack = np.empty(order.size + 1, dtype=np.int64)
    for p in order:
        if uf[p] == p and not has_trav[p]:
            q = peak[p]
            level = clearance[q] - _PLATEAU_TOLERANCE
            trav[q] = True
            opened[q] = clearance[q]
            top = 0
            stack[0] = q
            while top >= 0:
                v = stack[top]
                top -= 1
                vx = v % width
                vy = v // width
                for k in range(4):
                    nx = vx + _ORTHO[k, 0]
                    ny = vy + _ORTHO[k, 1]
                    if 0 <= nx < width and 0 <= ny < height:
                        w = ny * width + nx
                        if (
                            not trav[w]
                            and uf[w] >= 0
                            and clearance[w] >= level
                            and _find(uf, w) == p
                        ):
                            trav[w] = True
                            opened[w] = clearance[q]
                            top += 1
                            stack[top] = w


@njit(cache=True)
def _inside(x, y, width, height):
    return 0 <= x < width and 0 <= y < height


@njit(cache=True)
def _walk_open(tree, trav, opened, start, value):
    v = start
    while not trav[v]:
        trav[v] = True
        opened[v] = value
        if tree[v] == v:
            # Cannot happen while the invariant holds (roots of regions with traversable
            # cells are traversable); stop rather than spin.
            break
        v = tree[v]


@njit(cache=True)
def _reroot(tree, v):
    # Reverse the pointers from v up to its root, so v becomes the root (an "evert").
    prev = v
    cur = v
    while True:
        nxt = tree[cur]
        tree[cur] = prev
        if nxt == cur:
            break
        prev = cur
        cur = nxt


@njit(cache=True)
def dijkstra_path(passable, width, height, start, goal, target, target_label, labels):
    """Shortest octile path (no corner cutting) over ``passable`` cells.

    Stops at `goal` if ``goal >= 0``, else at the first cell with ``target[i]`` true and
    (if ``target_label >= 0``) ``labels[i] == target_label``.

    Returns
    -------
    path : int64[:]
        Flat indices from start to the reached cell; empty if none is reachable.
    length : float
    """
    n = width * height
    dist = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int32)
    done = np.zeros(n, dtype=np.bool_)
    heap_d = np.empty(1024, dtype=np.float64)
    heap_i = np.empty(1024, dtype=np.int64)
    size = 0
    dist[start] = 0.0
    heap_d[0] = 0.0
    heap_i[0] = start
    size = 1
    reached = -1
    while size > 0:
        d = heap_d[0]
        u = heap_i[0]
        size -= 1
        if size > 0:
            # Pop: sift the last element down from the root.
            ld = heap_d[size]
            li = heap_i[size]
            pos = 0
            while True:
                c = 2 * pos + 1
                if c >= size:
                    break
                if c + 1 < size and heap_d[c + 1] < heap_d[c]:
                    c += 1
                if heap_d[c] < ld:
                    heap_d[pos] = heap_d[c]
                    heap_i[pos] = heap_i[c]
                    pos = c
                else:
                    break
            heap_d[pos] = ld
            heap_i[pos] = li
        if done[u]:
            continue
        done[u] = True
        if goal >= 0:
            if u == goal:
                reached = u
                break
        elif target[u] and (target_label < 0 or labels[u] == target_label):
            reached = u
            break
        ux = u % width
        uy = u // width
        for k in range(8):
            dx = _MOVES[k, 0]
            dy = _MOVES[k, 1]
            vx = ux + dx
            vy = uy + dy
            if not (0 <= vx < width and 0 <= vy < height):
                continue
            v = vy * width + vx
            if done[v] or not passable[v]:
                continue
            step = 1.0
            if dx != 0 and dy != 0:
                if not (passable[uy * width + vx] and passable[vy * width + ux]):
                    continue
                step = _SQRT2
            nd = d + step
            if nd < dist[v]:
                dist[v] = nd
                parent[v] = u
                if size == heap_d.size:
                    heap_d = np.concatenate((heap_d, np.empty(size, dtype=np.float64)))
                    heap_i = np.concatenate((heap_i, np.empty(size, dtype=np.int64)))
                pos = size
                size += 1
                while pos > 0:
                    up = (pos - 1) // 2
                    if heap_d[up] <= nd:
                        break
                    heap_d[pos] = heap_d[up]
                    heap_i[pos] = heap_i[up]
                    pos = up
                heap_d[pos] = nd
                heap_i[pos] = v
    if reached < 0:
        return np.empty(0, dtype=np.int64), -1.0
    count = 1
    v = reached
    while v != start:
        v = parent[v]
        count += 1
    path = np.empty(count, dtype=np.int64)
    v = reached
    for j in range(count - 1, -1, -1):
        path[j] = v
        v = parent[v]
    return path, dist[reached]


@njit(cache=True)
def bottleneck_between(width, height, order, a, b):
    """Clearance rank at which cells `a` and `b` first join when adding `order` cells.

    Union-find over 4-neighbours, cells added in `order` (descending clearance). Returns the
    position in `order` of the cell whose addition connected them (the widest path's
    bottleneck), or -1 if they never connect.
    """
    n = width * height
    uf = np.full(n, -1, dtype=np.int64)
    for t in range(order.size):
        p = order[t]
        uf[p] = p
        x = p % width
        y = p // width
        for k in range(4):
            nx = x + _ORTHO[k, 0]
            ny = y + _ORTHO[k, 1]
            if 0 <= nx < width and 0 <= ny < height:
                q = ny * width + nx
                if uf[q] >= 0:
                    ra = _find(uf, q)
                    rb = _find(uf, p)
                    if ra != rb:
                        uf[ra] = rb
        if uf[a] >= 0 and uf[b] >= 0 and _find(uf, a) == _find(uf, b):
            return t
    return -1


@njit(cache=True)
def nearest_labels(near_x, near_y, labels, n):
    """Label of each cell's nearest obstacle: 1..n, n + 1 outside the map, 0 for none."""
    height, width = labels.shape
    out = np.empty((height, width), dtype=np.int32)
    for y in range(height):
        for x in range(width):
            nx = near_x[y, x]
            ny = near_y[y, x]
            if nx == -2:
                out[y, x] = 0
            elif 0 <= nx < width and 0 <= ny < height:
                out[y, x] = labels[ny, nx]
            else:
                out[y, x] = n + 1
    return out


@njit(cache=True)
def requirement_field(near, k, d, r):
    """``max(k[near] * d, r)`` per cell."""
    height, width = near.shape
    out = np.empty((height, width), dtype=np.float64)
    for y in range(height):
        for x in range(width):
            v = k[near[y, x]] * d
            out[y, x] = v if v > r else r
    return out
