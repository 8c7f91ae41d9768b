"""The sans-I/O transfers (`mavlink_bridge.transfers`): the same state objects in-process against
the loopback's mission servers on a fake clock with seeded loss, and over a real UDP link."""

from __future__ import annotations

import math

import pytest

from mavlink_bridge import connect
from mavlink_bridge.errors import BridgeError, CommandRejected, TransferTimeout
from mavlink_bridge.loopback import LoopbackAutopilot
from mavlink_bridge.loopback.inprocess import FakeClock, in_process_server, run_in_process
from mavlink_bridge.transfer import Target, TransferConfig, download_items
from mavlink_bridge.transfers import (
    ClearTransfer,
    CommandTransfer,
    DownloadTransfer,
    MessageRouter,
    SetCurrentTransfer,
    run_on_link,
)
from missions.items import MissionItem

TARGET = Target(system=1, component=1)


def waypoints(n: int) -> tuple[MissionItem, ...]:
    return tuple(MissionItem(seq=i, frame=6, command=16, param1=float(i % 3), param4=math.nan,
                             x=473977420 + 10 * i, y=85455940 - 7 * i, z=10.0 + 0.5 * i)
                 for i in range(n))


def same_items(got, stored) -> bool:
    """Same route: seq, command, position and hold of every item after ArduPilot's home row
    (row 0, which it answers with its own home), frames as each firmware encodes them."""
    keep = ("seq", "command", "x", "y", "z", "param1")
    if len(got) != len(stored):
        return False
    first = 1 if got and got[0].frame == 0 else 0
    return all(all(getattr(a, k) == getattr(b, k) for k in keep)
               for a, b in zip(got[first:], stored[first:], strict=True))


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_download_in_process_returns_what_the_vehicle_stores(profile):
    server, store, outbox = in_process_server(profile, {0: waypoints(40)})
    clock = FakeClock()
    result = run_in_process(DownloadTransfer(target=TARGET), server, outbox, clock=clock)
    assert same_items(result.items, store.stored(0))
    assert result.retries == 0
    assert clock.now < 1.0  # simulated seconds: 40 round trips of 20 ms


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_download_through_20_percent_loss_either_completes_exactly_or_times_out(profile):
    # 20 seeds of a 60-item download with a fifth of the datagrams lost each way: the sweep
    # that takes minutes over real sockets runs on simulated time.
    complete = 0
    simulated = 0.0
    for seed in range(20):
        server, store, outbox = in_process_server(profile, {0: waypoints(60)})
        clock = FakeClock()
        try:
            result = run_in_process(DownloadTransfer(target=TARGET), server, outbox,
                                    clock=clock, loss=0.2, seed=seed)
        except TransferTimeout:
            continue
        finally:
            simulated += clock.now
        assert same_items(result.items, store.stored(0)), seed  # never a wrong mission
        assert result.retries > 0
        complete += 1
    assert complete >= 18
    assert simulated > 20.0  # retries cost simulated seconds, none of them waited for


def test_a_dead_link_times_out_after_the_retry_budget_on_the_fake_clock():
    config = TransferConfig(timeout_s=1.5, max_retries=5)
    server, _, outbox = in_process_server("px4", {0: waypoints(3)})
    clock = FakeClock()
    with pytest.raises(TransferTimeout) as caught:
        run_in_process(DownloadTransfer(target=TARGET, config=config), server, outbox,
                       clock=clock, loss=1.0)
    assert caught.value.step == "MISSION_COUNT" and caught.value.retries == 5
    assert clock.now == pytest.approx(6 * 1.5)  # (retries + 1) timeouts, simulated


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_clear_in_process_empties_the_mission(profile):
    server, store, outbox = in_process_server(profile, {0: waypoints(5)})
    run_in_process(ClearTransfer(target=TARGET, mission_type=0), server, outbox, loss=0.3,
                   seed=4)
    assert len(store.stored(0)) <= (1 if profile == "ardupilot" else 0)  # ArduPilot keeps home


def test_the_same_objects_run_over_udp_while_telemetry_keeps_coming():
    with LoopbackAutopilot("px4", heartbeat_hz=20.0) as vehicle, \
            connect(vehicle.address) as link:
        vehicle_target = Target(system=link.vehicle.system, component=link.vehicle.component)
        items = waypoints(25)
        vehicle.missions.replace_items(0, items, current=0)
        seen: list[str] = []
        router = MessageRouter(target=vehicle_target,
                               listeners=[lambda message, now: seen.append(message.get_type())])
        result = run_on_link(DownloadTransfer(target=vehicle_target), link, router=router)
        assert same_items(result.items, vehicle.stored(0))
        blocking = download_items(link, target=vehicle_target)
        assert result.items == blocking.items  # the blocking loop agrees
        # Telemetry the download does not use reached the router's listeners meanwhile.
        assert "MISSION_CURRENT" in seen and "MISSION_ITEM_INT" in seen
        # PX4 refuses DO_SET_MISSION_CURRENT: the transfer falls back to MISSION_SET_CURRENT.
        done = run_on_link(SetCurrentTransfer(target=vehicle_target, seq=3), link)
        assert vehicle.missions.current_seq == 3 and done.method == "MISSION_SET_CURRENT"


def test_a_command_transaction_checks_the_ack_of_its_own_command():
    # PX4 1.15.2 refuses MAV_CMD_DO_SET_MISSION_CURRENT (its profile says so); ArduPilot takes it.
    for profile, accepted in (("px4", False), ("ardupilot", True)):
        with LoopbackAutopilot(profile) as vehicle, connect(vehicle.address) as link:
            target = Target(system=link.vehicle.system, component=link.vehicle.component)
            vehicle.missions.replace_items(0, waypoints(4), current=0)
            transfer = CommandTransfer(target=target, command=224, params=(1,))
            if accepted:
                run_on_link(transfer, link)
                assert transfer.ack_result == 0
            else:
                with pytest.raises(CommandRejected) as caught:
                    run_on_link(transfer, link)
                assert caught.value.command == 224


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_upload_in_process_through_loss_stores_exactly_what_was_sent(profile):
    from mavlink_bridge._transfer_upload import UploadTransfer

    stored_ok = 0
    for seed in range(10):
        server, store, outbox = in_process_server(profile)
        items = waypoints(30)
        try:
            run_in_process(UploadTransfer(target=TARGET, items=items, firmware=profile),
                           server, outbox, loss=0.15, seed=seed)
        except BridgeError:
            # A failed upload is a typed one (a lost final ACK on ArduPilot, say); anything
            # else fails the test.
            continue
        assert [(i.x, i.y) for i in store.stored(0)] == [(i.x, i.y) for i in items]
        stored_ok += 1
    assert stored_ok >= 7
