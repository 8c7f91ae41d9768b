"""The GCS side of the MAVLink mission protocol as explicit state machines.

Each operation (upload, download, clear, set current) is a loop over one `Transport` and one
injected clock; nothing here sleeps or reads the wall clock, so retries, timeouts, lost and
duplicated packets are unit-tested with a fake vehicle and a fake clock.

Behaviour, per the mission protocol (mavlink.io "Mission Protocol") and what PX4, ArduPilot,
QGroundControl and MAVSDK do:

- Every message that needs an answer has a timeout (1500 ms by default, 250 ms while
  downloading items); on expiry the last message is sent again, at most 5 times per step.
- Upload answers every ``MISSION_REQUEST_INT`` and deprecated ``MISSION_REQUEST`` with
  ``MISSION_ITEM_INT`` for the seq asked for, including repeats (vehicles re-request; that is
  normal). It succeeds only on ``MISSION_ACK`` ACCEPTED of the right mission type after the last
  item was requested. ACCEPTED before that is a protocol error (QGC and MAVSDK agree).
- ArduPilot answers a duplicated item with ``MAV_MISSION_INVALID_SEQUENCE`` and carries on
  (QGC ignores those acks too), so during the item phase that result is not fatal; the step
  timeouts still bound the transfer.
- ArduPilot answers ``MISSION_COUNT`` with NO_SPACE and "Only 0 items are supported" for a few
  seconds after boot: that is `VehicleNotReady`, retried within ``not_ready_timeout_s``.
- Download drops out-of-sequence items and re-requests the expected one; duplicates and late
  items for a seq already received are ignored.

Lossy, duplicating, reordering links (the product target is 100 of 100 verified uploads at 20 %
loss per direction plus 5 % duplication and 5 % reordering):

- MAVLink 2 without ``opaque_id`` cannot tell whose MISSION_ACK an error is. PX4
  (``mavlink_mission.cpp``, ``handle_mission_count``) answers a MISSION_COUNT that arrives once
  it is past item 0 with "WPM: REJ. CMD: Busy" + ``MAV_MISSION_ERROR`` *and keeps receiving our
  transfer* - a duplicated or reordered copy of our own MISSION_COUNT does exactly that. So a
  ``MAV_MISSION_ERROR`` (or ``MAV_MISSION_DENIED``, ArduPilot's answer to a late duplicate of a
  request from an earlier download) that arrives while items remain is held for up to
  ``timeout_s``: if the
  vehicle then requests an item beyond the highest it had requested (which it can only do while
  still in our transfer: a vehicle that really aborted is idle and requests nothing), the ACK
  was not the end of our upload and is logged in `TransferResult.ignored_acks`; otherwise the
  typed error is raised. Item-specific results (UNSUPPORTED_FRAME, INVALID_PARAMx, ...) stay
  final at once.
- ArduPilot (``MissionItemProtocol::handle_mission_count``) treats a MISSION_COUNT from the same
  GCS mid-upload as a new upload: it truncates and requests from seq 0 again, without an ACK.
  The client answers the restarted requests from seq 0 (it answers every request), and a request
  for the seq after the previous request counts as progress, so the restart does not stall out.
- Plain loss, upload: the vehicle drives (PX4 re-requests every 250 ms and gives up after 5 s of
  silence; ArduPilot every 1 s, 8 s). Each item is answered as often as asked; the client resends
  its last message after ``timeout_s`` of silence and ends a step after ``max_retries`` such
  resends or ``stall_s`` (9 s by default) without progress - longer than either vehicle waits,
  so the vehicle's own give-up (ArduPilot's OPERATION_CANCELLED) is what the user sees.
- Plain loss, download: the client drives. A request/response round trip survives 20 % loss per
  direction with p = 0.64, so the spec's 5 retries per item (0.36^6 = 0.2 % per item) fail one
  100-item download in five. Item requests are cheap (250 ms apart) so each item gets
  ``item_retries`` (default 20: 5.25 s, inside the spec's 6 x 1.5 s step patience; 0.36^21 per
  item); the counter restarts with every received item. MISSION_COUNT / REQUEST_LIST steps keep
  the spec's ``max_retries``.
- A download the vehicle itself ends (PX4 aborts with "Req. WP was unexpected" when a stale
  duplicate of an old MISSION_REQUEST_INT reaches it) is final for that download; the whole
  verify-download is retried by `mavlink_bridge.client` (``readback_attempts``).
- Messages are accepted only from the target system / component, for the operation's mission
  type, and addressed to us (or broadcast).
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from mavlink_bridge._mavlink import item_from_message, item_to_message, mavlink
from mavlink_bridge.errors import (
    BridgeValueError,
    CommandRejected,
    FinalAckLost,
    MissionNoSpace,
    MissionProtocolError,
    TransferCancelled,
    TransferTimeout,
    VehicleNotReady,
    mission_error_for,
    mission_result_name,
    mission_type_name,
)
from missions.items import MissionItem, MissionType

__all__ = [
    "SetCurrentResult",
    "Target",
    "TransferConfig",
    "TransferResult",
    "Transport",
    "clear_items",
    "download_items",
    "set_current_item",
    "upload_items",
    "wait_until_quiet",
]

Clock = Callable[[], float]
ProgressCallback = Callable[[int, int], None]
CancelCheck = Callable[[], bool]

_ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
_INVALID_SEQUENCE = mavlink.MAV_MISSION_INVALID_SEQUENCE
_NO_SPACE = mavlink.MAV_MISSION_NO_SPACE
_ERROR = mavlink.MAV_MISSION_ERROR
_DENIED = mavlink.MAV_MISSION_DENIED
# Error ACKs that may answer someone else's message rather than end our upload (no opaque_id):
# PX4's "busy" ERROR to a duplicate of our MISSION_COUNT, ArduPilot's DENIED to a late
# duplicate of a request from an earlier download. Held until the vehicle shows which.
_MAYBE_NOT_OURS = (_ERROR, _DENIED)
_CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED
_CMD_SET_MISSION_CURRENT = mavlink.MAV_CMD_DO_SET_MISSION_CURRENT
# ArduPilot's MissionItemProtocol: GCS_SEND_TEXT(..., "Only %u items are supported", max_items())
_CAPACITY_TEXT = re.compile(r"Only (\d+) items are supported")
# A STATUSTEXT older than this is not about the ack we are looking at.
_TEXT_MEMORY_S = 2.0
# Longest single wait on the transport, so a cancel request is seen promptly.
_POLL_S = 0.1


@runtime_checkable
class Transport(Protocol):
    """What the state machines need from a link.

    ``send`` takes a pymavlink message object and puts it on the wire (the link fills in our
    system / component id, sequence number and signature). ``recv`` returns the next received
    message, or None when nothing arrived within `timeout_s` seconds. Received messages must
    answer ``get_type()``, ``get_srcSystem()`` and ``get_srcComponent()``.
    """

    def send(self, message) -> None: ...

    def recv(self, timeout_s: float): ...


@dataclass(frozen=True, kw_only=True)
class Target:
    """The vehicle we talk to: its system id and autopilot component (1 by default).

    ``component=0`` accepts any component of that system. `own_system` / `own_component` are
    ours: messages addressed to another ground station (``target_system`` set and different)
    are ignored.
    """

    system: int
    component: int = mavlink.MAV_COMP_ID_AUTOPILOT1
    own_system: int = 255
    own_component: int = mavlink.MAV_COMP_ID_MISSIONPLANNER

    def __post_init__(self) -> None:
        for name in ("system", "component", "own_system", "own_component"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 255:
                raise BridgeValueError(f"Target.{name} must be an int in 0..255, got {value!r}")
        if self.system == 0:
            raise BridgeValueError("Target.system must be a real system id (1..255), not 0")


@dataclass(frozen=True, kw_only=True)
class TransferConfig:
    """Timeouts and retry limits (defaults: the mission protocol's recommended values).

    Attributes
    ----------
    timeout_s : float
        Wait for an answer to MISSION_COUNT, MISSION_REQUEST_LIST, MISSION_CLEAR_ALL, an item
        sent during upload, or a command, before sending again (spec: 1500 ms).
    item_timeout_s : float
        Wait for a requested item during download (spec and QGC: 250 ms).
    max_retries : int
        Retransmissions per step before `TransferTimeout` (spec: 5). A step that keeps being
        re-requested without progress also ends after ``(max_retries + 1) * timeout_s``.
    not_ready_timeout_s : float
        How long to keep retrying an upload ArduPilot answers with NO_SPACE / "Only 0 items"
        while its mission storage initialises after boot.
    not_ready_retry_s : float
        Pause between those retries.
    statustext_grace_s : float
        After an error ACK, how long to wait for the STATUSTEXT that explains it (ArduPilot
        sends the ACK first, then "Only N items are supported").
    confirm_timeout_s : float
        After set-current was accepted, how long to wait for MISSION_CURRENT to show it.
    item_retries : int
        Download only: re-requests of one item before `TransferTimeout` (default 20, i.e.
        5.25 s at 250 ms; restarts with every item received). More than the spec's 5 because
        the client drives a download and a request is cheap: with 20 % loss per direction 5
        retries lose one 100-item download in five, 20 lose ~1e-7.
    readback_attempts : int
        `MissionClient.upload` with verify: how many times the verifying download is tried when
        the vehicle ends it (error ACK, e.g. PX4's "Req. WP was unexpected" after a stale
        duplicate request) or it times out (default 8: at the target link - 20 % loss, 5 %
        duplication and reordering - about one PX4 readback in four is ended that way, so 5
        attempts would still fail 1 upload in ~600). Downloads the vehicle ends part-way, each
        at a different item, get this many attempts per 100 items: PX4 ends one at every stale
        duplicate request, so a 500-item readback through 5 % duplication and reordering
        gets through whole only about one time in five. Between attempts the client waits
        until the vehicle has been quiet for ``2 * timeout_s`` (at most ``stall_s`` more), so an
        ArduPilot upload restarted by a late duplicate of our MISSION_COUNT can time out first.
        A readback that completes but differs is never retried.
    upload_attempts : int
        `MissionClient.upload`: how many times one part's upload is started when the link
        rather than the plan ended it - the vehicle's own give-up
        (``MAV_MISSION_OPERATION_CANCELLED``: ArduPilot after 8 s without an item) or
        ``MAV_MISSION_ERROR`` (PX4's "busy"; ArduPilot's answer to an item once it gave up,
        when its CANCELLED was lost) - after waiting for the vehicle to go quiet as above
        (default 2). Not retried: `TransferTimeout` (a silent vehicle; the ``stall_s`` bound
        holds) and item rejections (UNSUPPORTED_FRAME, INVALID_PARAMx, NO_SPACE, DENIED, ...).
        A genuine MAV_MISSION_ERROR rejection is simply met twice. The retried upload is the
        same plan, and it is still proven only by the readback.
    """

    timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    max_retries: int = 5
    not_ready_timeout_s: float = 30.0
    not_ready_retry_s: float = 1.0
    statustext_grace_s: float = 0.25
    confirm_timeout_s: float = 3.0
    item_retries: int = 20
    readback_attempts: int = 8
    upload_attempts: int = 2

    def __post_init__(self) -> None:
        for name in (
            "timeout_s",
            "item_timeout_s",
            "not_ready_retry_s",
            "confirm_timeout_s",
        ):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise BridgeValueError(f"TransferConfig.{name} must be > 0, got {value!r}")
        for name in ("not_ready_timeout_s", "statustext_grace_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise BridgeValueError(f"TransferConfig.{name} must be >= 0, got {value!r}")
        for name, least in (
            ("max_retries", 0),
            ("item_retries", 0),
            ("readback_attempts", 1),
            ("upload_attempts", 1),
        ):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise BridgeValueError(f"TransferConfig.{name} must be an int, got {value!r}")
            if value < least:
                raise BridgeValueError(f"TransferConfig.{name} must be >= {least}, got {value}")

    @property
    def stall_s(self) -> float:
        """No progress for this long ends a step even while the vehicle keeps re-requesting."""
        return (self.max_retries + 1) * self.timeout_s


@dataclass(frozen=True, kw_only=True)
class TransferResult:
    """What an upload, download or clear did.

    Attributes
    ----------
    operation : str
        ``"upload"``, ``"download"`` or ``"clear"``.
    mission_type : int
    items : tuple of MissionItem
        Uploaded or downloaded items (empty for clear).
    retries : int
        Messages we sent more than once (timeouts plus re-requested items).
    seconds : float
        Duration on the injected clock.
    float_items : frozenset of int
        Download only: seqs that came as deprecated float ``MISSION_ITEM`` (coordinates carry
        float32 rounding, which `compare` allows for).
    not_ready_attempts : int
        Upload only: MISSION_COUNTs answered "vehicle not ready" before it was accepted.
    ignored_acks : tuple of str
        Upload only: error ACKs that the vehicle's next request showed were not the end of this
        transfer (PX4's "busy" answer to a duplicated MISSION_COUNT), one description each.
    """

    operation: str
    mission_type: int
    items: tuple[MissionItem, ...] = ()
    retries: int = 0
    seconds: float = 0.0
    float_items: frozenset[int] = field(default_factory=frozenset)
    not_ready_attempts: int = 0
    ignored_acks: tuple[str, ...] = ()

    @property
    def count(self) -> int:
        """Number of items transferred."""
        return len(self.items)


@dataclass(frozen=True, kw_only=True)
class SetCurrentResult:
    """What `set_current_item` did: `method` is ``"command"`` (MAV_CMD 224) or
    ``"MISSION_SET_CURRENT"`` (the fallback for vehicles without the command)."""

    seq: int
    method: str
    retries: int = 0
    seconds: float = 0.0


def _cancel_check(cancel) -> CancelCheck | None:
    if cancel is None:
        return None
    if hasattr(cancel, "is_set"):  # threading.Event
        return cancel.is_set
    if callable(cancel):
        return cancel
    raise BridgeValueError("cancel must be a callable returning bool or a threading.Event")


class _Session:
    """One operation's view of the link: filtered receive with deadlines, send, STATUSTEXT."""

    def __init__(
        self,
        transport: Transport,
        target: Target,
        clock: Clock,
        config: TransferConfig,
        cancel,
        operation: str,
        mission_type: int,
    ) -> None:
        self.transport = transport
        self.target = target
        self.clock = clock
        self.config = config
        self.cancel = _cancel_check(cancel)
        self.operation = operation
        self.mission_type = int(mission_type)
        self.started = clock()
        self.texts: list[tuple[float, str]] = []

    # -- receive --------------------------------------------------------------------------

    def _from_target(self, message) -> bool:
        if message.get_srcSystem() != self.target.system:
            return False
        if self.target.component and message.get_srcComponent() != self.target.component:
            return False
        # Addressed to another ground station: not ours to act on.
        to_system = getattr(message, "target_system", 0)
        if to_system not in (0, self.target.own_system):
            return False
        to_component = getattr(message, "target_component", 0)
        return to_component in (0, self.target.own_component)

    def next(self, deadline: float, types: frozenset[str]):
        """The next message from the target of one of `types`, or None at `deadline`.

        Mission messages of another mission type are dropped here (late duplicates from an
        earlier transfer of another type are normal). STATUSTEXT is always recorded.
        """
        while True:
            self.check_cancel()
            remaining = deadline - self.clock()
            if remaining <= 0:
                return None
            message = self.transport.recv(min(remaining, _POLL_S))
            if message is None:
                continue
            kind = message.get_type()
            if kind == "BAD_DATA" or not self._from_target(message):
                continue
            if kind == "STATUSTEXT":
                self.texts.append((self.clock(), _statustext(message)))
            if kind not in types:
                continue
            if (
                kind.startswith("MISSION_")
                and kind not in ("MISSION_CURRENT", "MISSION_ITEM_REACHED")
                and self.mission_type != MissionType.ALL
                and int(getattr(message, "mission_type", 0)) != self.mission_type
            ):
                continue
            return message

    def wait_text(self, pattern: re.Pattern[str], since: float) -> re.Match[str] | None:
        """A STATUSTEXT matching `pattern` received after `since`, waiting up to the grace
        period for it (ArduPilot sends the explanation right after the ACK)."""
        deadline = self.clock() + self.config.statustext_grace_s
        while True:
            for stamp, text in reversed(self.texts):
                if stamp >= since and (match := pattern.search(text)):
                    return match
            if self.next(deadline, frozenset({"STATUSTEXT"})) is None:
                return None

    def recent_text(self) -> str | None:
        """The vehicle's latest STATUSTEXT of the last couple of seconds (explains errors)."""
        now = self.clock()
        for stamp, text in reversed(self.texts):
            if now - stamp <= _TEXT_MEMORY_S:
                return text
        return None

    def idle_until(self, deadline: float) -> None:
        """Keep receiving (and recording STATUSTEXT) until `deadline`: a pause that still
        drains the link and honours cancel."""
        while self.next(deadline, frozenset({"STATUSTEXT"})) is not None:
            pass

    # -- send -----------------------------------------------------------------------------

    def send(self, message) -> None:
        self.transport.send(message)

    def ack(self, result: int) -> None:
        self.send(
            mavlink.MAVLink_mission_ack_message(
                self.target.system, self.target.component, result, self.mission_type
            )
        )

    # -- cancel / errors ------------------------------------------------------------------

    done = 0
    total = 0

    def check_cancel(self) -> None:
        if self.cancel is not None and self.cancel():
            if self.operation in ("upload", "download"):
                # Spec "Canceling Operations": answer with MISSION_ACK OPERATION_CANCELLED so
                # the vehicle returns to idle (clear and set-current have no transfer state).
                self.ack(_CANCELLED)
            raise TransferCancelled(
                f"{mission_type_name(self.mission_type)} {self.operation} cancelled after "
                f"{self.done} of {self.total} items",
                operation=self.operation,
                done=self.done,
                total=self.total,
                mission_type=self.mission_type,
            )

    def rejected(self, result: int, seq: int | None):
        error = mission_error_for(
            result, operation=self.operation, seq=seq, mission_type=self.mission_type
        )
        text = self.recent_text()
        if text:
            error.args = (f"{error.args[0]}; vehicle said: {text!r}",)
            error.vehicle_text = text
        return error

    def timeout(self, step: str, seq: int | None, retries: int) -> TransferTimeout:
        return TransferTimeout(
            f"{mission_type_name(self.mission_type)} {self.operation}: no answer from system "
            f"{self.target.system} while waiting for {step} after {retries} retries "
            f"({self.clock() - self.started:.1f} s)",
            operation=self.operation,
            step=step,
            seq=seq,
            retries=retries,
            mission_type=self.mission_type,
        )


def _statustext(message) -> str:
    text = message.text
    if isinstance(text, (bytes, bytearray)):
        text = bytes(text).split(b"\0", 1)[0].decode("utf-8", "replace")
    return str(text).rstrip("\0")


def _check_items(items: Sequence[MissionItem], mission_type: int) -> tuple[MissionItem, ...]:
    items = tuple(items)
    for index, item in enumerate(items):
        if not isinstance(item, MissionItem):
            raise BridgeValueError(f"items[{index}] is not a MissionItem: {item!r}")
        if item.seq != index:
            raise BridgeValueError(f"items[{index}] has seq {item.seq}; number items 0..")
        if item.mission_type != mission_type:
            raise BridgeValueError(
                f"items[{index}] has mission_type {item.mission_type}, expected {mission_type}"
            )
    if len(items) > 65535:
        raise BridgeValueError(f"{len(items)} items do not fit MISSION_COUNT (max 65535)")
    return items


def _mission_type(value: int) -> int:
    try:
        return int(MissionType(int(value)))
    except ValueError as exc:
        raise BridgeValueError(f"unknown mission_type {value!r} (0, 1, 2 or 255)") from exc


_UPLOAD_TYPES = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "STATUSTEXT"})


def upload_items(
    transport: Transport,
    items: Sequence[MissionItem],
    *,
    target: Target,
    mission_type: int = MissionType.MISSION,
    clock: Clock = time.monotonic,
    config: TransferConfig | None = None,
    progress: ProgressCallback | None = None,
    cancel=None,
    firmware: str | None = None,
) -> TransferResult:
    """Upload `items` (numbered 0.., all of `mission_type`); an empty list clears that type.

    Parameters
    ----------
    transport : Transport
    items : sequence of MissionItem
        Exactly what goes on the wire, in order (ArduPilot's home placeholder included).
    target : Target
    mission_type : int
        0 mission, 1 fence, 2 rally.
    clock : callable
        Monotonic seconds (injected for tests).
    config : TransferConfig
    progress : callable(done, total), optional
        Called as the vehicle confirms items (a request for seq n confirms 0..n-1).
    cancel : callable or threading.Event, optional
        Polled while waiting; when true the vehicle gets MISSION_ACK OPERATION_CANCELLED.
    firmware : {"px4", "ardupilot"}, optional
        Enables ArduPilot's boot-time NO_SPACE handling when the vehicle does not explain it.

    Returns
    -------
    TransferResult

    Raises
    ------
    MissionRejected
        The vehicle's error ACK, typed by result (`VehicleNotReady` if it never got ready).
    MissionProtocolError
        ACCEPTED before every item was requested, or a request beyond the count.
    TransferTimeout, TransferCancelled
    """
    config = config or TransferConfig()
    mission_type = _mission_type(mission_type)
    if mission_type == MissionType.ALL:
        raise BridgeValueError("upload needs mission_type 0, 1 or 2 (255 is for clear only)")
    items = _check_items(items, mission_type)
    count = len(items)
    s = _Session(transport, target, clock, config, cancel, "upload", mission_type)
    s.total = count

    def report(done: int) -> None:
        if done > s.done:
            s.done = done
            if progress is not None:
                progress(done, count)

    if progress is not None:
        progress(0, count)

    count_message = mavlink.MAVLink_mission_count_message(
        target.system, target.component, count, mission_type
    )
    count_sent_at = clock()
    s.send(count_message)
    last_sent = count_message
    in_items = False  # False: waiting for the first request (or the ACK of count 0)
    highest = -1  # highest seq the vehicle has requested
    retries = 0  # retransmissions on the current step
    total_retries = 0
    not_ready_since: float | None = None
    not_ready_attempts = 0
    # Items sent after the first send of items[count - 1] (-1: not sent yet). ArduPilot
    # answers ERROR to an item that arrives after its upload ended, so an ERROR once this is
    # >= 1 may be the answer to a repeat (timeout resend, or a duplicated / late request).
    sends_after_last = -1
    last_request = -1  # seq of the latest request (a restarted upload goes back to 0)
    # An error ACK while items remain, held until the vehicle shows whether it ended our
    # transfer: (result, highest seq requested when it came, deadline, what it said).
    held_error: tuple[int, int, float, str | None] | None = None
    ignored_acks: list[str] = []
    step_deadline = clock() + config.timeout_s
    progress_deadline = clock() + config.stall_s

    def waiting_for() -> str:
        if not in_items:
            return "the first MISSION_REQUEST" if count else "MISSION_ACK"
        if highest == count - 1:
            return "the final MISSION_ACK"
        return f"MISSION_REQUEST for seq {highest + 1}"

    while True:
        deadline = min(step_deadline, progress_deadline)
        if held_error is not None:
            deadline = min(deadline, held_error[2])
        message = s.next(deadline, _UPLOAD_TYPES)
        now = clock()
        if held_error is not None and now >= held_error[2]:
            # No request beyond it followed: the vehicle really ended the transfer there.
            raise s.rejected(held_error[0], held_error[1] if held_error[1] >= 0 else None)
        if message is None:
            stalled = now >= progress_deadline and in_items
            if stalled or retries >= config.max_retries:
                seq = highest if in_items else None
                raise s.timeout(waiting_for(), seq, retries)
            retries += 1
            total_retries += 1
            s.send(last_sent)
            if sends_after_last >= 0:
                sends_after_last += 1
            step_deadline = now + config.timeout_s
            if not in_items:
                progress_deadline = now + config.stall_s
            continue

        kind = message.get_type()
        if kind == "STATUSTEXT":
            continue
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            seq = int(message.seq)
            if seq >= count:
                raise MissionProtocolError(
                    f"vehicle requested {mission_type_name(mission_type)} item {seq} of a "
                    f"{count}-item upload",
                    operation="upload",
                    seq=seq,
                    mission_type=mission_type,
                )
            if held_error is not None and seq > held_error[1]:
                # Only a vehicle still in our transfer asks for an item it never asked for
                # before: the held error ACK answered someone else (a duplicate of our
                # MISSION_COUNT), not our upload.
                result, at, _, text = held_error
                ignored_acks.append(
                    f"MISSION_ACK {mission_result_name(result)} while item {at} was outstanding, "
                    f"followed by a request for item {seq}"
                    + (f" (vehicle said {text!r})" if text else "")
                )
                held_error = None
            if seq > highest:
                highest = seq
                retries = 0
                progress_deadline = now + config.stall_s
                report(seq)
            else:
                total_retries += 1  # a repeat request: its answer was lost, send it again
                if seq == last_request + 1:
                    # Moving forward again after going back (ArduPilot restarted the upload
                    # on a duplicate of our MISSION_COUNT): that is progress too.
                    retries = 0
                    progress_deadline = now + config.stall_s
            last_request = seq
            in_items = True
            # Always MISSION_ITEM_INT, also for the deprecated MISSION_REQUEST (spec; ArduPilot
            # requests with MISSION_REQUEST and accepts ITEM_INT replies).
            last_sent = item_to_message(
                items[seq], target_system=target.system, target_component=target.component
            )
            s.send(last_sent)
            if sends_after_last >= 0:
                sends_after_last += 1
            elif seq == count - 1:
                sends_after_last = 0
            step_deadline = now + config.timeout_s
            continue

        # MISSION_ACK
        result = int(message.type)
        if result == _ACCEPTED:
            if count == 0 or (in_items and highest == count - 1):
                report(count)
                return TransferResult(
                    operation="upload",
                    mission_type=mission_type,
                    items=items,
                    retries=total_retries,
                    seconds=clock() - s.started,
                    not_ready_attempts=not_ready_attempts,
                    ignored_acks=tuple(ignored_acks),
                )
            if not in_items:
                # ACCEPTED before any request cannot be for this upload: a late duplicate of an
                # earlier operation's ACK (there are no transaction ids). Keep waiting.
                continue
            raise MissionProtocolError(
                f"vehicle sent MISSION_ACK ACCEPTED after requesting only {highest + 1} of "
                f"{count} {mission_type_name(mission_type)} items; the upload is not trusted",
                operation="upload",
                seq=highest,
                mission_type=mission_type,
            )
        if result == _INVALID_SEQUENCE and in_items:
            # ArduPilot's answer to a duplicated item; the transfer goes on (see module doc).
            continue
        if result == _ERROR and sends_after_last >= 1 and firmware == "ardupilot":
            # ArduPilot answers an item outside an upload with ERROR: this is the answer to an
            # item we sent after the last one (our timeout resend, or the answer to a duplicated
            # or late request), so its upload has ended and its final ACCEPTED was lost (or it
            # gave up and its CANCELLED was lost). Not a success we may report, and not the
            # vehicle rejecting the plan either; waiting longer cannot help. (Should it have
            # rejected the last item itself, the readback that must follow shows it.)
            raise FinalAckLost(
                f"{mission_type_name(mission_type)} upload: every item was sent but the final "
                "MISSION_ACK was lost (the vehicle answered our repeat of the last item with "
                "MAV_MISSION_ERROR); download the mission to see what it holds",
                operation="upload",
                step="the final MISSION_ACK",
                seq=highest,
                retries=retries,
                mission_type=mission_type,
            )
        if result == _NO_SPACE and not in_items and count > 0:
            match = s.wait_text(_CAPACITY_TEXT, since=count_sent_at)
            capacity = int(match.group(1)) if match else None
            if capacity or (capacity is None and firmware != "ardupilot"):
                raise MissionNoSpace(
                    mission_type=mission_type, capacity=capacity, count=count
                ) from None
            # Capacity 0 (or ArduPilot without its explanation): storage not initialised yet.
            if not_ready_since is None:
                not_ready_since = now
            not_ready_attempts += 1
            if now + config.not_ready_retry_s - not_ready_since > config.not_ready_timeout_s:
                raise VehicleNotReady(
                    mission_type=mission_type,
                    count=count,
                    waited_s=now - not_ready_since,
                    attempts=not_ready_attempts,
                )
            s.idle_until(now + config.not_ready_retry_s)
            count_sent_at = clock()
            s.send(count_message)
            last_sent = count_message
            retries = 0
            step_deadline = clock() + config.timeout_s
            progress_deadline = clock() + config.stall_s
            continue
        if result in _MAYBE_NOT_OURS and highest < count - 1:
            # Maybe PX4's "busy" answer to a duplicate of our MISSION_COUNT while it goes on
            # with our transfer, or ArduPilot's DENIED to a late duplicate of an earlier
            # download's request (see module doc): decided by what the vehicle does next.
            if held_error is None:
                held_error = (result, highest, now + config.timeout_s, s.recent_text())
            continue
        if not in_items:
            s.wait_text(re.compile("."), since=count_sent_at)  # let an explanation arrive
        raise s.rejected(result, highest if in_items else None)


_DOWNLOAD_TYPES = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"})


def download_items(
    transport: Transport,
    *,
    target: Target,
    mission_type: int = MissionType.MISSION,
    clock: Clock = time.monotonic,
    config: TransferConfig | None = None,
    progress: ProgressCallback | None = None,
    cancel=None,
) -> TransferResult:
    """Download every item of `mission_type` from the vehicle, then send the final ACK.

    Items are requested with ``MISSION_REQUEST_INT``; deprecated ``MISSION_ITEM`` replies are
    accepted too (their seqs are listed in ``float_items``).

    Raises
    ------
    MissionRejected
        The vehicle's error ACK (e.g. DENIED while another GCS uploads).
    TransferTimeout, TransferCancelled
    """
    config = config or TransferConfig()
    mission_type = _mission_type(mission_type)
    if mission_type == MissionType.ALL:
        raise BridgeValueError("download needs mission_type 0, 1 or 2")
    s = _Session(transport, target, clock, config, cancel, "download", mission_type)

    list_message = mavlink.MAVLink_mission_request_list_message(
        target.system, target.component, mission_type
    )
    s.send(list_message)
    last_sent = list_message
    count: int | None = None
    received: list[MissionItem] = []
    float_items: set[int] = set()
    retries = 0
    total_retries = 0
    step_timeout = config.timeout_s
    step_deadline = clock() + step_timeout
    progress_deadline = clock() + config.stall_s

    def request(seq: int):
        return mavlink.MAVLink_mission_request_int_message(
            target.system, target.component, seq, mission_type
        )

    def finish() -> TransferResult:
        s.ack(_ACCEPTED)
        return TransferResult(
            operation="download",
            mission_type=mission_type,
            items=tuple(received),
            retries=total_retries,
            seconds=clock() - s.started,
            float_items=frozenset(float_items),
        )

    while True:
        message = s.next(min(step_deadline, progress_deadline), _DOWNLOAD_TYPES)
        now = clock()
        expected = len(received)
        if message is None:
            step = "MISSION_COUNT" if count is None else f"MISSION_ITEM seq {expected}"
            seq = None if count is None else expected
            budget = config.max_retries if count is None else config.item_retries
            if now >= progress_deadline or retries >= budget:
                raise s.timeout(step, seq, retries)
            retries += 1
            total_retries += 1
            s.send(last_sent)
            step_deadline = now + step_timeout
            continue

        kind = message.get_type()
        if kind == "MISSION_COUNT":
            if count is not None:
                continue  # a duplicate of the answer we already have
            count = int(message.count)
            s.total = count
            if progress is not None:
                progress(0, count)
            if count == 0:
                return finish()
            retries = 0
            step_timeout = config.item_timeout_s
            last_sent = request(0)
            s.send(last_sent)
            step_deadline = now + step_timeout
            progress_deadline = now + config.stall_s
            continue

        if kind == "MISSION_ACK":
            result = int(message.type)
            if result == _ACCEPTED:
                continue  # nothing in a download is acknowledged by the vehicle: stale
            # PX4 sends the ACK first, then the STATUSTEXT that says why ("Req. WP was
            # unexpected"): give the explanation a moment to arrive.
            s.wait_text(re.compile("."), since=now)
            raise s.rejected(result, expected if count is not None else None)

        # MISSION_ITEM_INT / MISSION_ITEM
        if count is None:
            continue  # unsolicited (ArduPilot pushes home as item 0 at times)
        seq = int(message.seq)
        if seq < expected:
            continue  # duplicate of an item we have
        if seq > expected:
            # Out of sequence: drop it and ask again for the one we need (spec).
            total_retries += 1
            last_sent = request(expected)
            s.send(last_sent)
            step_deadline = now + step_timeout
            continue
        item = item_from_message(message)
        if kind == "MISSION_ITEM":
            float_items.add(seq)
        received.append(item)
        retries = 0
        progress_deadline = now + config.stall_s
        s.done = len(received)
        if progress is not None:
            progress(len(received), count)
        if len(received) == count:
            return finish()
        last_sent = request(len(received))
        s.send(last_sent)
        step_deadline = now + step_timeout


_QUIET_TYPES = frozenset(
    {
        "MISSION_COUNT",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_ACK",
    }
)


def wait_until_quiet(
    transport: Transport,
    *,
    target: Target,
    mission_type: int,
    quiet_s: float,
    limit_s: float,
    clock: Clock = time.monotonic,
    cancel=None,
) -> float:
    """Receive until the vehicle has sent nothing of the mission protocol for `mission_type` in
    `quiet_s` seconds, or `limit_s` seconds passed; return the seconds waited.

    Used before retrying a readback: an ArduPilot upload restarted by a late duplicate of our
    MISSION_COUNT keeps re-requesting items (and denies downloads) until it times out, and a
    PX4 that aborted a download may still have items in flight. Nothing is sent.
    """
    config = TransferConfig()
    s = _Session(transport, target, clock, config, cancel, "wait", _mission_type(mission_type))
    start = clock()
    limit = start + limit_s
    quiet_until = start + quiet_s
    while s.next(min(quiet_until, limit), _QUIET_TYPES) is not None:
        quiet_until = clock() + quiet_s
    return clock() - start


def clear_items(
    transport: Transport,
    *,
    target: Target,
    mission_type: int = MissionType.MISSION,
    clock: Clock = time.monotonic,
    config: TransferConfig | None = None,
    cancel=None,
) -> TransferResult:
    """``MISSION_CLEAR_ALL`` for one mission type (or 255 for all) until the vehicle ACKs.

    Raises
    ------
    MissionRejected
        The error ACK (ArduPilot refuses to clear while an upload is in progress).
    TransferTimeout, TransferCancelled
    """
    config = config or TransferConfig()
    mission_type = _mission_type(mission_type)
    s = _Session(transport, target, clock, config, cancel, "clear", mission_type)
    clear_message = mavlink.MAVLink_mission_clear_all_message(
        target.system, target.component, mission_type
    )
    s.send(clear_message)
    retries = 0
    deadline = clock() + config.timeout_s
    while True:
        message = s.next(deadline, frozenset({"MISSION_ACK"}))
        if message is None:
            if retries >= config.max_retries:
                raise s.timeout("MISSION_ACK", None, retries)
            retries += 1
            s.send(clear_message)
            deadline = clock() + config.timeout_s
            continue
        result = int(message.type)
        if result != _ACCEPTED:
            raise s.rejected(result, None)
        return TransferResult(
            operation="clear",
            mission_type=mission_type,
            retries=retries,
            seconds=clock() - s.started,
        )


_SET_CURRENT_TYPES = frozenset({"COMMAND_ACK", "MISSION_CURRENT"})


def set_current_item(
    transport: Transport,
    seq: int,
    *,
    target: Target,
    clock: Clock = time.monotonic,
    config: TransferConfig | None = None,
    cancel=None,
) -> SetCurrentResult:
    """Make mission item `seq` (vehicle numbering) the current one, confirmed by MISSION_CURRENT.

    Sends ``COMMAND_LONG MAV_CMD_DO_SET_MISSION_CURRENT`` (224); if the vehicle answers
    UNSUPPORTED, or never acknowledges it, falls back to the older ``MISSION_SET_CURRENT``.
    Success is the vehicle's ``MISSION_CURRENT`` showing `seq` (spec: the confirmation of a
    current-item change is the broadcast MISSION_CURRENT, not the ack).

    Raises
    ------
    CommandRejected
        COMMAND_ACK DENIED / FAILED / TEMPORARILY_REJECTED (e.g. seq beyond the mission).
    TransferTimeout
    """
    if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq <= 65535:
        raise BridgeValueError(f"seq must be an int in 0..65535, got {seq!r}")
    config = config or TransferConfig()
    s = _Session(transport, target, clock, config, cancel, "set_current", MissionType.MISSION)
    confirmation = 0

    def command():
        return mavlink.MAVLink_command_long_message(
            target.system,
            target.component,
            _CMD_SET_MISSION_CURRENT,
            confirmation,
            float(seq),
            0.0,  # param2: do not reset the mission (jump counters, etc.)
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        )

    legacy = mavlink.MAVLink_mission_set_current_message(target.system, target.component, seq)
    method = "command"
    accepted = False
    last_sent = command()
    s.send(last_sent)
    retries = 0
    total_retries = 0
    deadline = clock() + config.timeout_s

    def fall_back() -> None:
        nonlocal method, last_sent, retries, deadline, accepted
        method = "MISSION_SET_CURRENT"
        accepted = True  # no ack exists for this message: MISSION_CURRENT is the answer
        last_sent = legacy
        s.send(legacy)
        retries = 0
        deadline = clock() + config.timeout_s

    while True:
        message = s.next(deadline, _SET_CURRENT_TYPES)
        now = clock()
        if message is None:
            if retries >= config.max_retries:
                if method == "command" and not accepted:
                    fall_back()  # a vehicle that predates the command may ignore it silently
                    continue
                raise s.timeout(f"MISSION_CURRENT showing seq {seq}", seq, retries)
            retries += 1
            total_retries += 1
            if method == "command" and not accepted:
                confirmation = min(confirmation + 1, 255)
                last_sent = command()
            s.send(last_sent)
            deadline = now + config.timeout_s
            continue
        kind = message.get_type()
        if kind == "COMMAND_ACK":
            if int(message.command) != _CMD_SET_MISSION_CURRENT or method != "command":
                continue
            result = int(message.result)
            if result == mavlink.MAV_RESULT_ACCEPTED:
                accepted = True
                deadline = now + config.confirm_timeout_s
            elif result == mavlink.MAV_RESULT_IN_PROGRESS:
                deadline = now + config.timeout_s
            elif result == mavlink.MAV_RESULT_UNSUPPORTED:
                fall_back()
            else:
                raise CommandRejected(command=_CMD_SET_MISSION_CURRENT, result=result)
            continue
        # MISSION_CURRENT: only a confirmation once the vehicle has taken the request.
        if accepted and int(message.seq) == seq:
            return SetCurrentResult(
                seq=seq, method=method, retries=total_retries, seconds=clock() - s.started
            )
