"""`missionctl fly` builds the mission for the vehicle that answers, not for the firmware the
scenario names: each firmware has its own tracking envelope and acceptance-radius rules, so a
PX4-built mission flown on ArduCopter would be checked against the wrong measurements."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

from mavlink_bridge._mavlink import mavutil
from mavlink_bridge.loopback import LoopbackAutopilot
from missionctl import _fly
from missions.scenario import load_scenario, resolve_scenario

REPO = Path(__file__).resolve().parents[2]


class _Planned(Exception):
    """Stops `fly_scenario` once it has planned: what was planned is all this test needs."""


@pytest.mark.parametrize("vehicle", ["px4", "ardupilot"])
def test_fly_plans_for_the_connected_vehicles_firmware(monkeypatch, tmp_path, vehicle):
    scenario = load_scenario(resolve_scenario("warehouse"))
    named = "ardupilot" if vehicle == "px4" else "px4"  # the scenario names the other one
    scenario = replace(scenario, firmware=named)
    planned: list[str] = []

    def plan_scenario(scn, out_dir, **kwargs):
        planned.append(scn.firmware)
        raise _Planned

    monkeypatch.setattr(_fly, "plan_scenario", plan_scenario)
    with LoopbackAutopilot(vehicle, "127.0.0.1:0") as autopilot, pytest.raises(_Planned):
        _fly.fly_scenario(scenario, tmp_path, connect=autopilot.address)
    assert planned == [vehicle]


def test_fly_against_the_ardupilot_sim_sets_wpnav_radius_and_flies_to_the_end(tmp_path):
    """`missionctl fly` on `missionctl sim --profile ardupilot`, both real processes on
    127.0.0.1: fly sets WPNAV_RADIUS (PARAM_SET, confirmed by PARAM_VALUE, as on ArduCopter
    SITL), takes off in GUIDED, flies AUTO to the final LAND and exits 0; the vehicle keeps
    the radius, read back afterwards with pymavlink's own param_fetch_one."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    sim = subprocess.Popen(
        [sys.executable, "-m", "missionctl", "sim", "--profile", "ardupilot", "--listen",
         "127.0.0.1:0", "--map", "warehouse", "--speedup", "5", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env,
    )  # fmt: skip
    try:
        ready = json.loads(sim.stdout.readline())
        fly = subprocess.run(
            [sys.executable, "-m", "missionctl", "fly", "warehouse", "--connect",
             ready["connect"], "--out", str(tmp_path / "out"), "--json"],
            capture_output=True, text=True, cwd=tmp_path, env=env, timeout=300,
        )  # fmt: skip
        assert fly.returncode == 0, fly.stderr
        report = json.loads(fly.stdout)
        assert report["firmware"] == "ardupilot" and report["finished"] and report["verified"]
        radius_cm = report["params"]["WPNAV_RADIUS"]
        assert 5 <= radius_cm <= 100  # the plan's smallest corner radius, in cm
        conn = mavutil.mavlink_connection(ready["connect"], source_system=255,
                                          source_component=190)
        try:
            conn.mav.heartbeat_send(6, 8, 0, 0, 0)
            assert conn.wait_heartbeat(timeout=10) is not None
            conn.param_fetch_one("WPNAV_RADIUS")
            echo = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
        finally:
            conn.close()
        assert echo is not None and echo.param_value == radius_cm
    finally:
        sim.send_signal(signal.SIGTERM)
        try:
            sim.communicate(timeout=30)
        finally:
            if sim.poll() is None:
                sim.kill()
                sim.communicate()
