"""What every mission operation shares: the transport and target types, the configuration and
result types, and `Session` (one operation's filtered receive, send, timeouts, ACK and
STATUSTEXT handling). See `mavlink_bridge.transfer` for the protocol rules."""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.errors import (
    BridgeValueError,
    TransferCancelled,
    TransferTimeout,
    mission_error_for,
    mission_type_name,
)
from missions.items import MissionItem, MissionType

Clock = Callable[[], float]
ProgressCallback = Callable[[int, int], None]
CancelCheck = Callable[[], bool]

ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
INVALID_SEQUENCE = mavlink.MAV_MISSION_INVALID_SEQUENCE
NO_SPACE = mavlink.MAV_MISSION_NO_SPACE
ERROR = mavlink.MAV_MISSION_ERROR
DENIED = mavlink.MAV_MISSION_DENIED
# Error ACKs that may answer someone else's message rather than end our upload (no opaque_id):
# PX4's "busy" ERROR to a duplicate of our MISSION_COUNT, ArduPilot's DENIED to a late
# duplicate of a request from an earlier download. Held until the vehicle shows which.
MAYBE_NOT_OURS = (ERROR, DENIED)
CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED
CMD_SET_MISSION_CURRENT = mavlink.MAV_CMD_DO_SET_MISSION_CURRENT
# ArduPilot's MissionItemProtocol: GCS_SEND_TEXT(..., "Only %u items are supported", max_items())
CAPACITY_TEXT = re.compile(r"Only (\d+) items are supported")
# A STATUSTEXT older than this is not about the ack we are looking at.
TEXT_MEMORY_S = 2.0
# Longest single wait on the transport, so a cancel request is seen promptly.
POLL_S = 0.1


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
        when its CANCELLED was lost) or a `TransferTimeout` while the vehicle was still heard
        from (anything, its HEARTBEAT say, within the last ``2 * timeout_s``: it left our
        transfer and its CANCELLED was lost) - after waiting for the vehicle to go quiet as
        above (default 2). Not retried: a `TransferTimeout` with the vehicle silent altogether
        (a dead link; the ``stall_s`` bound holds) and item rejections (UNSUPPORTED_FRAME,
        INVALID_PARAMx, NO_SPACE, DENIED, ...).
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


def cancel_check_for(cancel) -> CancelCheck | None:
    if cancel is None:
        return None
    if hasattr(cancel, "is_set"):  # threading.Event
        return cancel.is_set
    if callable(cancel):
        return cancel
    raise BridgeValueError("cancel must be a callable returning bool or a threading.Event")


class Session:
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
        self.cancel = cancel_check_for(cancel)
        self.operation = operation
        self.mission_type = int(mission_type)
        self.started = clock()
        self.texts: list[tuple[float, str]] = []
        # When the target last sent anything at all (HEARTBEAT included): tells a vehicle that
        # is alive but no longer in our transfer from a dead link.
        self.last_heard: float | None = None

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
            message = self.transport.recv(min(remaining, POLL_S))
            if message is None:
                continue
            kind = message.get_type()
            if kind == "BAD_DATA" or not self._from_target(message):
                continue
            self.last_heard = self.clock()
            if kind == "STATUSTEXT":
                self.texts.append((self.clock(), statustext_of(message)))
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
            if now - stamp <= TEXT_MEMORY_S:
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
                self.ack(CANCELLED)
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
        now = self.clock()
        heard = None if self.last_heard is None else now - self.last_heard
        return TransferTimeout(
            f"{mission_type_name(self.mission_type)} {self.operation}: no answer from system "
            f"{self.target.system} while waiting for {step} after {retries} retries "
            f"({now - self.started:.1f} s"
            + ("" if heard is None else f"; last heard from {heard:.1f} s ago")
            + ")",
            operation=self.operation,
            step=step,
            seq=seq,
            retries=retries,
            mission_type=self.mission_type,
            heard_s_ago=heard,
        )


def statustext_of(message) -> str:
    text = message.text
    if isinstance(text, (bytes, bytearray)):
        text = bytes(text).split(b"\0", 1)[0].decode("utf-8", "replace")
    return str(text).rstrip("\0")


def checked_items(items: Sequence[MissionItem], mission_type: int) -> tuple[MissionItem, ...]:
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


def checked_mission_type(value: int) -> int:
    try:
        return int(MissionType(int(value)))
    except ValueError as exc:
        raise BridgeValueError(f"unknown mission_type {value!r} (0, 1, 2 or 255)") from exc
