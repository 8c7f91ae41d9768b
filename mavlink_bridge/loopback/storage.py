"""How PX4 and ArduCopter store a mission item, i.e. what a download returns for it.

Used by the loopback autopilot's ``readback="firmware"`` mode. Each function maps an uploaded
`MissionItem` to the one the firmware sends back, following

- PX4 ``mavlink_mission.cpp``: ``parse_mavlink_mission_item`` keeps, for positional commands,
  only the params it uses (NAV_WAYPOINT: hold time, acceptance radius, yaw), stores yaw as
  ``wrap_2pi(radians(p4))`` and latitude / longitude as doubles; ``format_mavlink_mission_item``
  answers a MISSION_REQUEST_INT with the ``_INT`` global frames (6 for relative altitude, 5 for
  AMSL). Non-positional (frame MISSION) items keep all seven params.
- ArduPilot ``AP_Mission::mavlink_int_to_mission_cmd`` / ``mission_cmd_to_mavlink_int``
  (Copter build): a 15-byte command keeps e.g. only the integer hold time of a NAV_WAYPOINT;
  altitudes are integer centimetres; non-location commands come back in frame 0 with x = y =
  z = 0; NAV_LAND's p4 becomes +-1; NaN params come back as 0.

The default ``readback="documented"`` mode applies only the ArduPilot changes the project's
reference documents (frame 6 -> 3, NaN -> 0.0, autocontinue 1); this module is the stricter
model, for testing that a ground station's verification tolerates exactly what real vehicles do.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from missions.items import MissionItem

__all__ = ["ardupilot_firmware_readback", "px4_firmware_readback"]

_F32 = np.float32

# PX4: params kept per positional command, (index -> how). 'yaw' = wrapped degrees,
# 'bool' = (p > 0) as 0/1, 'f' = float32 as is, 'vertex' = int(p + 0.5).
_PX4_KEEP = {
    16: {1: "f", 2: "f", 4: "yaw"},
    17: {3: "f", 4: "yaw"},
    19: {1: "f", 2: "bool", 3: "f", 4: "bool"},
    21: {2: "f", 4: "yaw"},
    22: {4: "yaw"},
    31: {1: "bool", 2: "f", 4: "bool"},
    84: {4: "yaw"},
    85: {4: "yaw"},
    5001: {1: "vertex"},
    5002: {1: "vertex"},
    5003: {1: "f"},
    5004: {1: "f"},
}


def _px4_yaw(deg: float) -> float:
    if not math.isfinite(deg):
        return deg
    rad = _F32(math.radians(deg))
    two_pi = _F32(2 * math.pi)
    wrapped = rad - two_pi * _F32(math.floor(rad / two_pi))
    return float(_F32(math.degrees(float(wrapped))))


def _px4_param(how: str, value: float) -> float:
    if how == "yaw":
        return _px4_yaw(value)
    if how == "bool":
        return 1.0 if value > 0 else 0.0
    if how == "vertex":
        return float(int(value + 0.5)) if math.isfinite(value) else 0.0
    return float(_F32(value))


def px4_firmware_readback(item: MissionItem) -> MissionItem:
    """What PX4 returns (to MISSION_REQUEST_INT) for an uploaded `item`."""
    if item.frame == 2:  # no coordinates: x / y / z in mission_item_s float params[4..6]
        return replace(
            item, param1=float(_F32(item.param1)), param2=float(_F32(item.param2)),
            param3=float(_F32(item.param3)), param4=float(_F32(item.param4)),
            x=round(float(_F32(item.x))), y=round(float(_F32(item.y))), z=float(_F32(item.z)),
        )  # fmt: skip
    keep = _PX4_KEEP.get(item.command, {})
    params = [
        _px4_param(keep[i + 1], p) if (i + 1) in keep else 0.0 for i, p in enumerate(item.params)
    ]
    frame = 6 if item.frame in (3, 6) else 5
    autocontinue = item.autocontinue
    if item.mission_type == 1:
        # send_mission_item re-reads a fence point into a zeroed mission_item_s:
        # altitude_is_relative is false, so it always answers GLOBAL_INT, and
        # mission_fence_point_s has no autocontinue: it reads back 0 (PX4 v1.15.2 SITL).
        frame = 5
        autocontinue = 0
    return replace(
        item, frame=frame, autocontinue=autocontinue, param1=params[0], param2=params[1],
        param3=params[2], param4=params[3], z=float(_F32(item.z)),
    )  # fmt: skip


# ArduPilot (Copter): which params a command keeps, and how.
# 'u16' = truncated to uint16 (cmd.p1), 'f' = float32, 'sign' = -1 if p < 0 else 1,
# 'bool' = 1 if p > 0 else 0, 'land_yaw' = -1 if p < 0 else 1 (NaN -> 1).
_AP_KEEP = {
    16: {1: "u16"},
    17: {3: "abs_signed"},
    19: {1: "u16", 3: "sign", 4: "bool"},
    20: {},
    21: {1: "u16", 4: "land_yaw"},
    22: {1: "u16"},
    31: {2: "abs_signed", 4: "bool"},
    82: {1: "u16"},
    112: {1: "f"},
    114: {1: "f"},
    115: {1: "f", 2: "f", 3: "f", 4: "f"},
    177: {1: "u16", 2: "f"},
    178: {1: "u8", 2: "f", 3: "f"},
    179: {1: "u16"},
    189: {},
    201: {1: "u16"},
}
# AP_Mission::stored_in_location (195 kept from the original model; newer releases only).
_AP_LOCATION = frozenset(
    {16, 17, 18, 19, 21, 22, 30, 31, 82, 84, 85, 92, 94, 179, 189, 191, 195, 201}
)
_FLT_EPSILON = float(np.finfo(np.float32).eps)
_AP_FRAME = {0: 0, 5: 0, 3: 3, 6: 3, 10: 10, 11: 10}


def _ap_param(how: str, value: float) -> float:
    if math.isnan(value):
        return 1.0 if how == "land_yaw" else 0.0
    if how == "u16":
        return float(int(min(max(value, 0.0), 65535.0)))
    if how == "u8":
        return float(int(min(max(value, 0.0), 255.0)))
    if how == "abs_signed":
        magnitude = float(int(min(abs(value), 65535.0)))
        return -magnitude if value < 0 else magnitude
    if how == "sign":
        return -1.0 if value < 0 else 1.0
    if how == "land_yaw":  # loiter_ccw = is_negative(p4), i.e. p4 <= -FLT_EPSILON
        return -1.0 if value <= -_FLT_EPSILON else 1.0
    if how == "bool":
        return 1.0 if value > 0 else 0.0
    return float(_F32(value))


def ardupilot_firmware_readback(item: MissionItem) -> MissionItem:
    """What ArduCopter returns for an uploaded `item` of any mission type."""
    if item.mission_type == 1:
        return _ardupilot_fence_readback(item)
    if item.mission_type == 2:
        return _ardupilot_rally_readback(item)
    keep = _AP_KEEP.get(item.command)
    if keep is None:  # generic: params as float32, NaN -> 0
        params = [0.0 if math.isnan(p) else float(_F32(p)) for p in item.params]
    else:
        params = [
            _ap_param(keep[i + 1], p) if (i + 1) in keep else 0.0
            for i, p in enumerate(item.params)
        ]
    if item.command in _AP_LOCATION:
        alt_cm = int(_F32(item.z) * _F32(100.0))  # int32 centimetres, truncated
        z = float(_F32(alt_cm) * _F32(0.01))  # packet.z = alt * 0.01f
        frame, x, y = _AP_FRAME.get(item.frame, 0), item.x, item.y
    else:
        frame, x, y, z = 0, 0, 0, 0.0
    return replace(
        item, frame=frame, current=0, autocontinue=1, param1=params[0], param2=params[1],
        param3=params[2], param4=params[3], x=x, y=y, z=z,
    )  # fmt: skip


def _ardupilot_fence_readback(item: MissionItem) -> MissionItem:
    # MissionItemProtocol_Fence: AC_PolyFenceItem keeps the type, lat / lng and a uint8
    # vertex count or a float radius; get_item fills a zeroed MISSION_ITEM_INT (frame 0,
    # autocontinue 0, z = 0).
    if item.command in (5001, 5002):
        p1 = float(int(min(max(item.param1, 0.0), 255.0)))
    elif item.command in (5003, 5004):
        p1 = float(_F32(item.param1))
    else:
        p1 = 0.0
    return replace(
        item, frame=0, current=0, autocontinue=0, param1=p1, param2=0.0, param3=0.0,
        param4=0.0, z=0.0,
    )  # fmt: skip


def _ardupilot_rally_readback(item: MissionItem) -> MissionItem:
    # MissionItemProtocol_Rally: RallyLocation.alt is int16 metres (ret.alt = cmd.z);
    # get_item answers GLOBAL_RELATIVE_ALT with no params and autocontinue 0.
    return replace(
        item, frame=3, current=0, autocontinue=0, param1=0.0, param2=0.0, param3=0.0,
        param4=0.0, z=float(math.trunc(float(_F32(item.z)))),
    )  # fmt: skip
