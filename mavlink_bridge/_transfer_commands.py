"""The one-message operations: `clear_items` (MISSION_CLEAR_ALL) and `set_current_item`
(MAV_CMD_DO_SET_MISSION_CURRENT, falling back to MISSION_SET_CURRENT)."""

from __future__ import annotations

import time

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge._transfer_session import (
    CMD_SET_MISSION_CURRENT,
    Clock,
    Session,
    SetCurrentResult,
    Target,
    TransferConfig,
    TransferResult,
    Transport,
)
from mavlink_bridge.errors import (
    BridgeValueError,
    CommandRejected,
)
from mavlink_bridge.transfers import ClearTransfer, run_on_link
from missions.items import MissionType
from missions.mission import HomePosition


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
    # The sans-I/O ClearTransfer, driven over the transport (mavlink_bridge.transfers).
    transfer = ClearTransfer(target=target, mission_type=mission_type, config=config)
    return run_on_link(transfer, transport, clock=clock, cancel=cancel)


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
    s = Session(transport, target, clock, config, cancel, "set_current", MissionType.MISSION)
    confirmation = 0

    def command():
        return mavlink.MAVLink_command_long_message(
            target.system,
            target.component,
            CMD_SET_MISSION_CURRENT,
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
            if int(message.command) != CMD_SET_MISSION_CURRENT or method != "command":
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
                raise CommandRejected(command=CMD_SET_MISSION_CURRENT, result=result)
            continue
        # MISSION_CURRENT: only a confirmation once the vehicle has taken the request.
        if accepted and int(message.seq) == seq:
            return SetCurrentResult(
                seq=seq, method=method, retries=total_retries, seconds=clock() - s.started
            )


_HOME_TYPES = frozenset({"HOME_POSITION", "COMMAND_ACK"})
CMD_REQUEST_MESSAGE = 512  # MAV_CMD_REQUEST_MESSAGE
MSG_HOME_POSITION = 242


def request_home_position(
    transport: Transport,
    *,
    target: Target,
    clock: Clock = time.monotonic,
    config: TransferConfig | None = None,
    cancel=None,
) -> HomePosition | None:
    """The vehicle's home from HOME_POSITION (asked for with MAV_CMD_REQUEST_MESSAGE), or None.

    A PX4 mission download carries no home (PX4 keeps it outside the mission, unlike
    ArduPilot's seq 0), so a downloaded ``.plan`` would say ``plannedHomePosition`` [0, 0, 0]
    without this. None when the vehicle refuses (no home yet) or does not answer within the
    step timeout and its retries.
    """
    config = config or TransferConfig()
    s = Session(transport, target, clock, config, cancel, "home", MissionType.MISSION)
    for confirmation in range(config.max_retries + 1):
        s.send(
            mavlink.MAVLink_command_long_message(
                target.system, target.component, CMD_REQUEST_MESSAGE, confirmation,
                float(MSG_HOME_POSITION), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            )
        )  # fmt: skip
        deadline = clock() + config.timeout_s
        while (message := s.next(deadline, _HOME_TYPES)) is not None:
            if message.get_type() == "HOME_POSITION":
                return HomePosition(
                    lat_deg=message.latitude / 1e7,
                    lon_deg=message.longitude / 1e7,
                    alt_amsl_m=message.altitude / 1000.0,
                )
            if int(message.command) == CMD_REQUEST_MESSAGE and int(message.result) not in (
                mavlink.MAV_RESULT_ACCEPTED,
                mavlink.MAV_RESULT_IN_PROGRESS,
            ):
                return None
    return None
