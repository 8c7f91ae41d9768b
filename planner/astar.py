"""Reference A*: plain, obviously correct, same move rules and result type as JPS.

8-connected, straight step 1, diagonal step sqrt 2, a diagonal step only when both orthogonal
cells are traversable (no corner cutting), octile heuristic. Written independently of the JPS
kernel (no shared helpers) so the tests cross-check two implementations: a ``heapq`` open list
with lazy deletion (stale entries are skipped when popped), bounds checked explicitly.
Compiled with numba so it is fast enough to run on every test query and to benchmark.
"""

from __future__ import annotations

import heapq
import math

import numpy as np
from numba import njit

from planner.errors import EndpointError, PlannerArgumentError
from planner.jps import SearchResult

__all__ = ["astar_search"]

_SQRT2 = math.sqrt(2.0)

# The 8 moves (dx, dy); diagonals last.
_MOVES = np.array(
    [[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=np.int64
)


@njit(cache=True)
def _heuristic(x: int, y: int, gx: int, gy: int) -> float:
    dx = abs(x - gx)
    dy = abs(y - gy)
    return (max(dx, dy) - min(dx, dy)) + _SQRT2 * min(dx, dy)


@njit(cache=True)
def _astar(traversable: np.ndarray, sx: int, sy: int, gx: int, gy: int):
    height, width = traversable.shape
    g = np.full((height, width), np.inf)
    closed = np.zeros((height, width), dtype=np.bool_)
    parent = np.full((height, width), -1, dtype=np.int64)  # flat index y * width + x
    # Entries (f, -g, y * width + x): on equal f prefer the deeper node; the flat index makes
    # the order total, so the result is deterministic.
    open_list = [(_heuristic(sx, sy, gx, gy), 0.0, sy * width + sx)]
    g[sy, sx] = 0.0
    expansions = 0
    found = False
    while len(open_list) > 0:
        _, _, flat = heapq.heappop(open_list)
        y, x = divmod(flat, width)
        if closed[y, x]:
            continue  # a stale entry: the node was already expanded with a lower g
        closed[y, x] = True
        if x == gx and y == gy:
            found = True
            break
        expansions += 1
        for m in range(8):
            dx = _MOVES[m, 0]
            dy = _MOVES[m, 1]
            nx = x + dx
            ny = y + dy
            if nx < 0 or ny < 0 or nx >= width or ny >= height or not traversable[ny, nx]:
                continue
            if dx != 0 and dy != 0:
                if not traversable[y, nx] or not traversable[ny, x]:
                    continue  # would cut a corner
                step = _SQRT2
            else:
                step = 1.0
            cost = g[y, x] + step
            if cost < g[ny, nx]:
                g[ny, nx] = cost
                parent[ny, nx] = flat
                heapq.heappush(
                    open_list, (cost + _heuristic(nx, ny, gx, gy), -cost, ny * width + nx)
                )
    if not found:
        return expansions, np.empty((0, 2), np.int64)
    count = 1
    flat = gy * width + gx
    while flat != sy * width + sx:
        flat = parent[flat // width, flat % width]
        count += 1
    cells = np.empty((count, 2), np.int64)
    flat = gy * width + gx
    for i in range(count - 1, -1, -1):
        cells[i, 0] = flat % width
        cells[i, 1] = flat // width
        flat = parent[flat // width, flat % width]
    return expansions, cells


def astar_search(
    traversable: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> SearchResult | None:
    """Shortest path by A*, or None when the goal is unreachable.

    Parameters
    ----------
    traversable : ndarray of bool, shape (height, width)
        ``traversable[y, x]``.
    start, goal : tuple[int, int]
        Cells ``(x, y)``, both traversable.

    Returns
    -------
    SearchResult or None
        `jump_points` holds the start, every cell where the path turns, and the goal.

    Raises
    ------
    EndpointError
        An endpoint outside the map or not traversable.
    """
    mask = np.ascontiguousarray(traversable, dtype=np.bool_)
    if mask.ndim != 2:
        raise PlannerArgumentError(f"traversable must be 2-D, got shape {mask.shape}")
    height, width = mask.shape
    for which, (x, y) in (("start", start), ("goal", goal)):
        if not (0 <= x < width and 0 <= y < height):
            raise EndpointError(which=which, cell=(int(x), int(y)), reason="outside")
        if not mask[y, x]:
            raise EndpointError(which=which, cell=(int(x), int(y)), reason="blocked")
    expansions, cells = _astar(mask, int(start[0]), int(start[1]), int(goal[0]), int(goal[1]))
    if cells.shape[0] == 0:
        return None
    steps = np.diff(cells, axis=0)
    diagonal = int(np.count_nonzero(np.all(steps != 0, axis=1)))
    length = (len(steps) - diagonal) + _SQRT2 * diagonal
    if len(steps):
        turns = np.flatnonzero(np.any(steps[1:] != steps[:-1], axis=1)) + 1
        keep = np.concatenate(([0], turns, [len(cells) - 1]))
    else:
        keep = np.array([0])
    jump_points = cells[keep]
    cells.flags.writeable = False
    jump_points.flags.writeable = False
    return SearchResult(
        cells=cells, jump_points=jump_points, length_cells=float(length), expansions=expansions
    )
