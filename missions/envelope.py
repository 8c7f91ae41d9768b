"""Tracking envelopes: how far a real autopilot strays from the planned legs at a corner.

Measured on SITL by ``bench/sitl_tracks.py`` (the recorded tracks are in tests/data/tracks) and
``bench/sitl_envelope.py``, kept as data in ``missions/envelopes/<firmware>-<version>.json``
with the firmware version and the parameters they hold for. A corner is described by the
commanded speed, the turn angle (0 = straight on, 180 = reversal) and the waypoint's acceptance
radius; for each measured combination the envelope holds

- ``outside_m``: the overshoot, the furthest the vehicle went outside the corner (away from the
  turn's centre) from the planned legs;
- ``inside_m``: the corner cut, the furthest inside;
- ``max_offset_next_leg_m``: the lateral offset still carried a quarter to half a leg later.

The same is measured with a hold time at every corner (``hold_corners``: PX4 decelerates to
the waypoint and stops, then turns), and on straight flight (``straight_cross_track_m`` per
speed: no corner within half a leg). A collinear waypoint (turn below 1 degree) is answered by
the straight-flight cross-track error. ``acceptance_radius_floor`` holds the smallest
acceptance radius the vehicle met at every measured corner without circling.

Where a corner was flown several times (PX4 SIH flies differently every time) the file's
``corner_bounds`` / ``hold_corner_bounds`` hold a bound on the next flight per combination (the
99.5 % one-sided prediction bound, never below the worst flight: bench/sitl_envelope.py), and the
look-up uses those; the straight-flight error is bounded the same way.

`TrackingEnvelope.corner` answers for any corner inside the measured ranges with the worst of
the measured combinations that bracket it (the next measured speed and turn angle at or above,
both measured radii around it): never an interpolation below a measurement. Outside the
measured ranges it refuses (`MissionValueError`): there is no data there.
"""

from __future__ import annotations

import bisect
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from missions.errors import MissionValueError

__all__ = ["CornerDeviation", "TrackingEnvelope", "envelope_path", "load_envelope"]

ENVELOPES = Path(__file__).parent / "envelopes"
# Envelope files per firmware of `missions.mission.FIRMWARES`: ``<prefix>-<version>.json``.
_PREFIX = {"px4": "px4", "ardupilot": "arducopter"}
# Below this turn a waypoint is collinear: the straight-flight cross-track error applies.
_STRAIGHT_DEG = 1.0


@dataclass(frozen=True, kw_only=True)
class CornerDeviation:
    """How far the vehicle leaves the planned legs around one corner, metres."""

    outside_m: float
    inside_m: float
    max_offset_next_leg_m: float

    @property
    def worst_m(self) -> float:
        """The largest distance from the planned legs on either side."""
        return max(self.outside_m, self.inside_m, self.max_offset_next_leg_m)


@dataclass(frozen=True, kw_only=True)
class TrackingEnvelope:
    """A firmware's measured corner deviations (see the module doc).

    Attributes
    ----------
    firmware : str
    firmware_version : str
        As the vehicle reported it (AUTOPILOT_VERSION), e.g. ``"PX4 1.15.2 (4817c061)"``.
    params : mapping
        The autopilot parameters the measurements hold for.
    speeds_m_s, turns_deg, radii_m : tuple of float
        The measured grid.
    refused_radii_m : tuple of float
        Acceptance radii the vehicle did not meet (it circled the waypoint).
    min_acceptance_radius_m : float or None
        The smallest acceptance radius met at every measured corner (the floor a mission
        builder may use); None when not measured.
    hold_speeds_m_s : tuple of float
        Speeds measured with a hold at the corner (empty: stopping is not measured).
    """

    firmware: str
    firmware_version: str
    params: MappingProxyType
    speeds_m_s: tuple[float, ...]
    turns_deg: tuple[float, ...]
    radii_m: tuple[float, ...]
    refused_radii_m: tuple[float, ...]
    min_acceptance_radius_m: float | None
    hold_speeds_m_s: tuple[float, ...]
    _table: MappingProxyType
    _hold: MappingProxyType
    _straight: tuple[tuple[float, float], ...]
    _hold_s: float = 0.0

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> TrackingEnvelope:
        # The bounds on the next flight where the file has them (several flights per corner:
        # bench/sitl_envelope.py), else the worst recorded flight.
        table = _corner_table(data.get("corner_bounds") or data["corners"])
        hold = _corner_table(data.get("hold_corner_bounds") or data.get("hold_corners", ()))
        straight = tuple(
            sorted(
                (float(e["speed_m_s"]), float(e["cross_track_m"]))
                for e in data.get("straight_cross_track_m", ())
            )
        )
        speeds = tuple(sorted({k[0] for k in table}))
        turns = tuple(sorted({k[1] for k in table}))
        radii = tuple(sorted({k[2] for k in table}))
        refused = tuple(
            float(s["acceptance_radius_m"])
            for s in data.get("small_acceptance_radius", ())
            if not s["accepted"]
        )
        floor = data.get("acceptance_radius_floor", {}).get("min_acceptance_radius_m")
        return cls(
            firmware=str(data["firmware"]),
            firmware_version=str(data["firmware_version"]),
            params=MappingProxyType(dict(data["holds_for_params"])),
            speeds_m_s=speeds,
            turns_deg=turns,
            radii_m=radii,
            refused_radii_m=refused,
            min_acceptance_radius_m=None if floor is None else float(floor),
            hold_speeds_m_s=tuple(sorted({k[0] for k in hold})),
            _table=MappingProxyType(table),
            _hold=MappingProxyType(hold),
            _straight=straight,
            _hold_s=min((float(e.get("hold_s", 0.0)) for e in data.get("hold_corners", ())),
                        default=0.0),
        )  # fmt: skip

    @property
    def hold_s(self) -> float:
        """The hold time the ``hold_corners`` were measured with (0: none measured)."""
        return float(self._hold_s)

    def straight_m(self, *, speed_m_s: float) -> float:
        """Cross-track error on straight flight at `speed_m_s` (the next measured speed at or
        above it). Raises `MissionValueError` beyond the fastest measured speed."""
        if not self._straight:
            raise MissionValueError(f"{self.firmware_version}: straight flight not measured")
        speeds = tuple(s for s, _ in self._straight)
        at = _at_or_above(speeds, speed_m_s, "speed", "m/s", self.firmware_version)
        return dict(self._straight)[at]

    def corner(
        self,
        *,
        speed_m_s: float,
        turn_deg: float,
        acceptance_radius_m: float,
        hold: bool = False,
    ) -> CornerDeviation:
        """The worst measured deviation over the grid cell that contains this corner.

        `hold`: the waypoint has a hold time (the vehicle stops there): the ``hold_corners``
        measurements. A turn below 1 degree is straight flight (`straight_m`).

        Raises
        ------
        MissionValueError
            Speed above the fastest measured, turn sharper than the sharpest measured, or an
            acceptance radius outside the measured radii.
        """
        for name, value in (
            ("speed_m_s", speed_m_s),
            ("turn_deg", turn_deg),
            ("acceptance_radius_m", acceptance_radius_m),
        ):
            if not math.isfinite(value) or value < 0:
                raise MissionValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if turn_deg < _STRAIGHT_DEG:
            straight = self.straight_m(speed_m_s=speed_m_s)
            return CornerDeviation(
                outside_m=straight, inside_m=straight, max_offset_next_leg_m=straight
            )
        table = self._hold if hold else self._table
        if not table:
            raise MissionValueError(f"{self.firmware_version}: no measurement with a hold")
        return _lookup(table, self.firmware_version, speed_m_s, turn_deg, acceptance_radius_m,
                       "with a hold " if hold else "")  # fmt: skip


def _corner_table(entries) -> dict[tuple[float, float, float], CornerDeviation]:
    """Worst deviation per (speed, turn, radius). A (speed, radius) pair with a corner whose
    acceptance radius the vehicle missed (``missed``) is left out whole: it is not flown."""
    table: dict[tuple[float, float, float], CornerDeviation] = {}
    missed = {(float(e["speed_m_s"]), float(e["acceptance_radius_m"]))
              for e in entries if e.get("missed")}  # fmt: skip
    for entry in entries:
        if (float(entry["speed_m_s"]), float(entry["acceptance_radius_m"])) in missed:
            continue
        key = (
            float(entry["speed_m_s"]),
            float(round(entry["turn_deg"])),
            float(entry["acceptance_radius_m"]),
        )
        value = CornerDeviation(
            outside_m=float(entry["outside_m"]),
            inside_m=float(entry["inside_m"]),
            max_offset_next_leg_m=float(entry["max_offset_next_leg_m"]),
        )
        old = table.get(key)
        if old is None or value.worst_m > old.worst_m:
            table[key] = value
    return table


def _lookup(table, version: str, speed_m_s: float, turn_deg: float, radius_m: float,
            what: str) -> CornerDeviation:  # fmt: skip
    speed_grid = tuple(sorted({k[0] for k in table}))
    turn_grid = tuple(sorted({k[1] for k in table}))
    radius_grid = tuple(sorted({k[2] for k in table}))
    speeds = _at_or_above(speed_grid, speed_m_s, "speed", "m/s", version)
    turns = _at_or_above(turn_grid, turn_deg, "turn", "degrees", version)
    radii = _bracket(radius_grid, radius_m, version)
    missing = [r for r in radii if (speeds, turns, r) not in table]
    if missing:
        raise MissionValueError(
            f"{version}: no measurement {what}at {speeds:g} m/s, {turns:g} degrees, "
            f"acceptance radius {missing[0]:g} m"
        )
    cells = [table[(speeds, turns, r)] for r in radii]
    return CornerDeviation(
        outside_m=max(c.outside_m for c in cells),
        inside_m=max(c.inside_m for c in cells),
        max_offset_next_leg_m=max(c.max_offset_next_leg_m for c in cells),
    )


def _at_or_above(grid: tuple[float, ...], value: float, what: str, unit: str, version: str):
    index = bisect.bisect_left(grid, value - 1e-9)
    if index == len(grid):
        raise MissionValueError(
            f"{what} {value:g} {unit} is beyond the measured envelope of {version} "
            f"(up to {grid[-1]:g} {unit})"
        )
    return grid[index]


def _bracket(grid: tuple[float, ...], value: float, version: str) -> tuple[float, ...]:
    if value < grid[0] - 1e-9 or value > grid[-1] + 1e-9:
        raise MissionValueError(
            f"acceptance radius {value:g} m is outside the measured envelope of {version} "
            f"({grid[0]:g} to {grid[-1]:g} m)"
        )
    index = bisect.bisect_left(grid, value - 1e-9)
    if abs(grid[index] - value) <= 1e-9:
        return (grid[index],)
    return (grid[index - 1], grid[index])


def envelope_path(firmware: str) -> Path | None:
    """The bundled envelope file of `firmware` (``missions/envelopes/<prefix>-<version>.json``,
    the highest version when there are several), None when none is measured."""
    prefix = _PREFIX.get(firmware)
    if prefix is None:
        return None
    found = sorted(
        ENVELOPES.glob(f"{prefix}-*.json"),
        key=lambda p: tuple(int(n) for n in re.findall(r"\d+", p.stem)),
    )
    return found[-1] if found else None


def load_envelope(firmware: str = "px4", path: str | Path | None = None) -> TrackingEnvelope:
    """The bundled envelope of `firmware` (``"px4"``: PX4 1.15.2 SIH), or the one in `path`.

    Raises `MissionValueError` when no envelope is measured for `firmware`."""
    if path is None:
        path = envelope_path(firmware)
        if path is None:
            have = sorted(f for f in _PREFIX if envelope_path(f) is not None)
            raise MissionValueError(
                f"no tracking envelope measured for {firmware!r} (have: {have})"
            )
    return TrackingEnvelope.from_dict(json.loads(Path(path).read_text()))
