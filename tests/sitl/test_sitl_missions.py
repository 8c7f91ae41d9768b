"""Mission, geofence and rally transfers against real PX4 and ArduPilot SITL.

Each test boots a fresh SITL (see conftest). The proofs do not rest on our own download code
alone: `raw_download` below reads the vehicle with bare pymavlink messages, and what it gets
must equal what our client's download and readback got.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path

import pytest

from mavlink_bridge import MissionClient, MissionRejected, TransferConfig
from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.loopback import FaultyRelay
from missions import Frame, MissionItem, MissionType, read_mission

pytestmark = pytest.mark.sitl

PLAN = Path(__file__).parents[1] / "data" / "sitl" / "warehouse.plan"
TYPES = (MissionType.MISSION, MissionType.FENCE, MissionType.RALLY)


def _plan():
    return read_mission(PLAN)


def raw_download(link, mission_type: int, timeout_s: float = 30.0) -> list[MissionItem]:
    """Download with bare MISSION_REQUEST_LIST / MISSION_REQUEST_INT (an independent reader)."""
    target = link.target
    deadline = time.monotonic() + timeout_s
    count = None
    items: dict[int, MissionItem] = {}
    last_sent = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() - last_sent > 0.5:
            if count is None:
                link.send(mavlink.MAVLink_mission_request_list_message(
                    target.system, target.component, mission_type))
            elif len(items) < count:
                seq = min(set(range(count)) - set(items))
                link.send(mavlink.MAVLink_mission_request_int_message(
                    target.system, target.component, seq, mission_type))
            last_sent = time.monotonic()
        if count is not None and len(items) == count:
            link.send(mavlink.MAVLink_mission_ack_message(
                target.system, target.component, 0, mission_type))
            return [items[s] for s in range(count)]
        message = link.recv(0.2)
        if message is None or getattr(message, "mission_type", None) != mission_type:
            continue
        kind = message.get_type()
        if kind == "MISSION_COUNT" and count is None:
            count = int(message.count)
            last_sent = 0.0
        elif kind == "MISSION_ITEM_INT" and count is not None and message.seq not in items:
            items[int(message.seq)] = MissionItem(
                seq=int(message.seq), frame=int(message.frame), command=int(message.command),
                current=int(message.current), autocontinue=int(message.autocontinue),
                param1=message.param1, param2=message.param2, param3=message.param3,
                param4=message.param4, x=int(message.x), y=int(message.y), z=message.z,
                mission_type=int(message.mission_type),
            )  # fmt: skip
            last_sent = 0.0
    raise TimeoutError(f"raw download of type {mission_type}: got {len(items)} of {count}")


def wait_for_home(link, timeout_s: float = 90.0) -> None:
    """Until the vehicle answers HOME_POSITION (it has a GPS fix and a home). Before that
    ArduCopter 4.7 reads home (mission seq 0) as 0 / 0 and refuses an upload right after boot
    with MAV_MISSION_NO_SPACE ("Only 0 items are supported"; seen on SITL)."""
    client = MissionClient(link, config=TransferConfig(timeout_s=1.0, max_retries=1))
    deadline = time.monotonic() + timeout_s
    while client.home_position() is None:
        if time.monotonic() > deadline:
            raise TimeoutError(f"no HOME_POSITION within {timeout_s:g} s")
        time.sleep(1.0)


def _same(a: MissionItem, b: MissionItem) -> bool:
    # `current` reflects the vehicle's state at the time of reading, not what is stored.
    # (MissionItem equality takes NaN params as equal.)
    return replace(a, current=0) == replace(b, current=0)


def test_upload_is_verified_and_read_back_equal_by_an_independent_reader(sitl):
    plan = _plan()
    link = sitl.link()
    sitl.record(link, "upload_readback", operations=["upload mission+fence+rally, verify"])
    client = MissionClient(link)
    result = client.upload(plan)
    assert result.verified
    assert sorted(c.mission_type for c in result.comparisons) == [0, 1, 2]
    assert all(c.ok for c in result.comparisons), [c.mismatches for c in result.comparisons]
    sent = {int(k): plan.for_upload(sitl.firmware).items_of_type(k) for k in TYPES}
    for kind in TYPES:
        independent = raw_download(link, kind)
        assert len(independent) == len(sent[kind])
        ours = client.download(kind).mission.items_of_type(kind)
        assert len(ours) == len(independent)
        assert all(_same(a, b) for a, b in zip(ours, independent, strict=True))


def test_download_on_a_new_link_returns_what_was_uploaded(sitl):
    plan = _plan()
    link = sitl.link()
    wait_for_home(link)
    MissionClient(link).upload(plan)
    link.close()
    link = sitl.link()
    sitl.record(link, "download", operations=["download mission, fence, rally", "home"])
    client = MissionClient(link)
    got = client.download(TYPES).mission
    home = client.home_position() if sitl.firmware == "px4" else got.planned_home
    assert home is not None  # ArduPilot: its home is mission seq 0
    # The vehicle's home is where it was started (SIH / SITL --home), within the simulated
    # GPS's error (PX4 sets home from its position estimate: 0.2 m off seen).
    assert abs(home.lat_deg - sitl.process.home[0]) < 2e-5
    assert abs(home.lon_deg - sitl.process.home[1]) < 2e-5
    sent = plan.for_upload(sitl.firmware)
    real = got.real_items
    assert [i.command for i in real] == [i.command for i in sent.real_items]
    assert [(i.x, i.y) for i in real] == [(i.x, i.y) for i in sent.real_items]
    assert [(i.command, i.x, i.y) for i in got.fence] == [
        (i.command, i.x, i.y) for i in sent.fence
    ]
    assert [(i.x, i.y) for i in got.rally] == [(i.x, i.y) for i in sent.rally]


def test_set_current_makes_the_vehicle_report_that_item(sitl):
    link = sitl.link()
    client = MissionClient(link)
    client.upload(_plan())
    sitl.record(link, "set_current", operations=["set current 3"])
    seq = 3
    result = client.set_current(seq)
    assert result.seq == seq
    deadline = time.monotonic() + 10
    reported = None
    target = link.target
    while time.monotonic() < deadline:
        # ArduPilot streams MISSION_CURRENT only at its SRx rates: ask for one.
        link.send(mavlink.MAVLink_command_long_message(
            target.system, target.component, 512, 0, 42, 0, 0, 0, 0, 0, 0))
        message = link.recv(0.5)
        if message is not None and message.get_type() == "MISSION_CURRENT":
            reported = int(message.seq)
            if reported == seq:
                break
    assert reported == seq


def test_clear_all_leaves_no_mission_fence_or_rally(sitl):
    link = sitl.link()
    client = MissionClient(link)
    client.upload(_plan())
    sitl.record(link, "clear", operations=["clear all (255)", "download mission, fence, rally"])
    client.clear(MissionType.ALL)
    for kind in TYPES:
        items = raw_download(link, kind)
        assert items == []  # ArduCopter 4.7 too: a cleared mission downloads with count 0


def test_clear_one_type_keeps_the_others(sitl):
    link = sitl.link()
    client = MissionClient(link)
    plan = _plan()
    client.upload(plan)
    client.clear(MissionType.FENCE)
    assert raw_download(link, MissionType.FENCE) == []
    assert len(raw_download(link, MissionType.RALLY)) == len(plan.rally)
    assert len(raw_download(link, MissionType.MISSION)) == len(
        plan.for_upload(sitl.firmware).items
    )


def test_refused_item_is_a_typed_error_naming_the_result(sitl):
    plan = _plan()
    items = list(plan.items)
    # A waypoint in a local frame: neither firmware flies missions in MAV_FRAME_LOCAL_NED.
    bad = items[2]
    items[2] = MissionItem(**(bad.as_dict() | {"frame": int(Frame.LOCAL_NED)}))
    broken = plan.__class__(**(plan.__dict__ | {"items": tuple(items), "fence": (), "rally": ()}))
    link = sitl.link()
    sitl.record(link, "refused_item", operations=["upload mission with a LOCAL_NED waypoint"])
    with pytest.raises(MissionRejected) as caught:
        MissionClient(link).upload(broken)
    # MAV_MISSION_UNSUPPORTED_FRAME (1) on both firmwares.
    assert caught.value.result == mavlink.MAV_MISSION_UNSUPPORTED_FRAME, caught.value


def test_upload_through_a_lossy_relay_is_verified(sitl):
    """20 % loss each way and 5 % duplication, between our client and the real vehicle."""
    plan = _plan()
    if sitl.firmware == "px4":
        host, port = sitl.process.vehicle_udp
        forward = f"{host}:{port}"
        relay = FaultyRelay("127.0.0.1:0", forward, loss=0.2, dup=0.05, seed=14)
    else:
        # ArduPilot's SERIAL1 is a UDP client sending to our port: the relay listens there on
        # its vehicle side and answers whoever sent (see FaultyRelay forward_to=None).
        relay = FaultyRelay(
            "127.0.0.1:0", None, vehicle_listen=sitl.process.udp_listen_port,
            loss=0.2, dup=0.05, seed=14,
        )  # fmt: skip
    with relay:
        link = sitl.link(f"udpout:127.0.0.1:{relay.port}")
        result = MissionClient(link, config=TransferConfig()).upload(plan)
        up, down = relay.counters("uplink"), relay.counters("downlink")
    assert result.verified and all(c.ok for c in result.comparisons)
    assert up.dropped > 0 and down.dropped > 0 and (up.duplicated + down.duplicated) > 0
    print(
        f"\n{sitl.firmware}: lossy upload of {result.items} items verified in "
        f"{result.seconds:.1f} s, {result.retries} retries; uplink {up}, downlink {down}"
    )


@pytest.mark.sitl("ardupilot")
@pytest.mark.parametrize("firmware", ["ardupilot"])
def test_a_stalled_upload_is_requested_again_and_then_cancelled(sitl):
    """MISSION_COUNT, then silence: ArduPilot asks for item 0 again about once a second and
    gives up after its upload timeout with MISSION_ACK OPERATION_CANCELLED (the recording is
    the timing oracle the loopback profile is compared with)."""
    link = sitl.link()
    wait_for_home(link)
    recorder = sitl.record(link, "stalled_upload", operations=["MISSION_COUNT 3, then silence"])
    target = link.target
    link.send(mavlink.MAVLink_mission_count_message(target.system, target.component, 3, 0))
    deadline = time.monotonic() + 20.0
    ack = None
    while time.monotonic() < deadline and ack is None:
        message = link.recv(0.2)
        if message is None or getattr(message, "mission_type", None) != 0:
            continue
        if message.get_type() == "MISSION_ACK":
            ack = message
    assert ack is not None and ack.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    requests = [
        e for e in recorder.entries
        if e.direction == "vehicle" and e.type in ("MISSION_REQUEST", "MISSION_REQUEST_INT")
    ]  # fmt: skip
    assert len(requests) >= 3 and {e.msg["seq"] for e in requests} == {0}
    # Nothing was written: a fresh vehicle holds at most its home row (seq 0).
    assert len(raw_download(link, MissionType.MISSION)) <= 1
