"""Mission download (vehicle -> GCS) and waiting for a vehicle to go quiet: `download_items`,
`wait_until_quiet`. The rules are in `mavlink_bridge.transfer`; the download itself is the
sans-I/O `mavlink_bridge.transfers.DownloadTransfer`, driven over the transport."""

from __future__ import annotations

import time

from mavlink_bridge._transfer_session import (
    Clock,
    ProgressCallback,
    Session,
    Target,
    TransferConfig,
    TransferResult,
    Transport,
    checked_mission_type,
)
from mavlink_bridge.transfers import DownloadTransfer, run_on_link
from missions.items import MissionType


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
    VehicleDataError
        An item with a value no item can hold (an infinite param, a NaN altitude).
    TransferTimeout, TransferCancelled
    """
    # The sans-I/O DownloadTransfer, driven over the transport (mavlink_bridge.transfers).
    transfer = DownloadTransfer(target=target, mission_type=mission_type, config=config,
                                progress=progress)
    result = run_on_link(transfer, transport, clock=clock, cancel=cancel)
    assert isinstance(result, TransferResult)
    return result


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
    kind = checked_mission_type(mission_type)
    s = Session(transport, target, clock, config, cancel, "wait", kind)
    start = clock()
    limit = start + limit_s
    quiet_until = start + quiet_s
    while s.next(min(quiet_until, limit), _QUIET_TYPES) is not None:
        quiet_until = clock() + quiet_s
    return clock() - start
