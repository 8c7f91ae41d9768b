"""A real planner result on a shared MovingAI map becomes a mission, in every format."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pymavlink import mavwp

import planner
from missions import (
    Command,
    FlightSettings,
    GeoReference,
    build_mission,
    plan_legs,
    read_mission,
    write_mission,
)
from planner import DroneSpec, OccupancyGrid

from ._helpers import MOVINGAI_GOAL, MOVINGAI_START, brute_force_safe_radius, movingai_world


@pytest.fixture(scope="module")
def world(movingai_dir):
    inflated, georef, drone = movingai_world(movingai_dir)
    path = planner.plan_path(inflated, MOVINGAI_START, MOVINGAI_GOAL)
    return inflated, georef, drone, path


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_movingai_plan_round_trips_through_every_format(tmp_path, world, firmware):
    inflated, georef, drone, path = world
    mission = build_mission(
        path,
        inflated,
        georef,
        drone,
        FlightSettings(cruise_alt_m=20, cruise_speed_m_s=5, firmware=firmware, fence="obstacles"),
    )
    waypoints = [i for i in mission.items if i.command == Command.NAV_WAYPOINT and i.frame == 3]
    assert len(waypoints) == len(path.waypoints) - 1
    # The mission flies the planned polyline: back to cells, within degE7 (1.1 cm) rounding.
    lat = np.array([i.x / 1e7 for i in waypoints])
    lon = np.array([i.y / 1e7 for i in waypoints])
    np.testing.assert_allclose(georef.geodetic_to_cell(lat, lon), path.waypoints[1:], atol=0.05)
    for fmt in (".plan", ".waypoints", ".geojson"):
        target = tmp_path / f"den312d{fmt}"
        write_mission(mission, target)
        back = read_mission(target, firmware=firmware)
        assert back.items == mission.items
        assert back.planned_home == mission.planned_home
        if fmt != ".waypoints":
            assert back.fence == mission.fence
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(tmp_path / "den312d.waypoints")) == len(
        mission.for_firmware("ardupilot").items
    )


def test_every_acceptance_radius_keeps_a_corner_cutting_drone_clear(world):
    inflated, georef, drone, path = world
    mission = build_mission(
        path, inflated, georef, drone, FlightSettings(cruise_alt_m=20, cruise_speed_m_s=5)
    )
    radii = [i.param2 for i in mission.items if i.command == Command.NAV_WAYPOINT]
    wp = path.waypoints
    for k in range(1, len(wp) - 1):
        safe = brute_force_safe_radius(inflated, wp[k - 1], wp[k], wp[k + 1], drone.radius_m)
        assert radii[k - 1] <= max(safe, 0.1) + 1e-6


def test_multi_leg_route_is_planned_leg_by_leg_and_joined(world):
    inflated, georef, drone, path = world
    middle = tuple(int(v) for v in path.cells[len(path.cells) // 2])
    legs = plan_legs(inflated, MOVINGAI_START, [middle, MOVINGAI_GOAL])
    assert len(legs) == 2
    assert tuple(legs[0].waypoints[-1]) == middle == tuple(legs[1].waypoints[0])
    mission = build_mission(
        legs,
        inflated,
        georef,
        drone,
        FlightSettings(cruise_alt_m=20, cruise_speed_m_s=5, hold_s=3.0, end_action="loiter"),
    )
    waypoints = [i for i in mission.items if i.command == Command.NAV_WAYPOINT]
    assert len(waypoints) == len(legs[0].waypoints) - 1 + len(legs[1].waypoints) - 1
    positions = [(i.x, i.y) for i in waypoints]
    assert all(a != b for a, b in itertools.pairwise(positions))
    holds = [i.param1 for i in waypoints]
    join = len(legs[0].waypoints) - 2
    assert holds[join] == 3.0 and sum(holds) == 3.0
    assert mission.items[-1].command == Command.NAV_LOITER_UNLIM


def test_plan_legs_reports_the_failing_leg(world):
    inflated, _, _, _ = world
    blocked_cell = tuple(int(v) for v in np.argwhere(inflated.grid.blocked)[0][::-1])
    with pytest.raises(planner.PlannerError):
        plan_legs(inflated, MOVINGAI_START, [MOVINGAI_GOAL, blocked_cell])


@st.composite
def _worlds(draw):
    size = 16
    blocked = np.zeros((size, size), dtype=bool)
    for _ in range(draw(st.integers(2, 6))):
        x, y = draw(st.integers(3, size - 5)), draw(st.integers(0, size - 2))
        w, h = draw(st.integers(1, 5)), draw(st.integers(1, 5))
        blocked[y : y + h, x : x + w] = True
    resolution = draw(st.sampled_from([0.5, 1.0]))
    drone = DroneSpec(radius_m=draw(st.floats(0.1, 0.6)), safety_margin_m=0.2)
    # Start on the west side, goal on the east: routes then turn around the obstacles.
    free = np.argwhere(~blocked)
    west, east = free[free[:, 1] <= 3], free[free[:, 1] >= size - 4]
    assume(len(west) and len(east))
    start = tuple(int(v) for v in west[draw(st.integers(0, len(west) - 1))][::-1])
    goal = tuple(int(v) for v in east[draw(st.integers(0, len(east) - 1))][::-1])
    return blocked, resolution, drone, start, goal, draw(st.sampled_from(["local", "uniform"]))


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(world=_worlds())
def test_acceptance_radii_are_safe_on_random_maps(world):
    blocked, resolution, drone, start, goal, mode = world
    inflated = planner.inflate(OccupancyGrid(blocked=blocked, resolution_m=resolution), drone, mode)
    try:
        path = planner.plan_path(inflated, start, goal)
    except planner.PlannerError:
        assume(False)
    georef = GeoReference.for_grid(inflated, origin_lat_deg=10.0, origin_lon_deg=20.0)
    settings_ = FlightSettings(cruise_alt_m=5, cruise_speed_m_s=2, fence="none")
    mission = build_mission(path, inflated, georef, drone, settings_)
    radii = [i.param2 for i in mission.items if i.command == Command.NAV_WAYPOINT]
    wp = path.waypoints
    for k in range(1, len(wp) - 1):
        safe = brute_force_safe_radius(inflated, wp[k - 1], wp[k], wp[k + 1], drone.radius_m)
        if radii[k - 1] > safe + 1e-6:
            # Only allowed when the floor forced it, and then the user is told.
            assert radii[k - 1] == pytest.approx(settings_.min_acceptance_radius_m)
            assert any(n.startswith(f"WARNING waypoint seq {k + 1}:") for n in mission.notes)
