"""Which kernels are compiled ahead of time at install, and for which argument types (private).

A plan calls these kernels from Python; the install builds them once into the extension
module ``planner._aot_kernels`` (`planner._aot_build`, run by ``setup.py``), so a fresh
install's first plan compiles nothing. `planner._aot` calls the ahead-of-time code when the
arguments have exactly the types below and the JIT kernel otherwise.

Each signature is the one numba's JIT infers for the calls a plan makes (recorded on the
bench_cli plan, modes none / uniform / obstacle / local, and on ``plan_path`` over MovingAI
maps, where routes through sub-cell passages run `planner._subcell`'s). Arrays are typed
writable: the ahead-of-time wrapper does not look at the flag, and the kernels never write
the arrays the JIT types read-only (it would refuse to compile them).

Adding a kernel: its module, its name and its argument types here, and its Python callers
take it through `planner._aot.kernels` (or ``namespace``). Changing a kernel's parameters:
change its line here too; until then the build fails or the plan runs it under the JIT, and
``tests/planner/test_aot.py`` says so.
"""

from __future__ import annotations

from numba import from_dtype
from numba.core import types as t

from planner._heap import HEAP_ENTRY
from planner._jps_kernel import NODE_STATE

b, i8, f8 = t.boolean, t.int64, t.float64
B1, B2 = t.boolean[::1], t.boolean[:, ::1]
U1_1, U8_1 = t.uint8[::1], t.uint64[::1]
I4_1, I4_2 = t.int32[::1], t.int32[:, ::1]
I8_1, I8_2 = t.int64[::1], t.int64[:, ::1]
F8_1, F8_2 = t.float64[::1], t.float64[:, ::1]
STATE_1 = from_dtype(NODE_STATE)[::1]
HEAP_1 = from_dtype(HEAP_ENTRY)[::1]

# {module: {kernel: [argument types, ...]}}; the symbol in the extension is
# ``<module tail>__<kernel>__<n>`` (n: the signature's place in the list).
KERNELS: dict[str, dict[str, list[tuple]]] = {
    "planner.distance": {
        "_edt_columns": [(B2, I4_2, i8, i8)],
        "_edt_rows": [(I4_2, I4_2, I4_2, I4_2, F8_2, f8, i8, i8)],
    },
    "planner._graph": {
        "descending_order": [(I4_1, B1), (I8_1, B1)],
        "merge_tree_open": [(i8, i8, F8_1, B1, I8_1, b, f8, b)],
        "dijkstra_path": [(B1, i8, i8, i8, i8, B1, i8, I4_1)],
        "bottleneck_between": [(i8, i8, I8_1, i8, i8)],
        "merge_tree_init": [(i8, i8)],
        "merge_tree_seed": [(i8, B1, f8, I4_1, I4_1, B1, I4_1, B1, F8_1, i8, i8)],
        "merge_tree_roots": [(B1, I4_1, B1, I4_1, i8, i8)],
        "merge_tree_steps": [(i8, i8, F8_1, I8_1, i8, i8, b, b, I4_1, I4_1, B1, I4_1, B1,
                              F8_1)],
        "merge_tree_finish": [(i8, i8, F8_1, I8_1, I4_1, B1, I4_1, B1, F8_1)],
        "nearest_labels": [(I4_2, I4_2, I4_2, i8)],
        "requirement_field": [(I4_2, F8_1, f8, f8)],
    },
    "planner._jps_kernel": {
        "jps_kernel": [(U1_1, i8, i8, i8, I4_1, STATE_1, HEAP_1, U8_1, I8_2)],
    },
    "planner._reduction_kernels": {
        "check_cells": [(I8_2, i8, i8)],
        "candidates": [(F8_2, F8_2)],
        "reduce_points": [(B2, F8_2, b, F8_2, F8_2, f8, f8, F8_2, F8_1, I8_2, I8_1, b, f8,
                           f8, i8, i8, i8, i8, i8)],
    },
    "planner._clearance_kernels": {
        "centre_clearance_cells": [(B2, b)],
        "segment_clearance": [(B2, F8_2, b, f8, f8, f8, f8)],
        "segment_clears": [(B2, F8_2, b, f8, f8, f8, f8, f8)],
        "points_clearance": [(B2, F8_2, b, F8_2)],
        "polyline_clearance": [(B2, F8_2, b, F8_2)],
    },
}


def symbol(module: str, kernel: str, n: int) -> str:
    """The exported name of `kernel`'s `n`-th signature in ``planner._aot_kernels``."""
    return f"{module.rsplit('.', 1)[-1].lstrip('_')}__{kernel}__{n}"
