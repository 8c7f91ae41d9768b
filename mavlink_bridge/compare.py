"""Compare what was uploaded with what the vehicle gives back, allowing only known quirks.

A readback is never bit-identical on a real autopilot. What may legitimately differ:

- Numeric precision. Params and z are float32 on the wire, so sent values are compared after
  float32 rounding. Coordinates in ``MISSION_ITEM_INT`` are exact int32; an item that came back
  as deprecated float ``MISSION_ITEM`` carries float32 degrees (~1 m at 180 deg), allowed for
  those items only. ArduPilot stores altitude in whole centimetres (truncated): 0.01 m.
- Frames. PX4 answers with the ``_INT`` variant of a global frame (6 for 3, 5 for 0; see
  ``format_mavlink_mission_item``), ArduPilot with the float one (3 for 6): both mean the same.
- ``current`` reflects the vehicle's current item, not the upload; it is not compared.
- PX4 keeps only the params it uses (NAV_WAYPOINT p1, p2, p4; TAKEOFF p4; ...): the others
  read back 0.0. It stores yaw in radians wrapped to [0, 2 pi), so -90 reads back as 270.
- ArduPilot returns NaN params as 0.0, autocontinue always 1, NAV_WAYPOINT hold time (p1) in
  whole seconds, and its home position at mission seq 0 (the upload had a placeholder).

Everything else is a mismatch. Each tolerated difference is still reported (with its reason),
so a caller can show the operator what the vehicle changed, e.g. autocontinue 0 -> 1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mavlink_bridge.errors import VerificationError, mission_type_name
from missions.items import Command, Frame, MissionItem, MissionType

__all__ = ["Comparison", "Difference", "compare_items", "verify_items"]

# Global frames that differ only in float vs int coordinate encoding.
_SAME_FRAME = {
    Frame.GLOBAL: Frame.GLOBAL_INT,
    Frame.GLOBAL_INT: Frame.GLOBAL,
    Frame.GLOBAL_RELATIVE_ALT: Frame.GLOBAL_RELATIVE_ALT_INT,
    Frame.GLOBAL_RELATIVE_ALT_INT: Frame.GLOBAL_RELATIVE_ALT,
    Frame.GLOBAL_TERRAIN_ALT: 11,
    11: Frame.GLOBAL_TERRAIN_ALT,
}

# PX4 mavlink_mission.cpp parse/format_mavlink_mission_item: params each positional command
# keeps (1-based). Params not listed come back as 0.0. Non-positional items (frame MISSION)
# keep all four.
_PX4_STORED_PARAMS: dict[int, frozenset[int]] = {
    Command.NAV_WAYPOINT: frozenset({1, 2, 4}),
    Command.NAV_LOITER_UNLIM: frozenset({3, 4}),
    19: frozenset({1, 2, 3, 4}),  # NAV_LOITER_TIME
    Command.NAV_LAND: frozenset({2, 4}),
    Command.NAV_TAKEOFF: frozenset({4}),
    31: frozenset({1, 2, 4}),  # NAV_LOITER_TO_ALT
    84: frozenset({4}),  # NAV_VTOL_TAKEOFF
    85: frozenset({4}),  # NAV_VTOL_LAND
    Command.NAV_FENCE_RETURN_POINT: frozenset(),
    Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION: frozenset({1}),
    Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION: frozenset({1}),
    Command.NAV_FENCE_CIRCLE_INCLUSION: frozenset({1}),
    Command.NAV_FENCE_CIRCLE_EXCLUSION: frozenset({1}),
    Command.NAV_RALLY_POINT: frozenset(),
}
# Positional commands whose p4 is a yaw angle PX4 stores as wrap_2pi(radians(p4)).
_PX4_YAW_P4 = frozenset(
    {Command.NAV_WAYPOINT, Command.NAV_LOITER_UNLIM, Command.NAV_LAND, Command.NAV_TAKEOFF, 84, 85}
)
_YAW_TOLERANCE_DEG = 1e-3  # float32 radians <-> degrees round trip is ~2e-5 deg
_ARDUPILOT_ALT_TOLERANCE_M = 0.01  # Location.alt is int32 centimetres, assigned by truncation
_POSITIONAL_FRAMES = frozenset(_SAME_FRAME)


@dataclass(frozen=True, kw_only=True)
class Difference:
    """One field that differs between the sent and the read-back item.

    `tolerated` is True for a known, harmless firmware quirk; `reason` says which.
    """

    mission_type: int
    seq: int | None
    field: str
    sent: object
    read: object
    tolerated: bool
    reason: str = ""

    def __str__(self) -> str:
        where = f"{mission_type_name(self.mission_type)} item {self.seq}"
        if self.seq is None:
            where = f"{mission_type_name(self.mission_type)} items"
        verdict = f"tolerated: {self.reason}" if self.tolerated else "MISMATCH"
        return f"{where}: {self.field} sent {self.sent!r}, read {self.read!r} ({verdict})"


@dataclass(frozen=True, kw_only=True)
class Comparison:
    """Every difference found, tolerated or not."""

    mission_type: int
    differences: tuple[Difference, ...] = ()

    @property
    def mismatches(self) -> tuple[Difference, ...]:
        """Differences that are not known firmware quirks."""
        return tuple(d for d in self.differences if not d.tolerated)

    @property
    def tolerated(self) -> tuple[Difference, ...]:
        """Differences explained by a firmware quirk."""
        return tuple(d for d in self.differences if d.tolerated)

    @property
    def ok(self) -> bool:
        """True when the readback matches up to tolerated quirks."""
        return not self.mismatches


def _f32(value: float) -> float:
    return float(np.float32(value))


def _same_f32(sent: float, read: float) -> bool:
    a, b = _f32(sent), _f32(read)
    return (math.isnan(a) and math.isnan(b)) or a == b


def _degE7_float32_slack(value_degE7: int) -> int:
    # Half a float32 step at this magnitude of degrees, in degE7, plus one for the rounding
    # of the float back to an integer.
    spacing_deg = float(np.spacing(np.float32(abs(value_degE7) / 1e7)))
    return math.ceil(spacing_deg * 1e7 / 2) + 1


def _param_difference(
    sent_item: MissionItem, index: int, sent: float, read: float, firmware: str | None
) -> tuple[bool, str]:
    """(tolerated, reason) for a param that differs after float32 rounding."""
    command = sent_item.command
    positional = sent_item.frame in _POSITIONAL_FRAMES
    if firmware == "ardupilot":
        if math.isnan(sent) and read == 0.0:
            return True, "ArduPilot returns NaN params as 0.0"
        hold_s = command == Command.NAV_WAYPOINT and index == 1 and math.isfinite(sent)
        if hold_s and read == float(math.trunc(sent)):
            return True, "ArduCopter stores NAV_WAYPOINT hold time in whole seconds"
        if command == Command.NAV_WAYPOINT and index in (2, 3, 4) and read == 0.0:
            return True, "ArduCopter ignores NAV_WAYPOINT param2-4 (uses WPNAV_RADIUS)"
    if firmware == "px4" and positional:
        stored = _PX4_STORED_PARAMS.get(command)
        if stored is not None and index not in stored and read == 0.0:
            return True, f"PX4 does not store param{index} of command {command}"
        if index == 4 and command in _PX4_YAW_P4 and math.isfinite(sent) and math.isfinite(read):
            delta = (sent - read + 180.0) % 360.0 - 180.0
            if abs(delta) <= _YAW_TOLERANCE_DEG:
                return True, "PX4 stores yaw wrapped to [0, 360) degrees"
    return False, ""


def compare_items(
    sent: Sequence[MissionItem],
    read: Sequence[MissionItem],
    *,
    mission_type: int = MissionType.MISSION,
    firmware: str | None = None,
    float_items: frozenset[int] = frozenset(),
) -> Comparison:
    """Every field-level difference between `sent` and `read`, each marked tolerated or not.

    Parameters
    ----------
    sent, read : sequence of MissionItem
        As uploaded (ArduPilot numbering: placeholder at 0) and as downloaded.
    mission_type : int
    firmware : {"px4", "ardupilot"} or None
        None allows only the firmware-independent tolerances (float32, frame encoding).
    float_items : frozenset of int
        Seqs that were read back as float ``MISSION_ITEM`` (coordinate slack applies).

    Examples
    --------
    >>> from missions.items import MissionItem
    >>> a = MissionItem(seq=1, frame=6, command=16, x=473977420, y=85455940, z=10.0)
    >>> b = MissionItem(seq=1, frame=3, command=16, x=473977420, y=85455940, z=10.0)
    >>> result = compare_items([a], [b], firmware="px4")
    >>> result.ok, [d.field for d in result.tolerated]
    (True, ['frame'])
    """
    differences: list[Difference] = []

    def add(seq, name, a, b, tolerated, reason=""):
        differences.append(
            Difference(
                mission_type=int(mission_type),
                seq=seq,
                field=name,
                sent=a,
                read=b,
                tolerated=tolerated,
                reason=reason,
            )
        )

    if len(sent) != len(read):
        add(None, "count", len(sent), len(read), False)
    skip_home = firmware == "ardupilot" and int(mission_type) == MissionType.MISSION
    for a, b in zip(sent, read, strict=False):  # count checked above
        seq = a.seq
        if b.seq != a.seq:
            add(seq, "seq", a.seq, b.seq, False)
            continue
        if skip_home and seq == 0:
            # ArduPilot overwrites seq 0 with its real home; the placeholder is not kept.
            if a != b:
                add(seq, "home", (a.x, a.y, a.z), (b.x, b.y, b.z), True, "ArduPilot home")
            continue
        if a.command != b.command:
            add(seq, "command", a.command, b.command, False)
        if a.mission_type != b.mission_type:
            add(seq, "mission_type", a.mission_type, b.mission_type, False)
        if a.frame != b.frame:
            same = _SAME_FRAME.get(a.frame) == b.frame
            add(seq, "frame", a.frame, b.frame, same, "same frame, float vs int encoding")
        if a.autocontinue != b.autocontinue:
            quirk = firmware == "ardupilot" and b.autocontinue == 1
            add(
                seq,
                "autocontinue",
                a.autocontinue,
                b.autocontinue,
                quirk,
                "ArduPilot always reads back autocontinue 1",
            )
        for index, (pa, pb) in enumerate(zip(a.params, b.params, strict=True), start=1):
            if not _same_f32(pa, pb):
                tolerated, reason = _param_difference(a, index, pa, pb, firmware)
                add(seq, f"param{index}", pa, pb, tolerated, reason)
        slack = 0
        for name in ("x", "y"):
            va, vb = getattr(a, name), getattr(b, name)
            if seq in float_items:
                slack = _degE7_float32_slack(va) if a.frame in _POSITIONAL_FRAMES else 1
            if abs(va - vb) > slack:
                add(seq, name, va, vb, False)
            elif va != vb:
                add(seq, name, va, vb, True, "float32 coordinates of a MISSION_ITEM reply")
        if not _same_f32(a.z, b.z):
            close = abs(_f32(a.z) - b.z) <= _ARDUPILOT_ALT_TOLERANCE_M + 1e-6 * abs(a.z)
            if firmware == "ardupilot" and close:
                add(seq, "z", a.z, b.z, True, "ArduPilot stores altitude in centimetres")
            elif seq in float_items and abs(_f32(a.z) - b.z) <= 1e-6 * max(1.0, abs(a.z)):
                add(seq, "z", a.z, b.z, True, "float32 MISSION_ITEM")
            else:
                add(seq, "z", a.z, b.z, False)
    return Comparison(mission_type=int(mission_type), differences=tuple(differences))


def verify_items(
    sent: Sequence[MissionItem],
    read: Sequence[MissionItem],
    *,
    mission_type: int = MissionType.MISSION,
    firmware: str | None = None,
    float_items: frozenset[int] = frozenset(),
) -> Comparison:
    """`compare_items`, raising `VerificationError` on the first real mismatch.

    Raises
    ------
    VerificationError
        Names the mission type, seq, field, and the sent and read values; `mismatches` holds
        every non-tolerated difference.
    """
    comparison = compare_items(
        sent, read, mission_type=mission_type, firmware=firmware, float_items=float_items
    )
    bad = comparison.mismatches
    if bad:
        first = bad[0]
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise VerificationError(
            f"readback differs from upload: {first}{more}",
            mission_type=int(mission_type),
            seq=first.seq,
            field=first.field,
            sent=first.sent,
            read=first.read,
            mismatches=bad,
        )
    return comparison
