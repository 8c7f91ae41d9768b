"""Indexed binary min-heap for the compiled searches (numba; no Python objects).

The heap is a record array ``heap[0:size]`` of ``HEAP_ENTRY`` (key ``f``, tie-break ``g``,
``node``). ``state[node].pos`` is the node's slot in the heap, which is what makes
decrease-key O(log n) without duplicate entries; `state` is any record array with an int32
``pos`` field (the searches keep g, parent and a generation stamp in the same record, so one
cache line holds all of a node's search state). Order: smaller ``f`` first; on equal ``f``
the larger ``g`` (the node nearer the goal by the heuristic) first, the usual tie-break that
lets the search run straight down a corridor of equal-f nodes instead of fanning out. Equal
``(f, g)`` keys keep heap order, which depends only on the insertion sequence, so results
are deterministic.

The caller owns the arrays and the validity of ``pos``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["HEAP_ENTRY", "heap_decrease", "heap_pop", "heap_push"]

HEAP_ENTRY = np.dtype([("f", np.float64), ("g", np.float64), ("node", np.int64)], align=True)


@njit(cache=True, inline="always")
def _before(f_a: float, g_a: float, f_b: float, g_b: float) -> bool:
    return f_a < f_b or (f_a == f_b and g_a > g_b)


@njit(cache=True)
def _sift_up(heap: np.ndarray, state: np.ndarray, i: int, node: int, f: float, g: float) -> None:
    while i > 0:
        parent = (i - 1) >> 1
        if not _before(f, g, heap[parent].f, heap[parent].g):
            break
        moved = heap[parent].node
        heap[i].f = heap[parent].f
        heap[i].g = heap[parent].g
        heap[i].node = moved
        state[moved].pos = i
        i = parent
    heap[i].f = f
    heap[i].g = g
    heap[i].node = node
    state[node].pos = i


@njit(cache=True)
def heap_push(heap: np.ndarray, state: np.ndarray, size: int, node: int, f: float, g: float) -> int:
    """Insert `node` with key ``(f, g)``; returns the new size. Capacity is the caller's."""
    _sift_up(heap, state, size, node, f, g)
    return size + 1


@njit(cache=True)
def heap_decrease(heap: np.ndarray, state: np.ndarray, node: int, f: float, g: float) -> None:
    """Lower the key of `node`, which is in the heap, to ``(f, g)``."""
    # Slot and node as int64, the types heap_push passes: the int32 node a search's index
    # array holds would compile a second _sift_up.
    _sift_up(heap, state, np.int64(state[node].pos), np.int64(node), f, g)


@njit(cache=True)
def heap_pop(heap: np.ndarray, state: np.ndarray, size: int) -> int:
    """Remove the minimum and return it; the heap then holds ``size - 1`` entries.

    ``pos`` of the removed node is left for the caller to mark (closed).
    """
    top = heap[0].node
    size -= 1
    if size == 0:
        return top
    # Move the last entry to the root and sift it down.
    node = heap[size].node
    f = heap[size].f
    g = heap[size].g
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        right = child + 1
        if right < size and _before(heap[right].f, heap[right].g, heap[child].f, heap[child].g):
            child = right
        if not _before(heap[child].f, heap[child].g, f, g):
            break
        moved = heap[child].node
        heap[i].f = heap[child].f
        heap[i].g = heap[child].g
        heap[i].node = moved
        state[moved].pos = i
        i = child
    heap[i].f = f
    heap[i].g = g
    heap[i].node = node
    state[node].pos = i
    return top
