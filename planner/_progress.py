"""Long compiled passes in slices, so the caller hears how far they got (private).

A compiled kernel holds the interpreter for its whole call: on a 10000 x 10000 map the
inflation's passes run for seconds each, and a progress display could only say "still
inflating". The long passes are written so that their state lives in arrays and any range of
their outer loop can run on its own (`planner.distance._edt_rows`, the merge tree's
`planner._graph.merge_tree_steps`). `run_sliced` runs such a range in slices sized to take
about `TARGET_S` each and reports the completed fraction after every slice.

Without a `progress` callback a pass runs as one call, exactly as before.
"""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["Progress", "run_sliced", "span"]

Progress = Callable[[float], None]

# Seconds a slice aims at: short enough for a live display (updated every ~0.25 s), long
# enough that the per-slice cost (one kernel dispatch, a few microseconds) is noise.
TARGET_S = 0.25
# The first slice: small, so a slow machine reports soon; later slices are sized from the
# measured rate.
_FIRST = 1 << 16


def run_sliced(
    total: int,
    step: Callable[[int, int], object],
    progress: Progress | None,
    *,
    unit: int = 1,
) -> None:
    """Run ``step(lo, hi)`` over ``[0, total)``: one call without `progress`, else slices
    of about `TARGET_S` each, calling ``progress(done / total)`` after each.

    `unit` is the work of one index (a row's cells), so the first slice is about `_FIRST`
    units of work whatever the row length.
    """
    if progress is None or total <= 0:
        if total > 0:
            step(0, total)
        return
    size = max(1, _FIRST // max(unit, 1))
    done = 0
    while done < total:
        hi = min(total, done + size)
        t0 = time.perf_counter()
        step(done, hi)
        elapsed = time.perf_counter() - t0
        rate = (hi - done) / max(elapsed, 1e-4)
        done = hi
        progress(done / total)
        # Grow at most 8x a slice (a first slice can be unrepresentatively fast), never
        # below one index.
        size = max(1, min(int(rate * TARGET_S), 8 * size))


def span(progress: Progress | None, lo: float, hi: float) -> Progress | None:
    """`progress` for a part of the work that is ``[lo, hi]`` of the whole."""
    if progress is None:
        return None
    width = hi - lo
    return lambda f: progress(lo + width * f)
