"""The one place that imports pymavlink, chooses MAVLink 2, and converts mission items.

pymavlink reads ``MAVLINK20`` when it is first imported, so every module of ours that needs
pymavlink imports it from here.
"""

from __future__ import annotations

import math
import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # must follow the environment choice above

from missions.items import MissionItem

mavlink = mavutil.mavlink

__all__ = ["item_from_message", "item_to_message", "mavlink", "mavutil"]

if mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # pragma: no cover - guards a mis-ordered import
    raise ImportError(
        "pymavlink was imported before mavlink_bridge chose MAVLink 2; "
        "set MAVLINK20=1 in the environment or import mavlink_bridge first"
    )


def item_to_message(
    item: MissionItem, *, target_system: int, target_component: int
) -> mavutil.mavlink.MAVLink_message:
    """``MISSION_ITEM_INT`` for `item`, addressed to the given target."""
    return mavlink.MAVLink_mission_item_int_message(
        target_system,
        target_component,
        item.seq,
        item.frame,
        item.command,
        item.current,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x,
        item.y,
        item.z,
        item.mission_type,
    )


# Frames whose x / y are latitude / longitude: MISSION_ITEM carries them in float degrees.
GLOBAL_FRAMES = (0, 3, 5, 6, 10, 11)


def item_from_message(message, *, strict: bool = False) -> MissionItem:
    """A `MissionItem` from a received ``MISSION_ITEM_INT`` or deprecated ``MISSION_ITEM``.

    ``MISSION_ITEM`` x / y are float degrees only in global frames (they become degE7 with
    ``round()``); in other frames they are plain numbers (params 5 / 6), sent unscaled.

    Parameters
    ----------
    strict : bool
        The vehicle side: a non-finite ``MISSION_ITEM`` x / y or altitude raises ValueError
        (the item is refused). The GCS side (default) reads them as 0, so the readback
        comparison reports the difference instead of the decoder failing.
    """
    name = message.get_type()
    if name == "MISSION_ITEM_INT":
        x, y = int(message.x), int(message.y)
    elif name == "MISSION_ITEM":
        scale = 1e7 if int(message.frame) in GLOBAL_FRAMES else 1.0
        finite = math.isfinite(message.x) and math.isfinite(message.y)
        if strict and not finite:
            raise ValueError("MISSION_ITEM x / y must be finite")
        x = round(message.x * scale) if math.isfinite(message.x) else 0
        y = round(message.y * scale) if math.isfinite(message.y) else 0
    else:
        raise ValueError(f"not a mission item message: {name}")
    z = float(message.z)
    if not strict and not math.isfinite(z):
        z = 0.0
    return MissionItem(
        seq=int(message.seq),
        frame=int(message.frame),
        command=int(message.command),
        current=int(message.current),
        autocontinue=int(message.autocontinue),
        param1=float(message.param1),
        param2=float(message.param2),
        param3=float(message.param3),
        param4=float(message.param4),
        x=x,
        y=y,
        z=z,
        mission_type=int(getattr(message, "mission_type", 0)),
    )
