"""Upload + verify-download time of a 500-item mission to the loopback autopilot, no faults.

Target: < 1 s per upload-and-verify for both profiles, with the client's spec-default timeouts.

    python bench/bench_upload.py            # 500 items, 10 repeats, both profiles
    python bench/bench_upload.py --quick    # CI smoke run (50 items, 2 repeats)

Writes ``bench/results/bench_upload.{json,md}`` (or ``--out DIR``).
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

from _bridge_bench import make_mission, stored_matches
from _results import RESULTS, write_results

from mavlink_bridge import connect, upload_mission
from mavlink_bridge.loopback import LoopbackAutopilot

PROFILES = ("px4", "ardupilot")


def run(profile: str, n_items: int, repeats: int) -> dict:
    times, retries = [], []
    with LoopbackAutopilot(profile, heartbeat_hz=10.0) as vehicle, connect(vehicle.address) as link:
        for trial in range(repeats):
            mission = make_mission(n_items, variant=trial)
            start = time.perf_counter()
            result = upload_mission(link, mission, verify=True)
            times.append(time.perf_counter() - start)
            retries.append(result.retries)
            if not (result.verified and stored_matches(profile, mission, vehicle.stored(0))):
                raise SystemExit(f"{profile}: upload reported success but the vehicle differs")
    return {
        "profile": profile,
        "items": n_items,
        "repeats": repeats,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
        "retries": sum(retries),
        "target_s": 1.0,
        "meets_target": statistics.median(times) < 1.0,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--items", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--quick", action="store_true", help="tiny run for CI")
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    items, repeats = (50, 2) if args.quick else (args.items, args.repeats)
    rows = [run(profile, items, repeats) for profile in PROFILES]
    data = {
        "benchmark": "bench_upload",
        "quick": args.quick,
        "python": platform.python_version(),
        "machine": platform.machine(),
        "rows": rows,
    }
    lines = [
        "# Upload + verify to the loopback autopilot (no faults)",
        "",
        f"{items} items, {repeats} repeats, client spec-default timeouts, UDP on 127.0.0.1.",
        "",
        "| profile | items | median s | min s | max s | retries | < 1 s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['profile']} | {r['items']} | {r['median_s']:.3f} | {r['min_s']:.3f} "
            f"| {r['max_s']:.3f} | {r['retries']} | {'yes' if r['meets_target'] else 'NO'} |"
        )
    json_path, md_path = write_results(args.out, "bench_upload", data, "\n".join(lines) + "\n")
    sys.stdout.write("\n".join(lines) + f"\n\nwrote {json_path} and {md_path}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
