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
- the straight jump stops at the goal or at a cell with a forced side; the diagonal jump
  stops at the goal or at a cell from which either straight component jump finds a jump
  point.

All jumps are loops, never recursion, so a 20 000-cell corridor costs no stack.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner._heap import heap_decrease, heap_pop, heap_push

SQRT2 = math.sqrt(2.0)
NO_DIRECTION = 8  # the start node: every direction is a successor direction

DX = np.array([1, 0, -1, 0, 1, -1, -1, 1], dtype=np.int64)
DY = np.array([0, 1, 0, -1, 1, 1, -1, -1], dtype=np.int64)


@njit(cache=True)
def _octile(a: int, b: int, stride: int) -> float:
    ay, ax = divmod(a, stride)
    by, bx = divmod(b, stride)
    dx = abs(ax - bx)
    dy = abs(ay - by)
    if dx < dy:
        return SQRT2 * dx + (dy - dx)
    return SQRT2 * dy + (dx - dy)


@njit(cache=True)
def _jump_straight(free: np.ndarray, n: int, step: int, side: int, goal: int) -> int:
    """Jump from `n` along `step`; `side` is one perpendicular offset (``-side`` the other).

    Returns the jump point or -1 when the ray hits an obstacle first.
    """
    while True:
        n += step
        if free[n] == 0:
            return -1
        if n == goal:
            return n
        # Forced side: free beside n but blocked beside the cell we came from.
        back = n - step
        if (free[n + side] != 0 and free[back + side] == 0) or (
            free[n - side] != 0 and free[back - side] == 0
        ):
            return n


@njit(cache=True)
def _jump_diagonal(free: np.ndarray, n: int, step_a: int, step_b: int, goal: int) -> int:
    """Jump diagonally from `n` by ``step_a + step_b`` (two perpendicular straight offsets)."""
    step = step_a + step_b
    while True:
        # No corner cutting: both orthogonal cells and the target must be free.
        if free[n + step_a] == 0 or free[n + step_b] == 0 or free[n + step] == 0:
            return -1
        n += step
        if n == goal:
            return n
        if _jump_straight(free, n, step_a, step_b, goal) >= 0:
            return n
        if _jump_straight(free, n, step_b, step_a, goal) >= 0:
            return n


@njit(cache=True)
def jps_kernel(
    free: np.ndarray,
    stride: int,
    start: int,
    goal: int,
    gen: int,
    stamp: np.ndarray,
    pos: np.ndarray,
    parent: np.ndarray,
    arrived: np.ndarray,
    g: np.ndarray,
    heap_node: np.ndarray,
    heap_key: np.ndarray,
):
    """One query. Returns ``(expansions, length, jump_points, cells)``; length -1 = no path.

    ``stamp[i] == gen`` marks ``pos/parent/arrived/g[i]`` as written by this query, so the
    arrays are reused without clearing; ``pos[i] == -1`` means closed.
    """
    offset = DY * stride + DX
    stamp[start] = gen
    g[start] = 0.0
    parent[start] = -1
    arrived[start] = NO_DIRECTION
    size = heap_push(heap_node, heap_key, pos, 0, start, _octile(start, goal, stride), 0.0)
    expansions = 0
    found = start == goal
    while size > 0 and not found:
        n = heap_pop(heap_node, heap_key, pos, size)
        size -= 1
        pos[n] = -1
        if n == goal:
            found = True
            break
        expansions += 1
        d_in = arrived[n]
        if d_in == NO_DIRECTION:
            mask = 0xFF
        elif d_in < 4:
            mask = 1 << d_in
            back = n - offset[d_in]
            s1 = (d_in + 1) & 3
            s2 = (d_in + 3) & 3
            if free[n + offset[s1]] != 0 and free[back + offset[s1]] == 0:
                mask |= (1 << s1) | (1 << (4 + d_in))
            if free[n + offset[s2]] != 0 and free[back + offset[s2]] == 0:
                mask |= (1 << s2) | (1 << (4 + s2))
        else:
            k = d_in - 4
            mask = (1 << d_in) | (1 << k) | (1 << ((k + 1) & 3))
        g_n = g[n]
        for d in range(8):
            if (mask >> d) & 1 == 0:
                continue
            if d < 4:
                j = _jump_straight(free, n, offset[d], offset[(d + 1) & 3], goal)
            else:
                j = _jump_diagonal(free, n, offset[d - 4], offset[(d - 3) & 3], goal)
            if j < 0:
                continue
            cost = g_n + _octile(n, j, stride)
            if stamp[j] != gen:
                stamp[j] = gen
                g[j] = cost
                parent[j] = n
                arrived[j] = d
                size = heap_push(
                    heap_node, heap_key, pos, size, j, cost + _octile(j, goal, stride), cost
                )
            elif pos[j] >= 0 and cost < g[j]:
                g[j] = cost
                parent[j] = n
                arrived[j] = d
                heap_decrease(heap_node, heap_key, pos, j, cost + _octile(j, goal, stride), cost)
    if not found:
        return expansions, -1.0, np.empty((0, 2), np.int64), np.empty((0, 2), np.int64)
    length, jump_points, cells = trace_path(parent, stride, start, goal)
    return expansions, length, jump_points, cells


@njit(cache=True)
def trace_path(parent: np.ndarray, stride: int, start: int, goal: int):
    """Follow parents from goal to start: ``(length, jump_points, cells)`` in map (x, y)."""
    m = 1
    n = goal
    while n != start:
        n = parent[n]
        m += 1
    jump_points = np.empty((m, 2), np.int64)
    n = goal
    for i in range(m - 1, -1, -1):
        y, x = divmod(n, stride)
        jump_points[i, 0] = x - 1
        jump_points[i, 1] = y - 1
        if i > 0:
            n = parent[n]
    # Every segment between jump points is a straight or a diagonal ray.
    count = 1
    straight = 0
    diagonal = 0
    for i in range(m - 1):
        dx = abs(jump_points[i + 1, 0] - jump_points[i, 0])
        dy = abs(jump_points[i + 1, 1] - jump_points[i, 1])
        steps = max(dx, dy)
        count += steps
        if dx != 0 and dy != 0:
            diagonal += steps
        else:
            straight += steps
    cells = np.empty((count, 2), np.int64)
    cells[0, 0] = jump_points[0, 0]
    cells[0, 1] = jump_points[0, 1]
    c = 1
    for i in range(m - 1):
        sx = np.sign(jump_points[i + 1, 0] - jump_points[i, 0])
        sy = np.sign(jump_points[i + 1, 1] - jump_points[i, 1])
        steps = max(
            abs(jump_points[i + 1, 0] - jump_points[i, 0]),
            abs(jump_points[i + 1, 1] - jump_points[i, 1]),
        )
        for k in range(1, steps + 1):
            cells[c, 0] = jump_points[i, 0] + sx * k
            cells[c, 1] = jump_points[i, 1] + sy * k
            c += 1
    return straight + SQRT2 * diagonal, jump_points, cells
