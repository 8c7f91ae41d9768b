"""`fly_uploaded_mission` (``missionctl fly``'s flight driver) against the loopback autopilot.

The real-firmware runs are in tests/sitl (PX4 and ArduCopter SITL); here the same driver flies
the simulated PX4 vehicle (25x real time) so CI checks the arm / start / watch / log loop.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from gcs_fakes import FakeClock

from mavlink_bridge import MissionClient, connect
from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.external_flight import fly_uploaded_mission
from mavlink_bridge.loopback import LoopbackAutopilot
from mavlink_bridge.loopback.flight import FlightParams, FlightSimulator
from missions import read_mission

PLAN = Path(__file__).parents[1] / "data" / "sitl" / "warehouse.plan"


def test_the_driver_arms_starts_and_logs_the_vehicles_own_positions_until_it_lands():
    plan = read_mission(PLAN)
    simulator = FlightSimulator(
        home=plan.planned_home,
        params=FlightParams(profile="px4", cruise_speed_m_s=2.0, time_scale=25.0),
    )
    with (
        LoopbackAutopilot(profile="px4", vehicle=simulator, heartbeat_hz=5.0) as vehicle,
        connect(f"udpout:127.0.0.1:{vehicle.port}") as link,
    ):
        MissionClient(link).upload(plan)
        flight = fly_uploaded_mission(link, plan, firmware="px4", flight_timeout_s=60.0)
    assert flight.finished
    last = len(plan.items) - 1
    assert flight.reached[-1] == last
    track = flight.trajectory
    assert len(track) > 20
    # The logged track is the vehicle's own: it ends where the simulator landed, within the
    # 1e-7 degree resolution of GLOBAL_POSITION_INT (about 1 cm).
    flown = simulator.trajectory()
    assert abs(track.lat_deg[-1] - flown.lat_deg[-1]) < 2e-7
    assert abs(track.lon_deg[-1] - flown.lon_deg[-1]) < 2e-7
    assert np.max(track.alt_m) > 2.0  # it climbed to the 2.5 m cruise altitude


class _ScriptedArduCopter:
    """The far end of a link, scripted after ArduCopter 4.7.0-dev SITL's flight of the warehouse
    mission: commands are ACKed, GUIDED + arm + NAV_TAKEOFF climb at 1 m/s, AUTO walks the
    mission one item every 2 s (MISSION_ITEM_REACHED for waypoints, none for the final LAND),
    and on touchdown it disarms and makes item 1 current again, as the real vehicle did.
    MISSION_CURRENT is sent only once asked for with MAV_CMD_SET_MESSAGE_INTERVAL (42)."""

    def __init__(self, clock: FakeClock, last_seq: int) -> None:
        from gcs_fakes import wire

        from mavlink_bridge.transfer import Target

        self._wire = wire
        self.clock = clock
        self.target = Target(system=1, component=1)
        self.url = "scripted:arducopter"
        self._enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self._gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self.last_seq = last_seq
        self.queue: list = []
        self.mode, self.armed, self.alt_m, self.climb_to = 0, False, 0.0, 0.0
        self.current, self.current_rate_s = 1, None
        self._next_item_at = self._next_hb = self._next_pos = self._next_current = 0.0

    def _out(self, message) -> None:
        self.queue.append(self._wire(message, self._enc))

    def send(self, message) -> None:
        msg = self._wire(message, self._gcs)
        if msg.get_type() == "PARAM_SET":
            self._out(mavlink.MAVLink_param_value_message(
                msg.param_id.encode(), msg.param_value, msg.param_type, 1, 0))  # fmt: skip
        if msg.get_type() != "COMMAND_LONG":
            return
        if msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL and int(msg.param1) == 42:
            self.current_rate_s = msg.param2 / 1e6
        elif msg.command == mavlink.MAV_CMD_DO_SET_MODE:
            self.mode = int(msg.param2)
            self._next_item_at = self.clock() + 2.0
        elif msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = msg.param1 > 0.5
        elif msg.command == mavlink.MAV_CMD_NAV_TAKEOFF:
            self.climb_to = msg.param7
        self._out(mavlink.MAVLink_command_ack_message(msg.command, 0))

    def recv(self, timeout_s: float):
        if self.queue:
            return self.queue.pop(0)
        self.clock.advance(min(timeout_s, 0.05))
        now = self.clock()
        if self.armed:
            target = 0.0 if self.mode == 3 and self.current == self.last_seq else self.climb_to
            self.alt_m += max(-0.05, min(0.05, target - self.alt_m))
            if self.mode == 3 and self.alt_m <= 0.0 and self.current == self.last_seq:
                self.armed, self.current = False, 1  # disarmed on the ground, item 1 current
            elif self.mode == 3 and now >= self._next_item_at and self.current < self.last_seq:
                self._out(mavlink.MAVLink_mission_item_reached_message(self.current))
                self.current += 1
                self._next_item_at = now + 2.0
        if now >= self._next_hb:
            base = 89 | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            self._out(mavlink.MAVLink_heartbeat_message(2, 3, base, self.mode, 4, 3))
            self._next_hb = now + 1.0
        if now >= self._next_pos:
            self._out(mavlink.MAVLink_global_position_int_message(
                int(now * 1000) % 2**32, 473978297, 85456238, 488000 + int(self.alt_m * 1000),
                int(self.alt_m * 1000), 0, 0, 0, 0))  # fmt: skip
            self._next_pos = now + 0.05
        if self.current_rate_s and now >= self._next_current:
            self._out(mavlink.MAVLink_mission_current_message(self.current))
            self._next_current = now + self.current_rate_s
        return self.queue.pop(0) if self.queue else None


def test_the_arducopter_path_ends_at_the_disarm_after_its_final_land():
    """GUIDED, arm, NAV_TAKEOFF, AUTO; the mission ends in LAND, for which ArduCopter sends no
    MISSION_ITEM_REACHED and, as it disarms, makes item 1 current again (SITL): the flight
    is finished there, not after the time limit."""
    plan = read_mission(PLAN).for_upload("ardupilot")
    clock = FakeClock()
    vehicle = _ScriptedArduCopter(clock, last_seq=len(plan.items) - 1)
    flight = fly_uploaded_mission(
        vehicle, plan, firmware="ardupilot", params={"WPNAV_RADIUS": 46},
        flight_timeout_s=600.0, clock=clock,
    )  # fmt: skip
    assert flight.finished
    assert flight.reached[-1] == len(plan.items) - 2  # the item before LAND
    assert vehicle.current == 1 and not vehicle.armed
    assert flight.seconds < 100.0  # 11 items at 2 s each and the climb / descent, not 600 s
    assert np.max(flight.trajectory.alt_m) >= 0.9 * plan.items[1].z
