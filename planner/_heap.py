"""Indexed binary min-heap for the compiled searches (numba; no Python objects).

The heap holds node ids in ``heap_node[0:size]`` with their keys in ``heap_key[i] = (f, g)``.
``pos[node]`` is the node's slot in the heap, which is what makes decrease-key O(log n)
without duplicate entries. Order: smaller ``f`` first; on equal ``f`` the larger ``g`` (the
node nearer the goal by the heuristic) first, the usual tie-break that lets the search run
straight down a corridor of equal-f nodes instead of fanning out. Equal ``(f, g)`` keys keep
heap order, which depends only on the insertion sequence, so results are deterministic.

The caller owns the arrays and validity of ``pos`` (the searches keep a generation stamp
next to it so nothing has to be cleared between queries).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["heap_decrease", "heap_pop", "heap_push"]


@njit(cache=True, inline="always")
def _before(f_a: float, g_a: float, f_b: float, g_b: float) -> bool:
    return f_a < f_b or (f_a == f_b and g_a > g_b)


@njit(cache=True)
def _sift_up(heap_node: np.ndarray, heap_key: np.ndarray, pos: np.ndarray, i: int) -> None:
    node = heap_node[i]
    f = heap_key[i, 0]
    g = heap_key[i, 1]
    while i > 0:
        parent = (i - 1) >> 1
        if not _before(f, g, heap_key[parent, 0], heap_key[parent, 1]):
            break
        moved = heap_node[parent]
        heap_node[i] = moved
        heap_key[i, 0] = heap_key[parent, 0]
        heap_key[i, 1] = heap_key[parent, 1]
        pos[moved] = i
        i = parent
    heap_node[i] = node
    heap_key[i, 0] = f
    heap_key[i, 1] = g
    pos[node] = i


@njit(cache=True)
def heap_push(
    heap_node: np.ndarray,
    heap_key: np.ndarray,
    pos: np.ndarray,
    size: int,
    node: int,
    f: float,
    g: float,
) -> int:
    """Insert `node` with key ``(f, g)``; returns the new size. Capacity is the caller's."""
    heap_node[size] = node
    heap_key[size, 0] = f
    heap_key[size, 1] = g
    _sift_up(heap_node, heap_key, pos, size)
    return size + 1


@njit(cache=True)
def heap_decrease(
    heap_node: np.ndarray, heap_key: np.ndarray, pos: np.ndarray, node: int, f: float, g: float
) -> None:
    """Lower the key of `node`, which is in the heap, to ``(f, g)``."""
    i = pos[node]
    heap_key[i, 0] = f
    heap_key[i, 1] = g
    _sift_up(heap_node, heap_key, pos, i)


@njit(cache=True)
def heap_pop(heap_node: np.ndarray, heap_key: np.ndarray, pos: np.ndarray, size: int) -> int:
    """Remove the minimum and return it; the heap then holds ``size - 1`` entries.

    ``pos`` of the removed node is left for the caller to mark (closed).
    """
    top = heap_node[0]
    size -= 1
    if size == 0:
        return top
    # Move the last entry to the root and sift it down.
    node = heap_node[size]
    f = heap_key[size, 0]
    g = heap_key[size, 1]
    i = 0
    while True:
        child = 2 * i + 1
        if child >= size:
            break
        right = child + 1
        if right < size and _before(
            heap_key[right, 0], heap_key[right, 1], heap_key[child, 0], heap_key[child, 1]
        ):
            child = right
        if not _before(heap_key[child, 0], heap_key[child, 1], f, g):
            break
        moved = heap_node[child]
        heap_node[i] = moved
        heap_key[i, 0] = heap_key[child, 0]
        heap_key[i, 1] = heap_key[child, 1]
        pos[moved] = i
        i = child
    heap_node[i] = node
    heap_key[i, 0] = f
    heap_key[i, 1] = g
    pos[node] = i
    return top
