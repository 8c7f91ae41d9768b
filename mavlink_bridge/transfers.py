"""Sans-I/O mission transfers: state objects, a message router and two drivers.

A transfer is a state object that never touches a socket or a clock (as h11 / wsproto, and as
the loopback vehicle's mission servers do it):

- ``start(now)`` returns the first messages to send;
- ``on_message(message, now)`` takes one message from the vehicle and returns what to send;
- ``on_timeout(now)`` is called once ``now >= deadline`` and returns what to send (a retry);
- ``deadline`` says when to call ``on_timeout`` next; ``finished`` / ``result`` when it is
  over. A failure is raised from ``on_message`` / ``on_timeout`` as the same typed error the
  blocking functions raise (`TransferTimeout`, `MissionRejected`, `VehicleDataError`).

`DownloadTransfer`, `ClearTransfer` and `SetCurrentTransfer` follow the rules of
`mavlink_bridge.transfer` (download: MISSION_REQUEST_LIST, then MISSION_REQUEST_INT per item
with retries, duplicates dropped, an out-of-sequence item re-requested, the final ACK; clear:
MISSION_CLEAR_ALL until its ACK; set-current: DO_SET_MISSION_CURRENT, falling back to
MISSION_SET_CURRENT, until MISSION_CURRENT shows the item). `CommandTransfer` is one
COMMAND_LONG / COMMAND_ACK transaction (arm, mode, mission start), ACK source and command
checked.

`MessageRouter` hands each message from the target to the running transfer and every message
(heartbeats, telemetry, STATUSTEXT) to its listeners, so those coexist with a transfer.
`run_on_link` drives a transfer over a `Transport` (a `MavlinkLink`) with the real clock;
`mavlink_bridge.loopback.inprocess.run_in_process` drives the same object against a loopback
vehicle's mission server on a fake clock with seeded loss (the vehicle side imports the ground
station, never the other way round).

`upload_items`, `download_items` (and so every upload, download and readback of the client),
`clear_items` and `set_current_item` run `UploadTransfer` (in `mavlink_bridge._transfer_upload`)
/ `DownloadTransfer` / `ClearTransfer` / `SetCurrentTransfer` through `run_on_link`; no
transfer has a blocking loop of its own any more.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from mavlink_bridge._mavlink import item_from_message, mavlink
from mavlink_bridge._transfer_session import (
    ACCEPTED,
    CANCELLED,
    CMD_SET_MISSION_CURRENT,
    POLL_S,
    TEXT_MEMORY_S,
    SetCurrentResult,
    Target,
    TransferConfig,
    TransferResult,
    Transport,
    cancel_check_for,
    checked_mission_type,
    statustext_of,
)
from mavlink_bridge.errors import (
    BridgeValueError,
    CommandRejected,
    TransferCancelled,
    TransferTimeout,
    VehicleDataError,
    mission_error_for,
    mission_type_name,
)
from missions.items import MissionItem, MissionType

__all__ = [
    "ClearTransfer",
    "CommandTransfer",
    "DownloadTransfer",
    "MessageRouter",
    "SetCurrentTransfer",
    "run_on_link",
]


class _Transfer:
    """What every transfer shares: target, config, STATUSTEXT memory, result, timeouts."""

    def start(self, now: float) -> list:
        raise NotImplementedError

    def on_message(self, message, now: float) -> list:
        raise NotImplementedError

    def on_timeout(self, now: float) -> list:
        raise NotImplementedError

    operation = ""
    # Message types this transfer wants (the router filters the rest out).
    wants: frozenset[str] = frozenset()

    def __init__(self, target: Target, mission_type: int, config: TransferConfig | None):
        self.target = target
        self.mission_type = int(mission_type)
        self.config = config or TransferConfig()
        self.deadline: float | None = None
        self.finished = False
        self.result: TransferResult | SetCurrentResult | None = None
        self.retries = 0
        self.total_retries = 0
        self.started = 0.0
        self.texts: list[tuple[float, str]] = []
        self.last_heard: float | None = None
        self.done = 0  # items transferred, for progress and cancel reports
        self.total = 0
        self.on_failure: list = []  # what the driver sends when the transfer raises

    def cancel(self) -> list:
        """Give up at the caller's request: what to send (the spec's OPERATION_CANCELLED ACK
        for an upload or download) before `TransferCancelled` is raised."""
        self.finished = True
        if self.operation in ("upload", "download"):
            return [self._ack(CANCELLED)]
        return []

    def cancelled(self) -> TransferCancelled:
        return TransferCancelled(
            f"{mission_type_name(self.mission_type)} {self.operation} cancelled after "
            f"{self.done} of {self.total} items",
            operation=self.operation, done=self.done, total=self.total,
            mission_type=self.mission_type)

    def accepts(self, message) -> bool:
        """Whether `message` (already from the target) is for this transfer."""
        kind = message.get_type()
        if kind not in self.wants:
            return False
        # A mission message of another mission type: a late duplicate of another transfer.
        return not (kind.startswith("MISSION_") and kind != "MISSION_CURRENT"
                    and self.mission_type != MissionType.ALL
                    and int(getattr(message, "mission_type", 0)) != self.mission_type)

    def heard(self, message, now: float) -> None:
        """Every message from the target passes here (liveness, STATUSTEXT)."""
        self.last_heard = now
        if message.get_type() == "STATUSTEXT":
            self.texts.append((now, statustext_of(message)))

    def _ack(self, result: int):
        return mavlink.MAVLink_mission_ack_message(
            self.target.system, self.target.component, result, self.mission_type)

    def _finish(self, now: float, items=(), float_items=frozenset()) -> None:
        self.finished = True
        self.deadline = None
        self.result = TransferResult(
            operation=self.operation, mission_type=self.mission_type, items=tuple(items),
            retries=self.total_retries, seconds=now - self.started,
            float_items=frozenset(float_items))

    def _rejected(self, result: int, seq: int | None, now: float):
        error = mission_error_for(result, operation=self.operation, seq=seq,
                                  mission_type=self.mission_type)
        text = next((t for stamp, t in reversed(self.texts) if now - stamp <= TEXT_MEMORY_S),
                    None)
        if text:
            error.args = (f"{error.args[0]}; vehicle said: {text!r}",)
            error.vehicle_text = text
        return error

    def _timeout(self, step: str, seq: int | None, now: float) -> TransferTimeout:
        heard = None if self.last_heard is None else now - self.last_heard
        return TransferTimeout(
            f"{mission_type_name(self.mission_type)} {self.operation}: no answer from system "
            f"{self.target.system} while waiting for {step} after {self.retries} retries "
            f"({now - self.started:.1f} s"
            + ("" if heard is None else f"; last heard from {heard:.1f} s ago") + ")",
            operation=self.operation, step=step, seq=seq, retries=self.retries,
            mission_type=self.mission_type, heard_s_ago=heard)


class DownloadTransfer(_Transfer):
    """Download every item of one mission type (the rules of `download_items`)."""

    operation = "download"
    wants = frozenset({"MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK",
                       "STATUSTEXT"})

    def __init__(self, *, target: Target, mission_type: int = MissionType.MISSION,
                 config: TransferConfig | None = None, progress=None) -> None:
        kind = checked_mission_type(mission_type)
        if kind == MissionType.ALL:
            raise BridgeValueError("download needs mission_type 0, 1 or 2")
        super().__init__(target, kind, config)
        self.count: int | None = None
        self.items: list[MissionItem] = []
        self.float_items: set[int] = set()
        self._last_sent = None
        self._progress_deadline = 0.0
        self._rejection: tuple[int, int | None] | None = None  # error ACK awaiting its text
        self.progress = progress

    def _request(self, seq: int):
        return mavlink.MAVLink_mission_request_int_message(
            self.target.system, self.target.component, seq, self.mission_type)

    def _send(self, message, now: float, timeout_s: float) -> list:
        self._last_sent = message
        self.deadline = min(now + timeout_s, self._progress_deadline)
        return [message]

    def start(self, now: float) -> list:
        self.started = now
        self._progress_deadline = now + self.config.stall_s
        return self._send(mavlink.MAVLink_mission_request_list_message(
            self.target.system, self.target.component, self.mission_type),
            now, self.config.timeout_s)

    def on_timeout(self, now: float) -> list:
        if self._rejection is not None:  # the explanation never came
            raise self._rejected(self._rejection[0], self._rejection[1], now)
        counted = self.count is not None
        step = f"MISSION_ITEM seq {len(self.items)}" if counted else "MISSION_COUNT"
        budget = self.config.item_retries if counted else self.config.max_retries
        if now >= self._progress_deadline or self.retries >= budget:
            raise self._timeout(step, len(self.items) if counted else None, now)
        self.retries += 1
        self.total_retries += 1
        timeout = self.config.item_timeout_s if counted else self.config.timeout_s
        return self._send(self._last_sent, now, timeout)

    def on_message(self, message, now: float) -> list:
        kind = message.get_type()
        if self._rejection is not None:
            if kind == "STATUSTEXT":  # PX4 sends the ACK first, then why
                raise self._rejected(self._rejection[0], self._rejection[1], now)
            return []
        if kind == "STATUSTEXT":
            return []
        if kind == "MISSION_COUNT":
            if self.count is not None:
                return []  # a duplicate of the answer we already have
            self.count = int(message.count)
            self.total = self.count
            if self.progress is not None:
                self.progress(0, self.count)
            if self.count == 0:
                self._finish(now)
                return [self._ack(ACCEPTED)]
            self.retries = 0
            self._progress_deadline = now + self.config.stall_s
            return self._send(self._request(0), now, self.config.item_timeout_s)
        if kind == "MISSION_ACK":
            result = int(message.type)
            if result == ACCEPTED:
                return []  # nothing in a download is acknowledged by the vehicle: stale
            seq = len(self.items) if self.count is not None else None
            self._rejection = (result, seq)
            self.deadline = now + self.config.statustext_grace_s
            return []
        if self.count is None:
            return []  # unsolicited (ArduPilot pushes home as item 0 at times)
        seq, expected = int(message.seq), len(self.items)
        if seq < expected:
            return []  # a duplicate of an item we have
        if seq > expected:  # out of sequence: ask again for the one we need (spec)
            self.total_retries += 1
            return self._send(self._request(expected), now, self.config.item_timeout_s)
        try:
            item = item_from_message(message)
        except VehicleDataError:
            # End the vehicle's side of the transfer too (it would wait for our next request
            # until its own timeout), then report the value it sent.
            self.finished = True
            self.on_failure = [self._ack(mavlink.MAV_MISSION_INVALID)]
            raise
        if kind == "MISSION_ITEM":
            self.float_items.add(seq)
        self.items.append(item)
        self.done = len(self.items)
        self.retries = 0
        self._progress_deadline = now + self.config.stall_s
        if self.progress is not None:
            self.progress(len(self.items), self.count)
        if len(self.items) == self.count:
            self._finish(now, self.items, self.float_items)
            return [self._ack(ACCEPTED)]
        return self._send(self._request(len(self.items)), now, self.config.item_timeout_s)


class ClearTransfer(_Transfer):
    """MISSION_CLEAR_ALL for one mission type (or 255) until the vehicle ACKs it."""

    operation = "clear"
    wants = frozenset({"MISSION_ACK", "STATUSTEXT"})

    def __init__(self, *, target: Target, mission_type: int = MissionType.ALL,
                 config: TransferConfig | None = None) -> None:
        super().__init__(target, checked_mission_type(mission_type), config)

    def _message(self):
        return mavlink.MAVLink_mission_clear_all_message(
            self.target.system, self.target.component, self.mission_type)

    def start(self, now: float) -> list:
        self.started = now
        self.deadline = now + self.config.timeout_s
        return [self._message()]

    def on_timeout(self, now: float) -> list:
        if self.retries >= self.config.max_retries:
            raise self._timeout("MISSION_ACK", None, now)
        self.retries += 1
        self.total_retries += 1
        self.deadline = now + self.config.timeout_s
        return [self._message()]

    def on_message(self, message, now: float) -> list:
        if message.get_type() != "MISSION_ACK":
            return []
        result = int(message.type)
        if result != ACCEPTED:
            raise self._rejected(result, None, now)
        self._finish(now)
        return []


class SetCurrentTransfer(_Transfer):
    """Make item `seq` current, confirmed by MISSION_CURRENT (the rules of `set_current_item`).

    Sends ``MAV_CMD_DO_SET_MISSION_CURRENT`` (224, ``confirmation`` counting up); if the
    vehicle answers UNSUPPORTED (PX4 1.15.2), or never acknowledges it, falls back to the older
    ``MISSION_SET_CURRENT``. Success is the vehicle's ``MISSION_CURRENT`` showing `seq` once
    the request was taken (spec: the broadcast is the confirmation, not the ACK).
    """

    operation = "set_current"
    wants = frozenset({"COMMAND_ACK", "MISSION_CURRENT", "STATUSTEXT"})

    def __init__(self, *, target: Target, seq: int,
                 config: TransferConfig | None = None) -> None:
        if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq <= 65535:
            raise BridgeValueError(f"seq must be an int in 0..65535, got {seq!r}")
        super().__init__(target, MissionType.MISSION, config)
        self.seq = seq
        self.method = "command"
        self.accepted = False
        self.confirmation = 0
        self._last_sent = None

    def _command(self):
        return mavlink.MAVLink_command_long_message(
            self.target.system, self.target.component, CMD_SET_MISSION_CURRENT,
            self.confirmation, float(self.seq),
            0.0,  # param2: do not reset the mission (jump counters, etc.)
            0.0, 0.0, 0.0, 0.0, 0.0)

    def _send(self, message, now: float, timeout_s: float) -> list:
        self._last_sent = message
        self.deadline = now + timeout_s
        return [message]

    def _fall_back(self, now: float) -> list:
        self.method = "MISSION_SET_CURRENT"
        self.accepted = True  # no ack exists for this message: MISSION_CURRENT is the answer
        self.retries = 0
        return self._send(mavlink.MAVLink_mission_set_current_message(
            self.target.system, self.target.component, self.seq), now, self.config.timeout_s)

    def start(self, now: float) -> list:
        self.started = now
        return self._send(self._command(), now, self.config.timeout_s)

    def on_timeout(self, now: float) -> list:
        if self.retries >= self.config.max_retries:
            if self.method == "command" and not self.accepted:
                return self._fall_back(now)  # a vehicle predating the command may ignore it
            raise self._timeout(f"MISSION_CURRENT showing seq {self.seq}", self.seq, now)
        self.retries += 1
        self.total_retries += 1
        if self.method == "command" and not self.accepted:
            self.confirmation = min(self.confirmation + 1, 255)
            return self._send(self._command(), now, self.config.timeout_s)
        return self._send(self._last_sent, now, self.config.timeout_s)

    def on_message(self, message, now: float) -> list:
        kind = message.get_type()
        if kind == "COMMAND_ACK":
            if int(message.command) != CMD_SET_MISSION_CURRENT or self.method != "command":
                return []
            result = int(message.result)
            if result == mavlink.MAV_RESULT_ACCEPTED:
                self.accepted = True
                self.deadline = now + self.config.confirm_timeout_s
            elif result == mavlink.MAV_RESULT_IN_PROGRESS:
                self.deadline = now + self.config.timeout_s
            elif result == mavlink.MAV_RESULT_UNSUPPORTED:
                return self._fall_back(now)
            else:
                self.finished = True
                raise CommandRejected(command=CMD_SET_MISSION_CURRENT, result=result)
            return []
        # MISSION_CURRENT: only a confirmation once the vehicle has taken the request.
        if kind == "MISSION_CURRENT" and self.accepted and int(message.seq) == self.seq:
            self.finished = True
            self.deadline = None
            self.result = SetCurrentResult(seq=self.seq, method=self.method,
                                           retries=self.total_retries,
                                           seconds=now - self.started)
        return []


class CommandTransfer(_Transfer):
    """One COMMAND_LONG until its COMMAND_ACK (the same command, from the target)."""

    operation = "command"
    wants = frozenset({"COMMAND_ACK", "STATUSTEXT"})

    def __init__(self, *, target: Target, command: int, params=(),
                 config: TransferConfig | None = None,
                 in_progress_is_done: bool = False) -> None:
        super().__init__(target, MissionType.MISSION, config)
        self.command = int(command)
        # MAV_RESULT_IN_PROGRESS: keep waiting for the final ACK, or take it as the answer
        # (arming and MISSION_START report progress, the outcome shows in the telemetry).
        self.in_progress_is_done = in_progress_is_done
        self.params = [float(p) for p in params] + [0.0] * (7 - len(params))
        self.ack_result: int | None = None

    def _message(self):
        return mavlink.MAVLink_command_long_message(
            self.target.system, self.target.component, self.command, self.retries,
            *self.params)

    def start(self, now: float) -> list:
        self.started = now
        self.deadline = now + self.config.timeout_s
        return [self._message()]

    def on_timeout(self, now: float) -> list:
        if self.retries >= self.config.max_retries:
            raise self._timeout(f"COMMAND_ACK of command {self.command}", None, now)
        self.retries += 1
        self.total_retries += 1
        self.deadline = now + self.config.timeout_s
        return [self._message()]

    def on_message(self, message, now: float) -> list:
        if message.get_type() != "COMMAND_ACK" or int(message.command) != self.command:
            return []  # another command's answer
        result = int(message.result)
        if result == mavlink.MAV_RESULT_IN_PROGRESS and not self.in_progress_is_done:
            self.deadline = now + self.config.timeout_s
            return []
        self.ack_result = result
        if result not in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_IN_PROGRESS):
            self.finished = True
            raise CommandRejected(command=self.command, result=result)
        self._finish(now)
        return []


@dataclass
class MessageRouter:
    """Routes each received message: every one to the listeners, the target's to `transfer`.

    `listeners` see everything (HEARTBEAT, telemetry, STATUSTEXT, other systems); the running
    transfer sees only messages from its target (source system and component, addressed to
    us or broadcast) of the types it wants, so heartbeats and telemetry coexist with it.
    """

    target: Target
    listeners: list[Callable[[object, float], None]] = field(default_factory=list)
    transfer: _Transfer | None = None

    def _from_target(self, message) -> bool:
        if message.get_srcSystem() != self.target.system:
            return False
        if self.target.component and message.get_srcComponent() != self.target.component:
            return False
        if getattr(message, "target_system", 0) not in (0, self.target.own_system):
            return False
        return getattr(message, "target_component", 0) in (0, self.target.own_component)

    def route(self, message, now: float) -> list:
        """Deliver `message`; return what the transfer wants sent in answer."""
        if message.get_type() == "BAD_DATA":
            return []
        for listener in self.listeners:
            listener(message, now)
        transfer = self.transfer
        if transfer is None or transfer.finished or not self._from_target(message):
            return []
        transfer.heard(message, now)
        if not transfer.accepts(message):
            return []
        return transfer.on_message(message, now)


def run_on_link(transfer: _Transfer, transport: Transport, *,
                router: MessageRouter | None = None,
                clock: Callable[[], float] = time.monotonic,
                cancel=None, poll_s: float = POLL_S) -> TransferResult | SetCurrentResult:
    """Run `transfer` over `transport` (a `MavlinkLink`) until it finishes; its result.

    The one loop that owns ``recv``: messages go through `router` (default: one for the
    transfer's target), answers and retries are sent as the transfer returns them. `cancel`
    (a callable or ``threading.Event``) is checked at least every `poll_s` seconds.
    """
    router = router or MessageRouter(target=transfer.target)
    router.transfer = transfer
    cancelled = cancel_check_for(cancel)
    try:
        for message in transfer.start(clock()):
            transport.send(message)
        while not transfer.finished:
            if cancelled is not None and cancelled():
                transfer.on_failure = []  # cancel() says what the vehicle is told
                for message in transfer.cancel():
                    transport.send(message)
                raise transfer.cancelled()
            now = clock()
            if transfer.deadline is not None and now >= transfer.deadline:
                out = transfer.on_timeout(now)
            else:
                left = poll_s if transfer.deadline is None else transfer.deadline - now
                message = transport.recv(max(min(poll_s, left), 0.0))
                out = [] if message is None else router.route(message, clock())
            for message in out:
                transport.send(message)
    except BaseException:
        for message in transfer.on_failure:
            with contextlib.suppress(Exception):  # the link may be what failed
                transport.send(message)
        raise
    finally:
        router.transfer = None
    assert transfer.result is not None
    return transfer.result
