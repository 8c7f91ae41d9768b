"""The wire-exact mission model: one `MissionItem` is one MAVLink ``MISSION_ITEM_INT``.

This is what the bridge sends and compares; the friendly model (degrees, metres) lives in
`missions.model` and converts to and from this one in one place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from enum import IntEnum

from missions.errors import MissionTypeError, MissionValueError

__all__ = ["Command", "Frame", "MissionItem", "MissionType"]


class MissionType(IntEnum):
    """``MAV_MISSION_TYPE``."""

    MISSION = 0
    FENCE = 1
    RALLY = 2
    ALL = 255


class Frame(IntEnum):
    """The ``MAV_FRAME`` values missions use."""

    GLOBAL = 0
    LOCAL_NED = 1
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10


class Command(IntEnum):
    """The ``MAV_CMD`` values this project writes (others pass through unchanged)."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178
    DO_SET_MISSION_CURRENT = 224
    MISSION_START = 300
    NAV_FENCE_RETURN_POINT = 5000
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


_INT32 = (-(2**31), 2**31 - 1)
_RANGES = {
    "seq": (0, 65535),
    "frame": (0, 255),
    "command": (0, 65535),
    "current": (0, 255),
    "autocontinue": (0, 255),
    "x": _INT32,
    "y": _INT32,
    "mission_type": (0, 255),
}


@dataclass(frozen=True, kw_only=True, eq=False)
class MissionItem:
    """One ``MISSION_ITEM_INT``, field for field.

    ``x`` / ``y`` are latitude / longitude in degrees * 1e7 (int32) for global frames, and
    the raw integer otherwise; ``z`` is the altitude in metres (frame-relative). Params are
    float32 on the wire; NaN is meaningful (e.g. yaw "keep").
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MissionType.MISSION

    def __post_init__(self) -> None:
        for name, (low, high) in _RANGES.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise MissionTypeError(f"MissionItem.{name} must be an int, got {value!r}")
            if not low <= value <= high:
                raise MissionValueError(f"MissionItem.{name}={value} is outside [{low}, {high}]")
            object.__setattr__(self, name, int(value))
        for name in ("param1", "param2", "param3", "param4", "z"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise MissionTypeError(f"MissionItem.{name} must be a number, got {value!r}")
            if math.isinf(value):
                raise MissionValueError(f"MissionItem.{name} must not be infinite")
            object.__setattr__(self, name, float(value))
        if math.isnan(self.z):
            raise MissionValueError("MissionItem.z must not be NaN")

    @property
    def params(self) -> tuple[float, float, float, float]:
        """``(param1, param2, param3, param4)``."""
        return (self.param1, self.param2, self.param3, self.param4)

    def _key(self) -> tuple:
        # NaN params are meaningful ("keep yaw") and must compare equal to themselves, so a
        # round trip through a file or a vehicle gives an equal item.
        return tuple(
            "nan" if isinstance(v, float) and math.isnan(v) else v
            for v in (getattr(self, f.name) for f in fields(self))
        )

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MissionItem):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    def as_dict(self) -> dict:
        """Field name -> value, in ``MISSION_ITEM_INT`` order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
