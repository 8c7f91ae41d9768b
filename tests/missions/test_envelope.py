"""The PX4 tracking envelope: reproduced from the recorded SITL tracks, its corner geometry
checked with shapely (an independent oracle), and its conservative look-up."""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from missions import MissionValueError
from missions.envelope import load_envelope

REPO = Path(__file__).resolve().parents[2]
TRACKS = REPO / "tests" / "data" / "tracks"
ENVELOPE = REPO / "missions" / "envelopes" / "px4-1.15.2.json"


def _bench():
    spec = importlib.util.spec_from_file_location("sitl_envelope", REPO / "bench/sitl_envelope.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def committed() -> dict:
    return json.loads(ENVELOPE.read_text())


def test_tracks_say_what_they_hold_for():
    files = sorted(TRACKS.glob("px4_*.json"))
    assert files, "no recorded tracks"
    for path in files:
        doc = json.loads(path.read_text())
        assert doc["firmware_version"].startswith("PX4 1.15.2"), path.name
        assert {"MPC_XY_CRUISE", "MPC_ACC_HOR", "MPC_JERK_AUTO", "NAV_ACC_RAD"} <= set(
            doc["params"]
        )
        t = np.asarray(doc["track"]["t_ms"])
        assert len(t) > 50 and np.all(np.diff(t) > 0), path.name
        # 20 Hz (or 10 Hz where downsampled) from the vehicle's own clock: no long gaps.
        assert np.median(np.diff(t)) == pytest.approx(1000 / doc["rate_hz"], abs=15), path.name
        assert np.diff(t).max() < 4 * 1000 / doc["rate_hz"], path.name
        assert path.stat().st_size < 80_000, path.name


def test_envelope_file_is_what_the_recorded_tracks_give(committed):
    rebuilt = json.loads(json.dumps(_bench().build()))
    assert rebuilt == committed


def test_envelope_covers_every_recorded_turn_track(committed):
    envelope = load_envelope("px4")
    assert envelope.firmware_version == committed["firmware_version"]
    assert envelope.params["MPC_ACC_HOR"] == committed["holds_for_params"]["MPC_ACC_HOR"]
    docs = [json.loads(p.read_text()) for p in sorted(TRACKS.glob("px4_turns_*.json"))]
    # Only flights that measure the firmware (README: slowed down, or load below the limit)
    # make the envelope.
    docs = [d for d in docs if _measures_firmware(d, committed)]
    # A (speed, radius) pair with a corner PX4 missed (and came back to) is not used.
    missed = {(e["speed_m_s"], e["acceptance_radius_m"]) for e in committed["corners"]
              if e["missed"]}  # fmt: skip
    docs = [d for d in docs if (d["speed_m_s"], d["acceptance_radius_m"]) not in missed]
    assert envelope.speeds_m_s == tuple(sorted({d["speed_m_s"] for d in docs}))
    assert envelope.radii_m == tuple(sorted({d["acceptance_radius_m"] for d in docs}))
    assert envelope.turns_deg == (30.0, 60.0, 90.0, 135.0)
    for speed, radius in missed:
        # Not answered by its own flights (a faster usable measurement may answer it).
        assert all((speed, turn, radius) not in envelope._table for turn in envelope.turns_deg)
    for doc in docs:
        for turn in envelope.turns_deg:
            # Every recorded corner is answered, by its own measurement.
            envelope.corner(
                speed_m_s=doc["speed_m_s"],
                turn_deg=turn,
                acceptance_radius_m=doc["acceptance_radius_m"],
            )


def _measures_firmware(doc: dict, committed: dict) -> bool:
    """README "Tracking envelope on PX4 SITL": flown slowed down (PX4_SIM_SPEED_FACTOR <= 0.5)
    at any load, or at full speed below the load limit."""
    if doc.get("px4_sim_speed_factor", 1.0) <= 0.5:
        return True
    load = doc.get("load_avg_1m_max")
    return load is not None and load < committed["load_limit_1m"]


def _corner_geometry(doc: dict, turn_deg: float):
    """Planned legs around the corner with `turn_deg`, and the inside wedge, as shapely."""
    points = np.asarray(doc["corners_enu_m"], dtype=float)
    for i in range(1, len(points) - 1):
        a, c, b = points[i - 1], points[i], points[i + 1]
        d_in, d_out = (c - a) / np.linalg.norm(c - a), (b - c) / np.linalg.norm(b - c)
        angle = np.degrees(np.arccos(np.clip(d_in @ d_out, -1, 1)))
        if abs(angle - turn_deg) < 0.5:
            big = 1000.0
            wedge = Polygon([c, c - big * d_in, c - big * d_in + big * d_out, c + big * d_out])
            return LineString([a, c, b]), wedge, c
    raise AssertionError(f"no {turn_deg} degree corner")


def test_corner_deviations_match_shapely_on_the_recorded_tracks(committed):
    bench = _bench()
    checked = 0
    for entry in committed["corners"]:
        doc = json.loads((TRACKS / entry["track"]).read_text())
        _, east, north = bench.track_enu(doc)
        legs, wedge, corner = _corner_geometry(doc, entry["turn_deg"])
        start, end = entry["samples"]
        inside = outside = 0.0
        closest = np.inf
        for e, n in zip(east[start : end + 1], north[start : end + 1], strict=True):
            point = Point(e, n)
            distance = legs.distance(point)
            if wedge.contains(point):
                inside = max(inside, distance)
            else:
                outside = max(outside, distance)
            closest = min(closest, point.distance(Point(corner)))
        assert entry["inside_m"] == pytest.approx(inside, abs=2e-3), entry
        assert entry["outside_m"] == pytest.approx(outside, abs=2e-3), entry
        assert entry["closest_to_corner_m"] == pytest.approx(closest, abs=2e-3), entry
        checked += 1
    excluded = {e["track"] for e in committed["excluded_tracks"]}
    used = [p for p in TRACKS.glob("px4_turns_*.json") if p.name not in excluded]
    assert checked == 4 * len(used)


def test_lookup_is_the_bound_on_the_grid_and_never_below_a_flight(committed):
    envelope = load_envelope("px4")
    missed = {(e["speed_m_s"], e["acceptance_radius_m"]) for e in committed["corners"]
              if e["missed"]}  # fmt: skip
    for entry in committed["corners"]:
        if (entry["speed_m_s"], entry["acceptance_radius_m"]) in missed:
            continue
        got = envelope.corner(
            speed_m_s=entry["speed_m_s"],
            turn_deg=entry["turn_deg"],
            acceptance_radius_m=entry["acceptance_radius_m"],
        )
        cell = next(c for c in committed["corner_bounds"]
                    if (c["speed_m_s"], c["turn_deg"], c["acceptance_radius_m"])
                    == (entry["speed_m_s"], round(entry["turn_deg"]), entry["acceptance_radius_m"]))
        # The cell's bound on the next flight, which no recorded flight of it exceeds.
        assert got.outside_m == cell["outside_m"] >= entry["outside_m"]
        assert got.inside_m == cell["inside_m"] >= entry["inside_m"]
        assert got.max_offset_next_leg_m == cell["max_offset_next_leg_m"]
        assert cell["max_offset_next_leg_m"] >= entry["max_offset_next_leg_m"]
    # Between two measured speeds, turns and radii: answered by the next speed and turn at or
    # above and both radii around it (here the fastest speed, 90 degrees, the widest radii).
    slow, fast = envelope.speeds_m_s[-2:]
    measured_radii = [r for r in envelope.radii_m if (fast, 90.0, r) in envelope._table]
    low, high = measured_radii[-2:] if len(measured_radii) > 1 else measured_radii * 2
    between = envelope.corner(speed_m_s=(slow + fast) / 2, turn_deg=75.0,
                              acceptance_radius_m=(low + high) / 2)  # fmt: skip
    for radius in (low, high):
        measured = envelope.corner(speed_m_s=fast, turn_deg=90.0, acceptance_radius_m=radius)
        assert between.outside_m >= measured.outside_m
        assert between.inside_m >= measured.inside_m
    assert between.worst_m >= max(between.outside_m, between.inside_m)


@pytest.mark.parametrize(
    "corner, words",
    [
        ({"speed_m_s": 12.0, "turn_deg": 90.0, "acceptance_radius_m": 1.0}, "speed 12"),
        ({"speed_m_s": 2.0, "turn_deg": 170.0, "acceptance_radius_m": 1.0}, "turn 170"),
        ({"speed_m_s": 2.0, "turn_deg": 90.0, "acceptance_radius_m": 0.1}, "radius 0.1"),
        ({"speed_m_s": float("nan"), "turn_deg": 90.0, "acceptance_radius_m": 1.0}, "speed_m_s"),
    ],
)
def test_lookup_refuses_beyond_the_measurements(corner, words):
    with pytest.raises(MissionValueError, match=words):
        load_envelope("px4").corner(**corner)


def test_no_envelope_for_an_unmeasured_firmware():
    with pytest.raises(MissionValueError, match="'inav'"):
        load_envelope("inav")
    # The ArduCopter envelope recorded with the same bench is found by its file name.
    assert load_envelope("ardupilot").firmware_version.startswith("ArduCopter 4.7.0")


def test_straight_cross_track_matches_shapely_on_the_first_legs(committed):
    bench = _bench()
    by_speed: dict[float, float] = {}
    for row in committed["straight_legs"]:
        doc = json.loads((TRACKS / row["track"]).read_text())
        _, east, north = bench.track_enu(doc)
        points = np.asarray(doc["corners_enu_m"], dtype=float)
        rows = "hold_corners" if doc.get("hold_s") else "corners"
        first = min(e["samples"][0] for e in committed[rows] if e["track"] == row["track"])
        leg = LineString([points[0], points[1]])
        # Distance to the leg's infinite line, as PX4's cross-track error: extend the leg.
        d = (points[1] - points[0]) / np.linalg.norm(points[1] - points[0])
        line = LineString([points[0] - 100 * d, points[1] + 100 * d])
        worst = max(line.distance(Point(e, n)) for e, n in zip(east[: first + 1],
                                                                north[: first + 1], strict=True))
        assert row["cross_track_m"] == pytest.approx(worst, abs=2e-3), row["track"]
        assert leg.length > 10
        by_speed[row["speed_m_s"]] = max(by_speed.get(row["speed_m_s"], 0.0), worst)
    envelope = load_envelope("px4")
    for speed, worst in by_speed.items():
        assert envelope.straight_m(speed_m_s=speed) == pytest.approx(worst, abs=2e-3)
        # A collinear waypoint is answered by straight flight.
        assert envelope.corner(speed_m_s=speed, turn_deg=0.0, acceptance_radius_m=1.0).worst_m == (
            envelope.straight_m(speed_m_s=speed)
        )


def test_hold_corners_are_looked_up_apart_from_flying_through(committed):
    envelope = load_envelope("px4")
    assert committed["hold_corners"], "no hold tracks recorded"
    assert envelope.hold_s == 1.0
    missed = {(e["speed_m_s"], e["acceptance_radius_m"]) for e in committed["hold_corners"]
              if e["missed"]}  # fmt: skip
    for entry in committed["hold_corners"]:
        if (entry["speed_m_s"], entry["acceptance_radius_m"]) in missed:
            continue
        got = envelope.corner(speed_m_s=entry["speed_m_s"], turn_deg=entry["turn_deg"],
                              acceptance_radius_m=entry["acceptance_radius_m"], hold=True)
        assert got.worst_m >= max(entry["outside_m"], entry["inside_m"],
                                  entry["max_offset_next_leg_m"])  # fmt: skip
        # Flying through the same corner is a different measurement.
        assert envelope.hold_speeds_m_s


def test_only_slowed_or_low_load_flights_measure_the_firmware(committed):
    # README "Tracking envelope on PX4 SITL": a SIH flight at full speed at a 1-minute load
    # average of 2.5 or more (or an unrecorded one) is kept in tests/data/tracks, listed with
    # its reason, and used for no corner, stop or straight leg; one slowed to half speed counts
    # at any load.
    assert committed["load_limit_1m"] == 2.5
    excluded = {e["track"] for e in committed["excluded_tracks"]}
    slowed = 0
    for path in sorted(TRACKS.glob("px4_*.json")):
        if not path.name.startswith(("px4_turns_", "px4_hold_")):
            continue
        doc = json.loads(path.read_text())
        assert (path.name in excluded) == (not _measures_firmware(doc, committed)), path.name
        slowed += doc.get("px4_sim_speed_factor", 1.0) <= 0.5
    assert slowed >= 40  # this round's campaign: fresh PX4 per flight, half speed
    used = {e["track"] for key in ("corners", "hold_corners", "straight_legs")
            for e in committed[key]}  # fmt: skip
    assert used and not used & excluded
    # The excluded tracks are still there, to be looked at.
    assert all((TRACKS / name).is_file() for name in excluded)


def test_bounds_are_prediction_bounds_over_the_flights_of_each_cell(committed):
    """Recomputed here from the per-flight rows with scipy: per cell mean + t(q, df) * s *
    sqrt(1 + 1/n), s pooled over the cells of one speed, never below the worst flight; and
    held out, at most 1 % of corners came above their bound (the quantile's promise)."""
    from scipy import stats

    q = committed["bound_quantile"]
    assert q == 0.995
    rows = committed["corners"]
    cells: dict = {}
    for e in rows:
        key = (e["speed_m_s"], round(e["turn_deg"]), e["acceptance_radius_m"])
        cells.setdefault(key, []).append(e)
    for metric in ("outside_m", "inside_m", "max_offset_next_leg_m"):
        for speed in {k[0] for k in cells}:
            groups = [np.array([e[metric] for e in v]) for k, v in cells.items() if k[0] == speed]
            df = sum(len(g) - 1 for g in groups)
            sd = math.sqrt(sum(((g - g.mean()) ** 2).sum() for g in groups) / df)
            t = stats.t.ppf(q, df)
            for key, flights in cells.items():
                if key[0] != speed:
                    continue
                values = [e[metric] for e in flights]
                expect = max(max(values), np.mean(values) + t * sd * math.sqrt(1 + 1 / len(values)))
                cell = next(c for c in committed["corner_bounds"]
                            if (c["speed_m_s"], c["turn_deg"], c["acceptance_radius_m"]) == key)
                assert cell["flights"] == len(values)
                assert cell[metric] == pytest.approx(expect, abs=1.5e-3), (key, metric)
    held = committed["held_out_check"]
    for part in ("corners", "hold_corners"):
        assert held[part]["corners_checked"] >= 90
        assert held[part]["above_bound"] <= 0.01 * held[part]["corners_checked"]


def test_the_acceptance_radius_floor_excludes_every_radius_that_was_missed(committed):
    floor = committed["acceptance_radius_floor"]
    assert 0.1 in floor["circled_radii_m"]  # 0.1 m made PX4 circle the waypoint
    usable = {tuple(pair) for pair in floor["usable"]}
    for entry in committed["corners"]:
        nominal = entry["leg_at_speed_s"] + entry["speed_m_s"] / 3.0
        missed = entry["leg_s"] is None or entry["leg_s"] > 2 * nominal
        assert entry["missed"] == missed
        if missed:
            assert (entry["speed_m_s"], entry["acceptance_radius_m"]) not in usable
    assert floor["min_acceptance_radius_m"] == min(r for _, r in usable)
    assert not set(floor["circled_radii_m"]) & {r for _, r in usable}
    assert load_envelope("px4").min_acceptance_radius_m == floor["min_acceptance_radius_m"]
