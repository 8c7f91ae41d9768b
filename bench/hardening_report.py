"""The hardening figures in one page: reader fuzzing, MAVLink fuzzing, upload through loss.

Reads ``fuzz_readers.json``, ``fuzz_mavlink.json`` and ``loss_sweep.json`` from the results
directory (run those scripts first; a missing one is reported as not run) and writes
``hardening.{json,md}`` next to them::

    python bench/fuzz_readers.py && python bench/fuzz_mavlink.py && python bench/loss_sweep.py
    python bench/hardening_report.py
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _results import RESULTS, write_results


def _load(directory: Path, name: str) -> dict | None:
    path = directory / f"{name}.json"
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _readers(data: dict | None) -> tuple[dict, list[str]]:
    if data is None:
        return {}, ["Reader fuzzing: not run (`python bench/fuzz_readers.py`)."]
    lines = [
        f"Reader fuzzing ({'quick' if data['quick'] else 'long'} mode, seed {data['seed']}): "
        f"{data['total_inputs']} mutated inputs over {len(data['rows'])} readers, "
        f"{data['total_crashes']} crashes, {data['total_hangs']} hangs; slowest input "
        f"{1000 * max(r['max_s'] for r in data['rows']):.0f} ms.",
        "",
        "| reader | inputs | parsed ok | typed errors | crashes | hangs |",
        "|---|---|---|---|---|---|",
    ]
    for r in data["rows"]:
        lines.append(f"| {r['reader']} | {r['tried']} | {r['parsed_ok']} | {r['typed_errors']} "
                     f"| {r['crashes']} | {r['hangs']} |")
    summary = {"inputs": data["total_inputs"], "crashes": data["total_crashes"],
               "hangs": data["total_hangs"], "quick": data["quick"]}
    return summary, lines


def _mavlink(data: dict | None) -> tuple[dict, list[str]]:
    if data is None:
        return {}, ["MAVLink fuzzing: not run (`python bench/fuzz_mavlink.py`)."]
    rows = data["rows"]
    signing = sum(r["vehicle_counters"]["rejected_unsigned"]
                  + r["vehicle_counters"]["rejected_bad_signature"]
                  + r["vehicle_counters"]["rejected_replay"] for r in rows)
    desync = sum(len(r["store_problems"]) for r in rows
                 if r["case"] == "client-upload" and r["kind"] == "spoof" and not r["signed"])
    lines = [
        f"MAVLink fuzzing ({'quick' if data['quick'] else 'long'} mode, seed {data['seed']}): "
        f"{data['total_frames']} frames over UDP into the loopback autopilot and our client "
        f"({len(rows)} cases: px4 / ardupilot, signed / unsigned, idle / mid-upload); "
        f"{data['total_vehicle_rejected']} refused by the autopilot's parser and signing gate "
        f"({signing} of them signing rejections); {data['total_uploads']} uploads under fire; "
        f"{data['total_crashes']} crashes, {data['total_false_successes']} false successes, "
        f"{data['total_violations']} property violations.",
    ]
    if desync:
        lines.append(f"Recorded, not a violation: {desync} store states where an impersonated "
                     "vehicle (unsigned) desynchronised our client from PX4 (see fuzz_mavlink).")
    summary = {"frames": data["total_frames"], "rejected": data["total_vehicle_rejected"],
               "signing_rejections": signing, "uploads": data["total_uploads"],
               "crashes": data["total_crashes"], "false_successes": data["total_false_successes"],
               "violations": data["total_violations"], "quick": data["quick"]}
    return summary, lines


def _loss(data: dict | None) -> tuple[dict, list[str]]:
    if data is None:
        return {}, ["Loss sweep: not run (`python bench/loss_sweep.py`)."]
    rows = data["rows"]
    survived: dict[str, dict[int, float]] = {}
    for r in rows:
        if r["success_rate"] >= 0.9:
            best = survived.setdefault(r["profile"], {})
            best[r["items"]] = max(best.get(r["items"], 0.0), r["loss"])
    lines = [
        f"Loss sweep ({len(rows)} cells, timing '{data['timing']}'): "
        f"{sum(r['trials'] for r in rows)} uploads, "
        f"{sum(r['false_successes'] for r in rows)} false successes.",
        "Highest loss per direction with >= 90 % verified uploads (plus 5 % duplication and "
        "reordering): " + "; ".join(
            f"{p} " + ", ".join(f"{n} items {loss:.0%}" for n, loss in sorted(v.items()))
            for p, v in sorted(survived.items())
        ) + ".",
    ]
    summary = {"uploads": sum(r["trials"] for r in rows),
               "false_successes": sum(r["false_successes"] for r in rows),
               "survived_loss_at_90pct": survived, "timing": data["timing"]}
    return summary, lines


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=RESULTS, help="where the inputs are")
    parser.add_argument("--out", type=Path, default=None, help="default: --results")
    args = parser.parse_args(argv)
    parts = [("readers", _readers(_load(args.results, "fuzz_readers"))),
             ("mavlink", _mavlink(_load(args.results, "fuzz_mavlink"))),
             ("loss", _loss(_load(args.results, "loss_sweep")))]
    md = ["# Hardening figures", ""]
    for _, (_, lines) in parts:
        md += [*lines, ""]
    data = {"benchmark": "hardening", **{name: summary for name, (summary, _) in parts}}
    json_path, md_path = write_results(args.out or args.results, "hardening", data,
                                       "\n".join(md))
    sys.stdout.write("\n".join(md) + f"\nwrote {json_path} and {md_path}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
