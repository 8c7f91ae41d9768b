"""Fly the planned warehouse mission on real PX4 and ArduPilot SITL and measure the flown path.

PX4 flies the mission the builder makes now (`missionctl plan` of the default demo scenario,
under the measured PX4 tracking envelope); ArduPilot the recorded warehouse plan.

The vehicle's own GLOBAL_POSITION_INT reports (20 Hz) are the trajectory; its clearance is
measured exactly against the real (uninflated) obstacle squares of the map
(`missionctl.pipeline.trajectory_clearance`), and must be at least the drone radius.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mavlink_bridge import MissionClient
from mavlink_bridge.external_flight import fly_uploaded_mission
from missionctl.pipeline import trajectory_clearance
from missions import DEFAULT_SCENARIO, Command, load_scenario, read_mission

pytestmark = pytest.mark.sitl

REPO = Path(__file__).parents[2]
PLAN = REPO / "tests" / "data" / "sitl" / "warehouse.plan"  # `missionctl plan warehouse` + rally


def _world(name: str):
    import planner
    from missionctl._plan_files import georef_for

    scenario = load_scenario(REPO / "sim_configs" / f"{name}.yaml")
    grid = planner.load_map(scenario.map_path, resolution_m=scenario.resolution_m)
    return scenario, grid, georef_for(scenario, grid)


def _built(scenario):
    """The builder's PX4 mission (`missionctl plan`), and its worst case under the envelope."""
    from missionctl.pipeline import plan_scenario

    result = plan_scenario(scenario, None, figure=False)
    return result.mission, result.flown.worst_clearance_m


def _params(sitl, sent) -> dict:
    params = {}
    if sitl.firmware == "ardupilot":
        # What the plan's notes tell an ArduCopter operator: WPNAV_RADIUS = the smallest
        # corner slack (ArduCopter ignores per-waypoint radii), in cm.
        radii = [i.param2 for i in sent.items if i.command == Command.NAV_WAYPOINT and i.seq > 0]
        params["WPNAV_RADIUS"] = max(5.0, round(min(r for r in radii if r > 0) * 100))
    return params


def _fly(sitl, link, sent, plan):
    return fly_uploaded_mission(link, sent, firmware=sitl.firmware, params=_params(sitl, sent))


# Slowed like the flights the PX4 envelope is measured from (a loaded machine's threads run late
# against a full-speed SIH); ArduCopter's SITL is lockstep and ignores it.
@pytest.mark.px4_speed_factor(0.5)
def test_flying_the_planned_mission_keeps_the_drone_radius(sitl):
    if sitl.firmware == "px4":
        # Its start cell is the SITL's home (tests/sitl/conftest.py).
        scenario, grid, georef = _world(DEFAULT_SCENARIO)
        plan, worst = _built(scenario)
    else:
        scenario, grid, georef = _world("warehouse")
        plan, worst = read_mission(PLAN), None
    link = sitl.link()
    client = MissionClient(link)
    result = client.upload(plan)
    assert result.verified
    sent = plan.for_upload(sitl.firmware)
    flight = _fly(sitl, link, sent, plan)
    if not flight.took_off and sitl.firmware == "px4":
        # PX4 1.15 SIH: a fresh boot now and then arms, starts the mission, reports "Takeoff
        # detected" and stays on the ground (7 of 49 starts of bench/sitl_tracks.py this
        # round, at full and half speed). Not what this test measures: one fresh SITL more,
        # said in the output.
        print(f"\n{sitl.firmware}: did not take off ({flight.statustext[-1]}); a fresh SITL")
        sitl.restart()
        link = sitl.link()
        assert MissionClient(link).upload(plan).verified
        flight = _fly(sitl, link, sent, plan)
    assert flight.took_off, flight.statustext[-10:]
    assert flight.finished, (flight.reached, flight.statustext[-10:])
    assert len(flight.trajectory) > 100
    flown = trajectory_clearance(flight.trajectory, grid, georef, edge=scenario.edge)
    print(
        f"\n{sitl.firmware} {sitl.version}: flew {flight.trajectory.horizontal_length_m:.1f} m in "
        f"{flight.seconds:.0f} s, {flown.samples} samples, min flown clearance "
        f"{flown.min_clearance_m:.3f} m at cell {flown.at_xy[0]:.1f},{flown.at_xy[1]:.1f} "
        f"(r = {scenario.drone.radius_m} m, {scenario.name}, worst case under the envelope "
        f"{worst}); params {_params(sitl, sent)}"
    )
    assert not flown.outside_map
    assert flown.min_clearance_m >= scenario.drone.radius_m
