"""Fly the mission already on a vehicle (a real SITL or an aircraft) and log where it went.

`fly_uploaded_mission` is the ground station's part of a flight: it asks for
GLOBAL_POSITION_INT at 20 Hz (``MAV_CMD_SET_MESSAGE_INTERVAL``), arms, starts the mission the way
each firmware wants it, and records the vehicle's own position reports until the last item is
reached and the vehicle has landed and disarmed (or the time is up). The result's `Trajectory`
is measured against the map with `missionctl.pipeline.trajectory_clearance`.

- PX4: arm (retried while the preflight checks still refuse, e.g. the EKF has no position yet),
  then ``MAV_CMD_MISSION_START``; the mission's NAV_TAKEOFF takes it up.
- ArduCopter: GUIDED, arm, ``MAV_CMD_NAV_TAKEOFF`` to the mission's takeoff altitude, then
  AUTO once there (ArduCopter does not take off from the ground in AUTO without a pilot's
  throttle). Optional parameters (e.g. ``WPNAV_RADIUS`` from the mission notes) are set first
  with PARAM_SET and confirmed by their PARAM_VALUE.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge._trajectory import Trajectory
from mavlink_bridge.errors import CommandRejected, LinkError, TransferTimeout
from missions.firmware import profile_of
from missions.items import Command
from missions.mission import Mission

__all__ = ["ExternalFlight", "FlightWatch", "fly_uploaded_mission"]

_ACCEPTED = (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS)
_EARTH_RADIUS_M = 6378137.0


@dataclass(frozen=True, kw_only=True)
class ExternalFlight:
    """What the vehicle reported while flying.

    Attributes
    ----------
    trajectory : Trajectory
        GLOBAL_POSITION_INT samples while armed (time from the first sample, relative
        altitude, east / north from the first sample).
    reached : tuple of int
        MISSION_ITEM_REACHED seqs in the order reported.
    finished : bool
        The last item was reached (for a mission ending in LAND / RTL: it was current, or
        the item before it was reached, and the vehicle disarmed after flying).
    seconds : float
        Wall time from arming to the end.
    took_off : bool
        False: still on the ground `takeoff_timeout_s` after arming (the flight was given up).
    statustext : tuple of str
        The vehicle's STATUSTEXT messages during the flight.
    """

    trajectory: Trajectory
    reached: tuple[int, ...]
    finished: bool
    seconds: float
    statustext: tuple[str, ...] = ()
    took_off: bool = True


class FlightWatch:
    """What a ground station knows of a flight from the vehicle's messages: give it every
    message the link delivers (`observe`; also while commands are being acknowledged, so
    nothing sent meanwhile is missed) and ask `mission_finished`."""

    def __init__(
        self, link, clock: Callable[[], float], on_message: Callable[[object], None] | None = None
    ) -> None:
        self.link = link
        self.clock = clock
        self.on_message = on_message
        self.target = link.target
        self.samples: list[tuple[float, float, float, float]] = []
        self.reached: list[int] = []
        self.texts: list[str] = []
        self.armed = False
        self.was_armed = False
        self.current_seq: int | None = None
        self.ever_current: set[int] = set()  # every seq MISSION_CURRENT reported while armed
        self.relative_alt_m = 0.0
        self.mode = -1

    def observe(self, message) -> None:
        if self.on_message is not None:
            self.on_message(message)
        kind = message.get_type()
        if message.get_srcSystem() != self.target.system:
            return
        if kind == "GLOBAL_POSITION_INT":
            self.relative_alt_m = message.relative_alt / 1000.0
            if self.armed:
                self.samples.append(
                    (self.clock(), message.lat / 1e7, message.lon / 1e7, self.relative_alt_m)
                )
        elif kind == "HEARTBEAT" and message.get_srcComponent() == self.target.component:
            self.armed = bool(message.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.was_armed = self.was_armed or self.armed
            self.mode = int(message.custom_mode)
        elif kind == "MISSION_CURRENT":
            self.current_seq = int(message.seq)
            if self.armed:
                self.ever_current.add(self.current_seq)
        elif kind == "MISSION_ITEM_REACHED":
            if not self.reached or self.reached[-1] != message.seq:
                self.reached.append(int(message.seq))
        elif kind == "STATUSTEXT":
            self.texts.append(str(message.text))

    def mission_finished(self, mission: Mission) -> bool:
        """Whether the vehicle has flown `mission` (numbered as uploaded) to its end.

        A mission ending in LAND / RTL: its last item was current while armed, or it or the
        item before it was reached, and the vehicle disarmed after flying. Neither firmware
        reports MISSION_ITEM_REACHED for its final LAND, and ArduCopter 4.7 makes item 1
        current again as it disarms (seen on SITL), so "current now" is not enough. Judged
        from several kinds of message, each sent more than once (MISSION_CURRENT and
        HEARTBEAT are periodic), a lossy link does not hide the end. Otherwise: the last
        item's MISSION_ITEM_REACHED.
        """
        last_seq = len(mission.items) - 1
        lands = bool(mission.items) and mission.items[-1].command in (
            Command.NAV_LAND,
            Command.NAV_RETURN_TO_LAUNCH,
        )
        if not lands:
            return last_seq in self.reached
        at_end = (
            last_seq in self.reached
            or last_seq in self.ever_current
            or (last_seq - 1) in self.reached
        )
        return at_end and self.was_armed and not self.armed

    def pump(self, seconds: float) -> None:
        deadline = self.clock() + seconds
        while (remaining := deadline - self.clock()) > 0:
            message = self.link.recv(min(remaining, 0.1))
            if message is not None:
                self.observe(message)

    def command(self, command: int, *params: float, timeout_s: float = 1.5) -> int:
        """COMMAND_LONG until its COMMAND_ACK; returns the MAV_RESULT."""
        values = [*params, *([0.0] * (7 - len(params)))]
        for confirmation in range(4):
            self.link.send(
                mavlink.MAVLink_command_long_message(
                    self.target.system, self.target.component, command, confirmation, *values
                )
            )
            deadline = self.clock() + timeout_s
            while (remaining := deadline - self.clock()) > 0:
                message = self.link.recv(min(remaining, 0.1))
                if message is None:
                    continue
                self.observe(message)
                if message.get_type() == "COMMAND_ACK" and message.command == command:
                    return int(message.result)
        raise TransferTimeout(
            f"no COMMAND_ACK for command {command} after 4 tries",
            operation="command",
            step=f"COMMAND_ACK for {command}",
            retries=3,
        )

    def command_until_accepted(self, command: int, *params: float, limit_s: float) -> None:
        """Retry a command the vehicle refuses while it is not ready yet (arming, modes)."""
        deadline = self.clock() + limit_s
        while True:
            result = self.command(command, *params)
            if result in _ACCEPTED:
                return
            if self.clock() > deadline:
                raise CommandRejected(command=command, result=result)
            self.pump(1.0)

    def set_param(self, name: str, value: float, timeout_s: float = 10.0) -> None:
        """PARAM_SET until a PARAM_VALUE confirms `value`."""
        self._param(name, value, timeout_s)

    def read_param(self, name: str, timeout_s: float = 10.0) -> float:
        """PARAM_REQUEST_READ until the vehicle answers with PARAM_VALUE."""
        return self._param(name, None, timeout_s)

    def _param(self, name: str, value: float | None, timeout_s: float) -> float:
        deadline = self.clock() + timeout_s
        raw = name.encode()
        while self.clock() < deadline:
            if value is None:
                request = mavlink.MAVLink_param_request_read_message(
                    self.target.system, self.target.component, raw, -1
                )
            else:
                request = mavlink.MAVLink_param_set_message(
                    self.target.system, self.target.component, raw, float(value),
                    mavlink.MAV_PARAM_TYPE_REAL32,
                )  # fmt: skip
            self.link.send(request)
            until = self.clock() + 1.0
            while (remaining := until - self.clock()) > 0:
                message = self.link.recv(min(remaining, 0.1))
                if message is None:
                    continue
                self.observe(message)
                if message.get_type() != "PARAM_VALUE" or message.param_id != name:
                    continue
                got = float(message.param_value)
                if value is None or math.isclose(got, value, rel_tol=1e-6, abs_tol=1e-6):
                    return got
        wanted = "an answer" if value is None else f"{value:g}"
        raise LinkError(f"{name} = {wanted} was not confirmed by PARAM_VALUE", url=self.link.url)


def _takeoff_alt_m(mission: Mission) -> float:
    for item in mission.items:
        if item.command == Command.NAV_TAKEOFF:
            return float(item.z)
    waypoints = [i.z for i in mission.items if i.command == Command.NAV_WAYPOINT and i.seq > 0]
    return float(waypoints[0]) if waypoints else 5.0


def fly_uploaded_mission(
    link,
    mission: Mission,
    *,
    firmware: str,
    params: Mapping[str, float] | None = None,
    ready_timeout_s: float = 120.0,
    flight_timeout_s: float = 600.0,
    takeoff_timeout_s: float = 90.0,
    clock: Callable[[], float] = time.monotonic,
    on_message: Callable[[object], None] | None = None,
) -> ExternalFlight:
    """Arm, start and watch the mission `mission` that the vehicle holds (upload it first).

    Parameters
    ----------
    link : MavlinkLink
        Connected to the vehicle (``link.target`` set).
    mission : Mission
        What was uploaded, numbered for `firmware` (for the takeoff altitude, the last seq and
        whether it ends on the ground).
    firmware : {"px4", "ardupilot"}
    params : mapping, optional
        Parameters set (and confirmed) before arming.
    ready_timeout_s : float
        How long arming may be refused while the vehicle gets ready (GPS, EKF).
    flight_timeout_s : float
        From arming to the end of the mission.
    takeoff_timeout_s : float
        From arming to half the takeoff altitude: a vehicle still on the ground then has not
        taken off (seen on PX4 1.15 SIH: a fresh boot now and then arms, starts the mission,
        reports "Takeoff detected" and stays on the ground); the result says so
        (``took_off`` False, not finished) instead of waiting out `flight_timeout_s`.
    on_message : callable, optional
        Called with every message received during the flight (e.g. to keep the vehicle's own
        ``time_boot_ms`` of each position report, as bench/sitl_tracks.py does).

    Raises
    ------
    CommandRejected
        The vehicle still refused to arm or start after `ready_timeout_s`.
    TransferTimeout, LinkError
    """
    flight = FlightWatch(link, clock, on_message)
    # GLOBAL_POSITION_INT (33) every 50 ms. A vehicle that refuses keeps its own rate (the
    # samples are then sparser, which the clearance measurement between them tolerates).
    flight.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 50_000)
    # MISSION_CURRENT (42) twice a second: ArduCopter sends it only at its stream rates (none
    # on a SITL's SERIAL0 by default), and the final LAND is seen only as the current item.
    flight.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 42, 500_000)
    for name, value in (params or {}).items():
        flight.set_param(name, value)
    arm = (mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
    profile = profile_of(firmware)
    if not profile.takes_off_in_auto:  # ArduCopter: GUIDED, arm, take off, then AUTO
        flight.command_until_accepted(
            mavlink.MAV_CMD_DO_SET_MODE, 1.0, profile.custom_modes["guided"],
            limit_s=ready_timeout_s,
        )
        flight.command_until_accepted(*arm, limit_s=ready_timeout_s)
        started = clock()
        altitude = _takeoff_alt_m(mission)
        flight.command_until_accepted(
            mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude, limit_s=10.0
        )
        deadline = clock() + 60.0
        while flight.relative_alt_m < 0.9 * altitude and clock() < deadline:
            flight.pump(0.2)
        flight.command_until_accepted(
            mavlink.MAV_CMD_DO_SET_MODE, 1.0, profile.custom_modes["auto"], limit_s=10.0
        )
    else:
        flight.command_until_accepted(*arm, limit_s=ready_timeout_s)
        started = clock()
        flight.command_until_accepted(mavlink.MAV_CMD_MISSION_START, 0, 0, limit_s=10.0)
    finished = False
    deadline = started + flight_timeout_s
    climbed = False
    half_takeoff_m = 0.5 * _takeoff_alt_m(mission)
    while clock() < deadline:
        flight.pump(0.2)
        climbed = climbed or flight.relative_alt_m >= half_takeoff_m
        if not climbed and clock() - started > takeoff_timeout_s:
            return ExternalFlight(
                trajectory=_trajectory(flight.samples), reached=tuple(flight.reached),
                finished=False, seconds=clock() - started,
                statustext=(*flight.texts, f"did not climb to half the takeoff altitude within "
                            f"{takeoff_timeout_s:g} s of arming"),
                took_off=False,
            )  # fmt: skip
        if flight.mission_finished(mission):
            finished = True
            break
    return ExternalFlight(
        trajectory=_trajectory(flight.samples),
        reached=tuple(flight.reached),
        finished=finished,
        seconds=clock() - started,
        statustext=tuple(flight.texts),
    )


def _trajectory(samples: list[tuple[float, float, float, float]]) -> Trajectory:
    data = np.asarray(samples, dtype=np.float64).reshape(-1, 4)
    time_s, lat, lon, alt = data.T
    if len(data):
        time_s = time_s - time_s[0]
    lat0 = lat[0] if len(data) else 0.0
    lon0 = lon[0] if len(data) else 0.0
    east = np.radians(lon - lon0) * _EARTH_RADIUS_M * math.cos(math.radians(lat0))
    north = np.radians(lat - lat0) * _EARTH_RADIUS_M
    return Trajectory(time_s=time_s, lat_deg=lat, lon_deg=lon, alt_m=alt, east_m=east,
                      north_m=north)
