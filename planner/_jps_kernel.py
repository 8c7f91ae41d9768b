"""Compiled Jump Point Search kernel (numba), 8-connected, octile costs, no corner cutting.

Everything here works on a *padded, flattened* grid: ``free`` is the traversable mask with a
one-cell blocked border, raveled row-major, so a cell's neighbours are fixed index offsets and
the jumps never test bounds (the border stops every ray). Cell ``(x, y)`` of the map is node
``(y + 1) * stride + (x + 1)`` where ``stride = width + 2``.

Direction table
---------------
Directions are numbered so the straight ones come first and each diagonal is the sum of two
consecutive straight ones (``dy`` grows southwards, row 0 is north)::

    d   0   1   2   3   4    5    6    7
        E   S   W   N   SE   SW   NW   NE
    dx  1   0  -1   0   1   -1   -1   1
    dy  0   1   0  -1   1    1   -1   -1

so for a straight ``d``: its perpendiculars are ``(d + 1) % 4`` and ``(d + 3) % 4``; the
diagonal between ``d`` and ``(d + 1) % 4`` is ``4 + d`` and the one between ``(d + 3) % 4``
and ``d`` is ``4 + (d + 3) % 4``. A diagonal ``4 + k`` splits into the straights ``k`` and
``(k + 1) % 4``. The flat offset of ``d`` is ``DY[d] * stride + DX[d]``.

Pruning without corner cutting
------------------------------
A diagonal step needs both orthogonal cells free. Under that rule (Harabor & Grastien 2012,
the variant Warthog and jps3d use):

- arriving at ``n`` by a straight step ``d`` from ``p = n - d``, the natural successor is
  ``n + d``; a side cell ``n + s`` (``s`` perpendicular) is *forced* when it is free but the
  cell behind it, ``p + s``, is blocked (otherwise ``p -> p + s -> n + s`` or the diagonal
  ``p -> n + s`` is at least as short). A forced side adds the straight ``s`` and the
  diagonal ``d + s``;
- arriving by a diagonal step there are no forced neighbours (both orthogonal cells behind
  ``n`` were free, so every other neighbour is reached at least as cheaply without ``n``);
  the successors are the diagonal and its two straight components;
- the straight jump stops at the goal or at a cell with a forced side; on a diagonal ray
  the cells from which either straight component jump finds a jump point are (classic JPS)
  the diagonal jump points.

Those diagonal jump points are pruned as intermediate (see `_scan_diagonal`): the ray runs
on to its end, and the straight jump points seen from it become successors of the node the
ray started from, linked by a diagonal-then-straight route of octile length.

All jumps are loops, never recursion, so a 20 000-cell corridor costs no stack.

Jump tables (JPS+)
------------------
Optionally the jumps are precomputed per map (Harabor & Grastien 2014, "Improving Jump Point
Search"): ``tables[c, d]`` for a free cell ``c`` and direction ``d`` is ``v > 0`` when the
goal-free jump from ``c`` along ``d`` stops at the jump point ``v`` steps away, and ``-v <= 0``
when the ray meets an obstacle after ``v`` legal steps. A straight table is filled backwards
along its direction (the forced-side test only looks at the cell behind, which is on the same
ray), a diagonal table from the straight ones (a diagonal cell is a jump point when either
straight component is). The goal is handled at query time: it can only end a straight jump if
it lies on the ray within reach, and a diagonal jump only at the (at most two) cells sharing
its row or column, so a straight jump is O(1), a diagonal ray costs O(1) per table stop, and
the search offers the same successors in the same order as the online scan: same expansions,
same path.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from numba.cpython.unsafe.numbers import trailing_zeros

from planner._heap import HEAP_ENTRY, heap_decrease, heap_pop, heap_push

SQRT2 = math.sqrt(2.0)
NO_DIRECTION = 8  # the start node: every direction is a successor direction

DX = np.array([1, 0, -1, 0, 1, -1, -1, 1], dtype=np.int64)
DY = np.array([0, 1, 0, -1, 1, 1, -1, -1], dtype=np.int64)

# Search state lives in a sparse set, so nothing is cleared between queries and a query
# touches memory in proportion to the nodes it reaches, not to the map: ``index[cell]`` (4
# bytes per cell, never initialised) names a slot of ``state``, and the slot is valid only if
# ``slot < used`` and ``state[slot].cell == cell`` (``used`` restarts at 0 every query). A
# record is one cache line's worth: ``g`` cost so far, ``cell`` its node, ``pos`` heap slot
# (-1 once closed), ``parent`` node id, ``arrived`` direction of the step into the node. On a
# 4096 x 4096 map a full-size record array would page in ~400 MB on the first query; the
# index pages in at most 67 MB and the records only what the search reaches.
NODE_STATE = np.dtype(
    [
        ("g", np.float64),
        ("cell", np.int32),
        ("pos", np.int32),
        ("parent", np.int32),
        ("arrived", np.int32),
    ],
    align=True,
)
SIZE, USED = 0, 1  # slots of the ``count`` array: heap size, state records in use
__all__ = [
    "HEAP_ENTRY",
    "NODE_STATE",
    "build_jump_tables",
    "jps_kernel",
    "jps_tables_kernel",
    "pack_planes",
]


@njit(cache=True, inline="always")
def _octile_xy(dx: int, dy: int) -> float:
    """Octile length of a ``(dx, dy)`` offset (the same float as `_octile` gives)."""
    dx = abs(dx)
    dy = abs(dy)
    if dx < dy:
        return SQRT2 * dx + (dy - dx)
    return SQRT2 * dy + (dx - dy)


@njit(cache=True)
def _octile(a: int, b: int, stride: int) -> float:
    ay, ax = divmod(a, stride)
    by, bx = divmod(b, stride)
    return _octile_xy(ax - bx, ay - by)


# --- bit-parallel straight scans (online JPS) -------------------------------------------
# The padded grid is packed 64 cells to a uint64 word in four planes, one per straight
# direction, each laid out so that its direction runs towards higher bits (Warthog keeps a
# rotated copy of its map for the same reason): plane E = the rows, W = the rows mirrored,
# S = the columns, N = the columns mirrored (`pack_planes`). Bit ``64 + i`` of line ``k``
# of a plane is cell ``i`` of that line (a zero word in front keeps every window index
# positive, one behind keeps the last window in bounds). So every straight jump is the
# same forward scan: one copy of the scan code, inlined where the jumps are made. A scan
# step tests 63 cells: stop bits are "blocked" or "free beside but blocked beside the cell
# behind", the first stop bit is found with a count of trailing zeros.

_ONE = np.uint64(1)
_ZERO = np.uint64(0)
_LOW63 = np.uint64((1 << 63) - 1)


@njit(cache=True, inline="always")
def _window(lines: np.ndarray, row: int, p: int) -> np.uint64:
    """Bits ``p .. p + 63`` of the line starting at word `row` of `lines` as one word (bit 0
    = position p). Branch-free: the high part is shifted in two steps so a shift of 64
    gives 0."""
    w = row + (p >> 6)
    s = np.uint64(p & 63)
    return (lines[w] >> s) | ((lines[w + 1] << _ONE) << (np.uint64(63) - s))


@njit(cache=True, inline="always")
def _scan(lines, row: int, words: int, x: int, g: int) -> int:
    """First stop after position `x` on the line starting at word `row` (lines are `words`
    long; the side lines are the ones before and after it): jump point position, -1 if
    blocked first. `g` is the goal's position on this line, or -1. One window of each side
    line starting one cell behind the step gives both "free beside" and "blocked beside the
    cell behind" for 63 cells with a shift."""
    p = x + 1
    while True:
        m = _window(lines, row, p)
        a = _window(lines, row - words, p - 1)
        b = _window(lines, row + words, p - 1)
        # bit i: cell p + i blocked, or free beside it and blocked beside p + i - 1.
        stop = (~m | ((a >> _ONE) & ~a) | ((b >> _ONE) & ~b)) & _LOW63
        if p <= g < p + 63:
            before = stop & ((_ONE << np.uint64(g - p)) - _ONE)
            if before == _ZERO:
                return g
        if stop != _ZERO:
            i = int(trailing_zeros(stop))  # type: ignore[call-arg]  # numba intrinsic
            if (m >> np.uint64(i)) & _ONE == _ZERO:
                return -1
            return p + i
        p += 63


@njit(cache=True, inline="always")
def _jump_straight_bits(lines, layout, x, y, d, gx, gy, stride, rows_total) -> int:
    """Jump from padded cell ``(x, y)`` along straight direction `d` (the goal is ``(gx,
    gy)``; the padded grid is `stride` x `rows_total`; `lines` and `layout` from
    `pack_planes`): the number of steps to the jump point,
    0 when the ray hits an obstacle first. 63 cells per step from the first cell on, as
    Warthog's block scan does (a cell-by-cell prefix for short rays measured slower even on
    the cluttered maps). No division."""
    k, pos = _plane_position(x, y, d, stride, rows_total)
    if (gy == y) if d == 0 or d == 2 else (gx == x):
        goal_pos = _plane_position(gx, gy, d, stride, rows_total)[1] + 64
    else:
        goal_pos = -1
    words = layout[d, 1]
    r = _scan(lines, layout[d, 0] + k * words, words, pos + 64, goal_pos)
    return 0 if r < 0 else r - 64 - pos


@njit(cache=True, inline="always")
def _plane_position(x, y, d, stride, rows_total):
    """Line and position of padded cell ``(x, y)`` in the scan plane of direction `d`."""
    if d == 0:
        return y, x
    if d == 2:
        return y, stride - 1 - x
    if d == 1:
        return x, y
    return x, rows_total - 1 - y


def pack_planes(free2d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The scan planes of the padded mask `free2d` (uint8) in one flat uint64 array, and
    their layout: ``layout[d] = (first word, words per line)`` of the plane of straight
    direction ``d`` (E, S, W, N). About half a byte per cell: row and column planes have
    their own line lengths, so a long thin map costs no more than a square one."""
    planes = (free2d, free2d.T, free2d[:, ::-1], free2d[::-1, :].T)
    packed = []
    layout = np.zeros((4, 2), dtype=np.int64)
    start = 0
    for d, lines in enumerate(planes):
        count, length = lines.shape
        words = (64 + length + 63) // 64 + 1
        buf = np.zeros((count, words * 64), dtype=np.uint8)
        buf[:, 64 : 64 + length] = lines
        packed.append(np.packbits(buf, axis=1, bitorder="little").view("<u8").ravel())
        layout[d] = (start, words)
        start += count * words
    return np.concatenate(packed), layout


@njit(cache=True)
def _reach(v) -> int:
    return v if v > 0 else -v


@njit(cache=True)
def _jump_straight_table(tables, n, nx, ny, d, gx, gy, goal, step) -> int:
    v = tables[n, d]
    if DY[d] == 0:
        ahead = (gx - nx) * DX[d]
        if ny == gy and 0 < ahead <= _reach(v):
            return goal
    else:
        ahead = (gy - ny) * DY[d]
        if nx == gx and 0 < ahead <= _reach(v):
            return goal
    if v > 0:
        return n + v * step
    return -1


@njit(cache=True)
def _relax(index, state, heap, count, j, n, d, cost, goal, stride) -> None:
    """`_offer` with the heuristic computed from the flat ids (the jump-table search)."""
    _offer(index, state, heap, count, j, n, d, cost, _octile(j, goal, stride))


@njit(cache=True)
def _offer(index, state, heap, count, j, n, d, cost, h) -> None:
    """Offer node `j`, reached from `n` by a route that ends with direction `d`, at `cost`;
    `h` is its heuristic."""
    k = index[j]
    if k < 0 or k >= count[USED] or state[k].cell != j:
        k = count[USED]
        count[USED] = k + 1
        index[j] = k
        s = state[k]
        s.cell = j
        s.g = cost
        s.parent = n
        s.arrived = d
        count[SIZE] = heap_push(heap, state, count[SIZE], k, cost + h, cost)
        return
    s = state[k]
    if s.pos >= 0 and cost < s.g:
        s.g = cost
        s.parent = n
        s.arrived = d
        heap_decrease(heap, state, k, cost + h, cost)


@njit(cache=True)
def _table_diagonal(tables, index, state, heap, count, n, g_n, d, offset, goal, stride) -> None:
    """`_scan_diagonal` with the jumps read from the tables: the same successors in the same
    order, O(1) per table stop. Between two stops the goal can only be seen from the cells
    on its row or column."""
    a = d - 4
    b = (d - 3) & 3
    step = offset[d]
    dx = DX[d]
    dy = DY[d]
    horizontal = 0 if dx > 0 else 2
    vertical = 1 if dy > 0 else 3
    ny, nx = divmod(n, stride)
    gy, gx = divmod(goal, stride)
    k_row = (gy - ny) * dy  # diagonal steps from n to the goal's row (> 0 when ahead)
    k_col = (gx - nx) * dx
    k_first = min(k_row, k_col)
    k_second = max(k_row, k_col)
    c = n
    k0 = 0
    while True:
        v = tables[c, d]
        stop = k0 + (v if v > 0 else -v)
        last_plain = stop - 1 if v > 0 else stop  # cells before the table's jump point
        for i in range(2):
            kk = k_first if i == 0 else k_second
            if kk <= k0 or kk > last_plain or (i == 1 and kk == k_first):
                continue
            ck = n + kk * step
            if kk == k_row:
                ahead = (gx - (nx + kk * dx)) * dx
                along = horizontal
            else:
                ahead = (gy - (ny + kk * dy)) * dy
                along = vertical
            cost = g_n + _octile(n, goal, stride)
            if ahead == 0:  # ck is the goal
                _relax(index, state, heap, count, goal, n, d, cost, goal, stride)
                return
            if ahead > 0 and _reach(tables[ck, along]) >= ahead:
                _relax(index, state, heap, count, goal, n, along, cost, goal, stride)
        if v <= 0:
            return
        c = n + stop * step
        k0 = stop
        cost = g_n + _octile(n, c, stride)
        if c == goal:
            _relax(index, state, heap, count, c, n, d, cost, goal, stride)
            return
        cx = nx + stop * dx
        cy = ny + stop * dy
        j = _jump_straight_table(tables, c, cx, cy, a, gx, gy, goal, offset[a])
        if j >= 0:
            _relax(index, state, heap, count, j, n, a, g_n + _octile(n, j, stride), goal, stride)
        j = _jump_straight_table(tables, c, cx, cy, b, gx, gy, goal, offset[b])
        if j >= 0:
            _relax(index, state, heap, count, j, n, b, g_n + _octile(n, j, stride), goal, stride)


@njit(cache=True, inline="always")
def _fill_straight(free, tables, c, d, step, side) -> None:
    n = c + step
    if free[n] == 0:
        tables[c, d] = 0
    elif (free[n + side] != 0 and free[c + side] == 0) or (
        free[n - side] != 0 and free[c - side] == 0
    ):
        tables[c, d] = 1  # forced side at n
    else:
        t = tables[n, d]
        tables[c, d] = t + 1 if t > 0 else t - 1


@njit(cache=True, inline="always")
def _fill_diagonal(free, tables, c, d, step_a, step_b, a, b) -> None:
    n = c + step_a + step_b
    if free[c + step_a] == 0 or free[c + step_b] == 0 or free[n] == 0:
        tables[c, d] = 0
    elif tables[n, a] > 0 or tables[n, b] > 0:
        tables[c, d] = 1  # a straight component jump from n finds a jump point
    else:
        t = tables[n, d]
        tables[c, d] = t + 1 if t > 0 else t - 1


@njit(cache=True)
def build_jump_tables(free: np.ndarray, height: int, width: int, stride: int, tables) -> None:
    """Fill ``tables[c, d]`` (see the module notes) for every free cell of the padded grid.

    Each entry depends on the entry one step further along its direction, so cells are
    visited against the direction. Four sweeps (one per pair of row and column orders)
    cover the eight directions, each diagonal after the straight tables it reads: sweep 1
    (rows up from the bottom, columns right to left) fills E, S and SE; sweep 2 W and SW;
    sweep 3 N and NE; sweep 4 NW. A cell's 8 entries share a 32-byte line, so each sweep
    streams through the table once.
    """
    e, s, w, n_ = 1, stride, -1, -stride
    for sweep in range(4):
        rows_up = sweep < 2  # from the bottom row to the top
        cols_left = sweep % 2 == 0  # from the right column to the left
        for yy in range(height):
            y = height - yy if rows_up else yy + 1
            for xx in range(width):
                x = width - xx if cols_left else xx + 1
                c = y * stride + x
                if free[c] == 0:
                    continue
                if sweep == 0:
                    _fill_straight(free, tables, c, 0, e, s)
                    _fill_straight(free, tables, c, 1, s, e)
                    _fill_diagonal(free, tables, c, 4, e, s, 0, 1)
                elif sweep == 1:
                    _fill_straight(free, tables, c, 2, w, s)
                    _fill_diagonal(free, tables, c, 5, s, w, 1, 2)
                elif sweep == 2:
                    _fill_straight(free, tables, c, 3, n_, e)
                    _fill_diagonal(free, tables, c, 7, n_, e, 3, 0)
                else:
                    _fill_diagonal(free, tables, c, 6, w, n_, 2, 3)


@njit(cache=True, inline="always")
def _scan_diagonal(
    free, lines, layout, index, state, heap, count, n, nx, ny, g_n, d, offset, goal, gx, gy,
    stride, rows_total,
):
    """Scan diagonally from `n` = padded ``(nx, ny)``; offer every straight jump point seen.

    Intermediate pruning (Harabor & Grastien 2014): a diagonal cell whose straight component
    jump finds a jump point is not pushed as a node of its own; the straight jump point is
    offered directly as a successor of `n` (cost: octile distance, the route being diagonal
    then straight) and the scan goes on to the end of the diagonal. It saves a push, a pop
    and a re-scan per such cell (4x fewer expansions on random maps); the longer scans are
    cheap with 63-cell words. `_table_diagonal` offers the same successors in the same order.
    Coordinates move with the scan, so nothing here divides by the stride.
    """
    a = d - 4
    b = (d - 3) & 3
    step_a = offset[a]
    step_b = offset[b]
    step = step_a + step_b
    ax, ay, bx, by = DX[a], DY[a], DX[b], DY[b]
    c = n
    cx = nx
    cy = ny
    i = 0
    while True:
        if free[c + step_a] == 0 or free[c + step_b] == 0 or free[c + step] == 0:
            return
        c += step
        cx += ax + bx
        cy += ay + by
        i += 1
        if c == goal:
            _offer(index, state, heap, count, c, n, d, g_n + SQRT2 * i, 0.0)
            return
        k = _jump_straight_bits(lines, layout, cx, cy, a, gx, gy, stride, rows_total)
        if k > 0:
            h = _octile_xy(cx + k * ax - gx, cy + k * ay - gy)
            _offer(index, state, heap, count, c + k * step_a, n, a, g_n + (SQRT2 * i + k), h)
        k = _jump_straight_bits(lines, layout, cx, cy, b, gx, gy, stride, rows_total)
        if k > 0:
            h = _octile_xy(cx + k * bx - gx, cy + k * by - gy)
            _offer(index, state, heap, count, c + k * step_b, n, b, g_n + (SQRT2 * i + k), h)


@njit(cache=True, inline="always")
def _route_to_goal(free, n, tx, ty, stride):
    """The goal at offset ``(tx, ty)`` from `n` as Warthog's ``jump_target`` shoots for it:
    diagonal steps first, then straight. Returns ``(first, last, diagonal, straight, corner)``:
    the route's first and last direction, its step counts, and the cell where it turns; the
    diagonal part is checked here (both orthogonal cells free at each step), ``first = -1``
    when it is blocked."""
    ux = 1 if tx > 0 else (-1 if tx < 0 else 0)
    uy = 1 if ty > 0 else (-1 if ty < 0 else 0)
    ax = abs(tx)
    ay = abs(ty)
    diagonal = min(ax, ay)
    straight = max(ax, ay) - diagonal
    if ax > ay:
        last = 0 if ux > 0 else 2
    elif ay > ax:
        last = 1 if uy > 0 else 3
    else:
        last = -1
    if diagonal > 0:
        d = (4 if uy > 0 else 7) if ux > 0 else (5 if uy > 0 else 6)
        step_a = ux
        step_b = uy * stride
        c = n
        for _ in range(diagonal):
            if free[c + step_a] == 0 or free[c + step_b] == 0 or free[c + step_a + step_b] == 0:
                return -1, -1, 0, 0, c
            c += step_a + step_b
        return d, (d if last < 0 else last), diagonal, straight, c
    return last, last, 0, straight, n


@njit(cache=True, inline="always")
def _free_run(free, c, step, count) -> bool:
    """Are the `count` cells after `c` along `step` all free (cell by cell)?"""
    for _ in range(count):
        c += step
        if free[c] == 0:
            return False
    return True


@njit(cache=True, inline="always")
def _free_run_bits(lines, row, pos, count) -> bool:
    """`_free_run` on a scan plane: positions ``pos + 1 .. pos + count`` of the line
    starting at word `row` all free, 64 cells per word."""
    p = pos + 65
    while count > 0:
        want = ~_ZERO if count >= 64 else (_ONE << np.uint64(count)) - _ONE
        if _window(lines, row, p) & want != want:
            return False
        p += 64
        count -= 64
    return True


@njit(cache=True, inline="always")
def _successors(free, offset, n, d_in) -> int:
    """Bit mask of the directions to search from `n`, reached by a step in `d_in`."""
    if d_in == NO_DIRECTION:
        return 0xFF
    if d_in < 4:
        mask = 1 << d_in
        back = n - offset[d_in]
        s1 = (d_in + 1) & 3
        s2 = (d_in + 3) & 3
        if free[n + offset[s1]] != 0 and free[back + offset[s1]] == 0:
            mask |= (1 << s1) | (1 << (4 + d_in))
        if free[n + offset[s2]] != 0 and free[back + offset[s2]] == 0:
            mask |= (1 << s2) | (1 << (4 + s2))
        return mask
    k = d_in - 4
    return (1 << d_in) | (1 << k) | (1 << ((k + 1) & 3))


@njit(cache=True, inline="always")
def _start(index, state, heap, count, start, h) -> None:
    index[start] = 0
    state[0].cell = start
    state[0].g = 0.0
    state[0].parent = -1
    state[0].arrived = NO_DIRECTION
    count[USED] = 1
    # Slot 0 at size 0 (`count` is all zeros) and g 0, read from the arrays rather than
    # typed as constants: numba would compile a second heap_push / _sift_up specialised on
    # the literal 0s.
    count[SIZE] = heap_push(heap, state, count[SIZE], count[USED] - 1, h, state[0].g)


_NO_CELLS = np.empty((0, 2), np.int64)


@njit(cache=True)
def jps_kernel(
    free: np.ndarray,
    stride: int,
    start: int,
    goal: int,
    index: np.ndarray,
    state: np.ndarray,
    heap: np.ndarray,
    lines: np.ndarray,
    layout: np.ndarray,
):
    """One online query. Returns ``(expansions, length, jump_points, cells)``; length -1 =
    no path.

    `index` and `state` are the sparse set described at `NODE_STATE`; nothing needs clearing
    between queries. Nodes carry their padded ``(x, y)`` through the jumps, which return
    step counts, so costs and heuristics need no division.
    """
    offset = DY * stride + DX
    rows_total = free.shape[0] // stride
    gy, gx = divmod(goal, stride)
    sy, sx = divmod(start, stride)
    count = np.zeros(2, np.int64)
    _start(index, state, heap, count, start, _octile_xy(sx - gx, sy - gy))
    expansions = 0
    found = start == goal
    while count[SIZE] > 0 and not found:
        slot = heap_pop(heap, state, count[SIZE])
        count[SIZE] -= 1
        state[slot].pos = -1
        n = int(state[slot].cell)
        if n == goal:
            found = True
            break
        expansions += 1
        mask = _successors(free, offset, n, int(state[slot].arrived))
        g_n = state[slot].g
        ny, nx = divmod(n, stride)
        # The goal in sight along a successor direction (Warthog's jump_target): its cost
        # is g + h = f(n), the least f in the heap, so no other successor of n can lead to a
        # cheaper route and the scans from n are skipped.
        first, last, diag, rest, _ = _route_to_goal(free, n, gx - nx, gy - ny, stride)
        if first >= 0 and (mask >> first) & 1:
            if rest == 0:
                seen = True
            else:
                cx = nx + DX[first] * diag if first >= 4 else nx
                cy = ny + DY[first] * diag if first >= 4 else ny
                k, pos = _plane_position(cx, cy, last, stride, rows_total)
                row = layout[last, 0] + k * layout[last, 1]
                seen = _free_run_bits(lines, row, pos, rest)
            if seen:
                _offer(index, state, heap, count, goal, n, last, g_n + (SQRT2 * diag + rest), 0.0)
                continue
        for d in range(8):
            if (mask >> d) & 1 == 0:
                continue
            if d >= 4:
                _scan_diagonal(
                    free, lines, layout, index, state, heap, count, n, nx, ny, g_n, d, offset,
                    goal, gx, gy, stride, rows_total,
                )
                continue
            k = _jump_straight_bits(lines, layout, nx, ny, d, gx, gy, stride, rows_total)
            if k > 0:
                h = _octile_xy(nx + k * DX[d] - gx, ny + k * DY[d] - gy)
                _offer(index, state, heap, count, n + k * offset[d], n, d, g_n + k, h)
    if not found:
        return expansions, -1.0, _NO_CELLS, _NO_CELLS
    length, jump_points, cells = trace_path(index, state, stride, start, goal)
    return expansions, length, jump_points, cells


@njit(cache=True)
def jps_tables_kernel(
    free: np.ndarray,
    stride: int,
    start: int,
    goal: int,
    index: np.ndarray,
    state: np.ndarray,
    heap: np.ndarray,
    tables: np.ndarray,
):
    """`jps_kernel` with the jumps read from `tables` (from `build_jump_tables`): the same
    expansions and path. A separate entry point, so a process that never builds tables
    never compiles this code."""
    offset = DY * stride + DX
    gy, gx = divmod(goal, stride)
    count = np.zeros(2, np.int64)
    _start(index, state, heap, count, start, _octile(start, goal, stride))
    expansions = 0
    found = start == goal
    while count[SIZE] > 0 and not found:
        slot = heap_pop(heap, state, count[SIZE])
        count[SIZE] -= 1
        state[slot].pos = -1
        n = int(state[slot].cell)
        if n == goal:
            found = True
            break
        expansions += 1
        mask = _successors(free, offset, n, int(state[slot].arrived))
        g_n = state[slot].g
        ny, nx = divmod(n, stride)
        # The same goal test as `jps_kernel` (cell by cell), so both search the same nodes.
        first, last, diag, rest, corner = _route_to_goal(free, n, gx - nx, gy - ny, stride)
        if first >= 0 and (mask >> first) & 1 and _free_run(free, corner, offset[last], rest):
            _offer(index, state, heap, count, goal, n, last, g_n + (SQRT2 * diag + rest), 0.0)
            continue
        for d in range(8):
            if (mask >> d) & 1 == 0:
                continue
            if d >= 4:
                _table_diagonal(tables, index, state, heap, count, n, g_n, d, offset, goal, stride)
                continue
            j = _jump_straight_table(tables, n, nx, ny, d, gx, gy, goal, offset[d])
            if j >= 0:
                cost = g_n + _octile(n, j, stride)
                _relax(index, state, heap, count, j, n, d, cost, goal, stride)
    if not found:
        return expansions, -1.0, _NO_CELLS, _NO_CELLS
    length, jump_points, cells = trace_path(index, state, stride, start, goal)
    return expansions, length, jump_points, cells


@njit(cache=True)
def trace_path(index: np.ndarray, state: np.ndarray, stride: int, start: int, goal: int):
    """Follow parents from goal to start: ``(length, jump_points, cells)`` in map (x, y).

    A parent link is a straight ray, a diagonal ray, or (intermediate pruning) a diagonal
    ray followed by a straight one; the corner of the latter is reported as a jump point.
    """
    m = 1
    n = goal
    while n != start:
        n = state[index[n]].parent
        m += 1
    chain = np.empty((m, 2), np.int64)
    n = goal
    for i in range(m - 1, -1, -1):
        y, x = divmod(n, stride)
        chain[i, 0] = x - 1
        chain[i, 1] = y - 1
        if i > 0:
            n = state[index[n]].parent
    count = 1
    corners = 0
    straight = 0
    diagonal = 0
    for i in range(m - 1):
        dx = abs(chain[i + 1, 0] - chain[i, 0])
        dy = abs(chain[i + 1, 1] - chain[i, 1])
        diag = min(dx, dy)
        count += max(dx, dy)
        diagonal += diag
        straight += max(dx, dy) - diag
        if diag > 0 and dx != dy:
            corners += 1
    jump_points = np.empty((m + corners, 2), np.int64)
    cells = np.empty((count, 2), np.int64)
    cells[0, 0] = chain[0, 0]
    cells[0, 1] = chain[0, 1]
    jump_points[0, 0] = chain[0, 0]
    jump_points[0, 1] = chain[0, 1]
    c = 1
    p = 1
    for i in range(m - 1):
        x = chain[i, 0]
        y = chain[i, 1]
        sx = np.sign(chain[i + 1, 0] - x)
        sy = np.sign(chain[i + 1, 1] - y)
        dx = abs(chain[i + 1, 0] - x)
        dy = abs(chain[i + 1, 1] - y)
        diag = min(dx, dy)
        for _ in range(diag):
            x += sx
            y += sy
            cells[c, 0] = x
            cells[c, 1] = y
            c += 1
        if diag > 0 and dx != dy:
            jump_points[p, 0] = x
            jump_points[p, 1] = y
            p += 1
        # The straight remainder runs along the axis with the larger difference.
        ux = sx if dx > dy else 0
        uy = sy if dy > dx else 0
        for _ in range(max(dx, dy) - diag):
            x += ux
            y += uy
            cells[c, 0] = x
            cells[c, 1] = y
            c += 1
        jump_points[p, 0] = x
        jump_points[p, 1] = y
        p += 1
    return straight + SQRT2 * diagonal, jump_points, cells
