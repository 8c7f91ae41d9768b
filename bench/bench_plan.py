"""The whole planning call: `plan_path` against bare searches, and the first plan after install.

For every MovingAI map in ``tests/data/movingai``, in one run, over the 30 queries at
``numpy.linspace(0, n - 1, 30).round()`` of the map's ``.scen`` (best of ``--repeat`` runs
per query, median over queries):

- ``plan_path`` (endpoint checks, JPS, safe waypoint reduction, continuous clearance audit)
  on the bare map (mode ``none``: a point robot, so the ``.scen`` optima apply), against
  pyastar2d's C++ A* core (which solves an easier problem: diagonal step 1, corner cutting);
- ``JumpPointSearch.search`` alone against ``plan_path``;
- both against Warthog's C++ online JPS when a binary is named by ``--warthog`` or
  ``$WARTHOG_JPS`` (see ``bench/_warthog.py``), "not measured" otherwise;
- where ``plan_path``'s time goes: search, reduction, audit and the rest (timers wrapped
  around the stages inside ``planner.planning`` in a separate pass);
- the fixed cost of a call: ``plan_path`` between two neighbouring cells of the smallest map.

Then ``missionctl plan`` as a fresh process (the bench_cli command: Berlin_0_512, longest
query, mode local, with the figure): first with an empty numba cache (``NUMBA_CACHE_DIR`` a
new temporary directory: a fresh install) and then warm from that cache.

Every ratio in the output is between numbers measured in this run on this machine.

Usage::

    python bench/bench_plan.py                        # -> bench/results/plan.{json,md}
    WARTHOG_JPS=/path/to/warthog-jps python bench/bench_plan.py
    python bench/bench_plan.py --quick --out /tmp/b   # 1 map, 3 queries, no cold start
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
MOVINGAI = REPO / "tests" / "data" / "movingai"
sys.path.insert(0, str(REPO))

from bench import _warthog  # noqa: E402
from bench._results import RESULTS, write_results  # noqa: E402
from bench.bench_cli import command as cli_command  # noqa: E402
from bench.bench_search import machine, octile_length, pick_queries  # noqa: E402
from planner import _aot, planning  # noqa: E402
from planner.jps import JumpPointSearch  # noqa: E402
from planner.movingai import read_movingai_map, read_scenarios  # noqa: E402
from planner.planning import plan_path  # noqa: E402

NOT_MEASURED = _warthog.NOT_MEASURED
# The stages of plan_path timed in the breakdown pass: name in planner.planning -> label.
# Timed exclusively (a stage called inside another is billed to itself only), so the shares
# add up. "search" is the JPS engine call; "centring" (sub-cell centre lines, where the
# planner has them) calls the clearance function too, which is billed to "audit".
STAGES = {
    "reduce_path": "reduction",
    "reduce_points": "reduction",
    "polyline_clearance_m": "audit",
    "_route_clearance_m": "audit",  # the final audit of the planner's own points
    "_centre": "centring",
}


def best_ms(fn, repeat: int) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        best = min(best, time.perf_counter_ns() - t0)
    return best / 1e6


def pyastar2d_query(traversable: np.ndarray):
    """pyastar2d's C++ core on our map (as bench_search times it), or None if not installed."""
    try:
        import pyastar2d.astar as core
    except ImportError:
        return None
    flat = np.ascontiguousarray(np.where(traversable, 1.0, np.inf).astype(np.float32).ravel())
    h, w = traversable.shape

    def query(start, goal):
        return core.astar(flat, h, w, start[1] * w + start[0], goal[1] * w + goal[0], True, 0)

    return query


@contextlib.contextmanager
def stage_timers(totals: dict):
    """Wrap the stages of ``planner.planning`` (and ``JumpPointSearch.search``) with timers
    adding exclusive time to ``totals[label]`` (ns). Stages the module no longer has are
    left out (reported as not measured)."""
    stack: list[list[int]] = []  # [start ns, time spent in nested stages]

    def wrap(fn, label):
        def timed(*a, **k):
            stack.append([time.perf_counter_ns(), 0])
            try:
                return fn(*a, **k)
            finally:
                t0, nested = stack.pop()
                spent = time.perf_counter_ns() - t0
                totals[label] = totals.get(label, 0) + spent - nested
                if stack:
                    stack[-1][1] += spent

        return timed

    saved = {}
    for attr, label in STAGES.items():
        fn = getattr(planning, attr, None)
        if fn is not None:
            saved[attr] = fn
            setattr(planning, attr, wrap(fn, label))
    search = JumpPointSearch.search
    JumpPointSearch.search = wrap(search, "search")  # type: ignore[method-assign]
    try:
        yield
    finally:
        JumpPointSearch.search = search  # type: ignore[method-assign]
        for attr, fn in saved.items():
            setattr(planning, attr, fn)


def breakdown(grid, queries, repeat: int) -> dict:
    """Median share of plan_path time per stage (each query's best-of-`repeat` run)."""
    shares: dict[str, list[float]] = {}
    for s in queries:
        best = None
        for _ in range(repeat):
            totals: dict[str, int] = {}
            with stage_timers(totals):
                t0 = time.perf_counter_ns()
                plan_path(grid, s.start, s.goal)
                total = time.perf_counter_ns() - t0
            if best is None or total < best[0]:
                best = (total, totals)
        total, totals = best
        for label in dict.fromkeys(("search", *STAGES.values())):
            if label in totals:
                shares.setdefault(label, []).append(totals[label] / total)
        shares.setdefault("rest", []).append(1.0 - sum(totals.values()) / total)
    return {label: float(np.median(v)) for label, v in shares.items()}


def run_map(name: str, args, binary) -> dict:
    grid = read_movingai_map(MOVINGAI / f"{name}.map")
    scenarios = read_scenarios(MOVINGAI / f"{name}.map.scen")
    traversable = ~grid.blocked
    picks, _ = pick_queries(len(scenarios), 0)
    if args.quick:
        picks = picks[:: max(1, len(picks) // 3)][:3]
    queries = [scenarios[int(i)] for i in picks]
    engine = JumpPointSearch(traversable)
    astar = pyastar2d_query(traversable)
    # Untimed first calls: engine caches, numba cache loads.
    plan_path(grid, queries[0].start, queries[0].goal)
    engine.search(queries[0].start, queries[0].goal)
    plan_ms, search_ms, astar_ms, optimal = [], [], [], 0
    for s in queries:
        plan_ms.append(best_ms(lambda s=s: plan_path(grid, s.start, s.goal), args.repeat))
        search_ms.append(best_ms(lambda s=s: engine.search(s.start, s.goal), args.repeat))
        if astar is not None:
            astar_ms.append(best_ms(lambda s=s: astar(s.start, s.goal), args.repeat))
        path = plan_path(grid, s.start, s.goal)
        optimal += abs(octile_length(path.cells) - s.optimal_length) <= s.optimal_length_tolerance
    out = {
        "map": name,
        "shape": [grid.height, grid.width],
        "queries": len(queries),
        "plan_path_ms": float(np.median(plan_ms)),
        "search_ms": float(np.median(search_ms)),
        "pyastar2d_ms": float(np.median(astar_ms)) if astar_ms else NOT_MEASURED,
        "plan_path_optimal": int(optimal),
        "search_over_plan_path": float(np.median(search_ms)) / float(np.median(plan_ms)),
        "plan_path_breakdown": breakdown(grid, queries, args.repeat),
    }
    out["plan_path_over_pyastar2d"] = (
        out["plan_path_ms"] / out["pyastar2d_ms"] if astar_ms else NOT_MEASURED
    )
    if binary is None:
        out["warthog"] = NOT_MEASURED
        return out
    warthog = {}
    for algorithm in _warthog.WARTHOG_ALGORITHMS:
        run = _warthog.run_queries(
            binary, MOVINGAI / f"{name}.map", MOVINGAI / f"{name}.map.scen", picks,
            repeat=args.repeat, algorithm=algorithm,
        )
        median = float(np.median(run["ms"]))
        warthog[algorithm] = {
            "ms": median,
            "optimal": run["optimal"],
            "search_over_warthog": out["search_ms"] / median,
            "plan_path_over_warthog": out["plan_path_ms"] / median,
        }
    out["warthog"] = warthog
    return out


def fixed_cost(repeat: int) -> dict:
    """plan_path between two neighbouring free cells of den312d (65 x 81): what every call
    pays whatever the route, split like the breakdown."""
    grid = read_movingai_map(MOVINGAI / "den312d.map")
    s = read_scenarios(MOVINGAI / "den312d.map.scen")[0]
    x, y = s.start
    free = ~grid.blocked
    goal = next((x + dx, y) for dx in (1, -1) if 0 <= x + dx < grid.width and free[y, x + dx])
    engine = JumpPointSearch(free)
    plan_path(grid, (x, y), goal)
    engine.search((x, y), goal)
    many = max(50, 20 * repeat)
    one = type(s)(**{**s.__dict__, "goal": goal})
    return {
        "map": "den312d",
        "query": [[x, y], list(goal)],
        "plan_path_ms": best_ms(lambda: plan_path(grid, (x, y), goal), many),
        "search_ms": best_ms(lambda: engine.search((x, y), goal), many),
        "breakdown": breakdown(grid, [one], many),
    }


# The ways a first plan can get its kernels, measured side by side (issue #16, cold start).
CLI_VARIANTS = {
    "aot": "the install's ahead-of-time kernels (planner._aot; shipped)",
    "jit": f"numba's JIT only ({_aot.DISABLE_ENV}=1): the first run compiles every kernel",
    "jit_parallel": "JIT, with bench/_parallel_compile.py compiling the reduction and audit "
                    "kernels in a second process while the plan compiles the rest",
}


def _cli_run(argv: list[str], env: dict, helper: bool) -> dict:
    """One ``missionctl plan`` process: wall time until it exits, CPU of it (and of the helper
    process, when there is one)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    side = (subprocess.Popen([sys.executable, str(REPO / "bench" / "_parallel_compile.py")],
                             env=env, cwd=REPO, stdout=subprocess.DEVNULL)
            if helper else None)
    done = subprocess.run(argv, capture_output=True, text=True, env=env, cwd=REPO, check=False)
    wall = time.perf_counter() - t0
    if side is not None:
        side.wait()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"missionctl plan failed ({done.returncode}): {done.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu, "stderr": done.stderr.strip()[-400:]}


def cli_runs(repeat: int) -> dict:
    """``missionctl plan`` (bench_cli's command, with the figure) as fresh processes, for each
    of `CLI_VARIANTS`: first with an empty numba cache (``NUMBA_CACHE_DIR`` a new temporary
    directory: a fresh install), then `repeat` warm runs from the cache the first one wrote
    (one variant after the other within a round, so load drift hits them alike)."""
    map_path = MOVINGAI / "Berlin_0_512.map"
    status = subprocess.run([sys.executable, "-c", "from planner import _aot; "
                             "print(_aot.status())"], capture_output=True, text=True,
                            env=dict(os.environ, PYTHONPATH=str(REPO)), check=True)
    runs: dict[str, list[dict]] = {name: [] for name in CLI_VARIANTS}
    with contextlib.ExitStack() as stack:
        envs = {}
        for name in CLI_VARIANTS:
            cache = stack.enter_context(tempfile.TemporaryDirectory(prefix="numba-cold-"))
            env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=str(REPO))
            env.pop(_aot.DISABLE_ENV, None)
            if name != "aot":
                env[_aot.DISABLE_ENV] = "1"
            envs[name] = env
        for number in range(1 + repeat):
            for name in CLI_VARIANTS:
                if number > 0 and name == "jit_parallel":
                    continue  # warm, it is the "jit" variant: no compile left to share
                with tempfile.TemporaryDirectory(prefix="plan-out-") as out:
                    argv = cli_command(map_path, Path(out), figure=True)
                    run = _cli_run(argv, envs[name], helper=name == "jit_parallel"
                                   and number == 0)
                runs[name].append({**run, "cold": number == 0})
    warm_of = {"aot": "aot", "jit": "jit", "jit_parallel": "jit"}
    variants = {}
    for name, rs in runs.items():
        cold, warm = rs[0], runs[warm_of[name]][1:]
        warm_s = min(r["wall_s"] for r in warm)
        warm_cpu = min(r["cpu_s"] for r in warm)
        variants[name] = {
            "what": CLI_VARIANTS[name], "cold_s": cold["wall_s"], "cold_cpu_s": cold["cpu_s"],
            "warm_s": warm_s, "warm_cpu_s": warm_cpu,
            "cold_over_warm": cold["wall_s"] / warm_s,
            "cold_over_warm_cpu": cold["cpu_s"] / warm_cpu,
            "cold_stderr": cold["stderr"], "runs": rs,
        }
    shipped = variants["aot"]
    return {"map": map_path.name,
            "argv_tail": cli_command(map_path, Path("OUT"), figure=True)[3:],
            "aot_status": status.stdout.strip(),
            **{k: shipped[k] for k in ("cold_s", "warm_s", "cold_over_warm", "cold_cpu_s",
                                       "warm_cpu_s", "cold_over_warm_cpu", "cold_stderr",
                                       "runs")},
            "variants": variants}


# --- output ----------------------------------------------------------------------------------


def _f(value, digits: int = 3) -> str:
    if isinstance(value, str):
        return value
    if value is None:
        return "-"
    return f"{value:.{digits}g}"


def markdown(report: dict) -> str:
    m = report["machine"]
    load = m.get("loadavg")
    lines = [
        f"# Planning-call benchmark ({report['date']})",
        "",
        f"Machine: {m['cpu']} x{m['cpu_count']}, Python {m['python']}, numpy {m['numpy']}, "
        f"numba {m['numba']}, load average {load[0]:.1f} at the start"
        if load else f"Machine: {m['cpu']} x{m['cpu_count']}",
        f"(shared: other jobs ran alongside, so absolute times are noisy; every ratio below "
        f"is between two numbers of this run). 30 queries at linspace(0, n-1, 30) of each "
        f"`.scen`, best of {report['args']['repeat']} runs per query, median over queries. "
        f"Warthog: {report['warthog_binary']}.",
        "",
        "| map | plan_path ms | pyastar2d ms | plan_path / pyastar2d | search ms | search / "
        "plan_path | Warthog jpsP ms | search / Warthog | plan_path / Warthog | plan_path: "
        "search / reduction / audit / rest | optimal |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|",
    ]
    for r in report["maps"]:
        w = r["warthog"]
        wj = w.get("jpsP") if isinstance(w, dict) else None
        b = r["plan_path_breakdown"]
        split = " / ".join(
            f"{100 * b[k]:.0f}%" if k in b else "-"
            for k in ("search", "reduction", "audit", "rest")
        )
        lines.append(
            f"| {r['map']} | {_f(r['plan_path_ms'])} | {_f(r['pyastar2d_ms'])} | "
            f"{_f(r['plan_path_over_pyastar2d'])} | {_f(r['search_ms'])} | "
            f"{_f(r['search_over_plan_path'])} | {_f(wj['ms']) if wj else NOT_MEASURED} | "
            f"{_f(wj['search_over_warthog']) if wj else NOT_MEASURED} | "
            f"{_f(wj['plan_path_over_warthog']) if wj else NOT_MEASURED} | {split} | "
            f"{r['plan_path_optimal']}/{r['queries']} |"
        )
    if any(isinstance(r["warthog"], dict) for r in report["maps"]):
        lines += ["", "Warthog's two online variants (ms; our search over each):", ""]
        lines += ["| map | jps | search / jps | jpsP | search / jpsP | optimal jps / jpsP |",
                  "|---|---:|---:|---:|---:|---|"]
        for r in report["maps"]:
            w = r["warthog"]
            if isinstance(w, dict):
                lines.append(
                    f"| {r['map']} | {_f(w['jps']['ms'])} | {_f(w['jps']['search_over_warthog'])}"
                    f" | {_f(w['jpsP']['ms'])} | {_f(w['jpsP']['search_over_warthog'])} | "
                    f"{w['jps']['optimal']} / {w['jpsP']['optimal']} |"
                )
    fc = report["fixed_cost"]
    b = fc["breakdown"]
    lines += [
        "",
        f"Fixed cost of a call: `plan_path` between the neighbouring cells {fc['query'][0]} and "
        f"{fc['query'][1]} of {fc['map']} (65 x 81) takes {_f(fc['plan_path_ms'] * 1e3)} µs "
        f"(search alone {_f(fc['search_ms'] * 1e3)} µs); of the call: "
        + ", ".join(f"{k} {100 * v:.0f}%" for k, v in b.items())
        + ".",
    ]
    cli = report["cli"]
    if isinstance(cli, dict):
        lines += [
            "",
            f"`missionctl plan` as a fresh process ({cli['map']}, longest query, mode local, "
            f"with the figure): first run with an empty numba cache {cli['cold_s']:.1f} s, warm "
            f"{cli['warm_s']:.2f} s (best of {len(cli['runs']) - 1}): first / warm = "
            f"{cli['cold_over_warm']:.1f}x; CPU seconds (less sensitive to the other jobs) "
            f"{cli['cold_cpu_s']:.1f} against {cli['warm_cpu_s']:.2f}: "
            f"{cli['cold_over_warm_cpu']:.1f}x (ahead-of-time kernels: "
            f"{cli.get('aot_status', '-')}). Its notice on stderr: "
            + (f"\"{cli['cold_stderr'].splitlines()[0]}\"." if cli["cold_stderr"] else
               "(none: nothing was compiled)."),
        ]
        if "variants" in cli:
            lines += [
                "",
                "How the first plan gets its kernels, same run (warm = best warm run of the "
                "same kernels; `jit_parallel`'s warm is `jit`'s; CPU includes the helper "
                "process):",
                "",
                "| variant | first s | warm s | first / warm | first CPU s | warm CPU s | "
                "first / warm CPU | first / JIT warm |",
                "|---|---:|---:|---:|---:|---:|---:|---:|",
            ]
            jit_warm = cli["variants"]["jit"]["warm_s"]
            for name, v in cli["variants"].items():
                lines.append(
                    f"| `{name}`: {v['what']} | {v['cold_s']:.2f} | {v['warm_s']:.2f} | "
                    f"{v['cold_over_warm']:.1f}x | {v['cold_cpu_s']:.2f} | "
                    f"{v['warm_cpu_s']:.2f} | {v['cold_over_warm_cpu']:.1f}x | "
                    f"{v['cold_s'] / jit_warm:.1f}x |")
    else:
        lines += ["", f"`missionctl plan` cold against warm: {cli}."]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="runs per query (best kept)")
    parser.add_argument("--maps", nargs="*", help="map names (default: all in tests/data)")
    parser.add_argument("--warthog", help=f"warthog-jps binary (default: ${_warthog.ENV})")
    parser.add_argument("--cli-repeat", type=int, default=3, help="warm missionctl runs")
    parser.add_argument("--no-cli", action="store_true", help="skip the cold/warm missionctl runs")
    parser.add_argument("--quick", action="store_true", help="1 map, 3 queries, no cold start")
    parser.add_argument("--out", type=Path, default=RESULTS, help="output directory")
    args = parser.parse_args(argv)
    binary = _warthog.resolve_binary(args.warthog)
    maps = args.maps or sorted(p.stem for p in MOVINGAI.glob("*.map"))
    if args.quick:
        maps = maps[:1] if args.maps else ["den312d"]
        args.repeat = 1
    report = {
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": machine(),
        "args": {"repeat": args.repeat, "quick": args.quick},
        "warthog_binary": "warthog-jps v0.5.1 (online jps and jpsP), same run"
        if binary else NOT_MEASURED + " (no --warthog / $WARTHOG_JPS)",
        "maps": [],
    }
    for name in maps:
        print(f"bench_plan: {name}", file=sys.stderr)
        report["maps"].append(run_map(name, args, binary))
    report["fixed_cost"] = fixed_cost(args.repeat)
    if args.quick or args.no_cli:
        report["cli"] = NOT_MEASURED + (" (--quick)" if args.quick else " (--no-cli)")
    else:
        report["cli"] = cli_runs(args.cli_repeat)
    text = markdown(report)
    write_results(args.out, "plan-quick" if args.quick else "plan", report, text)
    sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
