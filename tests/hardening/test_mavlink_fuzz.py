"""MAVLink fuzzing over real UDP on 127.0.0.1: the loopback autopilot and our client survive
random, corrupt, hostile and spoofed frames, never accept a corrupted item, and keep a
consistent store (``bench/fuzz_mavlink.py`` does the work; see its docstring).
"""

from __future__ import annotations

import json
import os
import random
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "bench"))

import fuzz_mavlink as fm  # noqa: E402

from mavlink_bridge import SigningConfig, connect, upload_mission  # noqa: E402
from mavlink_bridge._mavlink import mavlink  # noqa: E402
from mavlink_bridge.loopback import LoopbackAutopilot  # noqa: E402


def _rejected(vehicle) -> int:
    c = vehicle.counters()
    return c.bad_crc + c.bad_data + c.truncated + c.unknown_messages + c.rejected_signing


def _wait_processed(vehicle, at_least: int, timeout_s: float = 5.0) -> None:
    """Wait (bounded) until the vehicle counted `at_least` rejections: every invalid datagram
    trips at least one counter. Pacing by this keeps a burst from overflowing the socket's
    receive buffer (the kernel would drop datagrams, ours included)."""
    deadline = time.monotonic() + timeout_s
    while _rejected(vehicle) < at_least and time.monotonic() < deadline:
        time.sleep(0.002)
    assert _rejected(vehicle) >= at_least


def _round_trip(link) -> None:
    """A request the vehicle answers: once it has, it has processed everything sent before."""
    deadline = time.monotonic() + 5.0
    asked = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() - asked > 1.0:  # UDP: ask again if the request was lost
            link.send(mavlink.MAVLink_mission_request_list_message(1, 1, 0))
            asked = time.monotonic()
        message = link.recv(0.2)
        if message is not None and message.get_type() == "MISSION_COUNT":
            # End the download we started: PX4 stays busy (refusing uploads) until it times
            # out otherwise.
            link.send(mavlink.MAVLink_mission_ack_message(1, 1, 0, 0))
            return
    raise AssertionError("the vehicle did not answer MISSION_REQUEST_LIST")


# -- the quick fuzz run, every case ---------------------------------------------------------


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("fuzz_mavlink")
    env = dict(os.environ, MAVLINK20="1")
    proc = subprocess.run(
        [sys.executable, str(REPO / "bench" / "fuzz_mavlink.py"), "--quick", "--out", str(out)],
        capture_output=True, text=True, env=env, cwd=REPO, timeout=600,
    )  # fmt: skip
    results = out / "fuzz_mavlink.json"
    if not results.exists():
        # A crash of the script itself: say what it printed, not just "no such file" (a failure
        # whose cause is lost cannot be fixed).
        pytest.fail(f"fuzz_mavlink.py wrote no results (exit {proc.returncode}); stderr:\n"
                    f"{proc.stderr[-4000:]}")
    return proc, json.loads(results.read_text()), out


def test_quick_fuzz_covers_every_case_and_reports_no_violation(quick_run):
    proc, data, out = quick_run
    rows = data["rows"]
    assert {(r["case"], r["profile"], r["signed"], r["kind"]) for r in rows} == {
        (c.name, c.profile, c.signed, c.kind) for c in fm.cases(quick=True)
    }
    for row in rows:
        assert row["violations"] == [], (row, proc.stderr[-3000:])
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert data["total_crashes"] == 0 and data["total_false_successes"] == 0
    assert "| vehicle-upload | px4 | yes | hostile |" in (out / "fuzz_mavlink.md").read_text()


def test_quick_fuzz_really_sent_every_frame_kind_and_the_vehicle_rejected_them(quick_run):
    _, data, _ = quick_run
    kinds: set[str] = set()
    for row in data["rows"]:
        kinds |= set(row["frames_by_kind"])
        assert row["frames_sent"] >= 150
        if row["case"] != "client-upload" and (row["kind"] == "noise" or row["signed"]):
            # Nearly every noise frame trips one of the vehicle's counters (wrong-target
            # frames are well formed: they are ignored, not counted as bad).
            wrong_target = row["frames_by_kind"].get("wrong_target", 0)
            assert row["vehicle_rejected"] >= 0.6 * (row["frames_sent"] - wrong_target), row
        if row["case"] == "client-upload" and row["kind"] == "noise":
            assert fm.client_rejected(row) > 0
        if row["case"] != "vehicle-idle":
            assert row["uploads"] > 0 and row["outcomes"].get("success", 0) > 0
        assert row["store_samples"] > 0
    assert {"random_bytes", "bad_crc", "truncated", "unknown_id", "wrong_target", "unsigned",
            "wrong_key", "replay", "old_timestamp", "random_payload",
            "hostile_mission_count", "hostile_mission_item_int",
            "spoof_mission_ack", "spoof_mission_request_int"} <= kinds  # fmt: skip


# -- focused properties ------------------------------------------------------------------------


@pytest.mark.parametrize("signed", [False, True])
def test_invalid_frames_never_take_over_the_reply_address(signed):
    """With udp_peers='last' the vehicle answers whoever last sent a *valid* packet: garbage,
    bad CRCs, truncations, unknown ids and badly signed frames must not divert its replies."""
    key = fm.KEY if signed else None
    invalid = {"random_bytes", "bad_crc", "truncated", "unknown_id", "unsigned", "wrong_key",
               "old_timestamp"}  # fmt: skip
    maker = fm.FrameMaker(random.Random(5), signed=signed)
    with LoopbackAutopilot("px4", signing_key=key, heartbeat_hz=5.0) as vehicle:
        signing = SigningConfig(key=fm.KEY) if signed else None
        with connect(vehicle.address, heartbeat_timeout_s=5.0, signing=signing) as link:
            owner = vehicle.peer
            sent = 0
            baseline = _rejected(vehicle)
            injector = fm.Injector(vehicle.port, lambda: None, interval_s=0, limit=0)
            try:
                while sent < 300:
                    kind, data = maker.noise()
                    if kind in invalid:
                        injector._send(kind, data)
                        sent += 1
                        if sent % 25 == 0:
                            _wait_processed(vehicle, baseline + sent)
                _round_trip(link)
            finally:
                injector.stop()
            assert vehicle.peer == owner
            mission = fm.make_mission(5, variant=3)
            result = upload_mission(link, mission, verify=True, config=fm._CLIENT)
            assert result.verified and result.retries == 0
            assert fm.stored_matches("px4", mission, vehicle.stored(0))


@pytest.mark.parametrize("profile", fm.PROFILES)
def test_signing_rejections_are_counted_one_for_one(profile):
    """Unsigned, wrongly signed, replayed and stale frames each land in their own counter."""
    maker = fm.FrameMaker(random.Random(9), signed=True)
    with (
        LoopbackAutopilot(profile, signing_key=fm.KEY) as vehicle,
        connect(vehicle.address, heartbeat_timeout_s=5, signing=SigningConfig(key=fm.KEY)) as link,
    ):
        before = vehicle.counters()
        injector = fm.Injector(vehicle.port, lambda: None, interval_s=0, limit=0)
        frames = {
            "unsigned": maker._mission_message(fm.VEHICLE, item_bad=False).pack(
                maker._unkeyed),
            "wrong_key": maker._mission_message(fm.VEHICLE, item_bad=False).pack(
                maker._wrong),
            "old_timestamp": mavlink.MAVLink_mission_clear_all_message(1, 1, 0).pack(
                maker._old_owner),
        }  # fmt: skip
        genuine = maker._last_genuine()  # a key holder's heartbeat: accepted once
        try:
            for _ in range(7):
                for kind, data in frames.items():
                    injector._send(kind, data)
            injector._send("genuine", genuine)
            for _ in range(5):
                injector._send("replay", genuine)
            _round_trip(link)
        finally:
            injector.stop()
        after = vehicle.counters()
        assert after.rejected_unsigned - before.rejected_unsigned == 7
        assert after.rejected_bad_signature - before.rejected_bad_signature == 7
        # 7 stale frames on the owner's stream + 5 exact copies of one genuine frame.
        assert after.rejected_replay - before.rejected_replay == 12
        assert after.rejected_signing - before.rejected_signing == 26
        assert vehicle.stored(0) == ()  # none of the stale clears acted, nothing uploaded


@pytest.mark.parametrize("profile", fm.PROFILES)
def test_items_with_nan_or_inf_fields_are_refused_and_never_stored(profile):
    maker = fm.FrameMaker(random.Random(11), signed=False)
    with (
        LoopbackAutopilot(profile, heartbeat_hz=5.0) as vehicle,
        connect(vehicle.address, heartbeat_timeout_s=5.0) as link,
    ):
        mission = fm.make_mission(4, variant=1)
        assert upload_mission(link, mission, verify=True, config=fm._CLIENT).verified
        stored = vehicle.stored(0)
        refused = 0
        for seq in range(10):
            link.send(mavlink.MAVLink_mission_count_message(1, 1, 1, 0))
            request = None
            deadline = time.monotonic() + 2.0
            while request is None and time.monotonic() < deadline:
                message = link.recv(0.2)
                if message is not None and message.get_type().startswith("MISSION_REQUEST"):
                    request = message
            assert request is not None and request.seq == 0
            link.send(maker._item(fm.VEHICLE, 0, 0, bad=True))
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline:
                message = link.recv(0.2)
                if message is not None and message.get_type() == "MISSION_ACK":
                    assert message.type != mavlink.MAV_MISSION_ACCEPTED, seq
                    refused += 1
                    break
        assert refused == 10
        _round_trip(link)
        if profile == "px4":
            assert vehicle.stored(0) == stored  # atomic: the old plan stays
        else:
            # ArduPilot truncates at MISSION_COUNT (1 item: its home) and stores nothing bad.
            assert len(vehicle.stored(0)) == 1 and vehicle.stored(0)[0] == stored[0]
        assert all(fm._finite(item) for item in vehicle.stored(0))


@pytest.mark.parametrize("profile", fm.PROFILES)
def test_client_ignores_a_spoofed_early_accept_from_another_system(profile):
    """An ACCEPTED from another system id (or to another GCS) must not end our upload early."""
    with (
        LoopbackAutopilot(profile, heartbeat_hz=5.0) as vehicle,
        connect(vehicle.address, heartbeat_timeout_s=5.0, target_system=1) as link,
    ):
        port = link._conn.port.getsockname()[1]
        other = mavlink.MAVLink(None, srcSystem=2, srcComponent=1)
        same = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        frames = [
            mavlink.MAVLink_mission_ack_message(255, 190, 0, 0).pack(other),
            mavlink.MAVLink_mission_ack_message(77, 190, 0, 0).pack(same),
        ]

        def make():
            return "fake_accept", frames[random.getrandbits(1)]

        injector = fm.Injector(port, make, interval_s=0.0005, limit=400).start()
        try:
            for variant in range(3):
                mission = fm.make_mission(15, variant=variant + 20)
                result = upload_mission(link, mission, verify=True, config=fm._CLIENT)
                assert result.verified
                assert fm.stored_matches(profile, mission, vehicle.stored(0))
        finally:
            injector.stop()
        assert injector.total > 0


def test_frames_are_well_formed_where_they_claim_to_be():
    """The fuzzer's own building blocks: a raw frame with a good CRC decodes, a bad one does
    not (otherwise 'bad_crc' frames would test nothing)."""
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    payload = mavlink.MAVLink_mission_count_message(1, 1, 3, 0).pack(
        mavlink.MAVLink(None, srcSystem=9, srcComponent=9)
    )[10:-2]
    good = fm.raw_frame(mavlink.MAVLINK_MSG_ID_MISSION_COUNT, payload, src=(9, 9))
    bad = fm.raw_frame(mavlink.MAVLINK_MSG_ID_MISSION_COUNT, payload, src=(9, 9), good_crc=False)
    decoded = parser.parse_buffer(good)
    assert [m.get_type() for m in decoded] == ["MISSION_COUNT"] and decoded[0].count == 3
    assert [m.get_type() for m in parser.parse_buffer(bad)] == ["BAD_DATA"]


def test_a_truncated_datagram_does_not_swallow_the_next_one_at_our_client():
    """UDP datagrams are parsed one by one: a frame cut short (or a header with a lying length)
    is dropped with its datagram instead of eating the genuine datagram after it."""
    from mavlink_bridge.link import MavlinkLink

    link = MavlinkLink.open("udpin:127.0.0.1:0")
    port = link._conn.port.getsockname()[1]
    sender = fm.Injector(port, lambda: None, interval_s=0, limit=0)
    vehicle = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    heartbeat = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3).pack(vehicle)
    try:
        for cut in range(1, len(heartbeat)):
            sender._send("truncated", heartbeat[:cut])
            sender._send("genuine", heartbeat + heartbeat)  # two frames in one datagram
        got = 0
        while (message := link.recv(0.5)) is not None:
            got += message.get_type() == "HEARTBEAT"
    finally:
        sender.stop()
        link.close()
    assert got == 2 * (len(heartbeat) - 1)


def test_hardening_report_summarises_what_was_run(quick_run):
    _, data, out = quick_run
    proc = subprocess.run(
        [sys.executable, str(REPO / "bench" / "hardening_report.py"), "--results", str(out)],
        capture_output=True, text=True, cwd=REPO, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "hardening.json").read_text())
    assert summary["mavlink"]["frames"] == data["total_frames"]
    assert summary["mavlink"]["crashes"] == 0 and summary["readers"] == {}
    text = (out / "hardening.md").read_text()
    assert f"{data['total_frames']} frames" in text and "Reader fuzzing: not run" in text
