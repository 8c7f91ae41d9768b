"""The one-message operations: `clear_items` (MISSION_CLEAR_ALL) and `set_current_item`
(MAV_CMD_DO_SET_MISSION_CURRENT, falling back to MISSION_SET_CURRENT)."""

from __future__ import annotations

import time

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge._transfer_session import (
    Clock,
    Session,
    SetCurrentResult,
    Target,
    TransferConfig,
    TransferResult,
    Transport,
)
from mavlink_bridge.transfers import ClearTransfer, SetCurrentTransfer, run_on_link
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
    result = run_on_link(transfer, transport, clock=clock, cancel=cancel)
    assert isinstance(result, TransferResult)
    return result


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
    # The sans-I/O SetCurrentTransfer, driven over the transport (mavlink_bridge.transfers).
    transfer = SetCurrentTransfer(target=target, seq=seq, config=config)
    result = run_on_link(transfer, transport, clock=clock, cancel=cancel)
    assert isinstance(result, SetCurrentResult)
    return result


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
