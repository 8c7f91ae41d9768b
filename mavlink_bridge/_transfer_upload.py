"""Mission upload (GCS -> vehicle): `upload_items`. The rules are in `mavlink_bridge.transfer`."""

from __future__ import annotations

import contextlib
import re
import time
from collections.abc import Sequence

from mavlink_bridge._mavlink import item_to_message, mavlink
from mavlink_bridge._transfer_session import (
    ACCEPTED,
    CANCELLED,
    CAPACITY_TEXT,
    ERROR,
    INVALID_SEQUENCE,
    MAYBE_NOT_OURS,
    NO_SPACE,
    Clock,
    ProgressCallback,
    Session,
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
    TransferCancelled,
    VehicleNotReady,
    mission_result_name,
    mission_type_name,
)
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
    config = config or TransferConfig()
    mission_type = checked_mission_type(mission_type)
    if mission_type == MissionType.ALL:
        raise BridgeValueError("upload needs mission_type 0, 1 or 2 (255 is for clear only)")
    items = checked_items(items, mission_type)
    count = len(items)
    s = Session(transport, target, clock, config, cancel, "upload", mission_type)
    s.total = count

    def report(done: int) -> None:
        if done > s.done:
            s.done = done
            if progress is not None:
                progress(done, count)

    if progress is not None:
        progress(0, count)

    try:
        return _upload(s, items, count, mission_type, config, report, firmware)
    except TransferCancelled:
        raise  # Session.check_cancel already told the vehicle
    except BaseException:
        # Spec "Canceling Operations": whatever ended our side (an error, Ctrl-C, SIGTERM),
        # tell the vehicle so it leaves the transfer now instead of at its own timeout. PX4
        # then drops the part (it commits only a complete upload); ArduPilot ignores a GCS's
        # MISSION_ACK and has stored what arrived, which `MissionClient.upload` repairs.
        with contextlib.suppress(Exception):
            s.ack(CANCELLED)
        raise


def _upload(s: Session, items, count: int, mission_type: int, config: TransferConfig, report,
            firmware: str | None) -> TransferResult:
    target, clock = s.target, s.clock
    fw = PROFILES.get(firmware) if firmware is not None else None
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
        if result == ACCEPTED:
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
        if result == INVALID_SEQUENCE and in_items:
            # ArduPilot's answer to a duplicated item; the transfer goes on (see module doc).
            continue
        if result == ERROR and sends_after_last >= 1 and fw is not None \
                and fw.stray_item_answered_error:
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
        if result == NO_SPACE and not in_items and count > 0:
            match = s.wait_text(CAPACITY_TEXT, since=count_sent_at)
            capacity = int(match.group(1)) if match else None
            if capacity or (capacity is None and (fw is None or fw.no_space_means_full)):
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
        if result in MAYBE_NOT_OURS and highest < count - 1:
            # Maybe PX4's "busy" answer to a duplicate of our MISSION_COUNT while it goes on
            # with our transfer, or ArduPilot's DENIED to a late duplicate of an earlier
            # download's request (see module doc): decided by what the vehicle does next.
            if held_error is None:
                held_error = (result, highest, now + config.timeout_s, s.recent_text())
            continue
        if not in_items:
            s.wait_text(re.compile("."), since=count_sent_at)  # let an explanation arrive
        raise s.rejected(result, highest if in_items else None)
