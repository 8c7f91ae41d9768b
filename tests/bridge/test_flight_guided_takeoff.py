"""ArduCopter's GUIDED takeoff on the simulated vehicle (``Mode::do_user_takeoff``): what
`missionctl fly` does on ArduCopter (GUIDED, arm, MAV_CMD_NAV_TAKEOFF, then AUTO)."""

from __future__ import annotations

import math

import pytest
from test_flight import ARM, HOME, Flight, square_mission, store_with

from mavlink_bridge.loopback.flight import ARDUCOPTER_MODES, FlightParams, FlightSimulator

SET_MODE, TAKEOFF = 176, 22
ACCEPTED, FAILED = 0, 4


def _takeoff(alt_m: float) -> tuple:
    return (0, 0, 0, 0, 0, 0, alt_m)


def _mode(name: str) -> tuple:
    return (1, ARDUCOPTER_MODES[name], 0, 0, 0, 0, 0)


def test_guided_takeoff_climbs_over_home_and_auto_then_flies_the_mission():
    sim = FlightSimulator(home=HOME, params=FlightParams(profile="ardupilot"))
    store = store_with(square_mission(ardupilot=True))
    flight = Flight(sim, store)
    assert sim.on_command(SET_MODE, _mode("GUIDED"), store) == ACCEPTED
    assert sim.on_command(TAKEOFF, _takeoff(4.0), store) == FAILED  # not armed yet
    assert sim.on_command(400, ARM, store) == ACCEPTED
    assert sim.on_command(TAKEOFF, _takeoff(4.0), store) == ACCEPTED
    flight.run(until=lambda s: s.position_enu_m[2] >= 3.9, limit_s=30)
    east, north, _ = sim.position_enu_m
    assert math.hypot(east, north) < 0.05 and sim.mode == "GUIDED"
    # It holds there (no mission item runs in GUIDED) ...
    flight.run(until=lambda s: s.sim_time_s > 10.0, limit_s=30)
    assert sim.position_enu_m[2] == pytest.approx(4.0, abs=0.1)
    assert flight.of_type("MISSION_ITEM_REACHED") == []
    # ... and a second takeoff in the air is refused (ArduCopter needs land_complete).
    assert sim.on_command(TAKEOFF, _takeoff(8.0), store) == FAILED
    assert sim.on_command(SET_MODE, _mode("AUTO"), store) == ACCEPTED
    flight.run()
    assert [m.seq for m in flight.of_type("MISSION_ITEM_REACHED")] == [1, 2, 3, 4, 5, 6]
    assert not sim.armed and sim.landed


def test_takeoff_is_refused_outside_a_user_takeoff_mode():
    sim = FlightSimulator(home=HOME, params=FlightParams(profile="ardupilot"))
    store = store_with(square_mission(ardupilot=True))
    assert sim.on_command(400, ARM, store) == ACCEPTED  # STABILIZE: no user takeoff
    assert sim.on_command(TAKEOFF, _takeoff(4.0), store) == FAILED
    assert sim.on_command(SET_MODE, _mode("GUIDED"), store) == ACCEPTED
    assert sim.on_command(TAKEOFF, _takeoff(0.0), store) == FAILED  # not above the vehicle
    assert sim.on_command(TAKEOFF, _takeoff(math.nan), store) == FAILED


def test_px4_takes_no_guided_takeoff_here():
    # PX4 takes off from its mission (MISSION_START); the command is not modelled for it.
    sim = FlightSimulator(home=HOME, params=FlightParams(profile="px4"))
    store = store_with(square_mission())
    assert sim.on_command(400, ARM, store) == ACCEPTED
    assert sim.on_command(TAKEOFF, _takeoff(4.0), store) is None  # the autopilot: UNSUPPORTED
