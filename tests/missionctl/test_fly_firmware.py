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

import numpy as np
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


def _fly_on_the_ardupilot_sim(tmp_path, radius_cm: float):
    """`fly_scenario` (what `missionctl fly --param WPNAV_RADIUS=...` runs) against a
    `missionctl sim --profile ardupilot` process; returns the report."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    sim = subprocess.Popen(
        [sys.executable, "-m", "missionctl", "sim", "--profile", "ardupilot", "--listen",
         "127.0.0.1:0", "--map", "warehouse", "--speedup", "5", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, env=env,
    )  # fmt: skip
    try:
        ready = json.loads(sim.stdout.readline())
        return _fly.fly_scenario(load_scenario(resolve_scenario("warehouse")), None,
                                 connect=ready["connect"], params={"WPNAV_RADIUS": radius_cm})
    finally:
        sim.send_signal(signal.SIGTERM)
        try:
            sim.communicate(timeout=30)
        finally:
            if sim.poll() is None:
                sim.kill()
                sim.communicate()


def _corner_misses_m(report) -> list[float]:
    """How far the flown track (the vehicle's GLOBAL_POSITION_INT) passes from each interior
    waypoint of the planned route, in metres (shapely)."""
    from shapely.geometry import LineString, Point

    plan, track = report.plan, report.flight.trajectory
    cells = np.asarray(plan.georef.geodetic_to_cell(track.lat_deg, track.lon_deg)).reshape(-1, 2)
    line = LineString(cells * plan.grid.resolution_m)
    corners = np.asarray(plan.path.waypoints)[1:-1] * plan.grid.resolution_m
    return [line.distance(Point(xy)) for xy in corners]


def test_wpnav_radius_set_over_mavlink_changes_how_the_sim_flies(tmp_path):
    """ArduCopter blends a waypoint into the next leg within WPNAV_RADIUS: set over MAVLink
    (PARAM_SET) on the simulated vehicle, the radius changes the flown track. 5 cm: every
    corner waypoint is passed closely; 5 m: the corners are cut."""
    tight = _fly_on_the_ardupilot_sim(tmp_path, 5.0)
    wide = _fly_on_the_ardupilot_sim(tmp_path, 500.0)
    for report in (tight, wide):
        assert report.flight.finished and report.verified
    tight_miss, wide_miss = _corner_misses_m(tight), _corner_misses_m(wide)
    assert max(wide_miss) > max(tight_miss) + 0.2, (tight_miss, wide_miss)


@pytest.mark.parametrize("profile", ["ardupilot", "px4"])
def test_the_simulated_vehicles_parameter_table_is_what_its_flight_model_flies_with(profile):
    # The demo's vehicle flies the parameters its envelope was recorded with: a ground station
    # reading the table must see those, not the firmware defaults.
    from mavlink_bridge.loopback import (
        ArduCopterParams,
        FlightParams,
        FlightSimulator,
        PX4Params,
    )
    from missionctl._sim_vehicle import SimulatedVehicle
    from missions import HomePosition
    from missions.firmware import profile_of

    navigator = ({"arducopter": ArduCopterParams(wpnav_speed_m_s=3.0, wpnav_radius_m=0.37)}
                 if profile == "ardupilot" else
                 {"px4": PX4Params(mpc_xy_cruise_m_s=3.0, nav_acc_rad_m=0.37)})  # fmt: skip
    sim = FlightSimulator(home=HomePosition(lat_deg=47.0, lon_deg=8.0),
                          params=FlightParams(profile=profile, **navigator))
    with SimulatedVehicle(profile=profile, listen="127.0.0.1:0", vehicle=sim,
                          signing_key=None, capacity=None, faults=None) as vehicle:
        model = profile_of(profile).params.flight_model_values(vehicle.autopilot.params)
    assert model["cruise_speed_m_s"] == pytest.approx(3.0)
    assert model["acceptance_radius_m"] == pytest.approx(0.37)
