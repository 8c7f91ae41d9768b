"""Behaviour both loopback profiles share: robustness, commands, set-current, processes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from loopback_helpers import RawGcs, waypoints

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.loopback import LoopbackAutopilot
from mavlink_bridge.loopback.vehicle import (
    HeartbeatState,
    MissionStore,
    StationaryVehicle,
    VehicleModel,
)

PROFILES = ("px4", "ardupilot")
ACCEPTED, NO_SPACE = 0, 4
REPO = Path(__file__).resolve().parents[2]


def _heartbeat_frame(gcs: RawGcs) -> bytearray:
    msg = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    return bytearray(msg.pack(gcs.mav))


@pytest.mark.parametrize("profile", PROFILES)
def test_capacity_limit_answers_no_space(profile, raw_gcs, fake_clock):
    with LoopbackAutopilot(profile, capacity={0: 5, 2: 1}, clock=fake_clock) as vehicle:
        gcs = raw_gcs(vehicle.port)
        ack = gcs.upload(waypoints(6))
        assert ack.type == NO_SPACE and ack.mission_type == 0
        assert gcs.upload(waypoints(5)).type == ACCEPTED
        gcs.mav.mission_count_send(1, 1, 2, 2)
        assert gcs.recv("MISSION_ACK").type == NO_SPACE
        assert len(vehicle.stored(0)) == 5


@pytest.mark.parametrize("profile", PROFILES)
def test_heartbeat_identifies_the_firmware_and_comes_from_the_model(profile, raw_gcs):
    model = StationaryVehicle(custom_mode=5)
    with LoopbackAutopilot(profile, system_id=7, vehicle=model) as vehicle:
        gcs = raw_gcs(vehicle.port)
        hb = gcs.hello()
        assert hb.get_srcSystem() == 7
        assert hb.autopilot == (12 if profile == "px4" else 3)
        assert hb.type == mavlink.MAV_TYPE_QUADROTOR
        assert (hb.base_mode, hb.custom_mode, hb.system_status) == (1, 5, 3)


@pytest.mark.parametrize("profile", PROFILES)
def test_garbage_and_broken_frames_do_not_crash_or_touch_the_store(profile, raw_gcs, fake_clock):
    with LoopbackAutopilot(profile, clock=fake_clock) as vehicle:
        gcs = raw_gcs(vehicle.port)
        assert gcs.upload(waypoints(4)).type == ACCEPTED
        before = vehicle.stored(0)
        sock_send = gcs.conn.write
        good = _heartbeat_frame(gcs)
        bad_crc = bytearray(good)
        bad_crc[-1] ^= 0xFF
        unknown = bytearray(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(gcs.mav))
        unknown[7] = 0x99  # msg id 0x99 0x00 0x00 -> 153, not in the dialect? force high id
        unknown[8], unknown[9] = 0x77, 0x77  # 0x777799: surely unknown (CRC cannot be checked)
        junk = [
            os.urandom(1), os.urandom(300), b"\xfd" * 40, bytes(bad_crc), bytes(good[:7]),
            bytes(good[:-3]), bytes(unknown), b"\xfe\x09" + os.urandom(20),
        ]  # fmt: skip
        for packet in junk:
            sock_send(packet)
        # MISSION_COUNT 0 clears (the spec's "upload of count 0"), 65535 exceeds any capacity.
        gcs.mav.mission_count_send(1, 1, 65535, 0)
        assert gcs.recv("MISSION_ACK").type == NO_SPACE
        assert vehicle.stored(0) == before
        counters = vehicle.counters()
        assert counters.bad_crc >= 1
        assert counters.truncated >= 2
        assert counters.unknown_messages >= 1
        assert counters.bad_data >= 1
        assert vehicle.error is None
        gcs.mav.mission_count_send(1, 1, 0, 0)
        assert gcs.recv("MISSION_ACK").type == ACCEPTED
        assert vehicle.stored(0) == ()
        assert gcs.upload(waypoints(2)).type == ACCEPTED  # still fully working


@pytest.mark.parametrize("profile", PROFILES)
def test_random_valid_mission_messages_leave_a_consistent_store(profile, raw_gcs, fake_clock):
    """A fuzzer's stream of well-formed but senseless mission messages: no crash, and the
    store always holds items numbered 0..n-1 of the right type."""
    import random

    rng = random.Random(7)
    with LoopbackAutopilot(profile, clock=fake_clock) as vehicle:
        gcs = raw_gcs(vehicle.port)
        items = waypoints(5)
        for _ in range(300):
            choice = rng.randrange(5)
            mission_type = rng.choice((0, 0, 1, 2, 7, 255))
            if choice == 0:
                gcs.mav.mission_count_send(1, 1, rng.choice((0, 1, 3, 5, 65535)), mission_type)
            elif choice == 1:
                gcs.send_item(items[rng.randrange(5)])
            elif choice == 2:
                gcs.mav.mission_request_int_send(1, 1, rng.randrange(6), mission_type)
            elif choice == 3:
                gcs.mav.mission_request_list_send(1, 1, mission_type)
            else:
                fake_clock.advance(rng.random() * 3)
        gcs.mav.mission_request_list_send(1, 1, 0)  # round trip: the loop has processed all
        assert gcs.recv(("MISSION_COUNT", "MISSION_ACK", "STATUSTEXT"), timeout=3) is not None
        assert vehicle.error is None
        for mission_type in (0, 1, 2):
            stored = vehicle.stored(mission_type)
            assert [i.seq for i in stored] == list(range(len(stored)))
            assert all(i.mission_type == mission_type for i in stored)


@pytest.mark.parametrize("profile", PROFILES)
def test_set_current_by_command_and_legacy_message_emit_mission_current(profile, raw_gcs):
    with LoopbackAutopilot(profile) as vehicle:
        gcs = raw_gcs(vehicle.port)
        assert gcs.upload(waypoints(5)).type == ACCEPTED
        gcs.mav.command_long_send(1, 1, 224, 0, 3, 0, 0, 0, 0, 0, 0)
        ack = gcs.recv("COMMAND_ACK", where=lambda m: m.command == 224)
        if profile == "px4":
            # PX4 v1.15.2 has no MAV_CMD_DO_SET_MISSION_CURRENT (px4_set_current.jsonl).
            assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED
            assert vehicle.missions.current_seq == 0
        else:
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
            assert gcs.recv("MISSION_CURRENT", where=lambda m: m.seq == 3) is not None
            assert vehicle.missions.current_seq == 3
            gcs.mav.command_long_send(1, 1, 224, 0, 9, 0, 0, 0, 0, 0, 0)  # no such item
            ack = gcs.recv("COMMAND_ACK", where=lambda m: m.command == 224)
            assert ack.result == mavlink.MAV_RESULT_FAILED
            assert vehicle.missions.current_seq == 3
        gcs.mav.mission_set_current_send(1, 1, 2)
        assert gcs.recv("MISSION_CURRENT", where=lambda m: m.seq == 2) is not None
        assert gcs.recv("MISSION_CURRENT").total == 5


class _RecordingModel(StationaryVehicle):
    def __init__(self) -> None:
        super().__init__()
        self.commands: list[tuple[int, tuple]] = []
        self.ticks = 0

    def on_command(self, command, params, missions: MissionStore):
        self.commands.append((command, tuple(params)))
        return mavlink.MAV_RESULT_ACCEPTED if command == 400 else None

    def on_set_mode(self, base_mode, custom_mode, missions):
        return mavlink.MAV_RESULT_ACCEPTED

    def heartbeat_state(self) -> HeartbeatState:
        return HeartbeatState(base_mode=129 if self.commands else 1)

    def tick(self, now_s, missions):
        self.ticks += 1
        return [mavlink.MAVLink_mission_item_reached_message(self.ticks)] if self.ticks == 3 else []


def test_commands_go_to_the_vehicle_model_first(raw_gcs):
    model = _RecordingModel()
    assert isinstance(model, VehicleModel)
    with LoopbackAutopilot("px4", vehicle=model, heartbeat_hz=20.0) as vehicle:
        gcs = raw_gcs(vehicle.port)
        gcs.hello()
        gcs.mav.command_long_send(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
        assert gcs.recv("COMMAND_ACK", where=lambda m: m.command == 400).result == 0
        assert gcs.recv("HEARTBEAT", where=lambda m: m.base_mode == 129) is not None
        gcs.mav.command_int_send(1, 1, 6, 192, 0, 0, 1, 2, 3, 4, 473977000, 85456000, 12.5)
        ack = gcs.recv("COMMAND_ACK", where=lambda m: m.command == 192)
        assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED  # model said None
        assert model.commands[-1] == (192, (1.0, 2.0, 3.0, 4.0, 473977000.0, 85456000.0, 12.5))
        gcs.mav.set_mode_send(1, 1, 4 << 16)
        assert gcs.recv("COMMAND_ACK", where=lambda m: m.command == 176).result == 0
        gcs.mav.command_long_send(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0)
        version = gcs.recv("AUTOPILOT_VERSION")
        assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        assert gcs.saw("MISSION_ITEM_REACHED", where=lambda m: m.seq == 3)
        assert model.ticks >= 3


def test_several_autopilots_at_once_on_different_ports(raw_gcs):
    vehicles = [
        LoopbackAutopilot(profile, system_id=sysid).start()
        for sysid, profile in ((1, "px4"), (2, "ardupilot"), (3, "px4"))
    ]
    try:
        assert len({v.port for v in vehicles}) == 3
        for vehicle in vehicles:
            gcs = raw_gcs(vehicle.port)
            n = 3 + vehicle.system_id
            ack = gcs.upload(waypoints(n), target=(vehicle.system_id, 1))
            assert ack.type == ACCEPTED and ack.get_srcSystem() == vehicle.system_id
        assert [len(v.stored(0)) for v in vehicles] == [4, 5, 6]
    finally:
        for vehicle in vehicles:
            vehicle.stop()


def test_tcp_listener_serves_a_client():
    from mavlink_bridge._mavlink import mavutil

    with LoopbackAutopilot("ardupilot", "tcp:127.0.0.1:0") as vehicle:
        conn = mavutil.mavlink_connection(
            f"tcp:127.0.0.1:{vehicle.port}", source_system=255, source_component=190
        )
        try:
            assert conn.wait_heartbeat(timeout=3) is not None
            conn.mav.mission_request_list_send(1, 1, 0)
            assert conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=3).count == 0
        finally:
            conn.close()


def test_process_mode_starts_and_answers_a_heartbeat(raw_gcs):
    env = dict(os.environ, PYTHONPATH=str(REPO), MAVLINK20="1")
    proc = subprocess.Popen(
        [sys.executable, "-m", "mavlink_bridge.loopback", "--listen", "127.0.0.1:0",
         "--profile", "ardupilot", "--sysid", "9"],
        stdout=subprocess.PIPE, text=True, env=env, cwd=REPO,
    )  # fmt: skip
    try:
        line = proc.stdout.readline()  # blocks until the socket is bound (or the process dies)
        assert line.startswith("listening ardupilot udpout:127.0.0.1:"), line
        port = int(line.rsplit(":", 1)[1])
        gcs = raw_gcs(port)
        hb = gcs.hello(timeout=5)
        assert hb is not None and hb.get_srcSystem() == 9 and hb.autopilot == 3
    finally:
        proc.terminate()
        assert proc.wait(timeout=10) == 0


def test_the_loop_thread_runs_between_start_and_stop_and_a_second_start_is_refused():
    vehicle = LoopbackAutopilot("px4")
    assert not vehicle.alive
    with vehicle:
        assert vehicle.alive and vehicle.error is None
        with pytest.raises(RuntimeError, match="LoopbackAutopilot already started"):
            vehicle.start()
    assert not vehicle.alive
    vehicle.stop()  # idempotent
