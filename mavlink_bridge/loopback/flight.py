"""A simulated multicopter that flies the mission stored in the loopback autopilot.

`FlightSimulator` implements `mavlink_bridge.loopback.vehicle.VehicleModel`: plug it into a
`LoopbackAutopilot` and a ground station can arm it (``MAV_CMD_COMPONENT_ARM_DISARM``), start
the mission (``MAV_CMD_MISSION_START``, or a mode change to PX4 AUTO.MISSION / ArduCopter AUTO)
and watch it fly: ``GLOBAL_POSITION_INT``, ``MISSION_CURRENT``, ``MISSION_ITEM_REACHED``,
``EXTENDED_SYS_STATE`` and the autopilot's ``HEARTBEAT`` with the right modes.

The vehicle moves in a local east/north/up frame at home. Waypoints are flown by the
firmware's own navigator, ported from its source and fed with its parameters: ArduCopter's
S-curve legs blended at fast waypoints (`mavlink_bridge.loopback._arducopter_nav`,
`ArduCopterParams`) or PX4's position smoothing through the acceptance circle
(`mavlink_bridge.loopback._px4_nav`, `PX4Params`), each with its position controller and the
SITL airframe's drag; README "Simulated flight" says how closely they match recorded SITL
flights. Takeoff, landing and RTL use a simpler point-mass guidance (speed and acceleration
limits, `mavlink_bridge.loopback._flight_guidance`). A waypoint is reached as the firmware
decides: PX4 inside the acceptance radius (``param2`` when > 0.01 m, else ``NAV_ACC_RAD``);
ArduCopter when its leg's profile is finished (and, before a stop, within ``WPNAV_RADIUS``,
which it uses for every waypoint), holding integer seconds. This module is the vehicle:
commands, modes, mission sequencing and telemetry.

Simplifications, on purpose: no wind, sensor noise, battery or failsafes; no auto-disarm
before takeoff (PX4 ``COM_DISARM_PRFLT``); RTL returns at the current altitude instead of
climbing to ``RTL_RETURN_ALT`` / ``RTL_ALT`` first (the map is the obstacle layer at cruise
height, so a straight RTL through obstacles shows up as a clearance failure, which is the
point); ``MISSION_ITEM_REACHED`` is sent for every item as it completes, DO items included
(ArduPilot reports navigation items only); DO items run when the sequence reaches them
(ArduPilot starts those after a navigation item as that item starts), and on the
``ardupilot`` profile a ``DO_CHANGE_SPEED`` applies from the next leg (ArduCopter's mid-leg
``SCurve::set_speed_max`` is not ported).

Time: the model integrates with a fixed physics step, driven by the clock the autopilot passes
to `tick`; ``time_scale`` > 1 simulates faster than real time. With a fake clock the flight is
fully deterministic. The flown `Trajectory` is recorded for `trajectory_clearance`, which
measures the minimum continuous clearance of the flown path against the real (uninflated)
obstacles of the map.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np
import pymap3d

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge._trajectory import Trajectory
from mavlink_bridge.errors import BridgeValueError
from mavlink_bridge.loopback._arducopter_nav import ArduCopterNav, ArduCopterParams
from mavlink_bridge.loopback._flight_guidance import (
    NavTarget,
    at_xy,
    corner_speed,
    hold_velocity,
    integrate,
    integrate_vertical,
    track_velocity,
    vertical_speed,
)
from mavlink_bridge.loopback._px4_nav import PX4Nav, PX4Params
from mavlink_bridge.loopback.vehicle import (
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_STATE_ACTIVE,
    MAV_STATE_STANDBY,
    HeartbeatState,
    MissionStore,
)
from missions.firmware import FIRMWARES, profile_of, stored_param
from missions.items import Command, Frame, MissionItem, MissionType
from missions.mission import HomePosition

__all__ = [
    "ARDUCOPTER_MODES",
    "PX4_MODES",
    "ArduCopterParams",
    "FlightParams",
    "FlightSimulator",
    "PX4Params",
    "Trajectory",
    "px4_custom_mode",
]

# MAV_CMD / MAV_RESULT values the model handles (pymavlink names them; spelled here so the
# table reads without the generated module open).
_CMD_ARM_DISARM = 400
_CMD_MISSION_START = 300
_CMD_DO_SET_MODE = 176
_CMD_NAV_RTL = 20
_CMD_NAV_LAND = 21
_CMD_NAV_TAKEOFF = 22
# ArduCopter modes whose Mode::has_user_takeoff is true (of the modes modelled here).
_ARDUCOPTER_USER_TAKEOFF_MODES = ("GUIDED", "LOITER")
_ARM_FORCE_MAGIC = 21196  # param2 that forces a disarm in the air, as PX4 and ArduPilot use
_RESULT_ACCEPTED = 0
_RESULT_TEMPORARILY_REJECTED = 1
_RESULT_DENIED = 2
_RESULT_UNSUPPORTED = 3
_RESULT_FAILED = 4

_MODE_FLAG_STABILIZE = 16
_MODE_FLAG_GUIDED = 8
_MODE_FLAG_AUTO = 4

_LANDED_ON_GROUND = 1
_LANDED_IN_AIR = 2
_LANDED_TAKEOFF = 3
_LANDED_LANDING = 4

_MISSION_STATE_NO_MISSION = 1
_MISSION_STATE_NOT_STARTED = 2
_MISSION_STATE_ACTIVE = 3
_MISSION_STATE_PAUSED = 4
_MISSION_STATE_COMPLETE = 5


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """PX4's HEARTBEAT ``custom_mode``: ``main_mode << 16 | sub_mode << 24``.

    >>> px4_custom_mode(4, 4) == (4 << 16) | (4 << 24)  # AUTO.MISSION
    True
    """
    return (int(main_mode) << 16) | (int(sub_mode) << 24)


# PX4 main mode 4 = AUTO with sub modes 2 TAKEOFF, 3 LOITER, 4 MISSION, 5 RTL, 6 LAND;
# main mode 3 = POSCTL.
PX4_MODES = {
    "POSCTL": px4_custom_mode(3),
    "AUTO.TAKEOFF": px4_custom_mode(4, 2),
    "AUTO.LOITER": px4_custom_mode(4, 3),
    "AUTO.MISSION": px4_custom_mode(4, 4),
    "AUTO.RTL": px4_custom_mode(4, 5),
    "AUTO.LAND": px4_custom_mode(4, 6),
}
# ArduCopter flight mode numbers (its HEARTBEAT custom_mode).
ARDUCOPTER_MODES = {"STABILIZE": 0, "AUTO": 3, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9}

# Items that move the vehicle; everything else (DO_*, unknown commands) is executed at once.
_NAV_COMMANDS = {
    Command.NAV_WAYPOINT,
    Command.NAV_TAKEOFF,
    Command.NAV_LAND,
    Command.NAV_RETURN_TO_LAUNCH,
    Command.NAV_LOITER_UNLIM,
}
_GLOBAL_FRAMES = {Frame.GLOBAL, Frame.GLOBAL_INT}
_RELATIVE_FRAMES = {Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT}


@dataclass(frozen=True, kw_only=True)
class FlightParams:
    """Performance and autopilot parameters of the simulated vehicle.

    Parameters
    ----------
    profile : str
        ``"px4"`` or ``"ardupilot"``: mode numbers, mission numbering (ArduPilot item 0 is
        home), acceptance-radius and hold-time semantics.
    cruise_speed_m_s : float
        Horizontal speed until a ``DO_CHANGE_SPEED`` says otherwise (PX4 ``MPC_XY_CRUISE``).
    max_speed_m_s : float
        Upper bound for any commanded speed.
    max_accel_m_s2 : float
        Horizontal acceleration limit (also used for braking).
    climb_rate_m_s, descent_rate_m_s : float
        Vertical speed limits (PX4 ``MPC_Z_VEL_MAX_UP`` / ``MPC_LAND_SPEED``).
    acceptance_radius_m : float
        PX4 ``NAV_ACC_RAD`` (used when a waypoint's param2 is <= 0.01 m) or, for
        ``ardupilot``, ``WPNAV_RADIUS`` in metres (used for every waypoint).
    altitude_acceptance_m : float
        How close to the target altitude counts as reached (takeoff, waypoints).
    disarm_after_land_s : float
        Auto-disarm delay once landed (PX4 ``COM_DISARM_LAND``).
    physics_step_s : float
        Fixed integration step in simulated seconds.
    time_scale : float
        Simulated seconds per second of the autopilot's clock (``> 1``: faster than real
        time, the "fast" option for tests and the demo).
    telemetry_period_s : float
        Simulated seconds between ``GLOBAL_POSITION_INT`` messages (at most one per tick).
    record_period_s : float
        Simulated seconds between trajectory samples.
    arducopter : ArduCopterParams, optional
        ``ardupilot`` profile: the navigator's parameters (``WPNAV_*``, ``PSC_*``; ArduPilot's
        own units through `ArduCopterParams.from_params`). Default: the firmware defaults
        with ``WPNAV_SPEED`` = `cruise_speed_m_s` and ``WPNAV_RADIUS`` =
        `acceptance_radius_m`. Waypoints are then flown as ArduCopter flies them (S-curve
        legs blended at fast waypoints, `mavlink_bridge.loopback._arducopter_nav`).
    px4 : PX4Params, optional
        ``px4`` profile: the navigator's parameters (``MPC_*``, ``NAV_ACC_RAD``). Default:
        the firmware defaults with ``MPC_XY_CRUISE`` = `cruise_speed_m_s`, ``MPC_ACC_HOR``
        = `max_accel_m_s2`, ``MPC_XY_VEL_MAX`` = `max_speed_m_s` and ``NAV_ACC_RAD`` =
        `acceptance_radius_m`. Waypoints are then flown as PX4 flies them (trajectory
        through the acceptance circle and out past the corner,
        `mavlink_bridge.loopback._px4_nav`).
    """

    profile: str = "px4"
    cruise_speed_m_s: float = 5.0
    max_speed_m_s: float = 12.0
    max_accel_m_s2: float = 3.0
    climb_rate_m_s: float = 2.0
    descent_rate_m_s: float = 1.0
    acceptance_radius_m: float = 1.0
    altitude_acceptance_m: float = 0.3
    disarm_after_land_s: float = 2.0
    physics_step_s: float = 0.02
    time_scale: float = 1.0
    telemetry_period_s: float = 0.1
    record_period_s: float = 0.05
    arducopter: ArduCopterParams | None = None
    px4: PX4Params | None = None

    def __post_init__(self) -> None:
        if self.profile not in FIRMWARES:
            raise BridgeValueError(f"profile must be 'px4' or 'ardupilot', got {self.profile!r}")
        for name in (
            "cruise_speed_m_s",
            "max_speed_m_s",
            "max_accel_m_s2",
            "climb_rate_m_s",
            "descent_rate_m_s",
            "acceptance_radius_m",
            "altitude_acceptance_m",
            "physics_step_s",
            "time_scale",
            "telemetry_period_s",
            "record_period_s",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise BridgeValueError(f"FlightParams.{name} must be a positive number,"
                                       f" got {value!r}")
        if not (math.isfinite(self.disarm_after_land_s) and self.disarm_after_land_s >= 0):
            raise BridgeValueError("FlightParams.disarm_after_land_s must be >= 0")


def _arducopter_navigator(p: FlightParams) -> ArduCopterNav:
    params = p.arducopter or ArduCopterParams(
        wpnav_speed_m_s=p.cruise_speed_m_s, wpnav_radius_m=p.acceptance_radius_m
    )
    return ArduCopterNav(params, min(params.wpnav_speed_m_s, p.max_speed_m_s))


def _px4_navigator(p: FlightParams) -> PX4Nav:
    return PX4Nav(p.px4 or PX4Params(
        mpc_xy_cruise_m_s=p.cruise_speed_m_s, mpc_xy_vel_max_m_s=p.max_speed_m_s,
        mpc_acc_hor_m_s2=p.max_accel_m_s2, nav_acc_rad_m=p.acceptance_radius_m,
    ))  # fmt: skip


# Each profile's waypoint navigator (what its firmware's source does, see the modules).
_NAVIGATORS: dict[str, Callable[[FlightParams], ArduCopterNav | PX4Nav]] = {
    "ardupilot": _arducopter_navigator,
    "px4": _px4_navigator,
}


class _Phase(Enum):
    IDLE = "idle"  # on the ground or hovering, nothing to execute
    MISSION = "mission"  # executing mission items
    RTL = "rtl"  # flying home, then landing
    LAND = "land"  # descending where it is


class FlightSimulator:
    """A point-mass multicopter flying the stored mission (a `VehicleModel`).

    Parameters
    ----------
    home : HomePosition
        Where the vehicle stands at start-up (and returns to on RTL).
    params : FlightParams, optional

    Examples
    --------
    >>> from mavlink_bridge.loopback.vehicle import MissionStore
    >>> sim = FlightSimulator(home=HomePosition(lat_deg=47.0, lon_deg=8.0))
    >>> sim.on_command(400, (1, 0, 0, 0, 0, 0, 0), MissionStore())  # arm
    0
    >>> sim.armed
    True
    """

    def __init__(self, *, home: HomePosition, params: FlightParams | None = None) -> None:
        self._home = home
        self.params = params or FlightParams()
        p = self.params
        self._armed = False
        self._mission_mode = False  # PX4 AUTO.MISSION / ArduCopter AUTO selected
        self._phase = _Phase.IDLE
        self._fw = profile_of(p.profile)  # modes, numbering, quirks (missions.firmware)
        self._mode_name = self._fw.modes["idle"]
        self._pos = [0.0, 0.0, 0.0]  # east, north, up (metres from home)
        self._vel = [0.0, 0.0, 0.0]
        # The firmware's navigator flies the waypoints (`_NAVIGATORS`): ArduCopter's S-curve
        # legs or PX4's position smoothing; its parameters set the starting cruise speed.
        navigator = _NAVIGATORS[p.profile](p)
        self._wpnav = navigator if isinstance(navigator, ArduCopterNav) else None
        self._px4nav = navigator if isinstance(navigator, PX4Nav) else None
        self._speed = min(navigator.cruise_m_s, p.max_speed_m_s)
        self._sim_time = 0.0
        self._last_now: float | None = None
        self._accumulator = 0.0
        self._target: NavTarget | None = None
        self._seq: int | None = None  # item being executed
        self._first_seq = 0
        self._last_seq: int | None = None
        self._mission_version: int | None = None
        self._hold_left: float | None = None
        self._landed_for = 0.0
        self._mission_complete = False
        self._reached: list[int] = []  # MISSION_ITEM_REACHED not yet sent
        self._current_dirty = True
        self._last_telemetry = -math.inf
        self._last_slow = -math.inf
        self._last_record = -math.inf
        self._samples: list[tuple[float, float, float, float]] = []
        self._reached_log: list[int] = []
        self._items: tuple[MissionItem, ...] = ()

    # -- VehicleModel ------------------------------------------------------------------------

    def heartbeat_state(self) -> HeartbeatState:
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self._armed:
            base |= MAV_MODE_FLAG_SAFETY_ARMED
        if self._fw.custom_mode_is_main_sub:
            custom = PX4_MODES[self._mode_name]
            if self._mode_name.startswith("AUTO"):
                # PX4 reports auto modes with the auto, guided and stabilize flags set.
                base |= _MODE_FLAG_AUTO | _MODE_FLAG_GUIDED | _MODE_FLAG_STABILIZE
        else:
            custom = ARDUCOPTER_MODES[self._mode_name]
            base |= _MODE_FLAG_STABILIZE
        status = MAV_STATE_ACTIVE if self._armed else MAV_STATE_STANDBY
        return HeartbeatState(base_mode=base, custom_mode=custom, system_status=status)

    def home(self) -> HomePosition:
        return self._home

    def on_command(
        self, command: int, params: Sequence[float], missions: MissionStore
    ) -> int | None:
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        if command == _CMD_ARM_DISARM:
            return self._arm(p[0] > 0.5, force=round(p[1]) == _ARM_FORCE_MAGIC)
        if command == _CMD_MISSION_START:
            return self._mission_start(first=int(p[0]), last=int(p[1]), missions=missions)
        if command == _CMD_DO_SET_MODE:
            if self._fw.custom_mode_is_main_sub:
                return self._set_mode_px4(int(p[1]), int(p[2]), missions)
            return self._set_mode_ardupilot(int(p[1]), missions)
        if command == _CMD_NAV_RTL:
            return self._begin_rtl()
        if command == _CMD_NAV_LAND:
            return self._begin_land()
        if command == _CMD_NAV_TAKEOFF and not self._fw.takes_off_in_auto:
            return self._user_takeoff(p[6])
        return None

    def on_set_mode(self, base_mode: int, custom_mode: int, missions: MissionStore) -> int | None:
        if self._fw.custom_mode_is_main_sub:
            return self._set_mode_px4(
                (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF, missions
            )
        return self._set_mode_ardupilot(custom_mode, missions)

    def tick(self, now_s: float, missions: MissionStore) -> list:
        if self._last_now is None:
            self._last_now = now_s
        elapsed = max(0.0, now_s - self._last_now) * self.params.time_scale
        self._last_now = now_s
        self._accumulator += elapsed
        dt = self.params.physics_step_s
        self._sync_mission(missions)
        # A fixed step, never a variable one: the flight depends only on the number of steps,
        # not on how the autopilot's ticks happened to fall.
        while self._accumulator >= dt:
            self._accumulator -= dt
            self._step(dt, missions)
        return self._messages(missions)

    # -- public state ------------------------------------------------------------------------

    @property
    def armed(self) -> bool:
        """Whether the motors are armed."""
        return self._armed

    @property
    def mode(self) -> str:
        """Flight mode name (``AUTO.MISSION``, ``AUTO.RTL``, ... or ``AUTO``, ``LAND``, ...)."""
        return self._mode_name

    @property
    def landed(self) -> bool:
        """On the ground (altitude within 5 cm of home and not climbing)."""
        return self._pos[2] <= 0.05 and self._vel[2] <= 0.0

    @property
    def mission_complete(self) -> bool:
        """The last mission item has been executed (for loiter: reached)."""
        return self._mission_complete

    @property
    def sim_time_s(self) -> float:
        """Simulated seconds since start."""
        return self._sim_time

    @property
    def position_enu_m(self) -> tuple[float, float, float]:
        """East, north, up metres from home."""
        return (self._pos[0], self._pos[1], self._pos[2])

    @property
    def reached(self) -> tuple[int, ...]:
        """Every ``MISSION_ITEM_REACHED`` seq so far, in order."""
        return tuple(self._reached_log)

    @property
    def current_seq(self) -> int | None:
        """The mission item being executed, or None."""
        return self._seq

    @property
    def flight_finished(self) -> bool:
        """The mission ran to its end and the vehicle is disarmed on the ground or loitering."""
        if not self._mission_complete:
            return False
        return (not self._armed and self.landed) or (
            self._target is not None and self._target.kind == "loiter"
        )

    @property
    def navigator_params(self) -> ArduCopterParams | PX4Params:
        """The parameters the waypoint navigator flies with now."""
        if self._wpnav is not None:
            return self._wpnav.p
        assert self._px4nav is not None
        return self._px4nav.p

    def set_vehicle_params(self, values: Mapping[str, float]) -> None:
        """Apply the vehicle's parameter table (firmware names and units, e.g. what a
        ``PARAM_SET`` stored: ``{"WPNAV_RADIUS": 200.0}``, ``{"MPC_XY_CRUISE": 3.0}``) to the
        navigator; names it does not use are ignored. Takes effect from the next waypoint
        (ArduCopter: the next leg built), as on the firmwares."""
        if self._wpnav is not None:
            self._wpnav.p = ArduCopterParams.from_params(values, base=self._wpnav.p)
            if "WPNAV_SPEED" in values and self._phase is not _Phase.MISSION:
                self._speed = min(self._wpnav.p.wpnav_speed_m_s, self.params.max_speed_m_s)
        if self._px4nav is not None:
            self._px4nav.p = PX4Params.from_params(values, base=self._px4nav.p)
            if "MPC_XY_CRUISE" in values and self._phase is not _Phase.MISSION:
                self._speed = min(self._px4nav.p.mpc_xy_cruise_m_s, self.params.max_speed_m_s)

    def trajectory(self) -> Trajectory:
        """The flown path so far (see `Trajectory`)."""
        if self._samples:
            t, e, n, u = (np.array(c, dtype=np.float64) for c in zip(*self._samples, strict=True))
        else:
            t = e = n = u = np.zeros(0)
        lat, lon, _ = pymap3d.enu2geodetic(
            e, n, np.zeros_like(e), self._home.lat_deg, self._home.lon_deg,
            self._home.alt_amsl_m, deg=True,
        )
        return Trajectory(time_s=t, lat_deg=lat, lon_deg=lon, alt_m=u, east_m=e, north_m=n)

    # -- commands ----------------------------------------------------------------------------

    def _arm(self, arm: bool, *, force: bool) -> int:
        if arm:
            if not self._armed:
                self._armed = True
                self._landed_for = 0.0
            return _RESULT_ACCEPTED
        if self._armed and not self.landed and not force:
            return _RESULT_DENIED  # neither stack disarms in the air unless forced
        self._disarm()
        return _RESULT_ACCEPTED

    def _disarm(self) -> None:
        self._armed = False
        self._vel = [0.0, 0.0, 0.0]
        # A mission interrupted on the ground (disarmed before takeoff) resumes on re-arming,
        # as the selected mode persists; a finished flight returns to the idle mode.
        if self._mission_complete or self._phase in (_Phase.LAND, _Phase.RTL):
            self._phase = _Phase.IDLE
            self._target = None
            self._mission_mode = False
            if self._fw.mode_follows_item:
                self._mode_name = self._fw.modes["idle"]

    def _mission_start(self, *, first: int, last: int, missions: MissionStore) -> int:
        items = missions.stored(MissionType.MISSION)
        first_real = self._fw.first_real_seq
        if len(items) <= first_real:
            return _RESULT_DENIED  # no mission to fly
        if self._fw.mission_start_needs_armed and not self._armed:
            # ArduCopter answers MISSION_START only when armed (GCS_MAVLink_Copter).
            return _RESULT_FAILED
        if first == 0 and last == 0 and self._running():
            return _RESULT_ACCEPTED  # a retransmitted MISSION_START: already flying it
        if first > 0 or last > 0:
            if not first_real <= first < len(items) or (last and last < first):
                return _RESULT_DENIED
            start = first
        else:
            start = self._resume_seq(missions)
        self._last_seq = last if last > 0 else None
        self._enter_mission(start, missions)
        return _RESULT_ACCEPTED

    def _set_mode_px4(self, main: int, sub: int, missions: MissionStore) -> int:
        if main != 4:
            if main == 3:  # POSCTL: hover where it is
                self._leave_auto("POSCTL")
                return _RESULT_ACCEPTED
            return _RESULT_UNSUPPORTED
        if sub == 4:
            items = missions.stored(MissionType.MISSION)
            if not items:
                return _RESULT_DENIED
            if self._running():
                return _RESULT_ACCEPTED
            self._last_seq = None
            self._enter_mission(self._resume_seq(missions), missions)
            return _RESULT_ACCEPTED
        if sub == 3:
            self._leave_auto("AUTO.LOITER")
            return _RESULT_ACCEPTED
        if sub == 5:
            return self._begin_rtl()
        if sub == 6:
            return self._begin_land()
        return _RESULT_UNSUPPORTED

    def _set_mode_ardupilot(self, number: int, missions: MissionStore) -> int:
        names = {v: k for k, v in ARDUCOPTER_MODES.items()}
        name = names.get(number)
        if name is None:
            return _RESULT_UNSUPPORTED
        if name == "AUTO":
            items = missions.stored(MissionType.MISSION)
            if len(items) <= 1:
                return _RESULT_DENIED
            if self._running():
                return _RESULT_ACCEPTED
            self._last_seq = None
            self._enter_mission(self._resume_seq(missions), missions)
            return _RESULT_ACCEPTED
        if name == "RTL":
            return self._begin_rtl()
        if name == "LAND":
            return self._begin_land()
        self._leave_auto(name)
        return _RESULT_ACCEPTED

    def _resume_seq(self, missions: MissionStore) -> int:
        """Where a mission (re)starts: the current item, or the first one after a finished run
        of the same upload (both stacks restart a completed mission from the beginning)."""
        first_real = self._fw.first_real_seq
        same_upload = missions.version(MissionType.MISSION) == self._mission_version
        if self._mission_complete and same_upload:
            return first_real
        return max(first_real, missions.current_seq)

    def _running(self) -> bool:
        """Executing the mission now (a repeated start or mode change changes nothing)."""
        return self._phase is _Phase.MISSION and not self._mission_complete

    def _enter_mission(self, start: int, missions: MissionStore) -> None:
        self._mission_mode = True
        self._mode_name = self._fw.modes["mission"]
        self._phase = _Phase.MISSION
        self._mission_complete = False
        self._items = missions.stored(MissionType.MISSION)
        self._mission_version = missions.version(MissionType.MISSION)
        self._first_seq = start
        self._begin_item(start, missions)

    def _leave_auto(self, mode_name: str) -> None:
        self._mission_mode = False
        self._mode_name = mode_name
        self._phase = _Phase.IDLE
        # Hover where it is: a target at the current position.
        e, n, u = self._pos
        self._target = NavTarget(
            kind="loiter", seq=-1, east=e, north=n, up=u, radius=0.0, hold_s=0.0,
            from_east=e, from_north=n,
        ) if u > 0.05 else None

    def _user_takeoff(self, alt_m: float) -> int:
        """ArduCopter's MAV_CMD_NAV_TAKEOFF outside AUTO (``Mode::do_user_takeoff``): armed, on
        the ground, in a mode with user takeoff (GUIDED) and a height above the current one;
        else MAV_RESULT_FAILED. It climbs over the current position and holds there."""
        if (not self._armed or not self.landed or not math.isfinite(alt_m)
                or self._mode_name not in _ARDUCOPTER_USER_TAKEOFF_MODES
                or alt_m <= self._pos[2]):
            return _RESULT_FAILED
        e, n, _ = self._pos
        self._target = NavTarget(
            kind="loiter", seq=-1, east=e, north=n, up=float(alt_m), radius=0.0, hold_s=0.0,
            from_east=e, from_north=n,
        )
        return _RESULT_ACCEPTED

    def _begin_rtl(self) -> int:
        if not self._armed or self.landed:
            return _RESULT_DENIED
        self._mission_mode = False
        self._mode_name = self._fw.modes["rtl"]
        self._start_rtl(seq=-1)
        return _RESULT_ACCEPTED

    def _begin_land(self) -> int:
        if not self._armed or self.landed:
            return _RESULT_DENIED
        self._mission_mode = False
        self._mode_name = self._fw.modes["land"]
        e, n, _ = self._pos
        self._phase = _Phase.LAND
        self._target = NavTarget(
            kind="land", seq=-1, east=e, north=n, up=0.0, radius=0.0, hold_s=0.0,
            from_east=e, from_north=n,
        )
        return _RESULT_ACCEPTED

    def _start_rtl(self, *, seq: int) -> None:
        e, n, u = self._pos
        # Return at the current altitude (the obstacles are 2-D at cruise height), then land.
        # A mission's RTL item keeps the mission phase, so landing completes the mission.
        if seq < 0:
            self._phase = _Phase.RTL
        self._target = NavTarget(
            kind="rtl", seq=seq, east=0.0, north=0.0, up=max(u, 0.0),
            radius=0.3, hold_s=0.0, from_east=e, from_north=n,
        )

    # -- mission sequencing ------------------------------------------------------------------

    def _sync_mission(self, missions: MissionStore) -> None:
        if self._phase is not _Phase.MISSION:
            return
        version = missions.version(MissionType.MISSION)
        if version != self._mission_version:
            # A new upload replaces the mission in flight; both stacks continue from the
            # current item of the new one.
            self._items = missions.stored(MissionType.MISSION)
            self._mission_version = version
            self._begin_item(missions.current_seq, missions)
        elif self._seq is not None and missions.current_seq != self._seq:
            # The ground station moved the current item (DO_SET_MISSION_CURRENT).
            self._begin_item(missions.current_seq, missions)

    def _acceptance_radius(self, item: MissionItem | None) -> float:
        p = self.params
        if self._wpnav is not None:
            return self._wpnav.p.radius_m
        if self._fw.item_acceptance_radius and item is not None and item.param2 > 0.01:
            return float(item.param2)
        if self._px4nav is not None:
            return self._px4nav.p.nav_acc_rad_m
        return p.acceptance_radius_m

    def _local(self, item: MissionItem) -> tuple[float, float, float]:
        """East, north, up of a positional item (lat/lon 0 means 'here', as both stacks do)."""
        if item.x == 0 and item.y == 0:
            east, north = self._pos[0], self._pos[1]
        else:
            e, n, _ = pymap3d.geodetic2enu(
                item.x * 1e-7, item.y * 1e-7, self._home.alt_amsl_m,
                self._home.lat_deg, self._home.lon_deg, self._home.alt_amsl_m, deg=True,
            )
            east, north = float(e), float(n)
        # Global frames carry AMSL altitudes; the relative ones (and others) height over home.
        up = item.z - self._home.alt_amsl_m if item.frame in _GLOBAL_FRAMES else item.z
        return east, north, up

    def _begin_item(self, seq: int, missions: MissionStore) -> None:
        """Start executing item `seq`; non-navigation items run at once and are skipped."""
        items = self._items
        first_real = self._fw.first_real_seq
        while True:
            end = len(items) if self._last_seq is None else min(len(items), self._last_seq + 1)
            if seq >= end or seq < first_real:
                if seq < first_real and seq < end:
                    seq = first_real
                    continue
                self._finish_mission()
                return
            self._seq = seq
            missions.set_current(seq)
            self._current_dirty = True
            item = items[seq]
            if item.command in _NAV_COMMANDS:
                self._start_nav(item)
                return
            self._execute_do(item)
            self._mark_reached(seq)
            seq += 1

    def _execute_do(self, item: MissionItem) -> None:
        if item.command == Command.DO_CHANGE_SPEED and item.param2 > 0:
            self._speed = min(float(item.param2), self.params.max_speed_m_s)

    def _start_nav(self, item: MissionItem) -> None:
        e0, n0, _ = self._pos
        if self._target is not None and self._target.kind in ("waypoint", "takeoff"):
            # Track the planned segment from the previous waypoint, not from wherever the
            # vehicle switched: it keeps the flown path on the planned polyline.
            e0, n0 = self._target.east, self._target.north
        east, north, up = self._local(item)
        command = item.command
        hold = 0.0
        if command == Command.NAV_TAKEOFF:
            # Both stacks climb vertically over the current position.
            kind, east, north = "takeoff", self._pos[0], self._pos[1]
            e0, n0 = east, north
        elif command == Command.NAV_WAYPOINT:
            kind = "waypoint"
            hold = float(item.param1)
            how = (self._fw.param_rule(MissionType.MISSION, command, True) or {}).get(1, "f")
            if how != "f":
                hold = stored_param(how, hold)  # ArduCopter holds whole seconds only
        elif command == Command.NAV_LAND:
            # Approach the landing point at the current altitude, then descend.
            kind, up = "land", self._pos[2]
        elif command == Command.NAV_LOITER_UNLIM:
            kind = "loiter"
        else:  # NAV_RETURN_TO_LAUNCH
            self._start_rtl(seq=self._seq if self._seq is not None else -1)
            if self._fw.mode_follows_item:
                self._mode_name = self._fw.modes["rtl"]
            return
        radius = self._acceptance_radius(item) if kind in ("waypoint", "loiter") else 0.3
        target = NavTarget(
            kind=kind, seq=int(item.seq), east=east, north=north, up=up, radius=radius,
            hold_s=max(hold, 0.0), from_east=e0, from_north=n0,
        )
        target.v_end = self._corner_speed(target)
        if self._wpnav is not None and kind == "waypoint":
            self._start_wpnav(target)
        if self._px4nav is not None and kind == "waypoint":
            self._start_px4nav(target)
        self._target = target
        self._hold_left = None
        if kind == "land" and self._fw.mode_follows_item:
            self._mode_name = self._fw.modes["mission"]

    def _start_wpnav(self, target: NavTarget) -> None:
        """ArduCopter: the leg to `target`; its corner flown through when the next navigation
        item is a waypoint and this one has no hold (``ModeAuto::set_next_wp``)."""
        nav = self._wpnav
        assert nav is not None
        nav.speed = self._speed
        nav.set_destination((target.east, target.north), nav.stop_point(self._pos, self._vel))
        if target.hold_s > 0:
            return
        for item in self._items[target.seq + 1:]:
            if item.command in (Command.NAV_WAYPOINT, Command.NAV_LOITER_UNLIM):
                if not (item.x == 0 and item.y == 0):
                    e, n, _ = self._local(item)
                    nav.set_destination_next((e, n))
                return
            if item.command in _NAV_COMMANDS:
                return  # land, RTL, takeoff: ArduCopter stops first

    def _start_px4nav(self, target: NavTarget) -> None:
        """PX4: the navigator's triplet for `target` (next = the target itself where the
        vehicle stops: a hold time, or no next position)."""
        nav = self._px4nav
        assert nav is not None
        if not nav.active:
            nav.start(self._pos, self._vel)
        following = None if target.hold_s > 0 else self._next_position(target.seq)
        here = (target.east, target.north)
        nav.set_triplet((target.from_east, target.from_north), here, following or here,
                        target.radius, self._speed, self._pos)  # fmt: skip

    def _mark_reached(self, seq: int) -> None:
        if seq >= 0:
            self._reached.append(seq)
            self._reached_log.append(seq)

    def _advance(self, missions: MissionStore) -> None:
        if self._seq is None:
            return
        self._mark_reached(self._seq)
        self._begin_item(self._seq + 1, missions)

    def _finish_mission(self) -> None:
        self._mission_complete = True
        self._current_dirty = True
        if self._target is not None and self._target.kind in ("land", "rtl"):
            return
        # PX4 switches to AUTO.LOITER at the end of a mission that does not land; ArduCopter
        # stays in AUTO and holds position.
        e, n, u = self._pos
        self._phase = _Phase.IDLE
        if self._fw.mode_follows_item:
            self._mode_name = self._fw.modes["idle"]
        if u > 0.05:
            self._target = NavTarget(
                kind="loiter", seq=-1, east=e, north=n, up=u, radius=0.0, hold_s=0.0,
                from_east=e, from_north=n,
            )

    # -- physics -----------------------------------------------------------------------------

    def _step(self, dt: float, missions: MissionStore) -> None:
        self._sim_time += dt
        if not self._armed:
            return
        self._fly(dt, missions)
        if self._sim_time - self._last_record >= self.params.record_period_s - 1e-9:
            self._record()
        target = self._target
        touched_down = (
            self.landed
            and target is not None
            and target.kind in ("land", "rtl")
            and at_xy(self._pos, target, 0.3)
        )
        if not touched_down:
            self._landed_for = 0.0
            return
        # Both stacks disarm on their own a moment after touchdown (PX4 COM_DISARM_LAND).
        self._landed_for += dt
        if self._landed_for >= self.params.disarm_after_land_s:
            self._record()
            self._disarm()

    def _record(self) -> None:
        self._last_record = self._sim_time
        e, n, u = self._pos
        self._samples.append((self._sim_time, e, n, u))

    def _fly(self, dt: float, missions: MissionStore) -> None:
        target = self._target
        p = self.params
        u = self._pos[2]
        if target is None or not (self._phase is not _Phase.IDLE or target.kind == "loiter"):
            if u > 0.05 or self._vel[2] > 0:
                self._integrate(dt, (0.0, 0.0), 0.0)  # brake and hover
            return
        if target.kind == "takeoff":
            self._integrate(dt, (0.0, 0.0), vertical_speed(self.params, target.up - u))
            if u >= target.up - p.altitude_acceptance_m:
                self._advance(missions)
            return
        if target.kind in ("land", "rtl") and at_xy(self._pos, target, 0.3):
            # Over the landing point: descend, slowing near the ground.
            descent = -min(p.descent_rate_m_s, max(u, 0.05) * 2.0 + 0.2)
            over = hold_velocity(self._pos, target, self._speed)
            self._integrate(dt, over, descent if u > 0 else 0.0)
            if self._pos[2] <= 0.0:
                self._pos[2] = 0.0
                self._vel = [0.0, 0.0, 0.0]
                if (
                    self._phase is _Phase.MISSION
                    and self._seq == target.seq
                    and not self._mission_complete
                ):
                    self._advance(missions)
            return
        # Horizontal navigation to the target along the planned segment.
        nav = self._wpnav
        if nav is not None and target.kind == "waypoint":
            nav.update(dt, self._pos, self._vel)
            integrate_vertical(p, self._pos, self._vel, dt,
                               vertical_speed(p, target.up - u), armed=self._armed)  # fmt: skip
            inside = nav.reached and (
                abs(self._pos[2] - target.up) <= max(p.altitude_acceptance_m, 0.5)
            )
        elif self._px4nav is not None and target.kind == "waypoint":
            self._px4nav.update(dt, self._pos, self._vel)
            integrate_vertical(p, self._pos, self._vel, dt,
                               vertical_speed(p, target.up - u), armed=self._armed)  # fmt: skip
            inside = at_xy(self._pos, target, target.radius) and (
                abs(self._pos[2] - target.up) <= max(p.altitude_acceptance_m, 0.5)
            )
        else:
            if nav is not None:
                nav.active = False  # ArduCopter re-initialises from its stopping point
            if self._px4nav is not None:
                self._px4nav.active = False
            vel_xy = track_velocity(self.params, self._pos, self._vel, target, self._speed)
            self._integrate(dt, vel_xy, vertical_speed(self.params, target.up - u))
            if target.kind == "rtl":
                return
            inside = at_xy(self._pos, target, target.radius) and (
                abs(self._pos[2] - target.up) <= max(p.altitude_acceptance_m, 0.5)
            )
        if target.kind == "waypoint" and inside:
            if target.hold_s <= 0:
                self._advance(missions)
                return
            if self._hold_left is None:
                self._hold_left = target.hold_s
            self._hold_left -= dt
            if self._hold_left <= 0:
                self._advance(missions)
        elif target.kind == "loiter" and inside and target.seq >= 0 and not self._mission_complete:
            # LOITER_UNLIM never completes; report it reached once and hold there.
            self._mark_reached(target.seq)
            self._mission_complete = True
            self._current_dirty = True
            self._target = NavTarget(**{**vars(target), "seq": -1})

    def _corner_speed(self, target: NavTarget) -> float:
        """Speed allowed when reaching `target`: 0 to stop, lower for sharper turns."""
        if target.kind != "waypoint" or target.hold_s > 0 or self._seq is None:
            return 0.0
        following = self._next_position(target.seq)
        if following is None:
            return 0.0
        return corner_speed(target, following, self._speed, self.params.max_accel_m_s2)

    def _next_position(self, seq: int) -> tuple[float, float] | None:
        for item in self._items[seq + 1:]:
            if item.command in (Command.NAV_WAYPOINT, Command.NAV_LOITER_UNLIM, Command.NAV_LAND):
                if item.x == 0 and item.y == 0:
                    return None
                e, n, _ = self._local(item)
                return (e, n)
            if item.command in _NAV_COMMANDS:
                return None  # RTL / takeoff: treat as a full stop
        return None

    def _integrate(self, dt: float, vel_xy: tuple[float, float], vel_up: float) -> None:
        integrate(self.params, self._pos, self._vel, dt, vel_xy, vel_up, armed=self._armed)

    # -- telemetry ---------------------------------------------------------------------------

    def _messages(self, missions: MissionStore) -> list:
        out: list = []
        now = self._sim_time
        time_boot_ms = int(now * 1000) & 0xFFFFFFFF
        if now - self._last_telemetry >= self.params.telemetry_period_s - 1e-9:
            self._last_telemetry = now
            out.append(self._global_position(time_boot_ms))
        for seq in self._reached:
            out.append(mavlink.MAVLink_mission_item_reached_message(seq))
        self._reached.clear()
        if self._current_dirty or now - self._last_slow >= 1.0:
            self._current_dirty = False
            self._last_slow = now
            out.append(self._mission_current(missions))
            landed_state = self._landed_state()
            out.append(mavlink.MAVLink_extended_sys_state_message(0, landed_state))
        return out

    def _global_position(self, time_boot_ms: int):
        e, n, u = self._pos
        lat, lon, _ = pymap3d.enu2geodetic(
            e, n, 0.0, self._home.lat_deg, self._home.lon_deg, self._home.alt_amsl_m, deg=True
        )
        vx, vy, vz = self._vel  # east, north, up -> MAVLink's north, east, down (cm/s)
        heading = math.degrees(math.atan2(vx, vy)) % 360.0 if math.hypot(vx, vy) > 0.1 else 0.0
        return mavlink.MAVLink_global_position_int_message(
            time_boot_ms,
            round(float(lat) * 1e7),
            round(float(lon) * 1e7),
            round((self._home.alt_amsl_m + u) * 1000),
            round(u * 1000),
            _clamp16(vy * 100),
            _clamp16(vx * 100),
            _clamp16(-vz * 100),
            round(heading * 100) % 36000,
        )

    def _mission_current(self, missions: MissionStore):
        total = missions.count(MissionType.MISSION)
        if total == 0:
            state = _MISSION_STATE_NO_MISSION
        elif self._mission_complete:
            state = _MISSION_STATE_COMPLETE
        elif self._phase is _Phase.MISSION and self._armed:
            state = _MISSION_STATE_ACTIVE
        elif self._seq is not None:
            state = _MISSION_STATE_PAUSED
        else:
            state = _MISSION_STATE_NOT_STARTED
        seq = missions.current_seq
        return mavlink.MAVLink_mission_current_message(
            seq, total, state, 1 if self._mission_mode else 0
        )

    def _landed_state(self) -> int:
        if self.landed:
            return _LANDED_ON_GROUND
        if self._target is not None and self._target.kind == "takeoff":
            return _LANDED_TAKEOFF
        if self._target is not None and self._target.kind in ("land", "rtl") and (
            at_xy(self._pos, self._target, 0.3)
        ):
            return _LANDED_LANDING
        return _LANDED_IN_AIR


def _clamp16(value: float) -> int:
    return max(-32768, min(32767, round(value)))
