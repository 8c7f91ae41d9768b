"""The pymavlink link: URL checks, heartbeat discovery, our GCS heartbeat, signing, over real
127.0.0.1 sockets (free ports, so tests can run side by side)."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from mavlink_bridge._mavlink import mavlink, mavutil
from mavlink_bridge.errors import LinkError, SigningError, WrongSystemError
from mavlink_bridge.link import MavlinkLink, connect, firmware_for_autopilot, parse_url
from mavlink_bridge.loopback import LoopbackAutopilot
from mavlink_bridge.signing import SigningConfig, key_from_passphrase

KEY = key_from_passphrase("test-link-key")
OTHER_KEY = key_from_passphrase("someone else")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Peer:
    """A bare pymavlink endpoint that sends heartbeats to a link under test (udpout)."""

    def __init__(self, port: int, *, system: int, component: int = 1, key: bytes | None = None):
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=system, source_component=component
        )
        if key is not None:
            self.conn.setup_signing(key, sign_outgoing=True)

    def heartbeat(self, mav_type=mavlink.MAV_TYPE_QUADROTOR, autopilot=mavlink.MAV_AUTOPILOT_PX4):
        self.conn.mav.heartbeat_send(mav_type, autopilot, 0, 0, mavlink.MAV_STATE_STANDBY)

    def close(self):
        self.conn.close()


def wait_for(condition, timeout_s=3.0):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        threading.Event().wait(0.01)  # poll a condition with a bound; not "wait a bit"
    return False


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("udpin:0.0.0.0:14550", ("udpin", "0.0.0.0", 14550)),
        ("udpout:127.0.0.1:14540", ("udpout", "127.0.0.1", 14540)),
        ("tcp:127.0.0.1:5760", ("tcp", "127.0.0.1", 5760)),
        ("tcpin:0.0.0.0:5760", ("tcpin", "0.0.0.0", 5760)),
        ("/dev/ttyACM0", ("serial", "/dev/ttyACM0", None)),
        ("COM4", ("serial", "COM4", None)),
    ],
)
def test_parse_url_accepts_pymavlink_strings(url, expected):
    assert parse_url(url) == expected


@pytest.mark.parametrize("url", ["", "udpin:14550", "udp://0.0.0.0:14550", "tcp:host:99999", "x"])
def test_parse_url_rejects_with_the_url_named(url):
    with pytest.raises(LinkError) as info:
        parse_url(url)
    assert info.value.url == url.strip() or url == ""


def test_firmware_for_autopilot():
    assert firmware_for_autopilot(12) == "px4"
    assert firmware_for_autopilot(3) == "ardupilot"
    assert firmware_for_autopilot(0) is None


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_connect_finds_the_loopback_autopilot(profile):
    with LoopbackAutopilot(profile=profile, system_id=7) as vehicle:
        with connect(vehicle.address, heartbeat_timeout_s=5) as link:
            info = link.vehicle
            assert (info.system, info.component, info.firmware) == (7, 1, profile)
            assert (link.target.system, link.target.own_system, link.target.own_component) == (
                7,
                255,
                190,
            )
            assert not info.signed
        assert vehicle.counters().packets_accepted > 0


def test_connect_over_tcp():
    with (
        LoopbackAutopilot(profile="ardupilot", listen="tcp:127.0.0.1:0") as vehicle,
        connect(vehicle.address, heartbeat_timeout_s=5) as link,
    ):
        assert link.vehicle.firmware == "ardupilot"


def test_no_heartbeat_is_a_link_error_naming_the_url():
    url = f"udpout:127.0.0.1:{free_udp_port()}"
    with pytest.raises(LinkError) as info:  # how soon: bench/timing_checks.py
        connect(url, heartbeat_timeout_s=0.3)
    assert url in str(info.value) and "0.3 s" in str(info.value)
    assert info.value.url == url and info.value.timeout_s == 0.3


def test_tcp_connection_refused_is_a_link_error():
    url = f"tcp:127.0.0.1:{free_tcp_port()}"
    with pytest.raises(LinkError) as info:
        MavlinkLink.open(url)
    assert url in str(info.value)


def test_only_the_expected_system_is_accepted():
    with (
        LoopbackAutopilot(profile="px4", system_id=3) as vehicle,
        pytest.raises(WrongSystemError) as info,
    ):
        connect(vehicle.address, target_system=9, heartbeat_timeout_s=1.5)
    assert info.value.expected_system == 9 and info.value.seen_systems == (3,)
    assert "9" in str(info.value) and "[3]" in str(info.value)


def test_ground_stations_and_non_autopilots_are_skipped():
    port = free_udp_port()
    link = MavlinkLink.open(f"udpin:127.0.0.1:{port}")
    peers = [Peer(port, system=200), Peer(port, system=100, component=154), Peer(port, system=4)]
    try:
        peers[0].heartbeat(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID)
        peers[1].heartbeat(mavlink.MAV_TYPE_GIMBAL, mavlink.MAV_AUTOPILOT_INVALID)
        peers[2].heartbeat(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
        info = link.wait_heartbeat(2.0)
        assert (info.system, info.firmware) == (4, "ardupilot")
    finally:
        for peer in peers:
            peer.close()
        link.close()


def test_gcs_heartbeat_is_sent_at_the_configured_rate_with_our_ids():
    port = free_udp_port()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
    link = MavlinkLink.open(
        f"udpout:127.0.0.1:{port}", heartbeat_rate_hz=20.0, source_system=250, source_component=191
    )
    got = []
    try:
        link.start_heartbeat()
        t0 = time.monotonic()
        while len(got) < 5 and time.monotonic() - t0 < 3.0:
            message = listener.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if message is not None:
                got.append(message)
    finally:
        link.close()
        listener.close()
    # Five within the 3 s loop (20 Hz asked); the rate itself: bench/timing_checks.py.
    assert len(got) == 5
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in got} == {(250, 191)}
    assert {(m.type, m.autopilot) for m in got} == {
        (mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID)
    }
    assert link._heartbeat_thread is None  # close() stopped it


def test_signed_link_talks_to_a_signed_vehicle():
    with LoopbackAutopilot(profile="px4", signing_key=KEY) as vehicle:
        config = SigningConfig(key=KEY, link_id=3)
        with connect(vehicle.address, signing=config, heartbeat_timeout_s=5) as link:
            assert link.vehicle.signed
        assert vehicle.counters().packets_accepted > 0


def test_wrong_key_looks_like_silence_to_a_udp_vehicle():
    # The vehicle drops our packets, so it never learns our address: no heartbeat at all.
    with LoopbackAutopilot(profile="px4", signing_key=KEY) as vehicle:
        with pytest.raises(LinkError) as info:
            connect(vehicle.address, signing=SigningConfig(key=OTHER_KEY), heartbeat_timeout_s=0.5)
        assert "wrong key looks like silence" in str(info.value)
        assert wait_for(lambda: vehicle.counters().rejected_bad_signature > 0)


def test_badly_signed_heartbeats_are_a_signing_error():
    port = free_udp_port()
    link = MavlinkLink.open(f"udpin:127.0.0.1:{port}", signing=SigningConfig(key=KEY))
    peer = Peer(port, system=1, key=OTHER_KEY)
    try:
        for _ in range(3):
            peer.heartbeat()
        with pytest.raises(SigningError) as info:
            link.wait_heartbeat(0.5)
        assert info.value.bad_signatures >= 1
        assert "signature" in str(info.value)
    finally:
        peer.close()
        link.close()


def test_unsigned_heartbeats_are_refused_when_signing_is_required():
    port = free_udp_port()
    link = MavlinkLink.open(f"udpin:127.0.0.1:{port}", signing=SigningConfig(key=KEY))
    peer = Peer(port, system=1)
    try:
        peer.heartbeat()
        with pytest.raises(SigningError) as info:
            link.wait_heartbeat(0.5)
        assert info.value.unsigned_rejected >= 1
    finally:
        peer.close()
        link.close()


def test_unsigned_heartbeats_allowed_when_configured():
    port = free_udp_port()
    link = MavlinkLink.open(
        f"udpin:127.0.0.1:{port}", signing=SigningConfig(key=KEY, allow_unsigned=True)
    )
    peer = Peer(port, system=1)
    try:
        peer.heartbeat()
        assert link.wait_heartbeat(2.0).system == 1
    finally:
        peer.close()
        link.close()


def test_a_signing_vehicle_is_noticed_by_an_unsigned_link():
    port = free_udp_port()
    link = MavlinkLink.open(f"udpin:127.0.0.1:{port}")
    peer = Peer(port, system=1, key=KEY)
    try:
        peer.heartbeat()
        info = link.wait_heartbeat(2.0)
        assert info.signed  # so a caller can tell the operator a key is probably needed
    finally:
        peer.close()
        link.close()
