"""A complete plan as the vehicle stores it: mission, fence and rally item lists.

Invariant (the one place the PX4 / ArduPilot numbering difference lives):

- ``firmware == "px4"``: ``items[0]`` is the first real item (usually the takeoff).
- ``firmware == "ardupilot"``: ``items[0]`` is the home-position placeholder (NAV_WAYPOINT,
  frame GLOBAL, at `planned_home`); the real items follow from seq 1.

`Mission.for_firmware` converts between the two, so the bridge can upload any mission to
either autopilot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from missions.errors import MissionValueError
from missions.firmware import FIRMWARES as _FIRMWARES
from missions.firmware import profile_of
from missions.items import Command, Frame, MissionItem, MissionType

__all__ = ["FIRMWARES", "HomePosition", "Mission"]

FIRMWARES = _FIRMWARES  # ("px4", "ardupilot"), from missions.firmware


@dataclass(frozen=True, kw_only=True)
class HomePosition:
    """Planned home: WGS84 degrees and altitude above mean sea level in metres."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lat_deg) and -90.0 <= self.lat_deg <= 90.0):
            raise MissionValueError(f"home latitude {self.lat_deg!r} is outside [-90, 90]")
        if not (math.isfinite(self.lon_deg) and -180.0 <= self.lon_deg <= 180.0):
            raise MissionValueError(f"home longitude {self.lon_deg!r} is outside [-180, 180]")
        if not math.isfinite(self.alt_amsl_m):
            raise MissionValueError(f"home altitude {self.alt_amsl_m!r} is not finite")


# The (command, param index) pairs where ArduPilot accepts NaN (AP_Mission.cpp,
# sanity_check_params); index 3 = param4.
_ARDUPILOT_NAN_OK = frozenset({(16, 3), (21, 3), (22, 3), (84, 3), (85, 2), (85, 3)})


def _ardupilot_params(item: MissionItem) -> MissionItem:
    params = item.params
    if not any(math.isnan(p) for p in params):
        return item
    fixed = [
        0.0 if math.isnan(p) and (item.command, i) not in _ARDUPILOT_NAN_OK else p
        for i, p in enumerate(params)
    ]
    return replace(item, param1=fixed[0], param2=fixed[1], param3=fixed[2], param4=fixed[3])


def _renumber(items: tuple[MissionItem, ...] | list[MissionItem]) -> tuple[MissionItem, ...]:
    return tuple(replace(item, seq=seq) for seq, item in enumerate(items))


@dataclass(frozen=True, kw_only=True)
class Mission:
    """Mission, geofence and rally items plus the metadata files carry.

    Attributes
    ----------
    items : tuple of MissionItem
        ``mission_type`` MISSION, numbered 0.. as `firmware` numbers them (see module doc).
    fence : tuple of MissionItem
        ``mission_type`` FENCE (5001/5002 polygon vertices, 5003/5004 circles).
    rally : tuple of MissionItem
        ``mission_type`` RALLY.
    firmware : str
        ``"px4"`` or ``"ardupilot"``.
    planned_home : HomePosition or None
    vehicle_type : int
        ``MAV_TYPE`` (2 = quadrotor).
    cruise_speed_m_s, hover_speed_m_s : float
    notes : tuple of str
        Human-readable remarks from the builder (e.g. clamped acceptance radii).
    """

    items: tuple[MissionItem, ...] = ()
    fence: tuple[MissionItem, ...] = ()
    rally: tuple[MissionItem, ...] = ()
    firmware: str = "px4"
    planned_home: HomePosition | None = None
    vehicle_type: int = 2
    cruise_speed_m_s: float = 5.0
    hover_speed_m_s: float = 5.0
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.firmware not in FIRMWARES:
            raise MissionValueError(f"firmware must be one of {FIRMWARES}, got {self.firmware!r}")
        for name, kind in (
            ("items", MissionType.MISSION),
            ("fence", MissionType.FENCE),
            ("rally", MissionType.RALLY),
        ):
            seq_items = tuple(getattr(self, name))
            for expected_seq, item in enumerate(seq_items):
                if item.seq != expected_seq:
                    raise MissionValueError(
                        f"{name}[{expected_seq}] has seq {item.seq}; items must be numbered 0.."
                    )
                if item.mission_type != kind:
                    raise MissionValueError(
                        f"{name}[{expected_seq}] has mission_type {item.mission_type}, "
                        f"expected {int(kind)}"
                    )
            object.__setattr__(self, name, seq_items)
        object.__setattr__(self, "notes", tuple(self.notes))

    def items_of_type(self, mission_type: int) -> tuple[MissionItem, ...]:
        """The item list for a ``MAV_MISSION_TYPE`` (0 mission, 1 fence, 2 rally)."""
        return {
            MissionType.MISSION: self.items,
            MissionType.FENCE: self.fence,
            MissionType.RALLY: self.rally,
        }[MissionType(mission_type)]

    @property
    def real_items(self) -> tuple[MissionItem, ...]:
        """The mission items without ArduPilot's home placeholder (seq as stored)."""
        return self.items[1:] if profile_of(self.firmware).home_row and self.items else self.items

    def home_placeholder(self) -> MissionItem:
        """The seq-0 item ArduPilot expects: NAV_WAYPOINT, frame GLOBAL, at the planned home."""
        home = self.planned_home or HomePosition(lat_deg=0.0, lon_deg=0.0, alt_amsl_m=0.0)
        return MissionItem(
            seq=0,
            frame=Frame.GLOBAL,
            command=Command.NAV_WAYPOINT,
            current=0,
            autocontinue=1,
            x=round(home.lat_deg * 1e7),
            y=round(home.lon_deg * 1e7),
            z=home.alt_amsl_m,
        )

    def for_firmware(self, firmware: str) -> Mission:
        """The same plan numbered for `firmware` (adds or drops the home placeholder).

        Lossless: every param is kept (files written from it hold exactly what was planned).
        `for_upload` is what a vehicle of that firmware accepts.
        """
        if firmware not in FIRMWARES:
            raise MissionValueError(f"firmware must be one of {FIRMWARES}, got {firmware!r}")
        if firmware == self.firmware:
            return self
        real = list(self.real_items)
        if profile_of(firmware).home_row:
            items = _renumber([self.home_placeholder(), *real])
        else:
            items = _renumber(real)
        return replace(self, items=items, firmware=firmware)

    def for_upload(self, firmware: str) -> Mission:
        """The plan as a `firmware` vehicle accepts it over MAVLink: `for_firmware`, and for
        ArduPilot the NaN params it would refuse set to 0.0 (its "default").

        PX4 and QGC write NaN for "unchanged" (the yaw of LOITER_UNLIM, say); ArduPilot
        refuses a NaN anywhere but the yaw (param 4) of WAYPOINT / LAND / TAKEOFF /
        VTOL_TAKEOFF / VTOL_LAND and param 3 of VTOL_LAND with MAV_MISSION_INVALID_PARAMn
        (``AP_Mission::sanity_check_params``), so a PX4 plan would fail part-way through the
        upload. Fence and rally items do not pass that check and are kept as they are.
        """
        plan = self.for_firmware(firmware)
        if not profile_of(firmware).nan_params_refused or not plan.items:
            return plan
        # items[0] is ArduPilot's home row, its own (a .waypoints file's) or the placeholder.
        items = plan.items[:1] + tuple(_ardupilot_params(item) for item in plan.items[1:])
        return plan if items == plan.items else replace(plan, items=items)
