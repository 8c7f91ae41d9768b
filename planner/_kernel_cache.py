"""Is numba's on-disk cache warm? `kernels_cached` answers before any kernel runs.

The compiled kernels are ``@njit(cache=True)``: the first process after an install (or after
a source change) compiles them, which takes tens of seconds; later processes load machine
code from the cache in well under a second. A caller that wants to say so before it starts
(the command line prints one line on stderr) asks `kernels_cached`.

The answer comes from numba's own cache index of each kernel a plan uses (the same files
and the same checks numba applies when it looks for cached code: source file stamp, CPU and
compiler flags, bytecode hash), so it does not compile or load anything. A kernel the install
compiled ahead of time (`planner._aot`: the extension is built and usable here) needs no cache.
"""

from __future__ import annotations

import importlib
from collections.abc import Iterable
from typing import Any

from planner import _aot

__all__ = ["kernels_cached", "plan_kernels"]

# The entry points of a planning call (inflation, search, reduction, audit) by module; each
# compiles (and caches) the helpers it calls with it. Looked up by name, so the list says
# what a plan runs without importing those modules here.
_PLAN_KERNELS = {
    "planner.distance": ("_edt_columns", "_edt_rows"),
    "planner._graph": ("descending_order", "merge_tree_init", "merge_tree_seed",
                       "merge_tree_roots", "merge_tree_steps", "merge_tree_finish"),
    "planner._jps_kernel": ("jps_kernel",),
    "planner._reduction_kernels": ("reduce_points", "check_cells", "candidates"),
    "planner._clearance_kernels": ("polyline_clearance",),
}


def plan_kernels() -> list[Any]:
    """The numba dispatchers whose cached code a planning call needs (see `_PLAN_KERNELS`)."""
    found: list[Any] = []
    for module_name, names in _PLAN_KERNELS.items():
        module = importlib.import_module(module_name)
        found.extend(getattr(module, name) for name in names)
    return found


def _cached(dispatcher) -> bool:
    """True when `dispatcher`'s cache index holds an entry this process could load."""
    cache: Any = getattr(dispatcher, "_cache", None)
    cache_file = getattr(cache, "_cache_file", None)
    if cache is None or cache_file is None:  # caching off (NUMBA_DISABLE_JIT, not cache=True)
        return False
    try:
        index = cache_file._load_index()  # {} when missing, of another version or stale
        codegen = dispatcher.targetctx.codegen()
        return any(cache._index_key(key[0], codegen) == key for key in index)
    except (OSError, EOFError, AttributeError, TypeError, ValueError, IndexError):
        # Unreadable index or a numba whose internals moved: say "not known to be cached".
        return False


def kernels_cached(dispatchers: Iterable | None = None) -> bool:
    """Whether the compiled kernels of a planning call are already in numba's disk cache.

    Parameters
    ----------
    dispatchers : iterable of numba dispatchers, optional
        Which kernels to check; default: those `plan_path` and `inflate` run.

    Returns
    -------
    bool
        False when the next plan compiles first (tens of seconds once): a fresh install
        whose ahead-of-time kernels were not built, or after the planner's source changed.
        True when every kernel is compiled ahead of time or has a loadable cache entry.
        Reads the index files only; nothing is compiled or loaded.

    Examples
    --------
    >>> import planner
    >>> isinstance(planner.kernels_cached(), bool)
    True
    """
    chosen = plan_kernels() if dispatchers is None else list(dispatchers)
    return all(_aot.uses_aot(d) or _cached(d) for d in chosen)
