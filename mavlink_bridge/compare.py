"""Compare what was uploaded with what the vehicle gives back, allowing only known quirks.

A readback is never bit-identical on a real autopilot. What may legitimately differ:

- Numeric precision. Params and z are float32 on the wire, so sent values are compared after
  float32 rounding. Coordinates in ``MISSION_ITEM_INT`` are exact int32; an item that came back
  as deprecated float ``MISSION_ITEM`` carries float32 degrees (~1 m at 180 deg), allowed for
  those items only. ArduPilot stores altitude in whole centimetres (truncated): 0.01 m.
- Frames. PX4 answers with the ``_INT`` variant of a global frame (6 for 3, 5 for 0; see
  ``format_mavlink_mission_item``), ArduPilot with the float one (3 for 6): both mean the same.
- ``current`` reflects the vehicle's current item, not the upload; it is not compared.
- Storage. Each firmware keeps only some fields of each command; what it keeps, and how, is
  read off its source per command and mission type (the firmware profile,
  `missions.firmware`):

  - PX4 (``mavlink_mission.cpp``): a global-frame item keeps only the params the navigator
    uses (NAV_WAYPOINT p1, p2, p4; TAKEOFF p4; LAND p2, p4; LOITER_UNLIM p3, p4; fence p1),
    the others read back 0; yaw is stored in radians wrapped to [0, 2 pi), so -90 reads back
    as 270; the vertex count is rounded to an integer; fence points come back in frame
    GLOBAL_INT whatever frame they were sent in, with autocontinue 0 (the stored fence point
    has no such field); x / y of a frame MISSION item pass through a float32.
  - ArduCopter (``AP_Mission.cpp``, ``MissionItemProtocol_Fence`` / ``_Rally``): a command
    keeps a uint16 ``p1`` and a location or a small struct, so NAV_WAYPOINT keeps only its
    hold time in whole seconds, TAKEOFF its pitch (no yaw), LAND only the sign of p4 (NaN
    reads back +1), LOITER_UNLIM its radius in whole metres; altitudes are whole centimetres;
    commands that are not locations (DO_CHANGE_SPEED, RTL) come back in frame 0 with
    x = y = z = 0; autocontinue reads back 1 for mission items and 0 for fence and rally
    items; fence items come back in frame 0 with z = 0; rally altitude is whole metres.
    NaN params of commands without a rule come back 0.0; the home position sits at mission
    seq 0 (the upload had a placeholder).

  Each rule tolerates exactly the value the firmware would store for the value sent: a
  kept param that changed, a coordinate of a location, an altitude beyond the storage
  precision, a command, a count are mismatches.

Everything else is a mismatch. Each tolerated difference is still reported (with its reason),
so a caller can show the operator what the vehicle changed, e.g. autocontinue 0 -> 1.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mavlink_bridge.errors import VerificationError, mission_type_name
from missions.firmware import PROFILES, STORAGE, FirmwareProfile, stored_param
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

_YAW_TOLERANCE_DEG = 1e-3  # float32 radians <-> degrees round trip is ~2e-5 deg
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


def _command_name(command: int) -> str:
    """``NAV_WAYPOINT`` for 16; the number for a command this project does not name."""
    try:
        return Command(command).name
    except ValueError:
        return f"command {command}"


def _degE7_float32_slack(value_degE7: int) -> int:
    # Half a float32 step at this magnitude of degrees, in degE7, plus one for the rounding
    # of the float back to an integer.
    spacing_deg = float(np.spacing(np.float32(abs(value_degE7) / 1e7)))
    return math.ceil(spacing_deg * 1e7 / 2) + 1


def _param_difference(
    sent_item: MissionItem,
    index: int,
    sent: float,
    read: float,
    fw: FirmwareProfile | None,
    mission_type: int,
) -> tuple[bool, str]:
    """(tolerated, reason) for a param that differs after float32 rounding."""
    if fw is None:
        return False, ""
    command = sent_item.command
    positional = sent_item.frame in _POSITIONAL_FRAMES
    rule = fw.param_rule(mission_type, command, positional)
    who = fw.label
    name = _command_name(command)
    if fw.nan_params_refused and math.isnan(sent) and read == 0.0:
        # Seen on a real ArduCopter SITL (V4.7.0-dev) for every NaN param, whatever the
        # per-command rule derived from the source says (e.g. LAND p4 -> +1): a NaN means
        # "unset", so reading 0 cannot hide a changed value.
        return True, f"{who} returns NaN params as 0.0"
    if rule is not None:
        how = rule.get(index)
        if how is None:
            if read == 0.0:
                return True, f"{who} does not store param{index} of {name} (reads back 0)"
            return False, ""
        expected = stored_param(how, sent)
        if how == "yaw":
            if math.isfinite(expected) and math.isfinite(read):
                delta = (expected - read + 180.0) % 360.0 - 180.0
                if abs(delta) <= _YAW_TOLERANCE_DEG:
                    return True, f"{who} stores {name} param{index} {STORAGE[how]}"
            return False, ""
        if how != "f" and _same_f32(expected, read):
            return True, f"{who} stores {name} param{index} {STORAGE[how]}"
        return False, ""
    return False, ""


def _autocontinue_difference(read: int, fw: FirmwareProfile | None,
                             mission_type) -> tuple[bool, str]:
    # PX4 re-reads a fence point from mission_fence_point_s (no autocontinue field) into a
    # zeroed mission_item_s (seen on PX4 v1.15.2 SITL); ArduPilot's mission_cmd_to_mavlink_int
    # sets autocontinue = 1, its fence and rally get_item fill a zeroed MISSION_ITEM_INT.
    if fw is None:
        return False, ""
    stored = fw.autocontinue_readback.get(int(mission_type))
    if stored is None:
        return False, ""
    if int(mission_type) == MissionType.MISSION:
        return read == stored, f"{fw.label} always reads back autocontinue {stored}"
    both = fw.autocontinue_readback.get(1) == fw.autocontinue_readback.get(2)
    kind = "fence and rally items" if both else {1: "fence points", 2: "rally points"}[
        int(mission_type)]
    return read == stored, f"{fw.label} reads {kind} back with autocontinue {stored}"


def _frame_difference(a: MissionItem, b: MissionItem, fw: FirmwareProfile | None,
                      mission_type) -> tuple[bool, str]:
    """(tolerated, reason) for a frame that differs."""
    if _SAME_FRAME.get(a.frame) == b.frame:
        return True, "same frame, float vs int encoding"
    if fw is None:
        return False, ""
    name = _command_name(a.command)
    if fw.location_commands is not None:
        keeps = fw.keeps_location(mission_type, a.command)
        if keeps is False and b.frame == Frame.GLOBAL:
            return True, f"{fw.label} stores no frame for {name} (not a location): reads back 0"
        if keeps and a.frame == Frame.MISSION and b.frame == Frame.GLOBAL:
            return True, (f"{fw.label} stores a frame MISSION {name} as GLOBAL "
                          "(absolute altitude)")
    fence = int(mission_type) == MissionType.FENCE
    if fence and a.frame in _POSITIONAL_FRAMES and b.frame in fw.fence_readback_frames:
        return True, (f"{fw.label} re-reads fence points without an altitude reference: "
                      "GLOBAL(_INT)")
    return False, ""


def _coordinate_difference(
    a: MissionItem, name: str, sent: float, read: float, fw: FirmwareProfile | None,
    mission_type,
) -> tuple[bool, str]:
    """(tolerated, reason) for an x / y / z that the firmware changed by its storage."""
    if fw is None:
        return False, ""
    cmd = _command_name(a.command)
    who = fw.label
    if fw.location_commands is not None:
        mission = int(mission_type) == MissionType.MISSION
        keeps = fw.keeps_location(mission_type, a.command)
        if keeps is False and read == 0:
            return True, f"{who} does not store {name} of {cmd} (not a location): reads 0"
        if name == "z":
            step = fw.mission_alt_step_m
            if mission and keeps is not False and step is not None:
                close = abs(_f32(sent) - read) <= step + 1e-6 * abs(sent)
                if close:
                    return True, f"{who} stores altitude in centimetres"
            if int(mission_type) == MissionType.FENCE and read == 0.0:
                return True, f"{who} fence items carry no altitude (z reads back 0)"
            rally = int(mission_type) == MissionType.RALLY and fw.rally_alt_whole_m
            if rally and math.isfinite(sent) and read == float(math.trunc(_f32(sent))):
                return True, f"{who} stores rally altitude in whole metres (int16)"
    # PX4 keeps x / y of a frame MISSION item in mission_item_s params[4..5], floats.
    as_float = fw.mission_frame_xy_float and a.frame == Frame.MISSION and name in ("x", "y")
    if as_float and read == round(_f32(sent)):
        return True, f"{who} stores {name} of a frame MISSION item as float32"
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
    fw = PROFILES.get(firmware) if firmware is not None else None
    skip_home = fw is not None and fw.home_row and int(mission_type) == MissionType.MISSION
    for a, b in zip(sent, read, strict=False):  # count checked above
        seq = a.seq
        if b.seq != a.seq:
            add(seq, "seq", a.seq, b.seq, False)
            continue
        if skip_home and seq == 0:
            # ArduPilot overwrites seq 0 with its real home; the placeholder is not kept.
            if a != b:
                who = fw.label if fw else ""
                add(seq, "home", (a.x, a.y, a.z), (b.x, b.y, b.z), True, f"{who} home")
            continue
        if a.command != b.command:
            add(seq, "command", a.command, b.command, False)
        if a.mission_type != b.mission_type:
            add(seq, "mission_type", a.mission_type, b.mission_type, False)
        if a.frame != b.frame:
            add(seq, "frame", a.frame, b.frame, *_frame_difference(a, b, fw, mission_type))
        if a.autocontinue != b.autocontinue:
            add(seq, "autocontinue", a.autocontinue, b.autocontinue,
                *_autocontinue_difference(b.autocontinue, fw, mission_type))  # fmt: skip
        for index, (pa, pb) in enumerate(zip(a.params, b.params, strict=True), start=1):
            if not _same_f32(pa, pb):
                tolerated, reason = _param_difference(a, index, pa, pb, fw, mission_type)
                add(seq, f"param{index}", pa, pb, tolerated, reason)
        slack = 0
        for name in ("x", "y"):
            va, vb = getattr(a, name), getattr(b, name)
            if seq in float_items:
                slack = _degE7_float32_slack(va) if a.frame in _POSITIONAL_FRAMES else 1
            if abs(va - vb) > slack:
                add(seq, name, va, vb, *_coordinate_difference(a, name, va, vb, fw,
                                                               mission_type))  # fmt: skip
            elif va != vb:
                add(seq, name, va, vb, True, "float32 coordinates of a MISSION_ITEM reply")
        if not _same_f32(a.z, b.z):
            tolerated, reason = _coordinate_difference(a, "z", a.z, b.z, fw, mission_type)
            if not tolerated and seq in float_items:
                tolerated = abs(_f32(a.z) - b.z) <= 1e-6 * max(1.0, abs(a.z))
                reason = "float32 MISSION_ITEM"
            add(seq, "z", a.z, b.z, tolerated, reason if tolerated else "")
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
