"""Jump Point Search on an 8-connected grid: octile costs, no corner cutting, optimal.

`JumpPointSearch` is built once per traversability mask and answers many queries. Its
search state (g, parents, heap) is allocated once and reused; it is a sparse set, so
nothing is cleared between queries and a query only pages in memory for the nodes it
reaches. The compiled kernel and its direction tables live in `planner._jps_kernel`.

Cells are ``(x, y)`` = (column, row); the mask is indexed ``[y, x]``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from planner import _aot
from planner._jps_kernel import (
    HEAP_ENTRY,
    NODE_STATE,
    build_jump_tables,
    jps_kernel,
    jps_tables_kernel,
    pack_planes,
)
from planner.errors import EndpointError, MapTooLargeError, PlannerArgumentError

jps_kernel = _aot.kernels(jps_kernel)  # compiled at install when built (`planner._aot`)

__all__ = ["JumpPointSearch", "SearchResult", "jps_search"]

# Node ids and heap slots are int32 in the state arrays.
_MAX_NODES = 2**31 - 1


@dataclass(frozen=True, kw_only=True)
class SearchResult:
    """An optimal grid path.

    Attributes
    ----------
    cells : ndarray of int64, shape (N, 2)
        Every cell ``(x, y)`` from start to goal inclusive; consecutive cells are
        8-neighbours and no diagonal step cuts a corner. Read-only.
    jump_points : ndarray of int64, shape (M, 2)
        The route's jump points in order, start and goal included: the nodes the search
        chained together, plus the corner of each diagonal-then-straight link that
        intermediate pruning creates. Consecutive jump points are joined by one straight or
        diagonal ray of `cells`. (For A*: the turning points of `cells`.) Read-only.
    length_cells : float
        Octile length of `cells` (straight step 1, diagonal step sqrt 2).
    expansions : int
        Nodes taken off the open list and expanded.
    """

    cells: np.ndarray
    jump_points: np.ndarray
    length_cells: float
    expansions: int


def _result(expansions: int, length: float, jump_points: np.ndarray, cells: np.ndarray):
    cells.setflags(write=False)
    jump_points.setflags(write=False)
    return SearchResult(
        cells=cells, jump_points=jump_points, length_cells=length, expansions=expansions
    )


class JumpPointSearch:
    """Reusable JPS engine for one traversability mask.

    Parameters
    ----------
    traversable : ndarray of bool, shape (height, width)
        ``traversable[y, x]`` is True where the drone's centre may be. Copied (padded), so
        later changes to the array do not affect this engine.
    jump_tables : bool
        Precompute every jump (JPS+: 8 int32 per cell, O(cells) once, see
        `preprocessing_s`) so that each jump in a query costs O(1) instead of a scan. Worth
        it when one mask answers many queries; paths and expansions are identical.

    Notes
    -----
    Not thread-safe: one engine runs one query at a time (its state arrays are shared).
    Build one engine per thread. Search state is 4 bytes per cell (index) plus 48 bytes per
    node the search reaches (record and heap slot), reserved for the whole map but paged in
    by the OS only as used. Jump tables add 32 bytes per cell, all touched.

    Examples
    --------
    >>> import numpy as np
    >>> free = np.ones((3, 4), dtype=bool)
    >>> free[1, 1:3] = False
    >>> r = JumpPointSearch(free).search((0, 1), (3, 1))
    >>> r.cells.tolist(), r.length_cells  # no corner cutting: round the wall square
    ([[0, 1], [0, 2], [1, 2], [2, 2], [3, 2], [3, 1]], 5.0)
    """

    def __init__(self, traversable: np.ndarray, *, jump_tables: bool = False) -> None:
        mask = np.asarray(traversable)
        if mask.ndim != 2 or mask.shape[0] < 1 or mask.shape[1] < 1:
            raise PlannerArgumentError(
                f"traversable must be a non-empty 2-D array, got {mask.shape}"
            )
        if mask.dtype != np.bool_:
            raise PlannerArgumentError(f"traversable must be a bool array, got dtype {mask.dtype}")
        height, width = mask.shape
        stride = width + 2
        nodes = (height + 2) * stride
        if nodes > _MAX_NODES:
            raise MapTooLargeError(path=None, cells=height * width, limit=_MAX_NODES)
        free = np.zeros((height + 2, stride), dtype=np.uint8)
        free[1:-1, 1:-1] = mask
        self._free = free.ravel()
        self._free.flags.writeable = False
        self._width = width
        self._height = height
        self._stride = stride
        # Lazily-touched state (np.zeros/np.empty of this size map fresh zero pages).
        # Never initialised: the sparse set (see NODE_STATE) validates every index entry, and
        # untouched pages of these large arrays are never paged in.
        self._index = np.empty(nodes, dtype=np.int32)
        self._state = np.empty(nodes, dtype=NODE_STATE)
        self._heap = np.empty(nodes, dtype=HEAP_ENTRY)
        self._preprocessing_s = 0.0
        if jump_tables:
            t0 = time.perf_counter()
            self._tables = np.zeros((nodes, 8), dtype=np.int32)
            build_jump_tables(self._free, height, width, stride, self._tables)
            self._preprocessing_s = time.perf_counter() - t0
        else:
            self._tables = np.zeros((1, 8), dtype=np.int32)
        self._use_tables = bool(jump_tables)
        if jump_tables:
            self._lines = np.zeros(1, dtype=np.uint64)
            self._layout = np.zeros((4, 2), dtype=np.int64)
        else:
            # Bit-packed rows and columns, plain and mirrored, for the word-at-a-time
            # straight scans (about half a byte per cell; see _jps_kernel).
            self._lines, self._layout = pack_planes(free)

    @property
    def preprocessing_s(self) -> float:
        """Seconds spent building the jump tables (0 without them)."""
        return self._preprocessing_s

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` of the mask."""
        return (self._height, self._width)

    def search(self, start: tuple[int, int], goal: tuple[int, int]) -> SearchResult | None:
        """Shortest path from `start` to `goal`, or None when the goal is unreachable.

        Parameters
        ----------
        start, goal : tuple[int, int]
            Cells ``(x, y)`` on traversable cells (the caller validates; an endpoint off
            the map or blocked raises rather than corrupting memory).

        Returns
        -------
        SearchResult or None
            ``start == goal`` gives a one-cell path of length 0.

        Raises
        ------
        EndpointError
            An endpoint outside the map or not traversable.
        """
        sx, sy = start
        gx, gy = goal
        w = self._width
        h = self._height
        s = (sy + 1) * self._stride + sx + 1
        t = (gy + 1) * self._stride + gx + 1
        free = self._free
        # One combined cheap test; the detailed one runs only on failure.
        if not (0 <= sx < w and 0 <= sy < h and 0 <= gx < w and 0 <= gy < h) or not (
            free[s] and free[t]
        ):
            self._reject(start, goal)
        if self._use_tables:
            expansions, length, jump_points, cells = jps_tables_kernel(
                free, self._stride, s, t, self._index, self._state, self._heap, self._tables
            )
        else:
            expansions, length, jump_points, cells = jps_kernel(
                free, self._stride, s, t, self._index, self._state, self._heap, self._lines,
                self._layout,
            )
        if length < 0:
            return None
        return _result(expansions, length, jump_points, cells)

    def _reject(self, start: tuple[int, int], goal: tuple[int, int]) -> None:
        for which, (x, y) in (("start", start), ("goal", goal)):
            cell = (int(x), int(y))
            if not (0 <= x < self._width and 0 <= y < self._height):
                raise EndpointError(which=which, cell=cell, reason="outside")
            if not self._free[(y + 1) * self._stride + x + 1]:
                raise EndpointError(which=which, cell=cell, reason="blocked")


def jps_search(
    traversable: np.ndarray, start: tuple[int, int], goal: tuple[int, int]
) -> SearchResult | None:
    """One-off JPS query; see `JumpPointSearch.search`. Build the engine yourself for many."""
    return JumpPointSearch(traversable).search(start, goal)
