"""How PX4 and ArduCopter store a mission item, i.e. what a download returns for it.

Used by the loopback autopilot's ``readback="firmware"`` mode. Each function maps an uploaded
`MissionItem` to the one the firmware sends back. The per-command param rules are the
firmware profile's (`missions.firmware`), the same tables the verifier tolerates; the recorded
PX4 and ArduCopter transcripts check them (``tests/bridge/test_firmware_transcripts.py``).
Following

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

from missions.firmware import ARDUPILOT, PX4, stored_param
from missions.items import MissionItem

__all__ = ["ardupilot_firmware_readback", "px4_firmware_readback"]

_F32 = np.float32


def _params(item: MissionItem, rule, *, nan_reads_zero: bool) -> list[float]:
    return [
        stored_param(rule[i + 1], p, nan_reads_zero=nan_reads_zero) if (i + 1) in rule else 0.0
        for i, p in enumerate(item.params)
    ]


def px4_firmware_readback(item: MissionItem) -> MissionItem:
    """What PX4 returns (to MISSION_REQUEST_INT) for an uploaded `item`."""
    if item.frame == 2:  # no coordinates: x / y / z in mission_item_s float params[4..6]
        return replace(
            item, param1=float(_F32(item.param1)), param2=float(_F32(item.param2)),
            param3=float(_F32(item.param3)), param4=float(_F32(item.param4)),
            x=round(float(_F32(item.x))), y=round(float(_F32(item.y))), z=float(_F32(item.z)),
        )  # fmt: skip
    # A global command the table does not model keeps none of its params.
    rule = PX4.param_rule(item.mission_type, item.command, True) or {}
    params = _params(item, rule, nan_reads_zero=False)
    frame = 6 if item.frame in (3, 6) else 5
    autocontinue = PX4.autocontinue_readback.get(item.mission_type, item.autocontinue)
    if item.mission_type == 1:
        # send_mission_item re-reads a fence point into a zeroed mission_item_s:
        # altitude_is_relative is false, so it always answers GLOBAL_INT (PX4 v1.15.2 SITL).
        frame = PX4.fence_readback_frames[-1]
    return replace(
        item, frame=frame, autocontinue=autocontinue, param1=params[0], param2=params[1],
        param3=params[2], param4=params[3], z=float(_F32(item.z)),
    )  # fmt: skip


_AP_FRAME = {0: 0, 5: 0, 3: 3, 6: 3, 10: 10, 11: 10}


def ardupilot_firmware_readback(item: MissionItem) -> MissionItem:
    """What ArduCopter returns for an uploaded `item` of any mission type."""
    if item.mission_type == 1:
        return _ardupilot_fence_readback(item)
    if item.mission_type == 2:
        return _ardupilot_rally_readback(item)
    rule = ARDUPILOT.param_rule(item.mission_type, item.command, True)
    if rule is None:  # generic: params as float32, NaN -> 0
        params = [0.0 if math.isnan(p) else float(_F32(p)) for p in item.params]
    else:
        params = _params(item, rule, nan_reads_zero=True)
    if ARDUPILOT.stores_location(item.command):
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
    rule = ARDUPILOT.param_rule(item.mission_type, item.command, True) or {}
    p1 = stored_param(rule[1], item.param1, nan_reads_zero=True) if 1 in rule else 0.0
    return replace(
        item, frame=ARDUPILOT.fence_readback_frames[0], current=0,
        autocontinue=ARDUPILOT.autocontinue_readback[1], param1=p1, param2=0.0, param3=0.0,
        param4=0.0, z=0.0,
    )  # fmt: skip


def _ardupilot_rally_readback(item: MissionItem) -> MissionItem:
    # MissionItemProtocol_Rally: RallyLocation.alt is int16 metres (ret.alt = cmd.z);
    # get_item answers GLOBAL_RELATIVE_ALT with no params and autocontinue 0.
    return replace(
        item, frame=3, current=0, autocontinue=0, param1=0.0, param2=0.0, param3=0.0,
        param4=0.0, z=float(math.trunc(float(_F32(item.z)))),
    )  # fmt: skip
