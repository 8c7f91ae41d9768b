"""The ArduPilot profile behaves as ArduPilot's MissionItemProtocol does (raw-pymavlink GCS)."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from loopback_helpers import fence_polygon, rally_points, waypoints

from mavlink_bridge.loopback import LoopbackAutopilot
from mavlink_bridge.loopback.vehicle import StationaryVehicle
from missions.items import MissionItem
from missions.mission import HomePosition

ACCEPTED, ERROR, UNSUPPORTED, NO_SPACE, INVALID_PARAM1 = 0, 1, 3, 4, 6
INVALID_SEQUENCE, DENIED, OPERATION_CANCELLED = 13, 14, 15
HOME = HomePosition(lat_deg=47.3977, lon_deg=8.5456, alt_amsl_m=488.0)


@pytest.fixture
def ardupilot(fake_clock):
    vehicle = StationaryVehicle(home=HOME)
    with LoopbackAutopilot("ardupilot", clock=fake_clock, vehicle=vehicle) as autopilot:
        yield autopilot


def as_read_back(item: MissionItem) -> MissionItem:
    """What ArduPilot returns: frame 6 -> 3, NaN -> 0.0, autocontinue 1, current 0."""
    params = [0.0 if math.isnan(p) else p for p in item.params]
    return replace(
        item,
        frame={6: 3, 5: 0}.get(item.frame, item.frame),
        current=0,
        autocontinue=1,
        param1=params[0], param2=params[1], param3=params[2], param4=params[3],
    )  # fmt: skip


def home_item() -> MissionItem:
    return MissionItem(seq=0, frame=0, command=16, x=473977000, y=85456000, z=488.0)


def test_ardupilot_round_trip_reports_home_at_seq_0_and_normalises_items(ardupilot, raw_gcs):
    gcs = raw_gcs(ardupilot.port)
    items = waypoints(6)  # item 0 is the placeholder the GCS must send
    ack = gcs.upload(items)
    assert ack.type == ACCEPTED
    assert gcs.saw("STATUSTEXT", where=lambda m: m.text == "Flight plan received")
    requests = {m.get_type() for m in gcs.received if m.get_type().startswith("MISSION_REQ")}
    assert requests == {"MISSION_REQUEST"}  # ArduPilot asks with the deprecated message
    back = gcs.download()
    assert back[0] == home_item()
    assert back[1:] == [as_read_back(i) for i in items[1:]]
    assert back[1].frame == 3 and back[1].param4 == 0.0
    assert list(ardupilot.stored(0)) == back


def test_ardupilot_fence_and_rally_round_trip(ardupilot, raw_gcs):
    gcs = raw_gcs(ardupilot.port)
    assert gcs.upload(fence_polygon(4), mission_type=1).type == ACCEPTED
    assert gcs.upload(rally_points(2), mission_type=2).type == ACCEPTED
    assert gcs.download(mission_type=1) == [as_read_back(i) for i in fence_polygon(4)]
    assert gcs.download(mission_type=2) == [as_read_back(i) for i in rally_points(2)]


def test_ardupilot_rejects_out_of_sequence_item_and_continues(ardupilot, raw_gcs):
    gcs = raw_gcs(ardupilot.port)
    items = waypoints(4)
    gcs.mav.mission_count_send(1, 1, 4, 0)
    assert gcs.recv("MISSION_REQUEST", where=lambda m: m.seq == 0)
    gcs.send_item(items[0])
    assert gcs.recv("MISSION_REQUEST", where=lambda m: m.seq == 1)
    gcs.send_item(items[2])  # wrong item
    ack = gcs.recv("MISSION_ACK")
    assert ack.type == INVALID_SEQUENCE
    assert ardupilot.busy  # the error ACK did not end the upload
    gcs.send_item(items[0])  # a duplicate is "wrong" too
    assert gcs.recv("MISSION_ACK").type == INVALID_SEQUENCE
    for seq in (1, 2, 3):
        gcs.send_item(items[seq])
        if seq < 3:
            assert gcs.recv("MISSION_REQUEST", where=lambda m, s=seq + 1: m.seq == s)
    assert gcs.recv("MISSION_ACK").type == ACCEPTED
    assert list(ardupilot.stored(0))[1:] == [as_read_back(i) for i in items[1:]]


def test_ardupilot_cancels_after_8s_without_items(ardupilot, raw_gcs, fake_clock):
    gcs = raw_gcs(ardupilot.port)
    gcs.mav.mission_count_send(1, 1, 3, 0)
    assert gcs.recv("MISSION_REQUEST", where=lambda m: m.seq == 0)
    for _ in range(7):  # re-requests once a second, no limit on their number
        fake_clock.advance(1.05)
        assert gcs.recv("MISSION_REQUEST", where=lambda m: m.seq == 0)
    gcs.expect_none("MISSION_ACK", timeout=0.1)
    fake_clock.advance(1.0)  # 8.35 s since the MISSION_COUNT
    ack = gcs.recv("MISSION_ACK")
    assert ack.type == OPERATION_CANCELLED
    assert gcs.recv("STATUSTEXT", where=lambda m: m.text == "Mission upload timeout")
    assert not ardupilot.busy


def test_ardupilot_upload_is_not_atomic_mission_truncated_at_count(ardupilot, raw_gcs):
    gcs = raw_gcs(ardupilot.port)
    old = waypoints(6)
    assert gcs.upload(old).type == ACCEPTED
    new = [replace(i, z=77.0) for i in waypoints(4)]
    gcs.mav.mission_count_send(1, 1, 4, 0)
    assert gcs.recv("MISSION_REQUEST", where=lambda m: m.seq == 0)
    gcs.send_item(new[0])
    assert gcs.recv("MISSION_REQUEST", where=lambda m: m.seq == 1)
    gcs.send_item(new[1])
    assert gcs.recv("MISSION_REQUEST", where=lambda m: m.seq == 2)
    # The link dies here. ArduPilot already cut the old plan to 4 items and wrote 2 new ones:
    stored = ardupilot.stored(0)
    assert len(stored) == 4
    assert stored[1] == as_read_back(new[1])
    assert stored[2:] == tuple(as_read_back(i) for i in old[2:4])


def test_ardupilot_fence_upload_is_atomic(ardupilot, raw_gcs, fake_clock):
    gcs = raw_gcs(ardupilot.port)
    assert gcs.upload(fence_polygon(4), mission_type=1).type == ACCEPTED
    gcs.mav.mission_count_send(1, 1, 5, 1)
    assert gcs.recv("MISSION_REQUEST", where=lambda m: m.seq == 0)
    gcs.send_item(fence_polygon(5)[0])
    assert gcs.recv("MISSION_REQUEST", where=lambda m: m.seq == 1)
    fake_clock.advance(8.5)
    assert gcs.recv("MISSION_ACK").type == OPERATION_CANCELLED
    assert list(ardupilot.stored(1)) == [as_read_back(i) for i in fence_polygon(4)]


def test_ardupilot_count_from_same_gcs_restarts_from_other_gcs_denied(ardupilot, raw_gcs):
    gcs = raw_gcs(ardupilot.port)
    items = waypoints(3)
    gcs.mav.mission_count_send(1, 1, 5, 0)
    assert gcs.recv("MISSION_REQUEST", where=lambda m: m.seq == 0)
    gcs.send_item(items[0])
    assert gcs.recv("MISSION_REQUEST", where=lambda m: m.seq == 1)
    intruder = raw_gcs(ardupilot.port, system_id=250)
    intruder.mav.mission_count_send(1, 1, 2, 0)
    assert intruder.recv("MISSION_ACK").type == DENIED
    # The first GCS restarts with a new count (replies go to the last peer: say hello again).
    assert gcs.upload(items).type == ACCEPTED
    assert len(ardupilot.stored(0)) == 3


def test_ardupilot_rejects_nan_where_it_has_no_meaning(ardupilot, raw_gcs):
    gcs = raw_gcs(ardupilot.port)
    items = waypoints(2)
    items[1] = replace(items[1], param1=math.nan)  # NaN hold time
    ack = gcs.upload(items)
    assert ack.type == INVALID_PARAM1
    assert not ardupilot.busy


def test_ardupilot_not_ready_answers_no_space_with_statustext(raw_gcs, fake_clock):
    with LoopbackAutopilot("ardupilot", clock=fake_clock, not_ready_s=10.0) as vehicle:
        gcs = raw_gcs(vehicle.port)
        gcs.mav.mission_count_send(1, 1, 3, 0)
        assert gcs.recv("MISSION_ACK").type == NO_SPACE
        assert gcs.recv("STATUSTEXT", where=lambda m: m.text == "Only 0 items are supported")
        fake_clock.advance(10.5)
        assert gcs.upload(waypoints(3)).type == ACCEPTED


def test_ardupilot_download_past_the_end_educates_the_gcs(ardupilot, raw_gcs):
    gcs = raw_gcs(ardupilot.port)
    assert gcs.upload(waypoints(3)).type == ACCEPTED
    gcs.mav.mission_request_int_send(1, 1, 7, 0)
    count = gcs.recv("MISSION_COUNT")
    assert count.count == 3
    assert gcs.recv("MISSION_ACK").type == ERROR
    # home (seq 0) can always be read, even with no mission
    gcs.mav.mission_clear_all_send(1, 1, 0)
    assert gcs.recv("MISSION_ACK").type == ACCEPTED
    gcs.mav.mission_request_int_send(1, 1, 0, 0)
    assert gcs.recv("MISSION_ITEM_INT").x == home_item().x


def test_ardupilot_clear_all_of_type_255_is_unsupported_and_clears_nothing(ardupilot, raw_gcs):
    """GCS_MAVLINK::handle_mission_clear_all finds no protocol for MAV_MISSION_TYPE_ALL (255)
    and answers MAV_MISSION_UNSUPPORTED (as ArduCopter 4.7.0-dev SITL did); each type clears
    on its own."""
    gcs = raw_gcs(ardupilot.port)
    assert gcs.upload(waypoints(3)).type == ACCEPTED
    assert gcs.upload(fence_polygon(4), mission_type=1).type == ACCEPTED
    assert gcs.upload(rally_points(2), mission_type=2).type == ACCEPTED
    gcs.mav.mission_clear_all_send(1, 1, 255)
    ack = gcs.recv("MISSION_ACK")
    assert (ack.type, ack.mission_type) == (UNSUPPORTED, 255)
    assert [len(ardupilot.stored(kind)) for kind in (0, 1, 2)] == [3, 4, 2]
    for kind in (0, 1, 2):
        gcs.mav.mission_clear_all_send(1, 1, kind)
        ack = gcs.recv("MISSION_ACK")
        assert (ack.type, ack.mission_type) == (ACCEPTED, kind)
    assert [len(ardupilot.stored(kind)) for kind in (0, 1, 2)] == [0, 0, 0]


def test_ardupilot_download_during_upload_is_denied(ardupilot, raw_gcs):
    gcs = raw_gcs(ardupilot.port)
    gcs.mav.mission_count_send(1, 1, 3, 0)
    assert gcs.recv("MISSION_REQUEST")
    gcs.mav.mission_request_list_send(1, 1, 0)
    assert gcs.recv("MISSION_ACK").type == DENIED


def test_ardupilot_answers_item_after_completion_with_error_not_a_second_ack(ardupilot, raw_gcs):
    """Unlike PX4, ArduPilot does not re-ACK a repeated last item: a GCS that lost the final
    ACK hears ERROR and must read the mission back to know it arrived."""
    gcs = raw_gcs(ardupilot.port)
    items = waypoints(3)
    assert gcs.upload(items).type == ACCEPTED
    gcs.send_item(items[2])
    assert gcs.recv("MISSION_ACK").type == ERROR
    assert len(ardupilot.stored(0)) == 3
