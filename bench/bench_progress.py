"""What planning progress costs: `inflate` in slices that report their fraction, against one call.

On a generated city (`bench.bench_scale.city`, 1 m cells, the scale benchmark's drone, modes
``local`` and ``obstacle``), in one run: `inflate(..., progress=None)` (each long compiled
pass is one call) and `inflate(..., progress=callback)` (the passes run in slices of about
0.25 s, `planner._progress`), interleaved, best of ``--repeat`` each. Also recorded for the
sliced runs: how many fractions were reported and the longest gap between two reports (the
time the display has nothing new), first report and last included.

Every ratio is between numbers measured in this run on this machine.

Usage::

    python bench/bench_progress.py                  # 4000 x 4000 -> bench/results/progress.*
    python bench/bench_progress.py --size 10000     # needs about 6 GB
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench._results import RESULTS, write_results  # noqa: E402
from bench.bench_scale import DRONE, city  # noqa: E402
from bench.bench_search import machine  # noqa: E402
from planner import DroneSpec, OccupancyGrid, inflate  # noqa: E402


def timed(grid, mode: str, sliced: bool) -> tuple[float, int, float]:
    """Seconds, fractions reported, longest gap between reports (s)."""
    stamps: list[float] = []
    progress = (lambda f: stamps.append(time.perf_counter())) if sliced else None
    t0 = time.perf_counter()
    inflate(grid, DroneSpec(**DRONE), mode=mode, progress=progress)
    t1 = time.perf_counter()
    marks = [t0, *stamps, t1]
    return t1 - t0, len(stamps), float(np.max(np.diff(marks)))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=4000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    grid = OccupancyGrid(blocked=city(args.size), resolution_m=1.0)
    rows = []
    for mode in ("local", "obstacle"):
        timed(grid, mode, True)  # compile / warm both paths
        timed(grid, mode, False)
        whole, sliced, reports, gaps = [], [], [], []
        for _ in range(args.repeat):
            whole.append(timed(grid, mode, False)[0])
            seconds, count, gap = timed(grid, mode, True)
            sliced.append(seconds)
            reports.append(count)
            gaps.append(gap)
        best = int(np.argmin(sliced))
        rows.append({
            "mode": mode,
            "one_call_s": min(whole),
            "sliced_s": min(sliced),
            "ratio": min(sliced) / min(whole),
            "reports": reports[best],
            "longest_gap_s": gaps[best],
        })
        print(rows[-1], flush=True)
    data = {"benchmark": "progress", "size": args.size, "repeat": args.repeat,
            "machine": machine(), "rows": rows}
    lines = [
        f"# Planning progress: sliced against one-call inflation ({args.size} x {args.size} city)",
        "",
        f"Best of {args.repeat}, interleaved, same run; load average "
        f"{data['machine'].get('loadavg')}. 'longest gap' is the longest time without a "
        "new fraction (from the call's start to its end).",
        "",
        "| mode | one call (s) | sliced (s) | sliced / one call | fractions reported | "
        "longest gap (s) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['mode']} | {r['one_call_s']:.3f} | {r['sliced_s']:.3f} | "
                     f"{r['ratio']:.3f} | {r['reports']} | {r['longest_gap_s']:.2f} |")
    write_results(args.out, "progress" if args.size == 4000 else f"progress_{args.size}", data,
                  "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
