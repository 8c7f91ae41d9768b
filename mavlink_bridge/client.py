"""Whole-plan operations on a vehicle: upload (and prove it by reading back), download, clear,
set current.

`MissionClient` binds a link (anything that is a `Transport` with a `target`, normally a
`~mavlink_bridge.link.MavlinkLink` from `connect`) to a firmware. The firmware decides the
numbering (`missions.Mission.for_firmware`): ArduPilot keeps its home at mission seq 0, so an
upload gets a placeholder there and a readback ignores what the vehicle puts in it.

On a lossy link a part whose upload the vehicle gave up (CANCELLED) or ended with
MAV_MISSION_ERROR is sent again (``TransferConfig.upload_attempts``, default 2), and a
verifying download the vehicle ended or that timed out is tried again
(``readback_attempts``, default 8, per 100 items for downloads the vehicle ended part-way), each
after the vehicle went quiet; the reasons are kept in
`UploadResult.upload_errors` / `readback_errors`. An upload timeout with the vehicle silent
altogether (no HEARTBEAT either: a dead link) and a readback that differs are final.

    with connect("udpin:0.0.0.0:14540") as link:
        result = upload_mission(link, mission)            # verify=True: read back, compare
        print(result.verified, result.retries, result.seconds)
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from dataclasses import dataclass, field, replace

from mavlink_bridge._upload_recovery import attach, recover, stores_as_received, take_backup
from mavlink_bridge.compare import Comparison, verify_items
from mavlink_bridge.errors import (
    BridgeValueError,
    FinalAckLost,
    LinkError,
    MissionCancelledByVehicle,
    MissionRejected,
    MissionResultError,
    TransferTimeout,
    UnsupportedCommandError,
)
from mavlink_bridge.transfer import (
    Clock,
    ProgressCallback,
    SetCurrentResult,
    Target,
    TransferConfig,
    TransferResult,
    clear_items,
    download_items,
    request_home_position,
    set_current_item,
    upload_items,
    wait_until_quiet,
)
from missions.firmware import profile_of
from missions.items import MissionItem, MissionType
from missions.mission import FIRMWARES, HomePosition, Mission

__all__ = [
    "DownloadResult",
    "MissionClient",
    "UploadResult",
    "clear_mission",
    "download_mission",
    "set_current",
    "upload_mission",
]

_PARTS = (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)
# Upload order: the small parts first and the mission last. If a part fails, the parts
# written before it are put back from the copy read before the upload (see
# `_upload_recovery`), and the mission - by far the largest part - then never needs that copy
# on PX4, which commits a part only when it is complete. (QGroundControl sends the mission
# first; the order is not part of the protocol.)
_UPLOAD_ORDER = (MissionType.FENCE, MissionType.RALLY, MissionType.MISSION)


@dataclass(frozen=True, kw_only=True)
class UploadResult:
    """An upload the vehicle acknowledged (and, if `verified`, read back equal).

    Attributes
    ----------
    mission : Mission
        What was sent, numbered for `firmware`.
    firmware : str
    transfers : tuple of TransferResult
        One per mission type uploaded, in order (mission, fence, rally).
    comparisons : tuple of Comparison
        The readback comparisons (empty without verify); their `tolerated` differences list
        what the vehicle changed within known quirks.
    verified : bool
    retries : int
        Retransmissions over all transfers (readback included).
    seconds : float
    final_ack_lost : tuple of int
        Mission types whose final ACK ArduPilot sent but the link lost (`FinalAckLost`): for
        these the proof is the item-by-item readback alone.
    readback_attempts : int
        Verifying downloads started over all parts (one per part when nothing went wrong; see
        `TransferConfig.readback_attempts`).
    readback_errors : tuple of str
        Why the readbacks that were retried failed (error type and message), in order.
    upload_errors : tuple of str
        Why the upload attempts that were started again failed (see
        `TransferConfig.upload_attempts`), in order; error ACKs a transfer found were not
        its end are in each `TransferResult.ignored_acks`.
    """

    mission: Mission
    firmware: str
    transfers: tuple[TransferResult, ...]
    comparisons: tuple[Comparison, ...] = ()
    verified: bool = False
    retries: int = 0
    seconds: float = 0.0
    final_ack_lost: tuple[int, ...] = ()
    readback_attempts: int = 0
    readback_errors: tuple[str, ...] = ()
    upload_errors: tuple[str, ...] = ()

    @property
    def items(self) -> int:
        """Items sent over all mission types."""
        return sum(t.count for t in self.transfers)


@dataclass(frozen=True, kw_only=True)
class DownloadResult:
    """What the vehicle holds.

    Attributes
    ----------
    mission : Mission
        As stored, numbered for `firmware` (ArduPilot: its home at ``items[0]``;
        `Mission.real_items` drops it). `planned_home` is that home when it is set.
    firmware : str
    transfers : tuple of TransferResult
    retries : int
    seconds : float
    """

    mission: Mission
    firmware: str
    transfers: tuple[TransferResult, ...]
    retries: int = 0
    seconds: float = 0.0

    @property
    def items(self) -> tuple[MissionItem, ...]:
        """The mission items as downloaded."""
        return self.mission.items


def _resolve_firmware(link, firmware: str | None) -> str:
    if firmware is not None:
        if firmware not in FIRMWARES:
            raise BridgeValueError(f"firmware must be one of {FIRMWARES}, got {firmware!r}")
        return firmware
    vehicle = getattr(link, "vehicle", None)
    detected = getattr(vehicle, "firmware", None)
    if detected in FIRMWARES:
        return detected
    autopilot = getattr(vehicle, "autopilot", None)
    raise BridgeValueError(
        f"cannot tell the firmware from HEARTBEAT.autopilot={autopilot!r} "
        "(12 = PX4, 3 = ArduPilot); pass firmware='px4' or firmware='ardupilot'"
    )


@dataclass
class _UploadState:
    """How far an upload got: the parts written completely, and the one in progress."""

    written: list[int] = field(default_factory=list)
    current: int | None = None


class MissionClient:
    """Mission operations on one vehicle.

    Parameters
    ----------
    link : Transport
        With a ``target`` (`Target`) unless `target` is given, and a ``vehicle``
        (`VehicleInfo`) unless `firmware` is given.
    firmware : {"px4", "ardupilot"}, optional
        Overrides the HEARTBEAT's autopilot.
    target : Target, optional
    clock : callable
        Monotonic seconds (inject a fake one for tests).
    config : TransferConfig, optional
    """

    def __init__(
        self,
        link,
        firmware: str | None = None,
        *,
        target: Target | None = None,
        clock: Clock = time.monotonic,
        config: TransferConfig | None = None,
    ) -> None:
        self.link = link
        found: Target | None = target or getattr(link, "target", None)
        if found is None:
            raise LinkError(
                "the link has no target vehicle yet: wait for its heartbeat "
                "(connect() does) or pass target=Target(system=...)",
                url=getattr(link, "url", None),
            )
        self.target: Target = found
        if firmware is not None:
            _resolve_firmware(link, firmware)  # validate now
        self._firmware = firmware
        self.clock = clock
        self.config = config or TransferConfig()

    @property
    def firmware(self) -> str:
        """``"px4"`` or ``"ardupilot"``: the override, else from the vehicle's HEARTBEAT.

        Clear and set-current do not need it, so an unknown autopilot only fails the
        operations that number items.
        """
        return _resolve_firmware(self.link, self._firmware)

    def _kw(self) -> dict:
        return {"target": self.target, "clock": self.clock, "config": self.config}

    def upload(
        self,
        mission: Mission,
        *,
        verify: bool = True,
        progress: ProgressCallback | None = None,
        cancel=None,
        readback_progress: ProgressCallback | None = None,
        mission_types: Iterable[int] | None = None,
        keep_previous: bool = True,
    ) -> UploadResult:
        """Replace the vehicle's geofence, rally points and mission (in that order).

        Whole-plan replace, as QGroundControl uploads a plan: every part in `mission_types`
        (default all three) is written, and a part the plan leaves empty is written empty
        (``MISSION_COUNT`` 0, which PX4 and ArduPilot answer by clearing that type; for
        ArduPilot an empty mission is its home row alone), so afterwards the vehicle holds
        exactly this plan. Pass ``mission_types=(MissionType.MISSION,)`` to touch the mission
        only (a ``.waypoints`` file carries nothing else).

        The mission is renumbered for the vehicle's firmware first. With `verify`, each part
        is downloaded again and compared item by item (`compare.verify_items`). If ArduPilot's
        final ACK of a part is lost (`FinalAckLost`), that readback is the proof: a match
        counts as uploaded (listed in `UploadResult.final_ack_lost`); without `verify` the
        error is raised.

        Parameters
        ----------
        mission : Mission
        verify : bool
        progress : callable(done, total), optional
            Items confirmed by the vehicle over all parts (readback not counted).
        cancel : callable or threading.Event, optional
        readback_progress : callable(done, total), optional
            Items read back over all parts (a retried readback starts its part again).
        mission_types : iterable of int, optional
            The parts to replace (0 mission, 1 fence, 2 rally); default all three.
        keep_previous : bool
            Read the parts back before writing them, and if the upload fails (an error,
            `KeyboardInterrupt`, ...) upload them again, or write them empty when that is
            not possible, so the vehicle never keeps a part-written plan (ArduPilot stores
            items as they arrive). The exception then carries ``vehicle_holds``, a
            `Recovery` saying what the vehicle holds per part, also appended to its message.

        Raises
        ------
        MissionRejected, MissionProtocolError, TransferTimeout, TransferCancelled
        VerificationError
            The readback differs beyond the firmware's known quirks.
        """
        if not isinstance(mission, Mission):
            raise BridgeValueError(f"upload needs a Mission, got {type(mission).__name__}")
        start = self.clock()
        plan = mission.for_upload(self.firmware)
        parts = upload_parts(plan, mission_types)
        kinds = [kind for kind, _ in parts]
        # The previous plan, to put back if this upload does not finish (see _upload_recovery).
        backups, backup_failures = (
            take_backup(self._download_part, self._needs_backup(kinds))
            if keep_previous
            else ({}, {})
        )
        state = _UploadState()
        try:
            return self._upload_parts(
                plan, parts, start, verify, progress, cancel, state, readback_progress
            )
        except BaseException as exc:
            if keep_previous:
                recovery = recover(
                    exc,
                    firmware=self.firmware,
                    kinds=kinds,
                    written=state.written,
                    failed=state.current,
                    backups=backups,
                    backup_failures=backup_failures,
                    write=self._write_part,
                    empty=lambda kind: dict(upload_parts(_emptied(plan), (kind,)))[kind],
                    alive=self._alive,
                )
                attach(exc, recovery)
            raise

    def _needs_backup(self, kinds: list[int]) -> list[int]:
        """Parts that a failure can leave changed: every part but the last (it may be
        followed by a failing one), and any part this firmware stores as items arrive."""
        return [
            kind for index, kind in enumerate(kinds)
            if index < len(kinds) - 1 or stores_as_received(self.firmware, kind)
        ]

    def _download_part(self, kind: int) -> tuple[MissionItem, ...]:
        return download_items(self.link, mission_type=kind, **self._kw()).items

    def _write_part(self, kind: int, items: tuple[MissionItem, ...]) -> None:
        numbered = tuple(replace(item, seq=seq) for seq, item in enumerate(items))
        upload_items(
            self.link, numbered, mission_type=kind, firmware=self.firmware, **self._kw()
        )

    def _upload_parts(self, plan, parts, start, verify, progress, cancel,
                      state: _UploadState, readback_progress=None) -> UploadResult:
        total = sum(len(items) for _, items in parts)
        offset = 0
        transfers: list[TransferResult] = []
        ack_lost: list[int] = []
        upload_errors: list[str] = []
        for kind, items in parts:
            base = offset

            def part_progress(done: int, _count: int, base: int = base) -> None:
                if progress is not None:
                    progress(base + done, total)

            part_start = self.clock()
            state.current = kind
            try:
                transfers.append(
                    self._upload_part(kind, items, part_progress, cancel, upload_errors)
                )
            except FinalAckLost as lost:
                # ArduPilot took every item but its ACK was lost. Only the readback below can
                # prove the plan is stored; without verify this stays an error.
                if not verify:
                    raise
                ack_lost.append(int(kind))
                transfers.append(
                    TransferResult(
                        operation="upload",
                        mission_type=int(kind),
                        items=items,
                        retries=lost.retries,
                        seconds=self.clock() - part_start,
                    )
                )
            state.written.append(kind)
            offset += len(items)
        comparisons: list[Comparison] = []
        retries = sum(t.retries for t in transfers)
        attempts = 0
        readback_errors: list[str] = []
        if verify:
            base = 0
            for kind, items in parts:
                state.current = kind
                readback, tries = self._readback(
                    kind, len(items), cancel, readback_errors,
                    _offset_progress(readback_progress, base, total),
                )
                base += len(items)
                attempts += tries
                retries += readback.retries
                comparisons.append(
                    verify_items(
                        items,
                        readback.items,
                        mission_type=kind,
                        firmware=self.firmware,
                        float_items=readback.float_items,
                    )
                )
        return UploadResult(
            mission=plan,
            firmware=self.firmware,
            transfers=tuple(transfers),
            comparisons=tuple(comparisons),
            verified=verify,
            retries=retries,
            seconds=self.clock() - start,
            final_ack_lost=tuple(ack_lost),
            readback_attempts=attempts,
            readback_errors=tuple(readback_errors),
            upload_errors=tuple(upload_errors),
        )

    def _wait_quiet(self, kind: int, cancel) -> None:
        # Let the vehicle finish (or time out) whatever it is still doing for `kind` before we
        # start again: quiet for 2 x timeout_s, at most stall_s more than that.
        wait_until_quiet(
            self.link,
            target=self.target,
            mission_type=kind,
            quiet_s=2 * self.config.timeout_s,
            limit_s=self.config.stall_s + 2 * self.config.timeout_s,
            clock=self.clock,
            cancel=cancel,
        )

    def _upload_part(self, kind: int, items, progress, cancel, errors: list[str]) -> TransferResult:
        """Upload one mission type, started again (`TransferConfig.upload_attempts`) when the
        link, not the plan, ended it: the vehicle's own give-up (CANCELLED) or
        MAV_MISSION_ERROR (PX4's "busy", ArduPilot's answer to an item after it gave up).
        Reasons are appended to `errors`."""
        attempts = self.config.upload_attempts
        attempt = 0
        while True:
            attempt += 1
            try:
                return upload_items(
                    self.link,
                    items,
                    mission_type=kind,
                    progress=progress,
                    cancel=cancel,
                    firmware=self.firmware,
                    **self._kw(),
                )
            except (MissionCancelledByVehicle, MissionResultError, TransferTimeout) as exc:
                # A timeout is final when the vehicle went silent altogether (a dead link will
                # not answer a second attempt, and the dead-link bound must hold); a vehicle
                # still heard from (HEARTBEAT) has left our transfer, e.g. gave up and its
                # CANCELLED was lost, and takes a new upload.
                if isinstance(exc, TransferTimeout) and not self._alive(exc):
                    raise
                if attempt == attempts:
                    if attempts > 1:
                        exc.args = (f"{exc.args[0]} (upload attempt {attempt} of {attempts})",)
                    raise
                errors.append(f"{type(exc).__name__}: {exc}")
                self._wait_quiet(kind, cancel)

    def _alive(self, timeout: TransferTimeout) -> bool:
        # Heard from (a HEARTBEAT, at 1 Hz) within the last two step timeouts, well inside the
        # mission-protocol silence that ended the transfer: the link is up. FinalAckLost has
        # its own handling (the readback).
        heard = timeout.heard_s_ago
        window = 2 * self.config.timeout_s
        return not isinstance(timeout, FinalAckLost) and heard is not None and heard <= window

    def _readback(
        self, kind: int, count: int, cancel, errors: list[str], progress=None
    ) -> tuple[TransferResult, int]:
        """Download `kind` (`count` items sent) for verification, retried when the vehicle
        ends the download or it times out (`TransferConfig.readback_attempts`); the reasons
        are appended to `errors`.

        Retrying is safe: a download changes nothing on the vehicle, and a readback that
        completes is compared as it is (a mismatch is never retried away).
        """
        limit = self.config.readback_attempts
        # PX4 ends a download at the first stale duplicate request it gets, so on a
        # duplicating link the chance that one whole readback gets through falls with the
        # mission's length: endings part-way, each at a new item, get `limit` tries per 100
        # items. Timeouts, endings before any item and an ending at an item seen before (a
        # vehicle that always stops there) get `limit` in all.
        mid_way_limit = limit * max(1, -(-count // 100))
        ended_at: set[int] = set()
        attempt = plain = 0
        while True:
            attempt += 1
            try:
                result = download_items(self.link, mission_type=kind, cancel=cancel,
                                        progress=progress, **self._kw())
            except (MissionRejected, TransferTimeout) as exc:
                seq = exc.seq if isinstance(exc, MissionRejected) else None
                if not seq or seq in ended_at:
                    plain += 1
                else:
                    ended_at.add(seq)
                if plain >= limit or attempt >= mid_way_limit:
                    if attempt > 1:
                        exc.args = (f"{exc.args[0]} (readback attempt {attempt})",)
                    raise
                errors.append(f"{type(exc).__name__}: {exc}")
                # An ArduPilot upload restarted by a late duplicate of our MISSION_COUNT
                # denies downloads until it times out.
                self._wait_quiet(kind, cancel)
                continue
            return result, attempt

    def download(
        self,
        mission_types: int | Iterable[int] = MissionType.MISSION,
        *,
        progress: ProgressCallback | None = None,
        cancel=None,
    ) -> DownloadResult:
        """Download the given mission types (default the mission only) into a `Mission`."""
        start = self.clock()
        kinds = [mission_types] if isinstance(mission_types, int) else list(mission_types)
        if not kinds or any(int(k) not in _PARTS for k in kinds):
            raise BridgeValueError(f"mission_types must be among 0, 1, 2, got {mission_types!r}")
        got: dict[int, tuple[MissionItem, ...]] = {}
        transfers = []
        for kind in kinds:
            result = download_items(
                self.link, mission_type=int(kind), progress=progress, cancel=cancel, **self._kw()
            )
            transfers.append(result)
            got[int(kind)] = result.items
        items = got.get(MissionType.MISSION, ())
        home = None
        if profile_of(self.firmware).home_row and items and (items[0].x or items[0].y):
            home = HomePosition(
                lat_deg=items[0].x / 1e7, lon_deg=items[0].y / 1e7, alt_amsl_m=items[0].z
            )
        mission = Mission(
            items=items,
            fence=got.get(MissionType.FENCE, ()),
            rally=got.get(MissionType.RALLY, ()),
            firmware=self.firmware,
            planned_home=home,
        )
        return DownloadResult(
            mission=mission,
            firmware=self.firmware,
            transfers=tuple(transfers),
            retries=sum(t.retries for t in transfers),
            seconds=self.clock() - start,
        )

    def home_position(self) -> HomePosition | None:
        """The vehicle's home (HOME_POSITION on request), or None if it has none or is silent."""
        return request_home_position(self.link, **self._kw())

    def clear(self, mission_type: int = MissionType.ALL) -> TransferResult:
        """Clear one mission type, or everything (255, the default).

        ArduCopter (4.7.0-dev SITL) answers MISSION_CLEAR_ALL with mission type 255 with
        MAV_MISSION_UNSUPPORTED; everything is then cleared type by type (0, 1, 2).
        """
        try:
            return clear_items(self.link, mission_type=mission_type, **self._kw())
        except UnsupportedCommandError:
            if int(mission_type) != MissionType.ALL:
                raise
        results = [clear_items(self.link, mission_type=kind, **self._kw()) for kind in _PARTS]
        return replace(
            results[-1],
            mission_type=int(MissionType.ALL),
            retries=sum(r.retries for r in results),
            seconds=sum(r.seconds for r in results),
        )

    def set_current(self, seq: int) -> SetCurrentResult:
        """Make item `seq` current (vehicle numbering: on ArduPilot 1 is the first real item)."""
        return set_current_item(self.link, seq, **self._kw())


def _offset_progress(progress: ProgressCallback | None, base: int, total: int):
    """`progress` for one part of several: ``(base + done, total)`` of all parts."""
    if progress is None:
        return None

    def part(done: int, _count: int) -> None:
        progress(base + done, total)

    return part


def upload_parts(
    plan: Mission, mission_types: Iterable[int] | None = None
) -> list[tuple[int, tuple[MissionItem, ...]]]:
    """``[(mission_type, items), ...]`` that replace `mission_types` of a vehicle with `plan`.

    `plan` is numbered for its vehicle (`Mission.for_upload`). An empty part is an empty list
    (the vehicle clears that type), except ArduPilot's mission, which always starts with its
    home row: an empty ArduPilot mission is that row alone (what QGroundControl sends).
    """
    kinds = _PARTS if mission_types is None else tuple(int(k) for k in mission_types)
    if not kinds or any(k not in _PARTS for k in kinds) or len(set(kinds)) != len(kinds):
        raise BridgeValueError(
            f"mission_types must be distinct among 0, 1, 2, got {mission_types!r}"
        )
    parts: list[tuple[int, tuple[MissionItem, ...]]] = []
    for kind in _UPLOAD_ORDER:
        if kind not in kinds:
            continue
        items = plan.items_of_type(kind)
        home_row = profile_of(plan.firmware).home_row
        if kind == MissionType.MISSION and home_row and not items:
            items = (plan.home_placeholder(),)
        parts.append((int(kind), items))
    return parts


def _emptied(plan: Mission) -> Mission:
    """`plan` with nothing in it (what clears each part: ArduPilot's mission keeps home)."""
    return replace(plan, items=(), fence=(), rally=())


def upload_mission(
    link,
    mission: Mission,
    *,
    verify: bool = True,
    progress: ProgressCallback | None = None,
    firmware: str | None = None,
    cancel=None,
    config: TransferConfig | None = None,
    readback_progress: ProgressCallback | None = None,
    mission_types: Iterable[int] | None = None,
) -> UploadResult:
    """Replace the vehicle's plan with `mission` over `link` and, by default, prove it by
    reading it back.

    See `MissionClient.upload` (`mission_types`: the parts to replace, default all).
    """
    client = MissionClient(link, firmware, config=config)
    return client.upload(
        mission, verify=verify, progress=progress, cancel=cancel,
        readback_progress=readback_progress, mission_types=mission_types,
    )


def download_mission(
    link,
    mission_type: int | Iterable[int] = MissionType.MISSION,
    *,
    firmware: str | None = None,
    progress: ProgressCallback | None = None,
    config: TransferConfig | None = None,
) -> DownloadResult:
    """Download what the vehicle holds. See `MissionClient.download`."""
    return MissionClient(link, firmware, config=config).download(mission_type, progress=progress)


def clear_mission(
    link,
    mission_type: int = MissionType.ALL,
    *,
    firmware: str | None = None,
    config: TransferConfig | None = None,
) -> TransferResult:
    """Clear a mission type on the vehicle (255 = all). See `MissionClient.clear`."""
    return MissionClient(link, firmware, config=config).clear(mission_type)


def set_current(
    link, seq: int, *, firmware: str | None = None, config: TransferConfig | None = None
) -> SetCurrentResult:
    """Set the current mission item. See `MissionClient.set_current`."""
    return MissionClient(link, firmware, config=config).set_current(seq)
