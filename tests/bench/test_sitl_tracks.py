"""bench/sitl_tracks.py without a SITL: the missions it flies are the ones its tracks record,
their corners turn by the angles the envelope is indexed by, and it refuses to run without a
binary."""

from __future__ import annotations

import importlib.util
import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
TRACKS = REPO / "tests" / "data" / "tracks"


@pytest.fixture(scope="module")
def script():
    spec = importlib.util.spec_from_file_location("sitl_tracks", REPO / "bench/sitl_tracks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("speed", [2.0, 3.0, 5.0, 10.0])
def test_test_legs_turn_by_the_stated_angles_and_leave_time_to_settle(script, speed):
    points = script.turn_polyline(speed)
    turns = []
    for a, c, b in zip(points, points[1:], points[2:], strict=False):
        h1 = math.atan2(c[1] - a[1], c[0] - a[0])
        h2 = math.atan2(b[1] - c[1], b[0] - c[0])
        turns.append(abs(math.degrees((h2 - h1 + math.pi) % (2 * math.pi) - math.pi)))
    assert turns == pytest.approx(list(script.TURNS_DEG), abs=0.01)
    for a, b in itertools.pairwise(points):
        assert math.dist(a, b) >= max(12.0, 4.0 * speed) - 0.01


def test_recorded_turn_tracks_hold_the_mission_the_script_builds(script):
    files = sorted(TRACKS.glob("px4_turns_*.json"))
    assert files
    lat0, lon0 = round(script.HOME[0] * 1e7), round(script.HOME[1] * 1e7)
    for path in files:
        doc = json.loads(path.read_text())
        mission = script.enu_mission(
            [tuple(p) for p in doc["corners_enu_m"]],
            speed_m_s=doc["speed_m_s"],
            radius_m=doc["acceptance_radius_m"],
        )
        rows = [
            [i.seq, int(i.command), i.param1, i.param2, i.x - lat0, i.y - lon0, i.z]
            for i in mission.items
        ]
        assert rows == doc["mission"], path.name
        assert doc["params"]["MPC_XY_CRUISE"] == doc["speed_m_s"], path.name


def test_recorded_arducopter_tracks_hold_the_mission_and_parameters_the_script_sets(script):
    """ArduCopter ignores param2: the radius of a track is the WPNAV_RADIUS the script set
    (cm), its speed WPNAV_SPEED; the mission is the PX4 one numbered for ArduPilot (home row
    at seq 0)."""
    files = sorted(TRACKS.glob("ardupilot_turns_*.json"))
    assert files
    lat0, lon0 = round(script.HOME[0] * 1e7), round(script.HOME[1] * 1e7)
    for path in files:
        doc = json.loads(path.read_text())
        mission = script.enu_mission(
            [tuple(p) for p in doc["corners_enu_m"]],
            speed_m_s=doc["speed_m_s"],
            radius_m=doc["acceptance_radius_m"],
        ).for_upload("ardupilot")
        rows = [
            [i.seq, int(i.command), i.param1, i.param2, i.x - lat0, i.y - lon0, i.z]
            for i in mission.items
        ]
        assert rows == doc["mission"], path.name
        assert doc["params"]["WPNAV_SPEED"] == 100 * doc["speed_m_s"], path.name
        assert doc["params"]["WPNAV_RADIUS"] == 100 * doc["acceptance_radius_m"], path.name
        assert doc["finished"] and len(doc["load_average_before"]) == 3, path.name


def test_without_a_binary_it_exits_2_and_says_why(tmp_path):
    proc = subprocess.run(
        [sys.executable, str(REPO / "bench" / "sitl_tracks.py"), "--px4", str(tmp_path / "px4")],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )
    assert proc.returncode == 2
    assert "no PX4 SITL binary" in proc.stderr
