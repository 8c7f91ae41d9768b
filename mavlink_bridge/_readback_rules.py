"""What PX4 and ArduCopter keep of an uploaded item: the rules `compare` tolerates.

Each rule is read off the firmware source, per command and mission type:

- PX4 ``src/modules/mavlink/mavlink_mission.cpp``: ``parse_mavlink_mission_item`` copies, for
  items in a global frame, only the params the navigator uses into ``mission_item_s``
  (NAV_WAYPOINT: time_inside, acceptance_radius, yaw = ``wrap_2pi(radians(p4))``);
  ``format_mavlink_mission_item`` zeroes param1-4 and writes back just those. Items in frame
  MISSION keep param1-4 as floats. Fence points are re-read from ``mission_fence_point_s``
  into a zeroed ``mission_item_s`` whose ``altitude_is_relative`` is false, so every fence
  point comes back in frame GLOBAL(_INT), whatever frame it was sent in.
- ArduPilot ``libraries/AP_Mission/AP_Mission.cpp`` (Copter build):
  ``mavlink_int_to_mission_cmd`` packs a command into 15 bytes (a uint16 ``p1`` plus a
  location or a 12-byte struct); ``mission_cmd_to_mavlink_int`` starts from param1-4 = 0,
  autocontinue = 1 and fills only what was stored. Only ``stored_in_location`` commands keep
  a frame and x / y / z; the others come back in a zeroed packet (frame 0, x = y = z = 0).
  Fence items (``MissionItemProtocol_Fence``): vertex count (uint8) or radius in param1,
  x / y, z = 0, frame 0. Rally points (``MissionItemProtocol_Rally``): int16 whole-metre
  altitude, frame GLOBAL_RELATIVE_ALT, no params.

A rule maps a param index to how the firmware stores it (``_HOW``); an index missing from a
command's rule reads back 0. Commands without a rule get no firmware-specific tolerance.
"""

from __future__ import annotations

import math

import numpy as np

from missions.items import Command, MissionType

# how -> a description of the storage, for the tolerated difference's reason.
_HOW = {
    "f": "as float32",
    "u16": "as a whole number (uint16, truncated)",
    "u8": "as a whole number (uint8, truncated)",
    "abs_u16": "as whole metres (uint16 of |p|) with its sign as the direction",
    "sign": "only as a direction (-1 if negative, else +1)",
    "land_dir": "only as a direction flag (-1 if negative, else +1; NaN -> +1)",
    "flag": "only as a flag (1 if > 0, else 0)",
    "yaw": "as radians wrapped to [0, 2 pi), read back in degrees",
    "vertex": "as a uint16 rounded to the nearest integer",
}

# PX4 global-frame items: param index -> how (parse / format_mavlink_mission_item).
_PX4: dict[int, dict[int, str]] = {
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
}

# ArduCopter mission items (mission type 0): param index -> how.
_AP_MISSION: dict[int, dict[int, str]] = {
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
    177: {1: "u16", 2: "f"},  # DO_JUMP (target uint16, num_times int16)
    Command.DO_CHANGE_SPEED: {1: "u8", 2: "f", 3: "f"},  # speed_type, target_ms, throttle_pct
    179: {1: "u16"},  # DO_SET_HOME
    189: {},  # DO_LAND_START
    201: {1: "u16"},  # DO_SET_ROI
}
# AP_Mission::stored_in_location: the commands that keep a frame and x / y / z.
_AP_LOCATION = frozenset({16, 17, 18, 19, 21, 22, 30, 31, 82, 84, 85, 92, 94, 179, 189, 191, 201})

_AP_FENCE: dict[int, dict[int, str]] = {
    Command.NAV_FENCE_RETURN_POINT: {},
    Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION: {1: "u8"},  # AC_PolyFenceItem.vertex_count
    Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION: {1: "u8"},
    Command.NAV_FENCE_CIRCLE_INCLUSION: {1: "f"},  # AC_PolyFenceItem.radius
    Command.NAV_FENCE_CIRCLE_EXCLUSION: {1: "f"},
}
_AP_RALLY: dict[int, dict[int, str]] = {Command.NAV_RALLY_POINT: {}}

_FLT_EPSILON = float(np.finfo(np.float32).eps)  # AP_Math is_negative(): x <= -FLT_EPSILON


def command_name(command: int) -> str:
    """``NAV_WAYPOINT`` for 16; the number for a command this project does not name."""
    try:
        return Command(command).name
    except ValueError:
        return f"command {command}"


def firmware_label(firmware: str) -> str:
    """How a reason names the firmware."""
    return {"px4": "PX4", "ardupilot": "ArduPilot"}.get(firmware, firmware)


def param_rule(
    firmware: str | None, mission_type: int, command: int, positional: bool
) -> dict[int, str] | None:
    """How `firmware` stores each param of `command`, or None when it is not modelled."""
    if firmware == "px4":
        # Frame MISSION items keep param1-4 (params[0..3]); only global items are parsed.
        return _PX4.get(command) if positional else None
    if firmware == "ardupilot":
        tables: dict[int, dict[int, dict[int, str]]] = {
            MissionType.MISSION: _AP_MISSION,
            MissionType.FENCE: _AP_FENCE,
            MissionType.RALLY: _AP_RALLY,
        }
        table = tables.get(int(mission_type))
        return None if table is None else table.get(command)
    return None


def stored_param(how: str, value: float) -> float:
    """The value a param stored `how` reads back as (float32, as on the wire)."""
    if how == "yaw":
        return _px4_yaw(value)
    if math.isnan(value):
        # ArduPilot accepts NaN only where it means "unset"; integer fields hold 0.
        return 1.0 if how == "land_dir" else (value if how == "f" else 0.0)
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
        return float(math.trunc(min(max(value + 0.5, 0.0), 65535.0)))
    return float(np.float32(value))


def _px4_yaw(deg: float) -> float:
    if not math.isfinite(deg):
        return deg
    return math.degrees(math.radians(deg) % (2 * math.pi))


def describe(how: str) -> str:
    """The storage `how` in words, for a tolerated difference's reason."""
    return _HOW[how]


def ardupilot_keeps_location(mission_type: int, command: int) -> bool | None:
    """True / False for a modelled ArduPilot mission command, None when not modelled."""
    if int(mission_type) != MissionType.MISSION or command not in _AP_MISSION:
        return None
    return command in _AP_LOCATION
