"""Mission upload (GCS -> vehicle): `upload_items`. The rules are in `mavlink_bridge.transfer`."""

from __future__ import annotations

import re
import time
from collections.abc import Sequence
from dataclasses import replace

from mavlink_bridge._mavlink import item_to_message, mavlink
from mavlink_bridge._transfer_session import (
    ACCEPTED,
    CANCELLED,
    CAPACITY_TEXT,
    ERROR,
    INVALID_SEQUENCE,
    MAYBE_NOT_OURS,
    NO_SPACE,
    TEXT_MEMORY_S,
    Clock,
    ProgressCallback,
    Target,
    TransferConfig,
    TransferResult,
    Transport,
    checked_items,
    checked_mission_type,
)
from mavlink_bridge.errors import (
    BridgeValueError,
    FinalAckLost,
    MissionNoSpace,
    MissionProtocolError,
    VehicleNotReady,
    mission_result_name,
    mission_type_name,
)
from mavlink_bridge.transfers import _Transfer, run_on_link
from missions.firmware import PROFILES
from missions.items import MissionItem, MissionType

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
    transfer = UploadTransfer(target=target, items=items, mission_type=mission_type,
                              config=config, progress=progress, firmware=firmware)
    result = run_on_link(transfer, transport, clock=clock, cancel=cancel)
    assert isinstance(result, TransferResult)
    return result


class UploadTransfer(_Transfer):
    """Upload `items` of one mission type: the sans-I/O state object `upload_items` drives.

    The rules are `mavlink_bridge.transfer`'s: MISSION_COUNT, then the item each request asks
    for (always as MISSION_ITEM_INT), retries per step and a stall limit, an error ACK that
    may answer someone else held until the vehicle shows whether it ended our transfer,
    ArduPilot's boot-time NO_SPACE retried, ERROR after a repeat of the last item read as a
    lost final ACK. Whatever ends the transfer on our side, the vehicle is told with
    MISSION_ACK OPERATION_CANCELLED (`on_failure`).
    """

    operation = "upload"
    wants = frozenset({"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "STATUSTEXT"})

    def __init__(self, *, target: Target, items: Sequence[MissionItem],
                 mission_type: int = MissionType.MISSION, config: TransferConfig | None = None,
                 progress: ProgressCallback | None = None, firmware: str | None = None) -> None:
        kind = checked_mission_type(mission_type)
        if kind == MissionType.ALL:
            raise BridgeValueError("upload needs mission_type 0, 1 or 2 (255 is for clear only)")
        super().__init__(target, kind, config)
        self.items = checked_items(items, kind)
        self.count = self.total = len(self.items)
        self.progress = progress
        self.fw = PROFILES.get(firmware) if firmware is not None else None
        self._count_message = mavlink.MAVLink_mission_count_message(
            target.system, target.component, self.count, kind)
        self._last_sent = self._count_message
        self.in_items = False  # False: waiting for the first request (or the ACK of count 0)
        self.highest = -1  # highest seq the vehicle has requested
        self.not_ready_since: float | None = None
        self.not_ready_attempts = 0
        # Items sent after the first send of items[count - 1] (-1: not sent yet). ArduPilot
        # answers ERROR to an item that arrives after its upload ended, so an ERROR once this
        # is >= 1 may be the answer to a repeat (timeout resend, or a duplicated request).
        self.sends_after_last = -1
        self.last_request = -1  # seq of the latest request (a restarted upload goes back to 0)
        # An error ACK while items remain, held until the vehicle shows whether it ended our
        # transfer: (result, highest seq requested when it came, deadline, what it said).
        self.held_error: tuple[int, int, float, str | None] | None = None
        self.ignored_acks: list[str] = []
        self._count_sent_at = 0.0
        self._step_deadline = 0.0
        self._progress_deadline = 0.0
        # A pause: ("no_space", NO_SPACE ack time) waiting for ArduPilot's capacity text,
        # ("reject", result) waiting for the text that explains an early error ACK,
        # ("not_ready", NO_SPACE ack time) before MISSION_COUNT is sent again.
        self._pause: tuple[str, float] | None = None

    # -- helpers -------------------------------------------------------------------------

    def _report(self, done: int) -> None:
        if done > self.done:
            self.done = done
            if self.progress is not None:
                self.progress(done, self.count)

    def _set_deadline(self) -> None:
        deadline = min(self._step_deadline, self._progress_deadline)
        if self.held_error is not None:
            deadline = min(deadline, self.held_error[2])
        self.deadline = deadline

    def _send(self, message, now: float) -> list:
        self._last_sent = message
        if self.sends_after_last >= 0:
            self.sends_after_last += 1
        self._step_deadline = now + self.config.timeout_s
        self._set_deadline()
        return [message]

    def _send_count(self, now: float) -> list:
        self._count_sent_at = now
        self._last_sent = self._count_message
        self.retries = 0
        self._step_deadline = now + self.config.timeout_s
        self._progress_deadline = now + self.config.stall_s
        self._set_deadline()
        return [self._count_message]

    def _recent_text(self, now: float) -> str | None:
        return next((t for stamp, t in reversed(self.texts) if now - stamp <= TEXT_MEMORY_S),
                    None)

    def _text_since(self, pattern, since: float):
        for stamp, text in reversed(self.texts):
            if stamp >= since and (match := pattern.search(text)):
                return match
        return None

    def _waiting_for(self) -> str:
        if not self.in_items:
            return "the first MISSION_REQUEST" if self.count else "MISSION_ACK"
        if self.highest == self.count - 1:
            return "the final MISSION_ACK"
        return f"MISSION_REQUEST for seq {self.highest + 1}"

    def _fail(self, error: BaseException) -> BaseException:
        self.finished = True
        return error

    # -- protocol ------------------------------------------------------------------------

    def start(self, now: float) -> list:
        self.started = now
        # Spec "Canceling Operations": whatever ends our side (an error, Ctrl-C, SIGTERM),
        # tell the vehicle so it leaves the transfer now instead of at its own timeout. PX4
        # then drops the part (it commits only a complete upload); ArduPilot ignores a GCS's
        # MISSION_ACK and has stored what arrived, which `MissionClient.upload` repairs.
        self.on_failure = [self._ack(CANCELLED)]
        if self.progress is not None:
            self.progress(0, self.count)
        return self._send_count(now)

    def on_timeout(self, now: float) -> list:
        if self._pause is not None:
            return self._end_pause(None, now)
        if self.held_error is not None and now >= self.held_error[2]:
            # No request beyond it followed: the vehicle really ended the transfer there.
            result, at = self.held_error[0], self.held_error[1]
            raise self._fail(self._rejected(result, at if at >= 0 else None, now))
        stalled = now >= self._progress_deadline and self.in_items
        if stalled or self.retries >= self.config.max_retries:
            seq = self.highest if self.in_items else None
            raise self._fail(self._timeout(self._waiting_for(), seq, now))
        self.retries += 1
        self.total_retries += 1
        if not self.in_items:
            self._progress_deadline = now + self.config.stall_s
        return self._send(self._last_sent, now)

    def _end_pause(self, text_match, now: float) -> list:
        assert self._pause is not None
        kind, at = self._pause
        self._pause = None
        if kind == "reject":
            raise self._fail(self._rejected(int(at), None, now))
        if kind == "not_ready":
            return self._send_count(now)
        # "no_space": the explanation came (or the grace ended); `at` is the ACK's time.
        capacity = int(text_match.group(1)) if text_match else None
        fw = self.fw
        if capacity or (capacity is None and (fw is None or fw.no_space_means_full)):
            raise self._fail(MissionNoSpace(mission_type=self.mission_type,
                                            capacity=capacity, count=self.count))
        # Capacity 0 (or ArduPilot without its explanation): storage not initialised yet.
        if self.not_ready_since is None:
            self.not_ready_since = at
        self.not_ready_attempts += 1
        config = self.config
        if at + config.not_ready_retry_s - self.not_ready_since > config.not_ready_timeout_s:
            raise self._fail(VehicleNotReady(
                mission_type=self.mission_type, count=self.count,
                waited_s=at - self.not_ready_since, attempts=self.not_ready_attempts))
        resume = at + config.not_ready_retry_s
        if now >= resume:
            return self._send_count(now)
        self._pause = ("not_ready", at)
        self.deadline = resume
        return []

    def on_message(self, message, now: float) -> list:
        kind = message.get_type()
        if self._pause is not None:
            pause = self._pause[0]
            if kind != "STATUSTEXT" or pause == "not_ready":
                return []  # a pause drops everything but the explanation it waits for
            if pause == "reject":
                return self._end_pause(None, now)
            match = self._text_since(CAPACITY_TEXT, self._count_sent_at)
            return self._end_pause(match, now) if match else []
        if self.held_error is not None and now >= self.held_error[2]:
            return self.on_timeout(now)
        if kind == "STATUSTEXT":
            return []
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            return self._on_request(int(message.seq), now)
        return self._on_ack(int(message.type), now)

    def _on_request(self, seq: int, now: float) -> list:
        count = self.count
        if seq >= count:
            raise self._fail(MissionProtocolError(
                f"vehicle requested {mission_type_name(self.mission_type)} item {seq} of a "
                f"{count}-item upload", operation="upload", seq=seq,
                mission_type=self.mission_type))
        held = self.held_error
        if held is not None and seq > held[1]:
            # Only a vehicle still in our transfer asks for an item it never asked for
            # before: the held error ACK answered someone else (a duplicate of our
            # MISSION_COUNT), not our upload.
            result, at, _, text = held
            self.ignored_acks.append(
                f"MISSION_ACK {mission_result_name(result)} while item {at} was outstanding, "
                f"followed by a request for item {seq}"
                + (f" (vehicle said {text!r})" if text else ""))
            self.held_error = None
        if seq > self.highest:
            self.highest = seq
            self.retries = 0
            self._progress_deadline = now + self.config.stall_s
            self._report(seq)
        else:
            self.total_retries += 1  # a repeat request: its answer was lost, send it again
            if seq == self.last_request + 1:
                # Moving forward again after going back (ArduPilot restarted the upload on a
                # duplicate of our MISSION_COUNT): that is progress too.
                self.retries = 0
                self._progress_deadline = now + self.config.stall_s
        self.last_request = seq
        self.in_items = True
        # Always MISSION_ITEM_INT, also for the deprecated MISSION_REQUEST (spec; ArduPilot
        # requests with MISSION_REQUEST and accepts ITEM_INT replies).
        item = item_to_message(self.items[seq], target_system=self.target.system,
                               target_component=self.target.component)
        out = self._send(item, now)
        if self.sends_after_last < 0 and seq == count - 1:
            self.sends_after_last = 0
        return out

    def _on_ack(self, result: int, now: float) -> list:
        count, highest, mission_type = self.count, self.highest, self.mission_type
        if result == ACCEPTED:
            if count == 0 or (self.in_items and highest == count - 1):
                self._report(count)
                self.on_failure = []
                self._finish(now, self.items)
                assert isinstance(self.result, TransferResult)
                self.result = replace(self.result, not_ready_attempts=self.not_ready_attempts,
                                      ignored_acks=tuple(self.ignored_acks))
                return []
            if not self.in_items:
                # ACCEPTED before any request cannot be for this upload: a late duplicate of
                # an earlier operation's ACK (there are no transaction ids). Keep waiting.
                return []
            raise self._fail(MissionProtocolError(
                f"vehicle sent MISSION_ACK ACCEPTED after requesting only {highest + 1} of "
                f"{count} {mission_type_name(mission_type)} items; the upload is not trusted",
                operation="upload", seq=highest, mission_type=mission_type))
        if result == INVALID_SEQUENCE and self.in_items:
            return []  # ArduPilot's answer to a duplicated item; the transfer goes on
        fw = self.fw
        if (result == ERROR and self.sends_after_last >= 1 and fw is not None
                and fw.stray_item_answered_error):
            # ArduPilot answers an item outside an upload with ERROR: this is the answer to
            # an item we sent after the last one (our timeout resend, or the answer to a
            # duplicated or late request), so its upload has ended and its final ACCEPTED was
            # lost (or it gave up and its CANCELLED was lost). Not a success we may report,
            # and not the vehicle rejecting the plan either; waiting longer cannot help.
            raise self._fail(FinalAckLost(
                f"{mission_type_name(mission_type)} upload: every item was sent but the final "
                "MISSION_ACK was lost (the vehicle answered our repeat of the last item with "
                "MAV_MISSION_ERROR); download the mission to see what it holds",
                operation="upload", step="the final MISSION_ACK", seq=highest,
                retries=self.retries, mission_type=mission_type))
        if result == NO_SPACE and not self.in_items and count > 0:
            match = self._text_since(CAPACITY_TEXT, self._count_sent_at)
            self._pause = ("no_space", now)
            if match:
                return self._end_pause(match, now)
            self.deadline = now + self.config.statustext_grace_s
            return []
        if result in MAYBE_NOT_OURS and highest < count - 1:
            # Maybe PX4's "busy" answer to a duplicate of our MISSION_COUNT while it goes on
            # with our transfer, or ArduPilot's DENIED to a late duplicate of an earlier
            # download's request (see module doc): decided by what the vehicle does next.
            if self.held_error is None:
                self.held_error = (result, highest, now + self.config.timeout_s,
                                   self._recent_text(now))
                self._set_deadline()
            return []
        # Before any request, let an explanation arrive (the ACK comes first, then the text).
        if not self.in_items and self._text_since(_ANY_TEXT, self._count_sent_at) is None:
            self._pause = ("reject", float(result))
            self.deadline = now + self.config.statustext_grace_s
            return []
        raise self._fail(self._rejected(result, highest if self.in_items else None, now))


_ANY_TEXT = re.compile(".")
