"""FaultyRelay: seeded fault statistics, corruption seen as bad CRC, reordering, a real upload."""

from __future__ import annotations

import itertools
import math
import socket
import threading
import time

import pytest
from loopback_helpers import waypoints

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.loopback import LoopbackAutopilot, VehicleTimings
from mavlink_bridge.loopback.relay import FaultSpec, FaultyRelay


class Endpoints:
    """A plain UDP 'GCS' and 'vehicle' around a relay."""

    def __init__(self) -> None:
        self.vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.vehicle.bind(("127.0.0.1", 0))
        self.gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.gcs.bind(("127.0.0.1", 0))
        for sock in (self.vehicle, self.gcs):
            sock.settimeout(0.3)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)

    @property
    def vehicle_address(self) -> str:
        return f"127.0.0.1:{self.vehicle.getsockname()[1]}"

    def close(self) -> None:
        self.vehicle.close()
        self.gcs.close()


def collect(sock: socket.socket, expected: int, timeout: float = 5.0) -> list[bytes]:
    """Datagrams until `expected` arrived or the link went quiet for the socket's timeout."""
    got: list[bytes] = []
    deadline = time.monotonic() + timeout
    while len(got) < expected and time.monotonic() < deadline:
        try:
            got.append(sock.recv(65535))
        except TimeoutError:
            break
    return got


@pytest.fixture
def endpoints():
    ends = Endpoints()
    yield ends
    ends.close()


def paced_send(ends: Endpoints, relay: FaultyRelay, n: int, chunk: int = 100) -> None:
    """Send `n` numbered datagrams, waiting (bounded) for the relay to take each chunk, so
    the kernel's socket buffers never overflow and every loss is the relay's doing."""
    for start in range(0, n, chunk):
        for i in range(start, min(n, start + chunk)):
            ends.gcs.sendto(i.to_bytes(4, "big") + b"payload", ("127.0.0.1", relay.port))
        deadline = time.monotonic() + 5
        taken = threading.Event()
        while relay.counters("uplink").received < min(n, start + chunk):
            assert time.monotonic() < deadline, "relay stalled"
            taken.wait(0.001)


def test_loss_and_duplication_follow_the_seeded_probabilities(endpoints):
    n, loss, dup = 2000, 0.3, 0.1
    with FaultyRelay("127.0.0.1:0", endpoints.vehicle_address, loss=loss, dup=dup, seed=3) as r:
        got: list[bytes] = []
        reader = threading.Thread(target=lambda: got.extend(collect(endpoints.vehicle, 2 * n)))
        reader.start()
        paced_send(endpoints, r, n)
        reader.join(10)
        counts = r.counters("uplink")
    assert counts.received == n
    sigma = math.sqrt(n * loss * (1 - loss))
    assert abs(counts.dropped - n * loss) < 4 * sigma
    kept = n - counts.dropped
    assert abs(counts.duplicated - kept * dup) < 4 * math.sqrt(kept * dup * (1 - dup))
    assert len(got) == counts.sent == kept + counts.duplicated


def test_same_seed_same_faults_other_seed_other_faults(endpoints):
    def run(seed: int) -> list[int]:
        with FaultyRelay("127.0.0.1:0", endpoints.vehicle_address, loss=0.5, seed=seed) as r:
            got: list[bytes] = []
            reader = threading.Thread(target=lambda: got.extend(collect(endpoints.vehicle, 200)))
            reader.start()
            paced_send(endpoints, r, 200)
            reader.join(10)
            expected = r.counters("uplink").sent
        assert len(got) == expected
        return [int.from_bytes(d[:4], "big") for d in got]

    assert run(11) == run(11)
    assert run(11) != run(12)


def test_reordering_holds_a_packet_until_after_the_next(endpoints):
    # A long hold limit: under CPU load a held packet must still wait for its successor.
    spec = FaultSpec(reorder=0.3, reorder_hold_ms=1000.0)
    with FaultyRelay("127.0.0.1:0", endpoints.vehicle_address, uplink=spec, seed=5) as r:
        endpoints.vehicle.settimeout(1.5)  # the last packet may be held the full second
        received: list[bytes] = []
        reader = threading.Thread(target=lambda: received.extend(collect(endpoints.vehicle, 300)))
        reader.start()
        paced_send(endpoints, r, 300)
        reader.join(10)
        got = [int.from_bytes(d[:4], "big") for d in received]
        counts = r.counters("uplink")
    assert sorted(got) == list(range(300))  # nothing lost or duplicated
    assert counts.reordered > 30
    swaps = sum(1 for a, b in itertools.pairwise(got) if a > b)
    assert swaps >= counts.reordered // 2  # each hold shows up as an inversion
    # a held packet moves back by exactly one slot (it goes right after its successor)
    for i, value in enumerate(got[:-1]):
        if value > got[i + 1]:
            assert value == got[i + 1] + 1


def test_corruption_is_detected_as_bad_crc_by_pymavlink(endpoints):
    sender = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    with FaultyRelay("127.0.0.1:0", endpoints.vehicle_address, corrupt=1.0, seed=1) as r:
        for i in range(50):
            frame = mavlink.MAVLink_mission_request_int_message(1, 1, i, 0).pack(sender)
            endpoints.gcs.sendto(frame, ("127.0.0.1", r.port))
        got = collect(endpoints.vehicle, 50)
        assert r.counters("uplink").corrupted == 50
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    decoded, bad_crc = 0, 0
    for datagram in got:
        for message in parser.parse_buffer(datagram) or []:
            if message.get_type() == "MISSION_REQUEST_INT":
                decoded += 1
            elif message.get_type() == "BAD_DATA" and "CRC" in message.reason:
                bad_crc += 1
        parser.buf, parser.buf_index = bytearray(), 0  # each datagram stands alone
    assert len(got) == 50
    # Nothing corrupted gets through as a valid message. Most are bad CRC; the rest became
    # bad prefixes, short frames or (magic byte flipped to MAVLink 1) unknown message ids.
    assert decoded == 0
    assert bad_crc >= 15


def test_directions_have_their_own_faults_and_delay(endpoints):
    relay = FaultyRelay(
        "127.0.0.1:0", endpoints.vehicle_address,
        uplink=FaultSpec(delay_ms=80.0), downlink=FaultSpec(loss=1.0),
    )  # fmt: skip
    with relay:
        start = time.monotonic()
        endpoints.gcs.sendto(b"up", ("127.0.0.1", relay.port))
        data, relay_addr = endpoints.vehicle.recvfrom(100)
        assert data == b"up" and time.monotonic() - start >= 0.075
        endpoints.vehicle.sendto(b"down", relay_addr)
        assert collect(endpoints.gcs, 1, timeout=0.5) == []
        assert relay.counters("downlink").dropped == 1


def test_rejects_bad_probabilities():
    with pytest.raises(ValueError):
        FaultyRelay("127.0.0.1:0", "127.0.0.1:1", loss=1.5)
    with pytest.raises(ValueError):
        FaultSpec(delay_ms=-1)


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_lossy_relay_in_front_of_the_loopback_vehicle(profile, raw_gcs):
    """A scripted GCS that re-sends its COUNT (the vehicle re-requests items) gets the whole
    mission through 20 % loss with duplicates and reordering in both directions."""
    items = waypoints(30)
    fast = VehicleTimings(request_interval_s=0.05, transfer_timeout_s=5.0)
    with LoopbackAutopilot(profile, timings=fast) as vehicle, FaultyRelay(
        "127.0.0.1:0", f"127.0.0.1:{vehicle.port}", loss=0.2, dup=0.05, reorder=0.05, seed=9
    ) as relay:
        gcs = raw_gcs(relay.port)
        deadline = time.monotonic() + 20
        started = False
        last_seq = -1
        acked = False
        gcs.mav.mission_count_send(1, 1, len(items), 0)
        while time.monotonic() < deadline:
            msg = gcs.recv(("MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"), 0.25)
            if msg is None:
                if not started:
                    gcs.mav.mission_count_send(1, 1, len(items), 0)  # the COUNT was lost
                elif last_seq == len(items) - 1 and not vehicle.busy:
                    break  # the final ACK was lost; the vehicle finished (checked below)
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type == 0:
                    acked = True
                    break
                continue  # INVALID_SEQUENCE for a duplicate: ArduPilot carries on
            started = True
            last_seq = msg.seq
            gcs.send_item(items[msg.seq])
        assert acked or last_seq == len(items) - 1
        stored = vehicle.stored(0)
        assert len(stored) == len(items)
        assert [i.x for i in stored[1:]] == [i.x for i in items[1:]]
        assert relay.counters("uplink").dropped > 0 and relay.counters("downlink").dropped > 0


def test_relay_process_mode_forwards_a_heartbeat(raw_gcs):
    import os
    import subprocess
    import sys
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    with LoopbackAutopilot("px4") as vehicle:
        proc = subprocess.Popen(
            [sys.executable, "-m", "mavlink_bridge.loopback.relay", "--listen", "127.0.0.1:0",
             "--forward", f"127.0.0.1:{vehicle.port}", "--dup", "0.1", "--seed", "3"],
            stdout=subprocess.PIPE, text=True, cwd=repo,
            env=dict(os.environ, PYTHONPATH=str(repo), MAVLINK20="1"),
        )  # fmt: skip
        try:
            line = proc.stdout.readline()
            assert line.startswith("relaying "), line
            port = int(line.split()[1])
            hb = raw_gcs(port).hello(timeout=5)
            assert hb is not None and hb.autopilot == 12
        finally:
            proc.terminate()
            assert proc.wait(timeout=10) == 0


def test_relay_learns_a_vehicle_that_sends_first():
    """ArduPilot SITL's ``udpclient:`` serial ports send to a fixed port from an ephemeral
    one: with forward_to=None the relay listens there and answers whoever sent."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        vehicle_port = probe.getsockname()[1]
    ends = Endpoints()
    try:
        with FaultyRelay("127.0.0.1:0", None, vehicle_listen=vehicle_port) as relay:
            ends.gcs.sendto(b"before", ("127.0.0.1", relay.port))  # nowhere to go yet
            time.sleep(0.1)
            ends.vehicle.sendto(b"hello from the vehicle", ("127.0.0.1", vehicle_port))
            assert collect(ends.gcs, 1) == [b"hello from the vehicle"]
            ends.gcs.sendto(b"gcs", ("127.0.0.1", relay.port))
            assert collect(ends.vehicle, 1) == [b"gcs"]  # "before" went nowhere
            assert relay.counters("uplink").sent == 1
    finally:
        ends.close()
