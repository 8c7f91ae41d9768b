"""One `FirmwareProfile` per autopilot: everything this project knows that differs by firmware.

A profile holds, for PX4 (``"px4"``) and ArduPilot / ArduCopter (``"ardupilot"``):

- numbering and upload transforms: ArduPilot's mission row 0 is home (``home_row``); the NaN
  params ArduPilot refuses are sent as 0 (``nan_params_refused``);
- storage and readback rules: what the firmware keeps of an uploaded item, per mission type,
  command and param (``param_rules``), which commands keep a location, how fence and rally
  items read back. The loopback vehicle's ``readback="firmware"`` model and the verifier's
  tolerances both read these tables; the recorded PX4 1.15.2 and ArduCopter 4.7.0-dev
  transcripts (``tests/data/transcripts``) are the independent check of them
  (``tests/bridge/test_firmware_transcripts.py``);
- protocol quirks seen on the real firmware (SITL): PX4 refuses ``MAV_CMD_DO_SET_MISSION_CURRENT``,
  ArduCopter answers ``MISSION_CLEAR_ALL`` for mission type 255 with MAV_MISSION_UNSUPPORTED, ...;
- mode tables (custom mode numbers and names) and how a mission is started;
- the parameters the tools and the loopback flight model use, with the SITL vehicle's boot
  values, and how each firmware's parameter protocol answers (`ParamProtocol`).

Nothing outside this module compares firmware names (``tests/test_layers.py`` checks it); code
asks ``profile_of(name).<property>``.

The param rules are read off the firmware source:

- PX4 ``src/modules/mavlink/mavlink_mission.cpp``: ``parse_mavlink_mission_item`` copies, for
  items in a global frame, only the params the navigator uses into ``mission_item_s``
  (NAV_WAYPOINT: time_inside, acceptance_radius, yaw = ``wrap_2pi(radians(p4))``);
  ``format_mavlink_mission_item`` zeroes param1-4 and writes back just those. Items in frame
  MISSION keep param1-4 as floats. Fence points are re-read from ``mission_fence_point_s``
  into a zeroed ``mission_item_s`` whose ``altitude_is_relative`` is false, so every fence
  point comes back in frame GLOBAL_INT, with autocontinue 0.
- ArduPilot ``libraries/AP_Mission/AP_Mission.cpp`` (Copter build):
  ``mavlink_int_to_mission_cmd`` packs a command into 15 bytes (a uint16 ``p1`` plus a
  location or a 12-byte struct); ``mission_cmd_to_mavlink_int`` starts from param1-4 = 0,
  autocontinue = 1 and fills only what was stored. Only ``stored_in_location`` commands keep
  a frame and x / y / z (altitude in integer centimetres); the others come back in a zeroed
  packet (frame 0, x = y = z = 0). Fence items (``MissionItemProtocol_Fence``): vertex count
  (uint8) or radius in param1, x / y, z = 0, frame 0. Rally points
  (``MissionItemProtocol_Rally``): int16 whole-metre altitude, frame GLOBAL_RELATIVE_ALT, no
  params.

A rule maps a param index to how the firmware stores it (`STORAGE`); an index missing from a
command's rule reads back 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from missions.errors import MissionValueError
from missions.items import Command, MissionType

__all__ = ["ARDUPILOT", "FIRMWARES", "PARAM_INT8", "PARAM_INT16", "PARAM_INT32", "PARAM_REAL32",
           "PROFILES", "PX4", "STORAGE", "FirmwareProfile", "ParamProtocol", "by_autopilot",
           "profile_of", "stored_param"]

# how -> the storage in words, for a tolerated difference's reason.
STORAGE = MappingProxyType({
    "f": "as float32",
    "u16": "as a whole number (uint16, truncated)",
    "u8": "as a whole number (uint8, truncated)",
    "abs_u16": "as whole metres (uint16 of |p|) with its sign as the direction",
    "sign": "only as a direction (-1 if negative, else +1)",
    "land_dir": "only as a direction flag (-1 if negative, else +1; NaN -> +1)",
    "flag": "only as a flag (1 if > 0, else 0)",
    "yaw": "as radians wrapped to [0, 2 pi), read back in degrees",
    "vertex": "as a uint16 rounded to the nearest integer",
})

_F32 = np.float32
_FLT_EPSILON = float(np.finfo(np.float32).eps)  # AP_Math is_negative(): x <= -FLT_EPSILON

Rules = Mapping[int, Mapping[int, str]]  # command -> {param index -> how}


def _frozen(table: dict[int, dict[int, str]]) -> Rules:
    return MappingProxyType({int(k): MappingProxyType(dict(v)) for k, v in table.items()})


# PX4 global-frame items, every mission type: param index -> how.
_PX4_RULES = _frozen({
    Command.NAV_WAYPOINT: {1: "f", 2: "f", 4: "yaw"},
    Command.NAV_LOITER_UNLIM: {3: "f", 4: "yaw"},
    19: {1: "f", 2: "flag", 3: "f", 4: "flag"},  # NAV_LOITER_TIME
    Command.NAV_LAND: {2: "f", 4: "yaw"},
    Command.NAV_TAKEOFF: {4: "yaw"},
    31: {1: "flag", 2: "f", 4: "flag"},  # NAV_LOITER_TO_ALT
    84: {4: "yaw"},  # NAV_VTOL_TAKEOFF
    85: {4: "yaw"},  # NAV_VTOL_LAND
    Command.NAV_FENCE_RETURN_POINT: {},
    Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION: {1: "vertex"},
    Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION: {1: "vertex"},
    Command.NAV_FENCE_CIRCLE_INCLUSION: {1: "f"},
    Command.NAV_FENCE_CIRCLE_EXCLUSION: {1: "f"},
    Command.NAV_RALLY_POINT: {},
})

# ArduCopter mission items (mission type 0): param index -> how.
_AP_MISSION = _frozen({
    Command.NAV_WAYPOINT: {1: "u16"},  # cmd.p1 = hold time; radius etc. not stored on Copter
    Command.NAV_LOITER_UNLIM: {3: "abs_u16"},  # cmd.p1 = fabsf(p3), loiter_ccw = p3 < 0
    19: {1: "u16", 3: "sign", 4: "flag"},  # NAV_LOITER_TIME: p1, loiter_ccw, loiter_xtrack
    Command.NAV_RETURN_TO_LAUNCH: {},
    Command.NAV_LAND: {1: "u16", 4: "land_dir"},  # abort alt; loiter_ccw = is_negative(p4)
    Command.NAV_TAKEOFF: {1: "u16"},  # minimum pitch; no yaw
    31: {2: "abs_u16", 4: "flag"},  # NAV_LOITER_TO_ALT
    82: {1: "u16"},  # NAV_SPLINE_WAYPOINT
    84: {},  # NAV_VTOL_TAKEOFF
    85: {},  # NAV_VTOL_LAND
    112: {1: "f"},  # CONDITION_DELAY
    114: {1: "f"},  # CONDITION_DISTANCE
    115: {1: "f", 2: "f", 3: "f", 4: "f"},  # CONDITION_YAW
    177: {1: "u16", 2: "f"},  # DO_JUMP (target uint16, num_times int16)
    Command.DO_CHANGE_SPEED: {1: "u8", 2: "f", 3: "f"},  # speed_type, target_ms, throttle_pct
    179: {1: "u16"},  # DO_SET_HOME
    189: {},  # DO_LAND_START
    201: {1: "u16"},  # DO_SET_ROI
})
_AP_FENCE = _frozen({
    Command.NAV_FENCE_RETURN_POINT: {},
    Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION: {1: "u8"},  # AC_PolyFenceItem.vertex_count
    Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION: {1: "u8"},
    Command.NAV_FENCE_CIRCLE_INCLUSION: {1: "f"},  # AC_PolyFenceItem.radius
    Command.NAV_FENCE_CIRCLE_EXCLUSION: {1: "f"},
})
_AP_RALLY = _frozen({Command.NAV_RALLY_POINT: {}})
# AP_Mission::stored_in_location: the commands that keep a frame and x / y / z (195,
# DO_SET_ROI_LOCATION, on newer releases only).
_AP_LOCATION = frozenset(
    {16, 17, 18, 19, 21, 22, 30, 31, 82, 84, 85, 92, 94, 179, 189, 191, 195, 201})


# MAVLink MAV_PARAM_TYPE numbers of the parameters below.
PARAM_INT8, PARAM_INT16, PARAM_INT32, PARAM_REAL32 = 2, 4, 6, 9


@dataclass(frozen=True, kw_only=True)
class ParamProtocol:
    """The firmware's parameter service: its table and how it answers on the wire.

    Read off PX4 ``src/modules/mavlink/mavlink_parameters.cpp`` and ArduPilot
    ``libraries/GCS_MAVLink/GCS_Param.cpp`` / ``AP_Param.cpp``; the loopback vehicle's
    parameter server (`mavlink_bridge.loopback.params`) follows it.

    Attributes
    ----------
    defaults : mapping
        Name -> (``MAV_PARAM_TYPE``, default at boot), in the firmware's index order (PX4:
        by name; ArduPilot: its ``var_info`` order). Only the parameters this project's
        tools and the loopback flight model use, with the SITL vehicle's boot values.
    int_bytewise : bool
        Integer parameters travel as their four bytes in ``param_value`` (PX4,
        MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); else as the number cast to float
        (ArduPilot).
    set_type_must_match : bool
        A PARAM_SET whose ``param_type`` differs from the parameter's is ignored (PX4:
        INT32 for integer, REAL32 for float parameters). ArduPilot converts the float.
    list_starts_with_hash : bool
        PARAM_REQUEST_LIST is answered with ``_HASH_CHECK`` (index -1, UINT32 CRC of names
        and values) before the parameters (PX4).
    echo_index_known : bool
        The PARAM_VALUE after a PARAM_SET, or a read by name, carries the parameter's index
        (PX4). ArduPilot sends -1 after a set and the requested index (-1 by name) to a read.
    resend_changed_after_s : float or None
        PX4 sends every parameter changed since boot again this long after a PARAM_SET that
        changes a value (``send_untransmitted``; 11-20 ms in the recorded v1.15.2 SITL
        session, which kept them "unsaved" throughout). None: no resend (ArduPilot).
    answers_broadcast : bool
        Requests for target system 0 are answered (ArduPilot's routing); PX4 answers only
        its own system id.
    list_burst : int
        Parameters sent per loop of the firmware's link while streaming a list (PX4 20 on
        UDP; ArduPilot at most 5 without flow control).
    sysid_param : str
        The parameter that holds the vehicle's MAVLink system id.
    capabilities : int
        The parameter bits of ``AUTOPILOT_VERSION.capabilities`` (PARAM_FLOAT = 2,
        PARAM_ENCODE_BYTEWISE = 16).
    flight_model : mapping
        Flight-model input -> (parameter, factor to SI units): cruise speed, acceptance
        radius and horizontal acceleration (ArduCopter keeps them in cm, cm/s, cm/s/s).
    """

    defaults: Mapping[str, tuple[int, float]]
    int_bytewise: bool
    set_type_must_match: bool
    list_starts_with_hash: bool
    echo_index_known: bool
    resend_changed_after_s: float | None
    answers_broadcast: bool
    list_burst: int
    sysid_param: str
    capabilities: int
    flight_model: Mapping[str, tuple[str, float]]

    def flight_model_values(self, values: Mapping[str, float]) -> dict[str, float]:
        """The flight-model inputs (``cruise_speed_m_s``, ``acceptance_radius_m``,
        ``max_accel_m_s2``) from parameter `values` (e.g. a vehicle's current ones)."""
        return {role: float(values[name]) * factor
                for role, (name, factor) in self.flight_model.items()}


_I8, _I16, _I32, _F = PARAM_INT8, PARAM_INT16, PARAM_INT32, PARAM_REAL32

# PX4 v1.15.2 SITL, SIH quadrotor: parameters.json defaults with what the boot scripts change
# (rc.mc_defaults: MAV_TYPE 2, NAV_ACC_RAD 2, RTL_RETURN_ALT 30; init.d-posix/rcS:
# COM_RC_IN_MODE 1, MAV_SYS_ID = instance + 1).
_PX4_PARAMS = MappingProxyType(dict(sorted({
    "COM_DISARM_LAND": (_F, 2.0), "COM_RC_IN_MODE": (_I32, 1), "MAV_SYS_ID": (_I32, 1),
    "MAV_TYPE": (_I32, 2), "MIS_TAKEOFF_ALT": (_F, 2.5), "MIS_YAW_TMT": (_F, -1.0),
    "MPC_ACC_HOR": (_F, 3.0), "MPC_ACC_HOR_MAX": (_F, 5.0), "MPC_JERK_AUTO": (_F, 4.0),
    "MPC_LAND_SPEED": (_F, 0.7), "MPC_XY_CRUISE": (_F, 5.0), "MPC_XY_ERR_MAX": (_F, 2.0),
    "MPC_XY_P": (_F, 0.95), "MPC_XY_TRAJ_P": (_F, 0.5), "MPC_XY_VEL_MAX": (_F, 12.0),
    "MPC_XY_VEL_P_ACC": (_F, 1.8), "MPC_YAWRAUTO_MAX": (_F, 45.0),
    "MPC_Z_VEL_MAX_DN": (_F, 1.5), "MPC_Z_VEL_MAX_UP": (_F, 3.0), "MPC_Z_V_AUTO_DN": (_F, 1.5),
    "MPC_Z_V_AUTO_UP": (_F, 3.0), "NAV_ACC_RAD": (_F, 2.0), "NAV_DLL_ACT": (_I32, 0),
    "NAV_MC_ALT_RAD": (_F, 0.8), "NAV_RCL_ACT": (_I32, 2), "RTL_RETURN_ALT": (_F, 30.0),
}.items())))

# ArduCopter 4.7.0-dev, in Copter::var_info order (Parameters.cpp; WPNAV_ = AC_WPNav,
# MAV = GCS): defaults of config.h / AC_WPNav.cpp / GCS.cpp (SITL's copter.parm changes none).
_AP_PARAMS = MappingProxyType({
    "FORMAT_VERSION": (_I16, 120), "RTL_ALT": (_I32, 1500), "RTL_SPEED": (_I16, 0),
    "RTL_ALT_FINAL": (_I16, 0), "WP_YAW_BEHAVIOR": (_I8, 2), "LAND_SPEED": (_I16, 50),
    "PILOT_SPEED_UP": (_I16, 250), "DISARM_DELAY": (_I8, 10), "ANGLE_MAX": (_I16, 3000),
    "WPNAV_SPEED": (_F, 1000.0), "WPNAV_RADIUS": (_F, 200.0), "WPNAV_SPEED_UP": (_F, 250.0),
    "WPNAV_SPEED_DN": (_F, 150.0), "WPNAV_ACCEL": (_F, 250.0), "WPNAV_ACCEL_Z": (_F, 100.0),
    "WPNAV_RFND_USE": (_I8, 1), "WPNAV_JERK": (_F, 1.0), "WPNAV_TER_MARGIN": (_F, 10.0),
    "WPNAV_ACCEL_C": (_F, 0.0), "MAV_SYSID": (_I16, 1), "MAV_GCS_SYSID": (_I16, 255),
})

PX4_PARAMS = ParamProtocol(
    defaults=_PX4_PARAMS, int_bytewise=True, set_type_must_match=True,
    list_starts_with_hash=True, echo_index_known=True, resend_changed_after_s=0.015,
    answers_broadcast=False, list_burst=20,
    sysid_param="MAV_SYS_ID",
    capabilities=2 | 16,
    flight_model=MappingProxyType({"cruise_speed_m_s": ("MPC_XY_CRUISE", 1.0),
                                   "acceptance_radius_m": ("NAV_ACC_RAD", 1.0),
                                   "max_accel_m_s2": ("MPC_ACC_HOR", 1.0)}),
)
ARDUPILOT_PARAMS = ParamProtocol(
    defaults=_AP_PARAMS, int_bytewise=False, set_type_must_match=False,
    list_starts_with_hash=False, echo_index_known=False, resend_changed_after_s=None,
    answers_broadcast=True, list_burst=5,
    sysid_param="MAV_SYSID",
    capabilities=2,
    flight_model=MappingProxyType({"cruise_speed_m_s": ("WPNAV_SPEED", 0.01),
                                   "acceptance_radius_m": ("WPNAV_RADIUS", 0.01),
                                   "max_accel_m_s2": ("WPNAV_ACCEL", 0.01)}),
)


@dataclass(frozen=True, kw_only=True)
class FirmwareProfile:
    """What one autopilot firmware does differently. Use `PX4`, `ARDUPILOT` or `profile_of`.

    Attributes
    ----------
    name : str
        ``"px4"`` or ``"ardupilot"`` (the value of ``Mission.firmware`` and ``--firmware``).
    label : str
        How messages name it (``"PX4"``, ``"ArduPilot"``).
    mav_autopilot : int
        ``HEARTBEAT.autopilot`` (MAV_AUTOPILOT_PX4 = 12, MAV_AUTOPILOT_ARDUPILOTMEGA = 3).
    qgc_firmware_type : int
        The ``.plan`` file's ``firmwareType`` (the same numbers).
    home_row : bool
        Mission row 0 is the home position (ArduPilot): uploaded as a placeholder, read back
        as the vehicle's real home, never flown.
    nan_params_refused : bool
        ``AP_Mission::sanity_check_params`` refuses NaN params (except a few yaws): the
        upload sends 0 for them, and a NaN a vehicle stores reads back as 0.
    param_rules : mapping
        Mission type -> command -> {param index -> how} (`STORAGE`); a command missing from
        the table is not modelled.
    rules_for_global_frames_only : bool
        PX4: only items in a global frame are parsed into the navigator's struct; frame
        MISSION items keep param1-4.
    location_commands : frozenset of int or None
        ArduPilot: the commands that keep a frame and x / y / z; None: every command does.
    mission_alt_step_m : float or None
        Resolution a mission item's altitude is stored with (ArduPilot: 0.01, centimetres).
    autocontinue_readback : mapping
        Mission type -> the autocontinue every item of that type reads back with.
    fence_readback_frames : tuple of int
        The frames fence points read back in, whatever frame they were sent in.
    rally_alt_whole_m : bool
        Rally altitudes are stored in whole metres (ArduPilot int16).
    mission_frame_xy_float : bool
        PX4 keeps x / y of a frame MISSION item as float32 (``mission_item_s.params[4..5]``).
    marks_current : bool
        The vehicle reports the current item in a download (PX4).
    accepts_do_set_mission_current : bool
        ``MAV_CMD_DO_SET_MISSION_CURRENT`` works (PX4 1.15.2 answers UNSUPPORTED; use
        ``MISSION_SET_CURRENT``).
    clear_all_types_at_once : bool
        ``MISSION_CLEAR_ALL`` for mission type 255 (ALL) works (ArduCopter 4.7 answers
        MAV_MISSION_UNSUPPORTED: clear 0, 1 and 2 one by one).
    stores_as_received : frozenset of int
        Mission types whose partial upload the vehicle keeps as received (ArduPilot writes
        mission and rally items as they arrive), so a backup restore is needed after a
        failure.
    cleared_mission_downloads_home : bool
        A cleared mission downloads as its home row alone (count 1).
    stray_item_answered_error : bool
        An item that arrives outside an upload is answered with MAV_MISSION_ERROR
        (ArduPilot): after the last item that means the final ACK was lost.
    no_space_means_full : bool
        MAV_MISSION_NO_SPACE to MISSION_COUNT without a capacity STATUSTEXT means the
        vehicle is full (PX4); ArduPilot says it while its storage is not ready yet.
    takes_off_in_auto : bool
        The mission's NAV_TAKEOFF lifts the vehicle off the ground when the mission starts
        (PX4). ArduCopter needs GUIDED, a takeoff command and then AUTO.
    mission_start_needs_armed : bool
        ``MAV_CMD_MISSION_START`` is refused (FAILED) while disarmed (ArduCopter,
        GCS_MAVLink_Copter).
    item_acceptance_radius : bool
        A NAV_WAYPOINT's param2 sets its acceptance radius (PX4); ArduCopter uses
        WPNAV_RADIUS for every waypoint.
    custom_mode_is_main_sub : bool
        ``custom_mode`` is PX4's ``main_mode << 16 | sub_mode << 24`` (else a plain mode
        number, ArduCopter).
    mode_follows_item : bool
        The reported mode follows the mission item being flown (PX4: AUTO.RTL for an RTL
        item, AUTO.MISSION while landing, AUTO.LOITER once done); ArduCopter stays in AUTO.
    modes : mapping
        Role -> the mode name the vehicle reports: ``idle``, ``mission``, ``rtl``, ``land``.
    custom_modes : mapping
        Role -> ``HEARTBEAT.custom_mode`` number where the protocol needs one (ArduCopter
        ``guided`` = 4, ``auto`` = 3).
    firmware_version : int
        ``AUTOPILOT_VERSION.flight_sw_version`` the loopback vehicle reports.
    params : ParamProtocol
        The parameter table and how the parameter protocol answers.
    """

    name: str
    label: str
    mav_autopilot: int
    qgc_firmware_type: int
    home_row: bool
    nan_params_refused: bool
    param_rules: Mapping[int, Rules]
    rules_for_global_frames_only: bool
    location_commands: frozenset[int] | None
    mission_alt_step_m: float | None
    autocontinue_readback: Mapping[int, int]
    fence_readback_frames: tuple[int, ...]
    rally_alt_whole_m: bool
    mission_frame_xy_float: bool
    marks_current: bool
    accepts_do_set_mission_current: bool
    clear_all_types_at_once: bool
    stores_as_received: frozenset[int]
    cleared_mission_downloads_home: bool
    stray_item_answered_error: bool
    no_space_means_full: bool
    takes_off_in_auto: bool
    mission_start_needs_armed: bool
    item_acceptance_radius: bool
    custom_mode_is_main_sub: bool
    mode_follows_item: bool
    modes: Mapping[str, str]
    custom_modes: Mapping[str, int]
    firmware_version: int
    params: ParamProtocol

    @property
    def first_real_seq(self) -> int:
        """The seq of the first flown mission item (1 after ArduPilot's home row)."""
        return 1 if self.home_row else 0

    def param_rule(self, mission_type: int, command: int,
                   positional: bool) -> Mapping[int, str] | None:
        """How this firmware stores each param of `command`, or None when it is not modelled.

        `positional`: the item is in a global frame (PX4 parses only those).
        """
        if self.rules_for_global_frames_only and not positional:
            return None
        table = self.param_rules.get(int(mission_type))
        return None if table is None else table.get(int(command))

    def stores_location(self, command: int) -> bool:
        """Whether a mission item of `command` keeps its frame and x / y / z."""
        return self.location_commands is None or int(command) in self.location_commands

    def keeps_location(self, mission_type: int, command: int) -> bool | None:
        """`stores_location` for a mission command the rules model; None when not modelled."""
        if self.location_commands is None:
            return True
        if int(mission_type) != MissionType.MISSION:
            return None
        if int(command) not in self.param_rules[MissionType.MISSION]:
            return None
        return int(command) in self.location_commands


PX4 = FirmwareProfile(
    name="px4",
    label="PX4",
    mav_autopilot=12,
    qgc_firmware_type=12,
    home_row=False,
    nan_params_refused=False,
    param_rules=MappingProxyType({int(t): _PX4_RULES for t in MissionType}),
    rules_for_global_frames_only=True,
    location_commands=None,
    mission_alt_step_m=None,
    autocontinue_readback=MappingProxyType({int(MissionType.FENCE): 0}),
    fence_readback_frames=(0, 5),
    rally_alt_whole_m=False,
    mission_frame_xy_float=True,
    marks_current=True,
    accepts_do_set_mission_current=False,
    clear_all_types_at_once=True,
    stores_as_received=frozenset(),
    cleared_mission_downloads_home=False,
    stray_item_answered_error=False,
    no_space_means_full=True,
    takes_off_in_auto=True,
    mission_start_needs_armed=False,
    item_acceptance_radius=True,
    custom_mode_is_main_sub=True,
    mode_follows_item=True,
    modes=MappingProxyType({"idle": "AUTO.LOITER", "mission": "AUTO.MISSION",
                            "rtl": "AUTO.RTL", "land": "AUTO.LAND"}),
    custom_modes=MappingProxyType({}),
    firmware_version=(1 << 24) | (15 << 16),
    params=PX4_PARAMS,
)

ARDUPILOT = FirmwareProfile(
    name="ardupilot",
    label="ArduPilot",
    mav_autopilot=3,
    qgc_firmware_type=3,
    home_row=True,
    nan_params_refused=True,
    param_rules=MappingProxyType({int(MissionType.MISSION): _AP_MISSION,
                                  int(MissionType.FENCE): _AP_FENCE,
                                  int(MissionType.RALLY): _AP_RALLY}),
    rules_for_global_frames_only=False,
    location_commands=_AP_LOCATION,
    mission_alt_step_m=0.01,
    autocontinue_readback=MappingProxyType({int(MissionType.MISSION): 1,
                                            int(MissionType.FENCE): 0,
                                            int(MissionType.RALLY): 0}),
    fence_readback_frames=(0,),
    rally_alt_whole_m=True,
    mission_frame_xy_float=False,
    marks_current=False,
    accepts_do_set_mission_current=True,
    clear_all_types_at_once=False,
    stores_as_received=frozenset({int(MissionType.MISSION), int(MissionType.RALLY)}),
    cleared_mission_downloads_home=True,
    stray_item_answered_error=True,
    no_space_means_full=False,
    takes_off_in_auto=False,
    mission_start_needs_armed=True,
    item_acceptance_radius=False,
    custom_mode_is_main_sub=False,
    mode_follows_item=False,
    modes=MappingProxyType({"idle": "STABILIZE", "mission": "AUTO", "rtl": "RTL",
                            "land": "LAND"}),
    custom_modes=MappingProxyType({"guided": 4, "auto": 3}),
    firmware_version=(4 << 24) | (6 << 16),
    params=ARDUPILOT_PARAMS,
)

PROFILES: Mapping[str, FirmwareProfile] = MappingProxyType({p.name: p for p in (PX4, ARDUPILOT)})
FIRMWARES = tuple(PROFILES)


def profile_of(firmware: str | FirmwareProfile) -> FirmwareProfile:
    """The profile of `firmware` (``"px4"`` / ``"ardupilot"``; a profile is returned as is).

    Raises
    ------
    MissionValueError
        Not a firmware this project knows.
    """
    if isinstance(firmware, FirmwareProfile):
        return firmware
    try:
        return PROFILES[firmware]
    except (KeyError, TypeError):
        raise MissionValueError(
            f"firmware must be one of {FIRMWARES}, got {firmware!r}") from None


def by_autopilot(mav_autopilot: int) -> FirmwareProfile | None:
    """The profile of a ``HEARTBEAT.autopilot`` value (12 / 3), else None."""
    return next((p for p in PROFILES.values() if p.mav_autopilot == mav_autopilot), None)


def stored_param(how: str, value: float, *, nan_reads_zero: bool = False) -> float:
    """The value a param stored `how` reads back as (float32, as on the wire).

    `nan_reads_zero`: the firmware holds the param in an integer or treats NaN as unset
    (ArduPilot), so a NaN reads back 0 (a ``land_dir`` flag +1).
    """
    if how == "yaw":
        return _px4_yaw(value)
    if math.isnan(value):
        if how == "land_dir":
            return 1.0
        return value if (how == "f" and not nan_reads_zero) else 0.0
    if how == "u16":
        return float(math.trunc(min(max(value, 0.0), 65535.0)))
    if how == "u8":
        return float(math.trunc(min(max(value, 0.0), 255.0)))
    if how == "abs_u16":
        magnitude = float(math.trunc(min(abs(value), 65535.0)))
        return -magnitude if value < 0 else magnitude
    if how == "sign":
        return -1.0 if value < 0 else 1.0
    if how == "land_dir":
        return -1.0 if value <= -_FLT_EPSILON else 1.0
    if how == "flag":
        return 1.0 if value > 0 else 0.0
    if how == "vertex":
        if not math.isfinite(value):
            return 0.0
        return float(math.trunc(min(max(value + 0.5, 0.0), 65535.0)))
    return float(_F32(value))


def _px4_yaw(deg: float) -> float:
    # wrap_2pi(radians(p4)) in float32, as mission_item_s.yaw, read back in degrees.
    if not math.isfinite(deg):
        return deg
    rad = _F32(math.radians(deg))
    two_pi = _F32(2 * math.pi)
    wrapped = rad - two_pi * _F32(math.floor(rad / two_pi))
    return float(_F32(math.degrees(float(wrapped))))
