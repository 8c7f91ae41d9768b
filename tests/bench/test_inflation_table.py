"""The README comparison table script: quick mode runs end to end and writes both formats."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[2] / "bench" / "inflation_table.py"


def _load():
    spec = importlib.util.spec_from_file_location("inflation_table", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_quick_mode_writes_the_table_and_json(tmp_path):
    table = _load()
    assert table.main(["--quick", "--out-dir", str(tmp_path)]) == 0
    result = json.loads((tmp_path / "inflation_table.json").read_text())
    assert result["meta"]["quick"] is True
    assert result["meta"]["inflation_m"] == 2.5
    (row,) = result["maps"]
    assert row["map"] == table.QUICK_MAP
    assert 0 < row["kept"] <= row["queries"] <= 24
    assert row["physically_solvable"] <= row["kept"]
    for mode in table.MODES:
        m = row["modes"][mode]
        assert 0 <= m["solvable"] <= row["kept"]
        assert m["grid_steps_below_radius"] == 0
        assert m["legs_below_radius"] == 0
        if mode != "none":
            # The flown routes keep the drone's body clear of every obstacle square.
            assert m["min_min_clearance_m"] is None or m["min_min_clearance_m"] >= 1.0 - 1e-9
    # obstacle / local close no passage the drone fits through.
    assert row["modes"]["local"]["solvable"] == row["physically_solvable"]
    assert row["modes"]["obstacle"]["solvable"] == row["physically_solvable"]
    assert row["modes"]["none"]["median_length_overhead"] == 0.0
    text = (tmp_path / "inflation_table.md").read_text()
    assert f"| {table.QUICK_MAP} | {row['kept']} | {row['physically_solvable']} |" in text
    assert result["meta"]["date"] in text
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "inflation_table.json",
        "inflation_table.md",
    ]
