"""Scale: a generated 4096 x 4096 city, ``local`` inflation and one corner-to-corner query.

The city (1 m cells, seeded): a street grid with irregular spacing and widths, blocks cut
into buildings by narrow alleys (1-3 m, some too narrow for the drone's body, some only
narrow enough to need the local safety band), a few open plazas, sparse street furniture.
Timed: inflation, engine build (and JPS+ tables), one query between the cells of the largest
connected free region nearest the north-west and the south-east corners. Memory: peak
resident set size of the process (``resource.ru_maxrss``) after each stage, and the peak
traced by ``tracemalloc`` in a separate pass with ``--tracemalloc``.

Targets: inflation + query < 5 s, peak < 2 GB.

Usage::

    python bench/bench_scale.py                  # writes bench/results/scale.{json,md}
    python bench/bench_scale.py --size 1024      # smaller, for a quick look
    python bench/bench_scale.py --profile        # where inflation spends its time
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import pstats
import resource
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bench._results import write_atomic  # noqa: E402
from bench.bench_search import machine  # noqa: E402
from planner import DroneSpec, OccupancyGrid, inflate  # noqa: E402
from planner.jps import JumpPointSearch  # noqa: E402

RESULTS = REPO / "bench" / "results"
DRONE = {"radius_m": 0.6, "safety_margin_m": 1.0}


def city(size: int, seed: int = 2026) -> np.ndarray:
    """``blocked[y, x]`` of a size x size city (vectorised; no per-cell Python)."""
    rng = np.random.default_rng(seed)

    def streets(n: int) -> np.ndarray:
        """A 1-D street mask: streets 6-20 m wide every 60-160 m."""
        mask = np.zeros(n, dtype=bool)
        pos = int(rng.integers(0, 40))
        while pos < n:
            width = int(rng.integers(6, 21))
            mask[pos : pos + width] = True
            pos += width + int(rng.integers(60, 161))
        return mask

    street_x = streets(size)
    street_y = streets(size)
    # Block ids along each axis: a new block after every street run.
    block_x = np.cumsum(np.diff(street_x.astype(np.int8), prepend=0) == -1)
    block_y = np.cumsum(np.diff(street_y.astype(np.int8), prepend=0) == -1)
    nbx = int(block_x.max()) + 1
    nby = int(block_y.max()) + 1

    # Position inside the block along each axis (0 at the block's first cell).
    def offset_in_block(street: np.ndarray, block: np.ndarray) -> np.ndarray:
        idx = np.arange(len(street))
        start = np.zeros(int(block.max()) + 1, dtype=np.int64)
        first = np.flatnonzero(np.diff(block, prepend=-1) != 0)
        start[block[first]] = first
        return idx - start[block]

    off_x = offset_in_block(street_x, block_x)
    off_y = offset_in_block(street_y, block_y)
    # Per block: an alley at some offset across x and one across y, widths 0 (none) to 3 m;
    # a setback from the street of 0-4 m; 8 % of blocks are open plazas.
    alley_x_at = rng.integers(15, 60, size=(nby, nbx))
    alley_y_at = rng.integers(15, 60, size=(nby, nbx))
    alley_x_w = rng.choice([0, 1, 2, 3], p=[0.25, 0.25, 0.25, 0.25], size=(nby, nbx))
    alley_y_w = rng.choice([0, 1, 2, 3], p=[0.25, 0.25, 0.25, 0.25], size=(nby, nbx))
    setback = rng.integers(0, 5, size=(nby, nbx))
    plaza = rng.random((nby, nbx)) < 0.08
    by = block_y[:, None]
    bx = block_x[None, :]
    ox = off_x[None, :]
    oy = off_y[:, None]
    # Cells from the block's end along each axis, for a setback on the far side too.
    lengths_x = np.bincount(block_x[~street_x], minlength=nbx)
    lengths_y = np.bincount(block_y[~street_y], minlength=nby)
    far_x = lengths_x[bx] - 1 - ox
    far_y = lengths_y[by] - 1 - oy
    sb = setback[by, bx]
    inside = (ox >= sb) & (oy >= sb) & (far_x >= sb) & (far_y >= sb)
    ax = alley_x_at[by, bx]
    ay = alley_y_at[by, bx]
    in_alley = ((ox >= ax) & (ox < ax + alley_x_w[by, bx])) | (
        (oy >= ay) & (oy < ay + alley_y_w[by, bx])
    )
    road = street_x[None, :] | street_y[:, None]
    blocked = ~road & inside & ~in_alley & ~plaza[by, bx]
    # Street furniture (poles, kiosks, trees): sparse 1-2 m obstacles on open ground, which
    # give JPS forced neighbours in the middle of wide streets.
    poles = rng.random((size, size)) < 0.0005
    poles |= np.roll(poles, 1, axis=1) & (rng.random((size, size)) < 0.5)
    blocked |= poles & ~blocked
    return blocked


def rss_mb() -> float:
    # ru_maxrss is in kilobytes on Linux.
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main_region(traversable: np.ndarray) -> np.ndarray:
    """The largest region connected under our moves (4-connected components are exactly the
    no-corner-cutting 8-connected ones: a diagonal step needs both orthogonal cells)."""
    from scipy import ndimage

    labels, n = ndimage.label(traversable)
    if n == 0:
        return traversable
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    return labels == int(np.argmax(sizes))


def nearest_free(traversable: np.ndarray, x: int, y: int) -> tuple[int, int]:
    """The traversable cell nearest (Chebyshev rings) to (x, y)."""
    h, w = traversable.shape
    for r in range(max(h, w)):
        y0, y1 = max(0, y - r), min(h, y + r + 1)
        x0, x1 = max(0, x - r), min(w, x + r + 1)
        window = traversable[y0:y1, x0:x1]
        if window.any():
            yy, xx = np.argwhere(window)[0]
            return int(x0 + xx), int(y0 + yy)
    raise ValueError("no traversable cell")


def run(size: int, profile: bool, tables: bool) -> dict:
    out: dict = {"size": size, "drone": DRONE, "mode": "local"}
    # Warm every compiled kernel on a small city so JIT / cache loading is not billed.
    small = OccupancyGrid(blocked=city(256, seed=1))
    warm = inflate(small, DroneSpec(**DRONE), "local")
    JumpPointSearch(warm.traversable, jump_tables=True).search(
        nearest_free(warm.traversable, 0, 0), nearest_free(warm.traversable, 0, 0)
    )
    out["rss_after_warmup_mb"] = rss_mb()

    t0 = time.perf_counter()
    grid = OccupancyGrid(blocked=city(size))
    out["generate_s"] = time.perf_counter() - t0
    out["blocked_fraction"] = float(grid.blocked.mean())
    out["rss_after_map_mb"] = rss_mb()

    drone = DroneSpec(**DRONE)
    if profile:
        prof = cProfile.Profile()
        prof.enable()
    t0 = time.perf_counter()
    inflated = inflate(grid, drone, "local")
    out["inflate_s"] = time.perf_counter() - t0
    if profile:
        prof.disable()
        text = io.StringIO()
        pstats.Stats(prof, stream=text).sort_stats("cumulative").print_stats(25)
        out["inflate_profile"] = text.getvalue()
    out["rss_after_inflate_mb"] = rss_mb()
    traversable = inflated.traversable
    out["traversable_fraction"] = float(traversable.mean())

    region = main_region(traversable)
    start = nearest_free(region, 0, 0)
    goal = nearest_free(region, size - 1, size - 1)
    del region
    out["start"], out["goal"] = start, goal

    t0 = time.perf_counter()
    engine = JumpPointSearch(traversable)
    out["engine_build_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    result = engine.search(start, goal)
    out["query_s"] = time.perf_counter() - t0
    out["rss_after_query_mb"] = rss_mb()
    if result is None:
        out["path"] = None
    else:
        out["path"] = {
            "length_cells": result.length_cells,
            "cells": len(result.cells),
            "jump_points": len(result.jump_points),
            "expansions": result.expansions,
        }
    out["inflate_plus_query_s"] = out["inflate_s"] + out["engine_build_s"] + out["query_s"]
    if tables:
        del engine
        t0 = time.perf_counter()
        plus = JumpPointSearch(traversable, jump_tables=True)
        out["jps_plus_build_s"] = time.perf_counter() - t0
        out["jps_plus_tables_s"] = plus.preprocessing_s
        t0 = time.perf_counter()
        again = plus.search(start, goal)
        out["jps_plus_query_s"] = time.perf_counter() - t0
        out["jps_plus_expansions"] = None if again is None else again.expansions
        if again is not None and result is not None:
            out["jps_plus_same_length"] = abs(again.length_cells - result.length_cells) < 1e-9
        out["rss_after_jps_plus_mb"] = rss_mb()
    out["peak_rss_mb"] = rss_mb()
    return out


def traced_peak(size: int) -> float:
    """Peak traced allocation (MB) over map + inflation + engine + query, in one pass."""
    tracemalloc.start()
    try:
        grid = OccupancyGrid(blocked=city(size))
        inflated = inflate(grid, DroneSpec(**DRONE), "local")
        t = inflated.traversable
        region = main_region(t)
        start = nearest_free(region, 0, 0)
        goal = nearest_free(region, size - 1, size - 1)
        del region
        JumpPointSearch(t).search(start, goal)
        return tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()


def markdown(report: dict) -> str:
    r = report["result"]
    m = report["machine"]
    lines = [
        f"# Scale benchmark ({report['date']})",
        "",
        f"Machine: {m['cpu']} x{m['cpu_count']}, numpy {m['numpy']}, numba {m['numba']}, "
        f"load average {m.get('loadavg')}.",
        f"Map: generated {r['size']} x {r['size']} city, 1 m cells, "
        f"{100 * r['blocked_fraction']:.1f} % blocked; drone {r['drone']}, mode `local` "
        f"({100 * r['traversable_fraction']:.1f} % traversable).",
        "",
        "| stage | seconds | peak RSS after (MB) |",
        "|---|---|---|",
        f"| generate map (not in the target) | {r['generate_s']:.3f}"
        f" | {r['rss_after_map_mb']:.0f} |",
        f"| inflate (local) | {r['inflate_s']:.3f} | {r['rss_after_inflate_mb']:.0f} |",
        f"| JPS engine build | {r['engine_build_s']:.3f} | |",
        f"| query {tuple(r['start'])} -> {tuple(r['goal'])} | {r['query_s']:.3f}"
        f" | {r['rss_after_query_mb']:.0f} |",
        f"| **inflate + build + query** | **{r['inflate_plus_query_s']:.3f}** (target < 5) | |",
    ]
    if "jps_plus_build_s" in r:
        lines += [
            f"| JPS+ engine build (tables {r['jps_plus_tables_s']:.3f} s) "
            f"| {r['jps_plus_build_s']:.3f} | {r['rss_after_jps_plus_mb']:.0f} |",
            f"| JPS+ query | {r['jps_plus_query_s']:.4f} | |",
        ]
    lines += [
        "",
        f"Peak RSS of the process: {r['peak_rss_mb']:.0f} MB (target < 2048; includes "
        f"{r['rss_after_warmup_mb']:.0f} MB of interpreter, libraries and JIT).",
    ]
    if "traced_peak_mb" in report:
        lines.append(
            f"Peak traced by tracemalloc (separate pass): {report['traced_peak_mb']:.0f} MB."
        )
    if r.get("path"):
        p = r["path"]
        lines.append(
            f"Path: {p['length_cells']:.1f} cells long, {p['cells']} cells, "
            f"{p['jump_points']} jump points, {p['expansions']} expansions"
            + (
                f"; JPS+ {r.get('jps_plus_expansions')} expansions."
                if "jps_plus_expansions" in r
                else "."
            )
        )
    else:
        lines.append("Path: none found.")
    if "inflate_profile" in r:
        lines += ["", "Inflation profile (cumulative):", "", "```", r["inflate_profile"], "```"]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=4096)
    parser.add_argument("--profile", action="store_true", help="cProfile the inflation")
    parser.add_argument("--no-tables", dest="tables", action="store_false", help="skip JPS+")
    parser.add_argument("--tracemalloc", action="store_true", help="extra traced pass")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    report = {
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": machine(),
        "result": run(args.size, args.profile, args.tables),
    }
    if args.tracemalloc:
        report["traced_peak_mb"] = traced_peak(args.size)
    name = "scale" if args.size == 4096 else f"scale-{args.size}"
    write_atomic(args.out / f"{name}.json", json.dumps(report, indent=2) + "\n")
    write_atomic(args.out / f"{name}.md", markdown(report))
    sys.stdout.write(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
