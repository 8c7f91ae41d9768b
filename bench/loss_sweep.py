"""Upload + verify through a lossy link: success rate, time and retries vs. packet loss.

For each profile, mission size and loss rate (per direction, plus 5 % duplication and 5 %
reordering in both directions) a seeded `FaultyRelay` sits between our client and the loopback
autopilot and N uploads are attempted. A success is counted only if the client reports a verified
upload AND the vehicle's stored mission independently equals what was sent; anything else
reported as success is a *false success* (must be 0). Failures are recorded by error type (the
only acceptable one is a typed `TransferTimeout`, or the vehicle's own cancel).

Timing: ``--timing fast`` (default) scales every timeout of client and vehicle by 0.1 so a sweep
finishes in minutes; ``--timing spec`` uses the spec / firmware values (1.5 s, 250 ms, PX4 250 ms
and 5 s, ArduPilot 1 s and 8 s).

    python bench/loss_sweep.py --jobs 20          # 10/100/500 items x 0..40 % loss, 50 trials
    python bench/loss_sweep.py --target           # 100 x 100 items at 20 % loss, both profiles
    python bench/loss_sweep.py --quick            # CI smoke run

Each cell's trials run in chunks (``--chunk``, default 10), each chunk through its own vehicle
and relay with a seed that depends only on the cell and the chunk; ``--jobs`` runs chunks in
parallel processes. Results are written after every finished cell.

Writes ``bench/results/loss_sweep.{json,md}`` (or ``--out DIR``; ``--target`` writes
``loss_target``).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

from _bridge_bench import make_mission, percentile, stored_matches, wait_idle
from _results import RESULTS, write_results

from mavlink_bridge import BridgeError, TransferConfig, connect, upload_mission
from mavlink_bridge.loopback import FaultSpec, FaultyRelay, LoopbackAutopilot, VehicleTimings
from mavlink_bridge.loopback.autopilot import ARDUPILOT_TIMINGS, PX4_TIMINGS

PROFILES = ("px4", "ardupilot")


def _timings(scale: float):
    client = TransferConfig(
        timeout_s=1.5 * scale,
        item_timeout_s=0.25 * scale,
        max_retries=5,
        statustext_grace_s=0.25 * scale,
    )
    vehicle = {
        "px4": VehicleTimings(
            request_interval_s=PX4_TIMINGS.request_interval_s * scale,
            transfer_timeout_s=PX4_TIMINGS.transfer_timeout_s * scale,
        ),
        "ardupilot": VehicleTimings(
            request_interval_s=ARDUPILOT_TIMINGS.request_interval_s * scale,
            transfer_timeout_s=ARDUPILOT_TIMINGS.transfer_timeout_s * scale,
        ),
    }
    return client, vehicle


def run_trials(profile, n_items, loss, first, count, seed, scale) -> dict:
    """Trials ``first .. first + count - 1`` of one cell through their own vehicle and relay
    (relay seed `seed`); the raw outcomes, merged into the cell's row by `_row`."""
    client_cfg, vehicle_timings = _timings(scale)
    spec = FaultSpec(loss=loss, dup=0.05, reorder=0.05)
    outcomes: dict[str, int] = {}
    times, retries = [], []
    false_success = 0
    with LoopbackAutopilot(
        profile, timings=vehicle_timings[profile], heartbeat_hz=10.0
    ) as vehicle, FaultyRelay(
        "127.0.0.1:0", f"127.0.0.1:{vehicle.port}", uplink=spec, downlink=spec, seed=seed
    ) as relay, connect(f"udpout:127.0.0.1:{relay.port}", heartbeat_timeout_s=30.0) as link:
        for trial in range(first, first + count):
            wait_idle(vehicle, 12.0 * scale + 1.0)
            mission = make_mission(n_items, variant=trial + 1)
            start = time.perf_counter()
            try:
                result = upload_mission(link, mission, verify=True, config=client_cfg)
            except BridgeError as exc:
                name = type(exc).__name__
                outcomes[name] = outcomes.get(name, 0) + 1
                continue
            elapsed = time.perf_counter() - start
            if result.verified and stored_matches(profile, mission, vehicle.stored(0)):
                outcomes["success"] = outcomes.get("success", 0) + 1
                times.append(elapsed)
                retries.append(result.retries)
            else:
                false_success += 1
        up, down = relay.counters("uplink"), relay.counters("downlink")
    return {
        "cell": (profile, n_items, loss), "trials": count, "seed": seed, "outcomes": outcomes,
        "times": times, "retries": retries, "false_successes": false_success,
        "packets": {"uplink_received": up.received, "uplink_dropped": up.dropped,
                    "downlink_received": down.received, "downlink_dropped": down.dropped},
    }  # fmt: skip


def _row(chunks: list[dict]) -> dict:
    """One cell's table row from its chunks of trials."""
    profile, n_items, loss = chunks[0]["cell"]
    trials = sum(c["trials"] for c in chunks)
    outcomes: dict[str, int] = {}
    packets: dict[str, int] = {}
    for c in chunks:
        for k, v in c["outcomes"].items():
            outcomes[k] = outcomes.get(k, 0) + v
        for k, v in c["packets"].items():
            packets[k] = packets.get(k, 0) + v
    times = [t for c in chunks for t in c["times"]]
    retries = [r for c in chunks for r in c["retries"]]
    successes = outcomes.get("success", 0)
    return {
        "profile": profile,
        "items": n_items,
        "loss": loss,
        "dup": 0.05,
        "reorder": 0.05,
        "trials": trials,
        "seeds": sorted(c["seed"] for c in chunks),
        "successes": successes,
        "success_rate": successes / trials,
        "false_successes": sum(c["false_successes"] for c in chunks),
        "failures": {k: v for k, v in outcomes.items() if k != "success"},
        "median_s": statistics.median(times) if times else None,
        "p95_s": percentile(times, 95) if times else None,
        "median_retries": statistics.median(retries) if retries else None,
        "max_retries": max(retries) if retries else None,
        "packets": packets,
    }


def _cell_seed(base: int, profile: str, n_items: int, loss: float) -> int:
    # A cell's seed depends only on the cell, so a sweep split across processes (one per
    # profile, say) reproduces the cells of a single run exactly.
    return base + 100_000 * PROFILES.index(profile) + 100 * n_items + round(loss * 100)


def _note(trials: int, timing: str, scale: float) -> str:
    return (
        f"{trials} seeded trials per row; loss per direction plus 5 % duplication and 5 % "
        f"reordering both ways; timing '{timing}' (all timeouts x{scale:g}); success = "
        "client verified AND vehicle's stored plan independently equal to the sent one."
    )


def _write(args, name: str, scale: float, rows: list[dict], note: str) -> tuple[Path, Path]:
    data = {
        "benchmark": name,
        "quick": args.quick,
        "timing": args.timing,
        "timeout_scale": scale,
        "python": platform.python_version(),
        "rows": rows,
    }
    md = _markdown("Upload + verify through a lossy link", rows, note)
    return write_results(args.out, name, data, md)


def _markdown(title: str, rows: list[dict], note: str) -> str:
    lines = [
        f"# {title}",
        "",
        note,
        "",
        "| profile | items | loss/dir | ok | false ok | failures | median s | p95 s "
        "| retries (median / max) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        failures = ", ".join(f"{k} {v}" for k, v in sorted(r["failures"].items())) or "-"
        med = f"{r['median_s']:.3f}" if r["median_s"] is not None else "-"
        p95 = f"{r['p95_s']:.3f}" if r["p95_s"] is not None else "-"
        rt = (
            f"{r['median_retries']:g} / {r['max_retries']}"
            if r["median_retries"] is not None
            else "-"
        )
        lines.append(
            f"| {r['profile']} | {r['items']} | {r['loss']:.0%} | {r['successes']}/{r['trials']} "
            f"| {r['false_successes']} | {failures} | {med} | {p95} | {rt} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=50)
    parser.add_argument("--sizes", type=int, nargs="+", default=[10, 100, 500])
    parser.add_argument("--losses", type=float, nargs="+", default=[0.0, 0.1, 0.2, 0.3, 0.4])
    parser.add_argument("--profiles", nargs="+", choices=PROFILES, default=list(PROFILES))
    parser.add_argument("--timing", choices=("fast", "spec"), default="fast")
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--quick", action="store_true", help="tiny run for CI")
    parser.add_argument("--target", action="store_true", help="100 x 100 items at 20 %% loss")
    parser.add_argument("--target-trials", type=int, default=100)
    parser.add_argument("--out", type=Path, default=RESULTS)
    parser.add_argument("--chunk", type=int, default=10, help="trials per worker task")
    parser.add_argument(
        "--jobs", type=int, default=1,
        help="chunks of trials run in parallel processes; a lossy upload mostly waits on "
             "timeouts (~7 %% of a core), so more jobs than cores is fine",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.chunk < 1 or args.jobs < 1:
        parser.error("--chunk and --jobs must be >= 1")
    if args.quick:
        sizes, losses, trials = [10], [0.0, 0.2], 2
    elif args.target:
        sizes, losses, trials = [100], [0.2], args.target_trials
    else:
        sizes, losses, trials = args.sizes, args.losses, args.trials
    scale = 0.1 if args.timing == "fast" else 1.0
    name = ("loss_target" if args.target else "loss_sweep") + (
        "_spec" if args.timing == "spec" else ""
    )
    note = _note(trials, args.timing, scale)
    # Each cell's trials run in chunks of --chunk, each chunk through its own vehicle and
    # relay with its own seed, so that the long cells (500 items at high loss) spread over
    # the workers too.
    chunks = [
        (profile, n_items, loss, first, min(args.chunk, trials - first),
         _cell_seed(args.seed, profile, n_items, loss) + 1_000_000 * (first // args.chunk),
         scale)
        for profile in args.profiles
        for n_items in sizes
        for loss in losses
        for first in range(0, trials, args.chunk)
    ]  # fmt: skip
    # Largest, lossiest cells first so that parallel workers finish together.
    chunks.sort(key=lambda c: (c[1], c[2]), reverse=args.jobs > 1)
    chunks_per_cell = -(-trials // args.chunk)
    order = {p: i for i, p in enumerate(PROFILES)}
    done: dict[tuple, list[dict]] = {}
    rows: list[dict] = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(run_trials, *chunk) for chunk in chunks]
        for future in as_completed(futures):
            part = future.result()
            cell = tuple(part["cell"])
            done.setdefault(cell, []).append(part)
            if len(done[cell]) < chunks_per_cell:
                continue
            r = _row(done[cell])
            rows.append(r)
            rows.sort(key=lambda r: (order[r["profile"]], r["items"], r["loss"]))
            sys.stderr.write(
                f"{r['profile']} {r['items']} items {r['loss']:.0%}: {r['successes']}/{trials} "
                f"ok, {r['false_successes']} false, {r['failures']}\n"
            )
            # Written after every cell: an hour-long sweep interrupted late keeps the cells it
            # finished.
            _write(args, name, scale, rows, note)
    json_path, md_path = _write(args, name, scale, rows, note)
    md = md_path.read_text(encoding="utf-8")
    sys.stdout.write(md + f"\nwrote {json_path} and {md_path}\n")
    return 1 if any(r["false_successes"] for r in rows) else 0


if __name__ == "__main__":
    raise SystemExit(main())
