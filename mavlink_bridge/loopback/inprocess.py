"""Ground-station transfers (`mavlink_bridge.transfers`) run in-process against the loopback
vehicle's mission servers, on a fake clock, with seeded loss.

The same state objects `run_on_link` drives over UDP talk here to a `Px4MissionServer` /
`ArduPilotMissionServer` directly: every message is packed to bytes by its sender's MAVLink
instance and parsed by the receiver's, each direction drops a datagram with probability `loss`
(seeded) and delivers the rest `latency_s` later. Nothing sleeps: simulated time jumps to the
next event (a delivery, the transfer's deadline, the server's update tick), so a lossy-link
sweep costs CPU seconds instead of wall-clock minutes.
"""

from __future__ import annotations

import random

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.errors import BridgeValueError
from mavlink_bridge.loopback.transfer import (
    ArduPilotMissionServer,
    Px4MissionServer,
    WritableMissionStore,
)
from mavlink_bridge.transfer import TransferResult
from mavlink_bridge.transfers import MessageRouter
from missions.firmware import PX4, profile_of
from missions.mission import HomePosition

__all__ = ["FakeClock", "in_process_server", "run_in_process"]


class FakeClock:
    """Simulated seconds, advanced by `run_in_process` only."""

    def __init__(self, start: float = 0.0) -> None:
        self.now = float(start)

    def __call__(self) -> float:
        return self.now


def run_in_process(transfer, server, outbox: list, *, clock: FakeClock | None = None,
                   loss: float = 0.0, seed: int = 0, latency_s: float = 0.01,
                   gcs_ids: tuple[int, int] = (255, 190), vehicle_ids: tuple[int, int] = (1, 1),
                   update_period_s: float = 0.05, limit_s: float = 600.0) -> TransferResult:
    """Run `transfer` against a loopback mission server in this process, on a fake clock.

    `server` is a `Px4MissionServer` / `ArduPilotMissionServer` whose ``send`` appends to
    `outbox` (see `in_process_server`). Every message is packed to bytes by
    its sender's MAVLink instance and parsed by the receiver's, each direction dropping a
    datagram with probability `loss` (seeded), delivered `latency_s` later.
    """
    clock = clock or FakeClock()
    rng = random.Random(seed)
    gcs = mavlink.MAVLink(None, srcSystem=gcs_ids[0], srcComponent=gcs_ids[1])
    veh = mavlink.MAVLink(None, srcSystem=vehicle_ids[0], srcComponent=vehicle_ids[1])
    gcs_parser = mavlink.MAVLink(None)
    veh_parser = mavlink.MAVLink(None)
    gcs_parser.robust_parsing = veh_parser.robust_parsing = True
    in_flight: list[tuple[float, int, str, bytes]] = []  # (arrival, order, "gcs"/"veh", bytes)
    order = 0

    def post(messages, sender, to: str) -> None:
        nonlocal order
        for message in messages:
            data = message.pack(sender)
            if rng.random() >= loss:
                order += 1
                in_flight.append((clock.now + latency_s, order, to, data))

    router = MessageRouter(target=transfer.target)
    router.transfer = transfer
    post(transfer.start(clock.now), gcs, "veh")
    next_update = clock.now
    end = clock.now + limit_s
    while not transfer.finished:
        if clock.now > end:
            raise BridgeValueError(f"in-process transfer still running after {limit_s} s")
        # The next event: a delivery, the transfer's deadline or the server's update tick.
        times = [next_update]
        if in_flight:
            times.append(min(t for t, *_ in in_flight))
        if transfer.deadline is not None:
            times.append(transfer.deadline)
        clock.now = max(clock.now, min(times))
        if clock.now >= next_update:
            server.update(clock.now)
            next_update = clock.now + update_period_s
        due = sorted(e for e in in_flight if e[0] <= clock.now)
        in_flight[:] = [e for e in in_flight if e[0] > clock.now]
        for _, _, to, data in due:
            parser = veh_parser if to == "veh" else gcs_parser
            for message in parser.parse_buffer(data) or []:
                if to == "veh":
                    server.handle(message, clock.now)
                else:
                    post(router.route(message, clock.now), gcs, "veh")
                    if transfer.finished:
                        break
        if outbox:
            post(list(outbox), veh, "gcs")
            outbox.clear()
        if (not transfer.finished and transfer.deadline is not None
                and clock.now >= transfer.deadline):
            post(transfer.on_timeout(clock.now), gcs, "veh")
    assert transfer.result is not None
    return transfer.result


def in_process_server(profile: str, items_by_type=None, *, vehicle_ids=(1, 1)):
    """A loopback mission server (PX4 or ArduPilot) holding `items_by_type`, for
    `run_in_process`: ``(server, store, outbox)``."""
    fw = profile_of(profile)
    store = WritableMissionStore(marks_current=fw.marks_current)
    for kind, items in (items_by_type or {}).items():
        store.replace_items(int(kind), tuple(items), current=0)
    outbox: list = []
    common = dict(store=store, send=outbox.append, statustext=lambda severity, text: None,
                  system_id=vehicle_ids[0], component_id=vehicle_ids[1],
                  capacity={0: 2000, 1: 100, 2: 20})
    if fw is PX4:
        return Px4MissionServer(**common), store, outbox
    home = HomePosition(lat_deg=47.397742, lon_deg=8.545594, alt_amsl_m=488.0)
    return ArduPilotMissionServer(**common, home=lambda: home, ready_at_s=0.0), store, outbox
