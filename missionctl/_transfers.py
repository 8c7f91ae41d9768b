"""Mission transfers from files and scenarios (the ``upload`` / ``download`` / ``clear``
subcommands).

Part of `missionctl.pipeline`; see there.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

from mavlink_bridge.client import MissionClient, clear_mission, download_mission, upload_mission
from mavlink_bridge.home import (
    DEFAULT_MAX_HOME_DISTANCE_M,
    MissionFarFromHome,
    check_plan_near_home,
    vehicle_home,
)
from mavlink_bridge.link import connect
from mavlink_bridge.signing import SigningConfig, load_key
from missionctl._output_set import output_directory
from missions import (
    FORMATS,
    MissionFileError,
    read_mission,
    write_mission,
)
from missions.firmware import PX4, profile_of
from missions.scenario import (
    ScenarioError,
    load_scenario,
    resolve_scenario,
)

_MISSION_TYPES = (0, 1, 2)  # mission, fence, rally: what a download fetches
# What an upload of each file kind replaces on the vehicle. A .plan / .geojson / scenario is a
# whole plan (QGroundControl's semantics: a part the file leaves empty is cleared); a
# .waypoints file carries the mission only, so fence and rally stay as they are.
_REPLACES = {".waypoints": (0,)}
WAYPOINTS_LEAVE_NOTE = (
    "a .waypoints file carries the mission only: the vehicle's geofence and rally points were "
    "left as they were"
)

# ---------------------------------------------------------------------------------------------
# Transfers


@dataclass(frozen=True, kw_only=True)
class TransferReport:
    """What an upload / download / clear did (``missionctl ... --json`` prints `as_dict`)."""

    operation: str
    url: str
    firmware: str | None
    items: int
    retries: int
    seconds: float
    verified: bool | None = None
    file: str | None = None
    per_type: dict[str, int] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def as_dict(self) -> dict:
        return {
            "operation": self.operation,
            "url": self.url,
            "firmware": self.firmware,
            "items": self.items,
            "per_type": dict(self.per_type),
            "retries": self.retries,
            "seconds": round(self.seconds, 6),
            "verified": self.verified,
            "file": self.file,
            "notes": list(self.notes),
        }

    def summary_lines(self) -> list[str]:
        what = {"upload": "uploaded", "download": "downloaded", "clear": "cleared"}[self.operation]
        parts = ", ".join(
            f"{n} {k}" if n or self.operation != "upload" else f"0 {k} (cleared)"
            for k, n in self.per_type.items()
            if n or self.operation == "upload"
        ) or "0 items"
        line = (
            f"{what} {parts} ({self.firmware or 'unknown'} vehicle at {self.url}) in "
            f"{self.seconds:.2f} s, {self.retries} retries"
        )
        if self.operation == "clear":
            line = f"cleared all missions at {self.url} in {self.seconds:.2f} s"
        lines = [line]
        if self.verified is not None:
            lines.append(
                "verified: read back equal, item for item" if self.verified
                else "not verified (--no-verify)"
            )
        if self.file:
            lines.append(f"{'from' if self.operation == 'upload' else 'wrote'} {self.file}")
        lines += [f"note: {note}" for note in self.notes]
        return lines


def _signing(signing_key: str | bytes | None) -> SigningConfig | None:
    if signing_key is None:
        return None
    return SigningConfig(key=load_key(signing_key))


def open_link(connect_url: str, *, signing_key=None, timeout_s: float = 10.0,
               target_system: int | None = None, baud: int = 57600):
    return connect(
        connect_url,
        target_system=target_system,
        baud=baud,
        heartbeat_timeout_s=timeout_s,
        signing=_signing(signing_key),
    )


def _type_name(mission_type: int) -> str:
    return {0: "mission", 1: "fence", 2: "rally"}.get(mission_type, str(mission_type))


def _is_scenario(path: Path) -> bool:
    return path.suffix.lower() in (".yaml", ".yml")


def _scenario_file(path: Path) -> Path | None:
    """The scenario file `path` names: a ``.yaml`` / ``.yml`` file, or the name of a bundled
    scenario (``warehouse``) when no file of that name exists; None for a mission file."""
    if _is_scenario(path):
        return path
    if path.suffix or path.exists():
        return None
    try:
        return resolve_scenario(str(path))
    except ScenarioError:
        return None  # read_mission names the missing file


def upload_file(
    path: str | os.PathLike,
    *,
    connect: str | None = None,
    signing_key: str | bytes | None = None,
    verify: bool = True,
    firmware: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    timeout_s: float | None = None,
    target_system: int | None = None,
    baud: int = 57600,
    readback_progress: Callable[[int, int], None] | None = None,
    on_stage: Callable[[str], None] | None = None,
    force: bool = False,
    max_home_distance_m: float = DEFAULT_MAX_HOME_DISTANCE_M,
    flight_envelope: str = "measured",
) -> TransferReport:
    """Upload a mission file, or a scenario's planned mission, verifying by readback.

    Before anything is written the vehicle is asked where it is (`home.vehicle_home`:
    HOME_POSITION, else its GPS position); a plan whose first waypoint is more than
    `max_home_distance_m` from there is refused (`MissionFarFromHome`) unless `force`.

    Parameters
    ----------
    path : path-like
        A ``.plan`` / ``.waypoints`` / ``.geojson`` mission, or a scenario (a ``.yaml`` file
        or a bundled scenario's name such as ``warehouse``): it is planned in memory and
        its ``link`` section gives the connection, signing key and heartbeat timeout (the
        arguments here override them).
    connect : str, optional
        pymavlink connection string; required for a mission file.
    timeout_s : float, optional
        Heartbeat timeout (default: the scenario's ``link.timeout_s``, else 10 s).
    progress, readback_progress : callable(done, total), optional
        Items confirmed by the vehicle; items read back for verification.
    on_stage : callable(stage), optional
        Planning stages of a scenario (see `plan_scenario`).
    force : bool
        Upload even when the plan is far from the vehicle (the note says how far).

    Raises
    ------
    missions.MissionError
        The file is missing or malformed; no `connect` for a mission file.
    planner.PlannerError
        A scenario that cannot be planned.
    BridgeError
        No heartbeat within `timeout_s` (`LinkError`), a rejection, a timeout, a readback
        mismatch (`VerificationError`).
    """
    path = Path(path)
    scenario_file = _scenario_file(path)
    if scenario_file is not None:
        scenario = load_scenario(scenario_file)
        # Only a scenario needs the planner (numba, scipy): a mission file is sent without it.
        from missionctl._plan_files import plan_scenario

        mission = plan_scenario(scenario, None, on_stage=on_stage,
                                flight_envelope=flight_envelope).mission
        link = scenario.link
        connect = connect or link.connect
        signing_key = signing_key if signing_key is not None else link.signing_key
        timeout_s = timeout_s if timeout_s is not None else link.timeout_s
    else:
        if connect is None:
            raise MissionFileError(
                "--connect is required to upload a mission file (a scenario file carries "
                "its own link.connect)",
                path=str(path),
            )
        mission = read_mission(path)
    replaces = _REPLACES.get(path.suffix.lower(), _MISSION_TYPES)
    timeout_s = 10.0 if timeout_s is None else timeout_s
    with open_link(connect, signing_key=signing_key, timeout_s=timeout_s,
                    target_system=target_system, baud=baud) as link:
        where = _where_vehicle_is(link, mission, force=force, limit_m=max_home_distance_m)
        result = upload_mission(link, mission, verify=verify, progress=progress,
                                firmware=firmware, readback_progress=readback_progress,
                                mission_types=replaces)
    return TransferReport(
        operation="upload",
        url=connect,
        firmware=result.firmware,
        items=result.items,
        retries=result.retries,
        seconds=result.seconds,
        verified=result.verified,
        file=str(path),
        per_type={
            _type_name(t.mission_type): t.count
            for t in sorted(result.transfers, key=lambda t: t.mission_type)
        },
        notes=(
            *mission.notes,
            where,
            *_replace_notes(replaces, result),
            *_sent_changes(mission, result),
            *_link_events(result),
        ),
    )


def _where_vehicle_is(link, mission, *, force: bool, limit_m: float) -> str:
    """Check the plan against the vehicle's position (refusing when far) and say how it went."""
    vehicle = vehicle_home(link)
    if vehicle is None:
        return (
            "the vehicle reported no home (HOME_POSITION) or GPS position, so the plan's "
            "distance from it was not checked"
        )
    try:
        found = check_plan_near_home(mission, vehicle, limit_m=limit_m)
    except MissionFarFromHome as far:
        if not force:
            raise
        return (
            f"--force: uploaded although the plan's {far.what} is "
            f"{far.distance_m / 1000:.1f} km from the vehicle ({vehicle.source})"
        )
    if found is None:
        return "the plan has no positions to compare with the vehicle's"
    what, distance = found
    return f"the plan's {what} is {distance:.0f} m from the vehicle ({vehicle.source})"


def _replace_notes(replaces: tuple[int, ...], result) -> list[str]:
    # What the upload did to the parts the file did not fill: the operator must know that a
    # geofence was cleared (or left) rather than find out in the air.
    if replaces != _MISSION_TYPES:
        return [WAYPOINTS_LEAVE_NOTE]
    cleared = [
        _type_name(t.mission_type)
        for t in sorted(result.transfers, key=lambda t: t.mission_type)
        if not result.mission.items_of_type(t.mission_type)
        or (t.mission_type == 0 and profile_of(result.firmware).cleared_mission_downloads_home
            and t.count <= 1)
    ]
    if not cleared:
        return []
    return [
        f"the plan has no {' / '.join(cleared)}: cleared on the vehicle (whole-plan replace, "
        "as QGroundControl does)"
    ]


def _sent_changes(mission, result) -> list[str]:
    # What the vehicle was sent that differs from the file (Mission.for_upload): the operator
    # should know the plan was changed, and where.
    planned = mission.for_firmware(result.firmware).items
    changed = [
        f"item {a.seq} param{k + 1}"
        for a, b in zip(planned, result.mission.items, strict=False)
        for k, (pa, pb) in enumerate(zip(a.params, b.params, strict=True))
        if math.isnan(pa) and not math.isnan(pb)
    ]
    if not changed:
        return []
    return [
        "sent 0 instead of NaN (ArduPilot refuses NaN outside the yaw of WAYPOINT / LAND / "
        "TAKEOFF): " + ", ".join(changed)
    ]


def _link_events(result) -> list[str]:
    # What the lossy-link rules had to do: proof that it was the link, not the plan.
    notes = [f"upload started again after {reason}" for reason in result.upload_errors]
    for transfer in result.transfers:
        notes += [f"not the end of the upload: {ack}" for ack in transfer.ignored_acks]
    if result.final_ack_lost:
        notes.append("the vehicle's final ACK was lost; the readback is the proof")
    if result.readback_errors:
        notes.append(
            f"readback took {result.readback_attempts} attempts (last retried after "
            f"{result.readback_errors[-1]})"
        )
    return notes


def download_to_file(
    out: str | os.PathLike,
    *,
    connect: str,
    signing_key: str | bytes | None = None,
    progress: Callable[[int, int], None] | None = None,
    timeout_s: float | None = 10.0,
    target_system: int | None = None,
    baud: int = 57600,
) -> TransferReport:
    """Download the vehicle's mission, fence and rally and write them to `out` (by extension)."""
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        # Checked before talking to the vehicle, so a typo costs nothing.
        raise MissionFileError(
            f"unknown mission file extension {out.suffix!r}; use one of "
            f"{', '.join(sorted(FORMATS))}",
            path=str(out),
        )
    if out.is_dir():
        raise MissionFileError("is a directory; --out takes a file here", path=str(out))
    # The same rule as every --out: a missing directory is created, with its parents.
    output_directory(out.parent if str(out.parent) else Path("."))
    with open_link(connect, signing_key=signing_key, timeout_s=timeout_s or 10.0,
                    target_system=target_system, baud=baud) as link:
        result = download_mission(link, _MISSION_TYPES, progress=progress)
        mission = result.mission
        if mission.planned_home is None:
            # PX4 keeps its home outside the mission: ask for it (HOME_POSITION), so the file
            # does not say plannedHomePosition [0, 0, 0].
            home = MissionClient(link, result.firmware).home_position()
            if home is not None:
                mission = replace(mission, planned_home=home)
    write_mission(mission, out)  # atomic; a new file is 0644
    return TransferReport(
        operation="download",
        url=connect,
        firmware=result.firmware,
        items=sum(t.count for t in result.transfers),
        retries=result.retries,
        seconds=result.seconds,
        file=str(out),
        per_type={_type_name(t.mission_type): t.count for t in result.transfers},
    )


def clear_vehicle(
    *,
    connect: str,
    signing_key: str | bytes | None = None,
    timeout_s: float | None = 10.0,
    target_system: int | None = None,
    baud: int = 57600,
) -> TransferReport:
    """Clear every mission type on the vehicle (MISSION_CLEAR_ALL, mission_type 255)."""
    with open_link(connect, signing_key=signing_key, timeout_s=timeout_s or 10.0,
                    target_system=target_system, baud=baud) as link:
        firmware = link.vehicle.firmware if link.vehicle is not None else None
        result = clear_mission(link, 255, firmware=firmware or PX4.name)
    return TransferReport(
        operation="clear",
        url=connect,
        firmware=firmware,
        items=0,
        retries=result.retries,
        seconds=result.seconds,
    )
