"""``missionctl demo``: plan -> files -> in-process autopilot -> upload + verify -> fly -> check."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from missionctl.cli import main
from missions import DEFAULT_SCENARIO

ROOM = """\
............
............
..@@........
..@@........
............
............
............
............
"""


def run(capsys, *argv) -> tuple[int, str, str]:
    # These tests are about the command line's mechanics on small maps; missions flown under
    # the measured tracking envelope (the default) are tested in tests/missions/test_flown.py.
    if argv and argv[0] in ("plan", "demo") and "--help" not in argv:
        argv = (*argv, "--flight-envelope", "none")
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def flown(out: str) -> tuple[float, float]:
    match = re.search(r"flown min clearance ([\d.]+) m vs drone radius ([\d.]+) m", out)
    assert match, out
    return float(match.group(1)), float(match.group(2))


def test_default_demo_flies_the_warehouse_with_clearance_above_the_radius(capsys, tmp_path):
    code, out, err = run(capsys, "demo", "--out", str(tmp_path))
    assert code == 0, err
    clearance, radius = flown(out)
    assert clearance >= radius
    assert "verified by readback" in out and "flight: finished" in out
    for suffix in (".plan", ".waypoints", ".geojson", "_flight.png"):
        assert (tmp_path / f"{DEFAULT_SCENARIO}{suffix}").is_file()
    assert f"{DEFAULT_SCENARIO}_flight.png" in out


def test_default_demo_is_built_and_flown_under_the_measured_px4_envelope(capsys, tmp_path):
    # No --flight-envelope none: the bundled default scenario must pass the measured PX4
    # tracking envelope (README "Safety guarantees"), and its simulated flight agrees.
    code = main(["demo", "--out", str(tmp_path), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    report = json.loads(out)
    radius = report["plan"]["drone"]["radius_m"]
    worst = report["plan"]["worst_case_flown_clearance_m"]
    assert worst is not None and worst >= radius
    assert report["flight"]["finished"] and report["flight"]["clearance_ok"]
    assert report["flight"]["flown_min_clearance_m"] >= radius


def test_narrow_passage_demo_shows_uniform_failing_and_local_flying(capsys, tmp_path):
    code, out, err = run(capsys, "demo", "narrow_passage", "--out", str(tmp_path), "--json")
    assert code == 0, err
    report = json.loads(out)
    modes = {c["mode"]: c for c in report["comparisons"]}
    assert report["plan"]["mode"] == "local"
    uniform = modes["uniform"]
    assert not uniform["ok"] and uniform["cause"] == "safety_margin"
    # The explanation compares the passage with what the mode needs (2 D).
    assert uniform["narrowest_passage_m"] < 2 * uniform["inflation_m"]
    assert modes["obstacle"]["ok"]
    flight = report["flight"]
    assert flight["finished"] and flight["clearance_ok"]
    assert flight["flown_min_clearance_m"] >= flight["drone_radius_m"] == 0.3
    # Through the door the vehicle stays inside the 0.45 m slack on each side of the centre.
    assert flight["max_deviation_from_plan_m"] < 0.45
    assert report["profile"] == "ardupilot" and report["upload"]["verified"]


def test_narrow_passage_text_report_explains_the_uniform_failure(capsys, tmp_path):
    code, out, _ = run(capsys, "demo", "narrow_passage", "--out", str(tmp_path))
    assert code == 0
    line = next(line for line in out.splitlines() if "uniform:" in line)
    assert "NO ROUTE (safety_margin)" in line and "narrowest passage" in line
    assert re.search(r"local: route found", out)


def test_demo_through_a_lossy_link_still_verifies(capsys, tmp_path):
    (tmp_path / "room.map").write_text(
        "type octile\nheight 8\nwidth 12\nmap\n" + ROOM
    )
    (tmp_path / "lossy.yaml").write_text(
        "map: room.map\ndrone: {radius_m: 0.3, safety_margin_m: 0.2, altitude_m: 4}\n"
        "georef: {origin_lat_deg: 47.397742, origin_lon_deg: 8.545594}\n"
        "start: [0, 0]\ngoals: [[11, 7]]\n"
        "link: {loss: 0.1, dup: 0.05, reorder: 0.05, seed: 3}\n"
    )
    code, out, err = run(capsys, "demo", str(tmp_path / "lossy.yaml"), "--out",
                         str(tmp_path / "o"), "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["faults"]["loss"] == 0.1
    assert report["upload"]["verified"] and report["upload"]["retries"] > 0
    # The ground station saw the flight end (mission over, landed, disarmed) from the
    # telemetry that crossed the lossy link, and the vehicle did fly the route to the goal.
    flight = report["flight"]
    assert flight["finished"] and flight["clearance_ok"]
    assert flight["flown_length_m"] >= 0.9 * report["plan"]["length_m"]


def test_demo_with_a_signing_key_signs_both_ends(capsys, tmp_path):
    (tmp_path / "room.map").write_text("type octile\nheight 8\nwidth 12\nmap\n" + ROOM)
    (tmp_path / "key.hex").write_text("c3" * 32 + "\n")
    (tmp_path / "signed.yaml").write_text(
        "map: room.map\ndrone: {radius_m: 0.3, safety_margin_m: 0.2, altitude_m: 4}\n"
        "georef: {origin_lat_deg: 47.397742, origin_lon_deg: 8.545594}\n"
        "start: [0, 0]\ngoals: [[11, 0]]\nfirmware: ardupilot\n"
        "link: {signing_key: key.hex, profile: ardupilot}\n"
    )
    code, out, err = run(capsys, "demo", str(tmp_path / "signed.yaml"), "--out",
                         str(tmp_path / "o"), "--json")
    assert code == 0, err
    report = json.loads(out)
    assert report["upload"]["verified"] and report["flight"]["clearance_ok"]


def test_demo_fails_loudly_when_the_flight_comes_too_close(capsys, tmp_path):
    # RTL flies straight home, right through the block at (2..3, 2..3).
    (tmp_path / "room.map").write_text("type octile\nheight 8\nwidth 12\nmap\n" + ROOM)
    (tmp_path / "rtl.yaml").write_text(
        "map: room.map\ndrone: {radius_m: 0.3, safety_margin_m: 0.2, altitude_m: 4}\n"
        "georef: {origin_lat_deg: 47.397742, origin_lon_deg: 8.545594}\n"
        "start: [0, 0]\ngoals: [[11, 7]]\nend_action: rtl\n"
    )
    code, out, err = run(capsys, "demo", str(tmp_path / "rtl.yaml"), "--out", str(tmp_path))
    assert code == 5
    assert "BELOW RADIUS" in out  # the report is still printed, with the numbers
    assert err.splitlines()[-1].startswith("error: FLOWN CLEARANCE")
    clearance, radius = flown(out)
    assert clearance < radius
    assert (tmp_path / "rtl_flight.png").is_file()  # the figure shows where


def test_demo_of_an_unknown_scenario_exits_2(capsys):
    code, _, err = run(capsys, "demo", "no_such_scenario")
    assert code == 2 and "warehouse" in err


@pytest.mark.parametrize("name", ["paper_figure5", "city_block"])
def test_every_bundled_scenario_flies_safely(capsys, tmp_path, name):
    code, out, err = run(capsys, "demo", name, "--out", str(tmp_path), "--speedup", "50")
    assert code == 0, err
    clearance, radius = flown(out)
    assert clearance >= radius


def test_paper_figure5_uniform_closes_the_channel_the_paper_reopens(capsys, tmp_path):
    code, out, _ = run(capsys, "demo", "paper_figure5", "--out", str(tmp_path), "--json")
    assert code == 0
    modes = {c["mode"]: c for c in json.loads(out)["comparisons"]}
    assert not modes["uniform"]["ok"] and modes["local"]["ok"]


def test_demo_out_dir_defaults_under_the_working_directory(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, "demo", "paper_figure5", "--speedup", "50")
    assert code == 0, err
    assert (Path(tmp_path) / "missionctl-demo" / "paper_figure5" / "paper_figure5.plan").is_file()
