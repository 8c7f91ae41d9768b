"""Option 2 of the cold-start study (issue #16), measured by ``bench_plan.py``, not shipped:
compile the plan's later kernels (the reduction and the clearance audit) in a second process
while the first compiles the inflation and the search, both into one numba cache.

Run as ``python bench/_parallel_compile.py`` with the plan's ``NUMBA_CACHE_DIR``: it compiles
(and caches) the reduction and audit kernels for the exact argument types the bench_cli plan
passes (read-only arrays included: another type would be another compilation), so the plan
process, reaching them later, loads them from the cache instead of compiling them.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from numba.core import types as t

from planner import _clearance_kernels, _reduction_kernels


def _ro(dtype, ndim):
    return t.Array(dtype, ndim, "C", readonly=True)


B2R, F2R, I2R = _ro(t.boolean, 2), _ro(t.float64, 2), _ro(t.int64, 2)
F2, F1, I1 = t.float64[:, ::1], t.float64[::1], t.int64[::1]
b, i8, f8 = t.boolean, t.int64, t.float64
# (dispatcher, argument types) as numba types them on the bench_cli plan (mode local).
LATER = [
    (_reduction_kernels.check_cells, (I2R, i8, i8)),
    (_reduction_kernels.candidates, (F2, F2)),
    (_reduction_kernels.reduce_points, (B2R, F2R, b, F2R, F2R, f8, f8, F2, F1, I2R, I1, b, f8,
                                        f8, i8, i8, i8, i8, i8)),
    (_clearance_kernels.polyline_clearance, (B2R, F2R, b, F2R)),
    (_clearance_kernels.polyline_clearance, (B2R, F2R, b, F2)),
]


def main() -> int:
    for dispatcher, args in LATER:
        dispatcher.compile(args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
