"""Download state machine against a scripted vehicle on a fake clock."""

from __future__ import annotations

import pytest
from gcs_fakes import kind, make_items, rig

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.errors import MissionDenied, TransferCancelled, TransferTimeout
from mavlink_bridge.transfer import TransferConfig, download_items


def _final_ack(vehicle):
    acks = vehicle.sent_of("MISSION_ACK")
    assert len(acks) == 1
    return acks[0]


def test_download_requests_each_item_and_sends_final_ack():
    clock, vehicle, target = rig()
    items = make_items(5)
    vehicle.stored[0] = list(items)
    result = download_items(vehicle, target=target, clock=clock)
    assert result.items == items and result.retries == 0 and result.float_items == frozenset()
    assert [m.seq for m in vehicle.sent_of("MISSION_REQUEST_INT")] == [0, 1, 2, 3, 4]
    ack = _final_ack(vehicle)
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED and ack.mission_type == 0
    assert vehicle.sent[-1] is ack


def test_download_of_empty_mission_acks_at_once():
    clock, vehicle, target = rig()
    result = download_items(vehicle, target=target, clock=clock)
    assert result.items == () and vehicle.sent_of("MISSION_REQUEST_INT") == []
    assert _final_ack(vehicle).type == mavlink.MAV_MISSION_ACCEPTED


def test_download_drops_out_of_sequence_item_and_rerequests():
    clock, vehicle, target = rig()
    items = make_items(4)
    vehicle.stored[0] = list(items)
    default = type(vehicle).on_mission_request_int
    sent_early = []

    def on_request(v, message):
        if message.seq == 1 and not sent_early:
            sent_early.append(True)
            v.reply(v.item_message(items[2]), delay_s=0.0)  # item 2 overtakes item 1
            v.reply(v.item_message(items[1]), delay_s=0.05)
            return
        default(v, message)

    vehicle.handlers["MISSION_REQUEST_INT"] = on_request
    result = download_items(vehicle, target=target, clock=clock)
    assert result.items == items
    # Item 2 arrived while 1 was expected: dropped, and 1 was requested again.
    assert [m.seq for m in vehicle.sent_of("MISSION_REQUEST_INT")][:3] == [0, 1, 1]
    assert result.retries >= 1


def test_download_ignores_duplicate_items():
    clock, vehicle, target = rig()
    items = make_items(3)
    vehicle.stored[0] = list(items)
    vehicle.dup_down.append([kind("MISSION_ITEM_INT"), 10**6])
    result = download_items(vehicle, target=target, clock=clock)
    assert result.items == items
    assert [m.seq for m in vehicle.sent_of("MISSION_REQUEST_INT")] == [0, 1, 2]


def test_download_retries_a_lost_item_after_the_item_timeout():
    clock, vehicle, target = rig()
    items = make_items(3)
    vehicle.stored[0] = list(items)
    vehicle.drop_down.append([kind("MISSION_ITEM_INT", seq=1), 2])
    t0 = clock()
    result = download_items(vehicle, target=target, clock=clock)
    assert result.items == items and result.retries == 2
    assert [m.seq for m in vehicle.sent_of("MISSION_REQUEST_INT")] == [0, 1, 1, 1, 2]
    assert clock() - t0 == pytest.approx(2 * 0.25, abs=0.1)  # spec item timeout, twice


def test_download_resends_request_list_when_count_is_lost():
    clock, vehicle, target = rig()
    vehicle.stored[0] = list(make_items(2))
    vehicle.drop_down.append([kind("MISSION_COUNT"), 1])
    result = download_items(vehicle, target=target, clock=clock)
    assert len(vehicle.sent_of("MISSION_REQUEST_LIST")) == 2 and result.count == 2


def test_download_fails_with_timeout_after_retries_exhausted():
    clock, vehicle, target = rig()
    vehicle.stored[0] = list(make_items(3))
    vehicle.drop_down.append([kind("MISSION_ITEM_INT", seq=2), 10**6])
    config = TransferConfig(item_timeout_s=0.1, max_retries=3, item_retries=3)
    with pytest.raises(TransferTimeout) as info:
        download_items(vehicle, target=target, clock=clock, config=config)
    err = info.value
    assert (err.operation, err.seq, err.retries) == ("download", 2, 3)
    assert "seq 2" in err.step
    assert [m.seq for m in vehicle.sent_of("MISSION_REQUEST_INT")].count(2) == 4


def test_download_accepts_deprecated_mission_item_replies():
    clock, vehicle, target = rig(float_replies=True)
    items = make_items(3)
    vehicle.stored[0] = list(items)
    result = download_items(vehicle, target=target, clock=clock)
    assert result.float_items == frozenset({0, 1, 2})
    for sent, read in zip(items, result.items, strict=True):
        assert read.command == sent.command and read.seq == sent.seq
        assert abs(read.x - sent.x) <= 100 and abs(read.y - sent.y) <= 100  # float32 degrees


def test_download_error_ack_is_typed():
    clock, vehicle, target = rig()
    vehicle.handlers["MISSION_REQUEST_LIST"] = lambda v, m: v.ack(
        mavlink.MAV_MISSION_DENIED, m.mission_type
    )
    with pytest.raises(MissionDenied) as info:
        download_items(vehicle, target=target, clock=clock)
    assert info.value.operation == "download" and info.value.seq is None


def test_download_ignores_stale_accepted_ack():
    clock, vehicle, target = rig()
    vehicle.stored[0] = list(make_items(2))
    vehicle.ack(mavlink.MAV_MISSION_ACCEPTED, 0, delay_s=0.0)
    assert download_items(vehicle, target=target, clock=clock).count == 2


@pytest.mark.parametrize("mission_type", [1, 2])
def test_fence_and_rally_download(mission_type):
    clock, vehicle, target = rig()
    vehicle.stored[0] = list(make_items(4))
    items = make_items(3, mission_type=mission_type)
    vehicle.stored[mission_type] = list(items)
    result = download_items(vehicle, target=target, clock=clock, mission_type=mission_type)
    assert result.items == items and result.mission_type == mission_type
    assert {m.mission_type for m in vehicle.sent} == {mission_type}


def test_download_progress_and_cancellation():
    clock, vehicle, target = rig()
    vehicle.stored[0] = list(make_items(5))
    calls = []
    with pytest.raises(TransferCancelled) as info:
        download_items(
            vehicle,
            target=target,
            clock=clock,
            progress=lambda d, t: calls.append((d, t)),
            cancel=lambda: len(calls) >= 3,
        )
    assert calls == [(0, 5), (1, 5), (2, 5)]
    last = vehicle.sent[-1]
    assert last.get_type() == "MISSION_ACK"
    assert last.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert (info.value.done, info.value.total) == (2, 5)


def test_unsolicited_item_before_count_is_ignored():
    # ArduPilot pushes its home as a seq-0 MISSION_ITEM now and then.
    clock, vehicle, target = rig()
    items = make_items(2)
    vehicle.stored[0] = list(items)
    vehicle.reply(vehicle.item_message(make_items(1)[0]), delay_s=0.0)
    assert download_items(vehicle, target=target, clock=clock).items == items
