"""The bridge benchmark scripts run (``--quick``) and write well-formed results.

Timings are not checked here (benchmarks are never timed tests); structure and the absence of
false successes are.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def run_script(name: str, out: Path, *extra: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, MAVLINK20="1")
    return subprocess.run(
        [sys.executable, str(REPO / "bench" / name), "--quick", "--out", str(out), *extra],
        capture_output=True, text=True, env=env, cwd=REPO, timeout=300,
    )  # fmt: skip


def test_bench_upload_quick_writes_json_and_markdown(tmp_path):
    proc = run_script("bench_upload.py", tmp_path)
    assert proc.returncode == 0, proc.stderr
    data = json.loads((tmp_path / "bench_upload.json").read_text())
    assert data["quick"] is True
    assert {r["profile"] for r in data["rows"]} == {"px4", "ardupilot"}
    for row in data["rows"]:
        assert row["items"] == 50 and row["repeats"] == 2
        assert 0 < row["min_s"] <= row["median_s"] <= row["max_s"]
    md = (tmp_path / "bench_upload.md").read_text()
    assert md.startswith("# Upload + verify") and "| px4 |" in md and "| ardupilot |" in md


@pytest.mark.slow
def test_loss_sweep_quick_reports_every_cell_and_no_false_success(tmp_path):
    # One trial per task on two workers: each cell's row is merged from its chunks.
    proc = run_script("loss_sweep.py", tmp_path, "--chunk", "1", "--jobs", "2")
    assert proc.returncode == 0, proc.stderr  # non-zero means a false success
    data = json.loads((tmp_path / "loss_sweep.json").read_text())
    rows = data["rows"]
    assert {(r["profile"], r["items"], r["loss"]) for r in rows} == {
        (p, 10, loss) for p in ("px4", "ardupilot") for loss in (0.0, 0.2)
    }
    for row in rows:
        assert row["false_successes"] == 0
        assert row["successes"] + sum(row["failures"].values()) == row["trials"] == 2
        assert row["dup"] == 0.05 and row["reorder"] == 0.05
        assert len(set(row["seeds"])) == 2  # two chunks, each its own relay seed
        if row["successes"]:
            assert row["median_s"] > 0 and row["p95_s"] >= row["median_s"]
    lossless = [r for r in rows if r["loss"] == 0.0]
    assert all(r["packets"]["uplink_dropped"] == 0 for r in lossless)
    assert all(r["packets"]["uplink_dropped"] > 0 for r in rows if r["loss"] > 0)
    assert (tmp_path / "loss_sweep.md").read_text().count("\n| ") >= 5
