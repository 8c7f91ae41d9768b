"""The friendly mission model (degrees, metres, seconds) and its ONE conversion to the wire.

`to_item` turns an action into a `MissionItem` (``MISSION_ITEM_INT``); `from_item` turns an
item back into the action that produces exactly that item, or into a `RawItem` when no
friendly action does (unknown commands, other frames, unusual params): so every item
survives ``from_item`` -> ``to_item`` unchanged.

Degrees become degE7 with ``round()``, never truncation (truncation moves every point up
to 1.1 cm towards 0/0, always in the same direction).

Example
-------
>>> item = to_item(Waypoint(lat_deg=47.1, lon_deg=8.5, alt_m=20.0, acceptance_radius_m=1.5),
...                seq=3)
>>> item.command, item.frame, item.x, item.param2
(16, 3, 471000000, 1.5)
>>> from_item(item) == Waypoint(lat_deg=47.1, lon_deg=8.5, alt_m=20.0, acceptance_radius_m=1.5)
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from missions.errors import MissionValueError
from missions.items import Command, Frame, MissionItem, MissionType

__all__ = [
    "Action",
    "ChangeSpeed",
    "FenceVertex",
    "Land",
    "LoiterUnlimited",
    "RawItem",
    "ReturnToLaunch",
    "Takeoff",
    "Waypoint",
    "deg_to_e7",
    "e7_to_deg",
    "from_item",
    "to_item",
]

_NAN = float("nan")


def deg_to_e7(value_deg: float) -> int:
    """Degrees -> degE7 integer, rounded to nearest (never truncated)."""
    return round(float(value_deg) * 1e7)


def e7_to_deg(value_e7: int) -> float:
    """degE7 integer -> degrees."""
    return int(value_e7) / 1e7


def _check_position(owner: str, lat_deg: float, lon_deg: float, alt_m: float) -> None:
    for name, value in (("lat_deg", lat_deg), ("lon_deg", lon_deg), ("alt_m", alt_m)):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise MissionValueError(f"{owner}.{name} must be a number, got {value!r}")
        if not math.isfinite(value):
            raise MissionValueError(f"{owner}.{name} must be finite, got {value!r}")
    if not -90.0 <= lat_deg <= 90.0:
        raise MissionValueError(f"{owner}.lat_deg {lat_deg} is outside [-90, 90]")
    if not -180.0 <= lon_deg <= 180.0:
        raise MissionValueError(f"{owner}.lon_deg {lon_deg} is outside [-180, 180]")


def _check_nonneg(owner: str, name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MissionValueError(f"{owner}.{name} must be a finite number, got {value!r}")
    if value < 0:
        raise MissionValueError(f"{owner}.{name} must be >= 0, got {value}")


def _check_yaw(owner: str, yaw_deg: float | None) -> None:
    if yaw_deg is None:
        return
    if isinstance(yaw_deg, bool) or not isinstance(yaw_deg, (int, float)):
        raise MissionValueError(f"{owner}.yaw_deg must be a number or None, got {yaw_deg!r}")
    if not math.isfinite(yaw_deg):
        raise MissionValueError(f"{owner}.yaw_deg must be finite (None means keep heading)")


def _yaw_param(yaw_deg: float | None) -> float:
    # NaN in param4 means "keep the current heading" on PX4 and ArduPilot.
    return _NAN if yaw_deg is None else float(yaw_deg)


def _yaw_from(param: float) -> float | None:
    return None if math.isnan(param) else param


@dataclass(frozen=True, kw_only=True)
class Waypoint:
    """Fly to a point (``NAV_WAYPOINT``); `alt_m` is relative to home.

    `acceptance_radius_m` must be > 0.01: PX4 treats smaller values as "use NAV_ACC_RAD".
    """

    lat_deg: float
    lon_deg: float
    alt_m: float
    acceptance_radius_m: float
    hold_s: float = 0.0
    yaw_deg: float | None = None

    def __post_init__(self) -> None:
        _check_position("Waypoint", self.lat_deg, self.lon_deg, self.alt_m)
        _check_nonneg("Waypoint", "hold_s", self.hold_s)
        _check_nonneg("Waypoint", "acceptance_radius_m", self.acceptance_radius_m)
        if self.acceptance_radius_m <= 0.01:
            raise MissionValueError(
                f"Waypoint.acceptance_radius_m {self.acceptance_radius_m} must be > 0.01 m "
                "(PX4 falls back to NAV_ACC_RAD for smaller values)"
            )
        _check_yaw("Waypoint", self.yaw_deg)


@dataclass(frozen=True, kw_only=True)
class Takeoff:
    """Climb to `alt_m` (relative to home) above the given point (``NAV_TAKEOFF``)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    yaw_deg: float | None = None

    def __post_init__(self) -> None:
        _check_position("Takeoff", self.lat_deg, self.lon_deg, self.alt_m)
        if self.alt_m <= 0:
            raise MissionValueError(f"Takeoff.alt_m must be > 0, got {self.alt_m}")
        _check_yaw("Takeoff", self.yaw_deg)


@dataclass(frozen=True, kw_only=True)
class Land:
    """Land at the given point (``NAV_LAND``); `alt_m` is relative to home."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0
    yaw_deg: float | None = None

    def __post_init__(self) -> None:
        _check_position("Land", self.lat_deg, self.lon_deg, self.alt_m)
        _check_yaw("Land", self.yaw_deg)


@dataclass(frozen=True, kw_only=True)
class LoiterUnlimited:
    """Hold at a point until the operator intervenes (``NAV_LOITER_UNLIM``)."""

    lat_deg: float
    lon_deg: float
    alt_m: float
    radius_m: float = 0.0
    yaw_deg: float | None = None

    def __post_init__(self) -> None:
        _check_position("LoiterUnlimited", self.lat_deg, self.lon_deg, self.alt_m)
        _check_nonneg("LoiterUnlimited", "radius_m", self.radius_m)
        _check_yaw("LoiterUnlimited", self.yaw_deg)


@dataclass(frozen=True, kw_only=True)
class ReturnToLaunch:
    """Return to the launch point (``NAV_RETURN_TO_LAUNCH``) at the vehicle's RTL altitude,
    in a straight line: NOT along the planned route."""


@dataclass(frozen=True, kw_only=True)
class ChangeSpeed:
    """Set the ground speed (``DO_CHANGE_SPEED``: p1 = 1 ground speed, p2 = m/s,
    p3 = -1 throttle unchanged)."""

    speed_m_s: float

    def __post_init__(self) -> None:
        _check_nonneg("ChangeSpeed", "speed_m_s", self.speed_m_s)
        if self.speed_m_s == 0:
            raise MissionValueError("ChangeSpeed.speed_m_s must be > 0")


@dataclass(frozen=True, kw_only=True)
class FenceVertex:
    """One geofence polygon vertex (``NAV_FENCE_POLYGON_VERTEX_INCLUSION`` / ``_EXCLUSION``).

    `vertex_count` is the number of vertices of the polygon it belongs to (p1, the same on
    every vertex).
    """

    lat_deg: float
    lon_deg: float
    vertex_count: int
    inclusion: bool = True

    def __post_init__(self) -> None:
        _check_position("FenceVertex", self.lat_deg, self.lon_deg, 0.0)
        count = self.vertex_count
        if isinstance(count, bool) or not isinstance(count, int) or count < 3:
            raise MissionValueError(f"FenceVertex.vertex_count must be an int >= 3, got {count!r}")


@dataclass(frozen=True, kw_only=True)
class RawItem:
    """An item no friendly action describes, kept exactly (seq is renumbered on use)."""

    item: MissionItem


Action = (
    Waypoint
    | Takeoff
    | Land
    | LoiterUnlimited
    | ReturnToLaunch
    | ChangeSpeed
    | FenceVertex
    | RawItem
)

_REL = int(Frame.GLOBAL_RELATIVE_ALT)


def _f32(value: float) -> float:
    # Params and z are float32 on the wire: quantise here so the item a vehicle sends back
    # compares equal to the one we built.
    return float(np.float32(value))


def to_item(action: Action, *, seq: int, current: int = 0) -> MissionItem:
    """The ``MISSION_ITEM_INT`` for `action` at position `seq` (the one conversion).

    Params and altitude are rounded to float32, what ``MISSION_ITEM_INT`` carries.
    """
    if isinstance(action, RawItem):
        fields = action.item.as_dict()
        fields.update(seq=seq, current=current)
        return MissionItem(**fields)
    item = _friendly_item(action, seq=seq, current=current)
    return MissionItem(
        **{
            **item.as_dict(),
            **{
                name: _f32(getattr(item, name))
                for name in ("param1", "param2", "param3", "param4", "z")
            },
        }
    )


def _friendly_item(action: Action, *, seq: int, current: int) -> MissionItem:
    common = {"seq": seq, "current": current, "autocontinue": 1}
    if isinstance(action, Waypoint):
        return MissionItem(
            frame=_REL,
            command=Command.NAV_WAYPOINT,
            param1=float(action.hold_s),
            param2=float(action.acceptance_radius_m),
            param3=0.0,
            param4=_yaw_param(action.yaw_deg),
            x=deg_to_e7(action.lat_deg),
            y=deg_to_e7(action.lon_deg),
            z=float(action.alt_m),
            **common,
        )
    if isinstance(action, Takeoff):
        return MissionItem(
            frame=_REL,
            command=Command.NAV_TAKEOFF,
            param4=_yaw_param(action.yaw_deg),
            x=deg_to_e7(action.lat_deg),
            y=deg_to_e7(action.lon_deg),
            z=float(action.alt_m),
            **common,
        )
    if isinstance(action, Land):
        return MissionItem(
            frame=_REL,
            command=Command.NAV_LAND,
            param4=_yaw_param(action.yaw_deg),
            x=deg_to_e7(action.lat_deg),
            y=deg_to_e7(action.lon_deg),
            z=float(action.alt_m),
            **common,
        )
    if isinstance(action, LoiterUnlimited):
        return MissionItem(
            frame=_REL,
            command=Command.NAV_LOITER_UNLIM,
            param3=float(action.radius_m),
            param4=_yaw_param(action.yaw_deg),
            x=deg_to_e7(action.lat_deg),
            y=deg_to_e7(action.lon_deg),
            z=float(action.alt_m),
            **common,
        )
    if isinstance(action, ReturnToLaunch):
        return MissionItem(frame=Frame.MISSION, command=Command.NAV_RETURN_TO_LAUNCH, **common)
    if isinstance(action, ChangeSpeed):
        return MissionItem(
            frame=Frame.MISSION,
            command=Command.DO_CHANGE_SPEED,
            param1=1.0,
            param2=float(action.speed_m_s),
            param3=-1.0,
            param4=0.0,
            **common,
        )
    if isinstance(action, FenceVertex):
        command = (
            Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION
            if action.inclusion
            else Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        )
        return MissionItem(
            frame=Frame.GLOBAL,
            command=command,
            param1=float(action.vertex_count),
            x=deg_to_e7(action.lat_deg),
            y=deg_to_e7(action.lon_deg),
            z=0.0,
            mission_type=MissionType.FENCE,
            **common,
        )
    raise MissionValueError(f"not a mission action: {action!r}")


def _candidate(item: MissionItem) -> Action | None:
    lat, lon, alt = e7_to_deg(item.x), e7_to_deg(item.y), item.z
    command, frame = item.command, item.frame
    try:
        if command == Command.NAV_WAYPOINT and frame == _REL:
            return Waypoint(
                lat_deg=lat,
                lon_deg=lon,
                alt_m=alt,
                hold_s=item.param1,
                acceptance_radius_m=item.param2,
                yaw_deg=_yaw_from(item.param4),
            )
        if command == Command.NAV_TAKEOFF and frame == _REL:
            return Takeoff(lat_deg=lat, lon_deg=lon, alt_m=alt, yaw_deg=_yaw_from(item.param4))
        if command == Command.NAV_LAND and frame == _REL:
            return Land(lat_deg=lat, lon_deg=lon, alt_m=alt, yaw_deg=_yaw_from(item.param4))
        if command == Command.NAV_LOITER_UNLIM and frame == _REL:
            return LoiterUnlimited(
                lat_deg=lat,
                lon_deg=lon,
                alt_m=alt,
                radius_m=item.param3,
                yaw_deg=_yaw_from(item.param4),
            )
        if command == Command.NAV_RETURN_TO_LAUNCH and frame == Frame.MISSION:
            return ReturnToLaunch()
        if command == Command.DO_CHANGE_SPEED and frame == Frame.MISSION:
            return ChangeSpeed(speed_m_s=item.param2)
        if (
            command
            in (
                Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
            )
            and frame == Frame.GLOBAL
            and float(item.param1).is_integer()
        ):
            return FenceVertex(
                lat_deg=lat,
                lon_deg=lon,
                vertex_count=int(item.param1),
                inclusion=command == Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            )
    except MissionValueError:
        return None
    return None


def from_item(item: MissionItem) -> Action:
    """The friendly action that `to_item` turns back into exactly `item`, else `RawItem`."""
    action = _candidate(item)
    if action is not None and to_item(action, seq=item.seq, current=item.current) == item:
        return action
    return RawItem(item=item)
