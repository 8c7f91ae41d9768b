"""Wall time of a whole ``missionctl plan`` process on a 512 x 512 map (target < 1.5 s).

Runs the console command as a fresh process (what a user waits for: interpreter start,
imports, numba cache load, map load, inflation, JPS, mission build, three files and the
figure), once to warm the numba cache and then ``--repeat`` times, and reports the run after
the warm-up (and the median). With ``--importtime`` (or when the target is missed) it also
records ``python -X importtime`` and lists the slowest imports.

Two more measurements say where the time goes:

- ``with_figure_bytecode``: the same command with Python allowed to cache bytecode (in a
  temporary ``PYTHONPYCACHEPREFIX``, nothing written into the repo). A pip-installed user has
  that; this sandbox sets ``PYTHONDONTWRITEBYTECODE=1``, so without it every module of ours
  is compiled from source on every run.
- ``warm_in_process_s``: the stage timings of a second plan in the same process. The first
  plan's ``inflate`` and ``plan`` include numba's once-per-process start (loading its typing
  registries on the first cached kernel), and ``figure`` includes importing matplotlib.

Usage::

    python bench/bench_cli.py                # Berlin_0_512, figure on and off
    python bench/bench_cli.py --map tests/data/movingai/random512-10-0.map --repeat 5
    git archive REV | tar -x -C /tmp/before && python bench/bench_cli.py --baseline /tmp/before

Writes ``bench/results/bench_cli.md`` and ``bench/results/bench_cli.json``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_MAP = REPO / "tests" / "data" / "movingai" / "Berlin_0_512.map"
TARGET_S = 1.5


def longest_query(map_path: Path) -> tuple[tuple[int, int], tuple[int, int]]:
    """Start and goal of the longest query in the map's ``.scen`` file (its last line)."""
    scen = map_path.with_name(map_path.name + ".scen")
    lines = [line.split() for line in scen.read_text().splitlines()[1:] if line.strip()]
    best = max(lines, key=lambda f: float(f[8]))
    return (int(best[4]), int(best[5])), (int(best[6]), int(best[7]))


def command(map_path: Path, out: Path, *, figure: bool) -> list[str]:
    start, goal = longest_query(map_path)
    argv = [
        sys.executable, "-m", "missionctl", "plan", "--map", str(map_path),
        "--start", f"{start[0]},{start[1]}", "--goal", f"{goal[0]},{goal[1]}",
        "--drone-radius", "1.0", "--safety-margin", "1.5", "--inflation", "local",
        "--origin", "52.52,13.405", "--out", str(out), "--json",
        # The longest query ends in a cell 2.5 m from the map edge: under PX4's measured
        # tracking envelope its last leg is refused (exit 3). What is timed here is planning.
        "--flight-envelope", "none",
    ]
    if not figure:
        argv.append("--no-figure")
    return argv


def timed_run(argv: list[str], env: dict | None = None, cwd: Path = REPO
              ) -> tuple[float, float, dict]:
    """(wall s, CPU s of the child, its JSON). CPU time is reported too because on a shared
    machine the wall time mostly measures the other processes."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    done = subprocess.run(argv, capture_output=True, text=True, cwd=cwd, env=env, check=False)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    if done.returncode != 0:
        raise SystemExit(f"missionctl failed ({done.returncode}): {done.stderr.strip()}")
    return wall, cpu, json.loads(done.stdout)


_WARM = """
import json, sys
from missionctl import pipeline
start, goal = (tuple(json.loads(a)) for a in sys.argv[2:4])
scenario = pipeline.scenario_from_options(  # the options of command()
    map_path=sys.argv[1], start=start, goals=[goal], radius_m=1.0, safety_margin_m=1.5,
    mode="local", origin=(52.52, 13.405))
runs = [pipeline.plan_scenario(scenario, sys.argv[4], figure=True).timings_s for _ in range(2)]
print(json.dumps(runs))
"""


def warm_in_process(map_path: Path, out: Path) -> dict:
    """Stage timings of the first and of a second plan in one process (ms)."""
    start, goal = longest_query(map_path)
    done = subprocess.run(
        [sys.executable, "-c", _WARM, str(map_path), json.dumps(start), json.dumps(goal),
         str(out)],
        capture_output=True, text=True, cwd=REPO, env={**os.environ, "MPLBACKEND": "Agg"},
        check=True,
    )
    first, second = json.loads(done.stdout)
    return {"first": {k: round(v, 4) for k, v in first.items()},
            "second": {k: round(v, 4) for k, v in second.items()}}


def bytecode_env(cache_dir: Path) -> dict:
    """The environment of a normal install: bytecode cached (outside the repo)."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["PYTHONPYCACHEPREFIX"] = str(cache_dir)
    return env


def import_breakdown(argv: list[str], top: int = 12) -> list[tuple[str, float]]:
    """Import self time summed per distribution (``scipy.special``, ``numba``, ...), slowest
    first: which dependency the start-up time goes to, whoever imports it."""
    done = subprocess.run([argv[0], "-X", "importtime", *argv[1:]], capture_output=True,
                          text=True, cwd=REPO, check=False)
    totals: dict[str, float] = {}
    for line in done.stderr.splitlines():
        if not line.startswith("import time:"):
            continue
        parts = line[len("import time:"):].split("|")
        if len(parts) != 3 or not parts[0].strip().isdigit():
            continue  # the header line
        name = parts[2].strip()
        # scipy's cost is in its subpackages (special via ndimage, spatial, linalg): keep two
        # levels for it, one for everything else.
        key = ".".join(name.split(".")[:2]) if name.startswith("scipy.") else name.split(".")[0]
        totals[key] = totals.get(key, 0.0) + int(parts[0]) / 1e6
    return sorted(totals.items(), key=lambda r: -r[1])[:top]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--map", type=Path, default=DEFAULT_MAP)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--importtime", action="store_true")
    parser.add_argument(
        "--baseline", type=Path, metavar="DIR",
        help="another checkout (e.g. `git archive REV | tar -x -C DIR`) run interleaved with "
        "this one, so a before/after comparison sees the same machine load",
    )
    parser.add_argument("--baseline-label", metavar="TEXT",
                        help="what the baseline is (a commit), for the report")
    parser.add_argument("--out", type=Path, default=REPO / "bench" / "results")
    args = parser.parse_args()

    results = {}
    breakdown = None
    with tempfile.TemporaryDirectory() as tmp:
        configs = (
            ("with_figure", True, None),
            ("no_figure", False, None),
            ("with_figure_bytecode", True, bytecode_env(Path(tmp) / "pycache")),
        )
        runs = {key: {"argv": command(args.map, Path(tmp) / key, figure=figure), "env": env,
                      "cwd": REPO, "walls": [], "cpus": [], "data": None}
                for key, figure, env in configs}
        if args.baseline is not None:
            # `python -m missionctl` imports the packages of its working directory first.
            for figure in (True, False):
                key = f"baseline_{'with' if figure else 'no'}_figure"
                runs[key] = {"argv": command(args.map, Path(tmp) / key, figure=figure),
                             "env": None, "cwd": args.baseline.resolve(), "walls": [],
                             "cpus": [], "data": None}
        for run in runs.values():
            # Warm-up: fills the numba (and bytecode) cache.
            timed_run(run["argv"], run["env"], run["cwd"])
        # Interleaved (A B C A B C ...): on a shared machine the load drifts over a minute, and
        # back-to-back blocks would charge that drift to whichever configuration ran then.
        for _ in range(max(1, args.repeat)):
            for run in runs.values():
                wall, cpu, run["data"] = timed_run(run["argv"], run["env"], run["cwd"])
                run["walls"].append(wall)
                run["cpus"].append(cpu)
        for key, run in runs.items():
            walls, cpus, data = run["walls"], run["cpus"], run["data"]
            results[key] = {
                "second_run_s": round(walls[0], 3),
                "min_s": round(min(walls), 3),
                "median_s": round(statistics.median(walls), 3),
                "runs_s": [round(w, 3) for w in walls],
                "second_run_cpu_s": round(cpus[0], 3),
                "min_cpu_s": round(min(cpus), 3),
                "load_average": [round(v, 2) for v in os.getloadavg()],
                "in_process_timings_s": data["timings_s"],
                "cells": data["cells"],
                "waypoints": data["waypoint_count"],
            }
        warm = warm_in_process(args.map, Path(tmp) / "warm")
        if args.importtime or results["with_figure"]["second_run_s"] > TARGET_S:
            breakdown = {
                "with_figure": import_breakdown(command(args.map, Path(tmp) / "imp", figure=True)),
                "no_figure": import_breakdown(command(args.map, Path(tmp) / "imp", figure=False)),
            }

    meta = {
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cpus",
        "python": platform.python_version(),
        "map": str(args.map.relative_to(REPO)) if args.map.is_relative_to(REPO) else str(args.map),
        "target_s": TARGET_S,
        "baseline": (args.baseline_label or str(args.baseline)) if args.baseline else None,
        "environment": {k: os.environ.get(k) for k in
                        ("PYTHONDONTWRITEBYTECODE", "OPENBLAS_NUM_THREADS", "NUMBA_CACHE_DIR")},
    }
    report = {"meta": meta, "results": results, "warm_in_process_s": warm,
              "slowest_imports_s": breakdown}
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_cli.json").write_text(json.dumps(report, indent=2) + "\n")
    lines = [
        "# `missionctl plan` process wall time",
        "",
        f"{meta['date']}, {meta['machine']}, Python {meta['python']}, map `{meta['map']}` "
        f"(longest .scen query, r = 1 m, margin 1.5 m, mode local). Target < {TARGET_S} s.",
        "",
        "| run | 2nd run (warm cache) wall s | min wall s | median wall s | min CPU s | "
        "load avg | in-process load / inflate / plan / build / write / figure ms |",
        "|---|---|---|---|---|---|---|",
    ]
    if meta["baseline"]:
        lines[3:3] = ["", f"`baseline_*` rows: {meta['baseline']}, run interleaved with "
                      "this checkout's rows (same load)."]
    for key, r in results.items():
        t = r["in_process_timings_s"]
        stages = " / ".join(f"{t.get(s, 0) * 1000:.0f}" for s in
                            ("load", "inflate", "plan", "build", "write", "figure"))
        lines.append(
            f"| {key} | {r['second_run_s']} | {r['min_s']} | {r['median_s']} | "
            f"{r['min_cpu_s']} | {r['load_average'][0]} | {stages} |"
        )
    fig = results["with_figure"]
    verdict = "met" if fig["median_s"] < TARGET_S else (
        "met by the fastest run only" if fig["min_s"] < TARGET_S else "missed")
    lines += ["", f"Target {TARGET_S} s with the figure: {verdict} (min {fig['min_s']} s, median "
              f"{fig['median_s']} s, load average {fig['load_average'][0]}; wall times on this "
              "shared 2-core VM vary by 30 % from minute to minute, compare rows of one run)."]
    stages = ("load", "inflate", "plan", "build", "write", "figure")
    lines += [
        "",
        "In one process, first plan vs a second one (ms): the difference is once-per-process "
        "start-up (numba's registries on the first cached kernel; matplotlib's import in "
        "`figure`).",
        "",
        "| plan | " + " | ".join(stages) + " |",
        "|---|" + "---|" * len(stages),
    ]
    for which in ("first", "second"):
        t = warm[which]
        lines.append(f"| {which} | " + " | ".join(f"{t.get(s, 0) * 1000:.0f}" for s in stages)
                     + " |")
    if breakdown:
        for key, rows in breakdown.items():
            lines += ["", f"Import self time per package (`python -X importtime`, one run "
                      f"{key.replace('_', ' ')}; inflated by the tracing):", ""]
            lines += [f"- `{name}`: {seconds:.3f} s" for name, seconds in rows]
    (args.out / "bench_cli.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
