"""MAVLink fuzzing over real UDP on 127.0.0.1: the loopback autopilot and our client under fire.

Frames (seeded, `FrameMaker`):

- ``noise`` - frames that must change nothing: random bytes, a valid frame with a wrong CRC,
  truncated frames, unknown message ids, mission traffic addressed to another system or
  component; with signing also unsigned frames, frames signed with another key and replays
  (a genuine frame sent twice, or an old timestamp on the owner's stream).
- ``hostile`` - well-formed, correctly addressed frames from a second ground station (system 254)
  that try to break the transfer: MISSION_COUNT of 0, of 65535 and random, MISSION_ITEM_INT with
  NaN / inf fields, items for the wrong mission type, out-of-range sequence numbers, stray ACKs,
  requests, clears and set-currents, and valid frames of random message types with random
  payloads. Every item it sends is corrupt (NaN / inf altitude or an infinite param), so no
  upload of its own can complete: whatever the vehicle stores must come from our client.
- ``spoof`` (client side) - frames sent straight to our client's UDP port while it uploads,
  claiming to come from the vehicle: early / random MISSION_ACKs, requests for out-of-range
  seqs, MISSION_COUNTs and NaN items during the readback, frames for the wrong mission type.

Cases (``--quick`` for CI, the default long mode for the figures):

1. ``vehicle-idle``: frames into an idle loopback autopilot (px4 / ardupilot, signed / unsigned);
   then its loop thread must be alive and it must still answer a heartbeat and an upload.
2. ``vehicle-upload``: frames into the autopilot while our client uploads (and verifies) missions.
3. ``client-upload``: frames into our client's port while it uploads.

Properties checked per case: no crash (the autopilot's loop thread is alive with no stored error,
every client failure is a typed `BridgeError`), no corrupted item accepted (after a reported
success the vehicle's stored mission equals the sent one item for item - checked independently of
the client's own verify), a consistent store (sampled throughout: numbered 0..n-1, right type,
finite; PX4's mission is always the old plan, the new plan or empty - never a mix), and for noise
no effect at all (every upload succeeds). Counts: frames sent per category, the autopilot's
rejection counters, client outcomes.

Known and recorded, not a violation: a vehicle impersonated to our client without signing
(``client-upload`` / ``spoof`` / unsigned) can make the client give up a transfer the real PX4
still runs; PX4 keeps the first MISSION_COUNT when item 0 never came, so the client's next plan
can be stored cut to that count. The client reports that upload as failed (a typed error, never a
success); the store-consistency column shows how often it happened. Signing prevents it.

    python bench/fuzz_mavlink.py              # long mode (about 10 minutes on 2 shared cores)
    python bench/fuzz_mavlink.py --quick      # CI (tests/hardening/test_mavlink_fuzz.py)

Writes ``bench/results/fuzz_mavlink.{json,md}`` (``--out DIR``).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import random
import select
import socket
import struct
import sys
import threading
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

from _bridge_bench import make_mission, stored_matches, wait_idle
from _results import RESULTS, write_results

from mavlink_bridge import BridgeError, SigningConfig, TransferConfig, connect, upload_mission
from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.loopback import LoopbackAutopilot, VehicleTimings
from mavlink_bridge.loopback.link import signing_timestamp_now
from missions.items import MissionItem

PROFILES = ("px4", "ardupilot")
KEY = bytes(range(7, 39))
OTHER_KEY = bytes(range(100, 132))
VEHICLE = (1, 1)
GCS = (255, mavlink.MAV_COMP_ID_MISSIONPLANNER)  # our client's ids (connect's defaults)
HOSTILE = (254, mavlink.MAV_COMP_ID_MISSIONPLANNER)
_MISSION_IDS = (
    mavlink.MAVLINK_MSG_ID_MISSION_COUNT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT, mavlink.MAVLINK_MSG_ID_MISSION_ACK,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST, mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL,
    mavlink.MAVLINK_MSG_ID_MISSION_SET_CURRENT, mavlink.MAVLINK_MSG_ID_MISSION_ITEM,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST, mavlink.MAVLINK_MSG_ID_COMMAND_LONG,
)  # fmt: skip
_KNOWN_IDS = tuple(sorted(mavlink.mavlink_map))
_BAD_FLOATS = (math.nan, math.inf, -math.inf)


# -- frames ------------------------------------------------------------------------------------


def _crc(frame_without_crc: bytes, msgid: int) -> bytes:
    crc = mavlink.x25crc(frame_without_crc[1:])
    extra = mavlink.mavlink_map[msgid].crc_extra if msgid in mavlink.mavlink_map else 0
    crc.accumulate(bytes([extra]))
    return struct.pack("<H", crc.crc)


def raw_frame(msgid: int, payload: bytes, *, src: tuple[int, int], seq: int = 0,
              good_crc: bool = True) -> bytes:
    """A MAVLink 2 frame built byte by byte (any id, any payload; CRC right or wrong)."""
    header = struct.pack("<BBBBBBB", 0xFD, len(payload), 0, 0, seq & 0xFF, src[0], src[1])
    body = header + struct.pack("<I", msgid)[:3] + payload
    crc = _crc(body, msgid)
    if not good_crc:
        crc = bytes([crc[0] ^ 0x5A, crc[1]])
    return body + crc


class FrameMaker:
    """Seeded frame generator.

    Parameters
    ----------
    rng : random.Random
    signed : bool
        The vehicle requires signing: noise includes unsigned, wrongly signed and replayed frames.
    """

    def __init__(self, rng: random.Random, *, signed: bool) -> None:
        self.rng = rng
        self.signed = signed
        # A correctly keyed sender for the frames that must still be refused (replays) and
        # senders with no key / the wrong key.
        self._keyed = self._mav(HOSTILE, KEY)
        self._unkeyed = self._mav(HOSTILE, None)
        self._wrong = self._mav(HOSTILE, OTHER_KEY)
        # With signing on, the second ground station and the fake vehicle have no key (they
        # sign with another one): everything they send must be refused.
        self._hostile = self._mav(HOSTILE, OTHER_KEY if signed else None)
        self._vehicle = self._mav(VEHICLE, OTHER_KEY if signed else None)
        self._old_owner = self._mav(GCS, KEY)
        self._old_owner.signing.timestamp = signing_timestamp_now() - 10 * 60 * 100_000

    @staticmethod
    def _mav(src, key):
        mav = mavlink.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
        if key is not None:
            mav.signing.secret_key = key
            mav.signing.sign_outgoing = True
            mav.signing.link_id = 0
            mav.signing.timestamp = signing_timestamp_now()
        return mav

    # Messages with arbitrary fields; `to` is the (system, component) they address.
    def _mission_message(self, to: tuple[int, int], *, item_bad: bool = True):
        rng = self.rng
        kind = rng.randrange(9)
        mtype = rng.choice((0, 0, 0, 1, 2, 3, 7, 255))
        seq = rng.choice((0, 1, 2, 5, 99, 1000, 65534, 65535))
        if kind == 0:
            count = rng.choice((0, 65535, 1, 2, 3, 10, 725, 2001, rng.randrange(65536)))
            return mavlink.MAVLink_mission_count_message(*to, count, mtype)
        if kind in (1, 2):
            return self._item(to, seq, mtype, bad=item_bad)
        if kind == 3:
            return mavlink.MAVLink_mission_request_int_message(*to, seq, mtype)
        if kind == 4:
            return mavlink.MAVLink_mission_ack_message(*to, rng.randrange(256), mtype)
        if kind == 5:
            return mavlink.MAVLink_mission_request_list_message(*to, mtype)
        if kind == 6:
            return mavlink.MAVLink_mission_clear_all_message(*to, mtype)
        if kind == 7:
            return mavlink.MAVLink_mission_set_current_message(*to, seq)
        return mavlink.MAVLink_command_long_message(
            *to, rng.choice((224, 176, 400, 512, 520, 20, rng.randrange(65536))), 0,
            *(rng.choice((0.0, 1.0, -1.0, 1e9, *_BAD_FLOATS)) for _ in range(7)),
        )  # fmt: skip

    def _item(self, to, seq, mtype, *, bad: bool):
        rng = self.rng
        values = [0.0, rng.uniform(0, 5), 0.0, math.nan, 10.0]  # p1..p4, z
        if bad:
            # z NaN / inf, or an infinite param: no MissionItem can hold it, no vehicle stores it.
            if rng.random() < 0.5:
                values[4] = rng.choice(_BAD_FLOATS)
            else:
                values[rng.randrange(4)] = rng.choice((math.inf, -math.inf))
        return mavlink.MAVLink_mission_item_int_message(
            *to, seq, rng.choice((6, 3, 0, 2, 1, 99)), rng.choice((16, 22, 21, 5001, 0, 65535)),
            rng.randrange(3), rng.randrange(3), *values[:4],
            rng.randrange(-(2**31), 2**31), rng.randrange(-(2**31), 2**31), values[4], mtype,
        )  # fmt: skip

    def _random_payload(self, src) -> bytes:
        msgid = self.rng.choice(_KNOWN_IDS)
        size = mavlink.mavlink_map[msgid].unpacker.size
        return raw_frame(msgid, self.rng.randbytes(self.rng.randint(1, size)), src=src)

    def noise(self) -> tuple[str, bytes]:
        """A frame the vehicle (or client) must reject or ignore."""
        rng = self.rng
        choices = ["random_bytes", "bad_crc", "truncated", "unknown_id", "wrong_target"]
        if self.signed:
            choices += ["unsigned", "wrong_key", "replay", "old_timestamp"]
        kind = rng.choice(choices)
        if kind == "random_bytes":
            data = rng.randbytes(rng.randint(1, 280))
            if rng.random() < 0.3:
                data = b"\xfd" + data  # looks like the start of a frame
            return kind, data
        if kind == "bad_crc":
            msgid = rng.choice(_MISSION_IDS)
            size = mavlink.mavlink_map[msgid].unpacker.size
            return kind, raw_frame(msgid, rng.randbytes(size), src=HOSTILE, good_crc=False)
        if kind == "truncated":
            frame = self._mission_message(VEHICLE).pack(self._hostile)
            return kind, frame[: rng.randint(1, len(frame) - 1)]
        if kind == "unknown_id":
            msgid = rng.choice((rng.randrange(1 << 24), 0xFFFFFF, 60000, 299))
            while msgid in mavlink.mavlink_map:
                msgid = rng.randrange(1 << 24)
            return kind, raw_frame(msgid, rng.randbytes(rng.randint(0, 60)), src=HOSTILE)
        if kind == "wrong_target":
            to = rng.choice(((2, 1), (77, 1), (1, 2), (1, 154), (254, 190), (255, 1)))
            # With signing, from a key holder: right signature, still not for this vehicle.
            sender = self._keyed if self.signed else self._hostile
            return kind, self._mission_message(to, item_bad=False).pack(sender)
        if kind == "unsigned":
            return kind, self._mission_message(VEHICLE, item_bad=False).pack(self._unkeyed)
        if kind == "wrong_key":
            return kind, self._mission_message(VEHICLE, item_bad=False).pack(self._wrong)
        if kind == "old_timestamp":
            # A frame captured ten minutes ago on our client's own stream.
            return kind, mavlink.MAVLink_mission_clear_all_message(*VEHICLE, 0).pack(
                self._old_owner
            )
        # replay: the sender's previous genuine frame again (a harmless heartbeat the first
        # time; its exact bytes the second time, which must be refused).
        return kind, self._last_genuine()

    def _last_genuine(self) -> bytes:
        frame = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(self._keyed)
        self._pending_replay = frame
        return frame

    def hostile(self) -> tuple[str, bytes]:
        """A well-formed frame from the second ground station, addressed to the vehicle."""
        if self.rng.random() < 0.15:
            return "random_payload", self._random_payload(HOSTILE)
        message = self._mission_message(VEHICLE)
        return f"hostile_{message.get_type().lower()}", message.pack(self._hostile)

    def spoof(self) -> tuple[str, bytes]:
        """A frame to our client claiming to be the vehicle."""
        rng = self.rng
        if rng.random() < 0.4:
            kind, data = self.noise()
            if kind in ("wrong_target", "truncated", "unsigned", "wrong_key"):
                # Aimed at the client instead: another GCS's traffic, or from another system.
                to = rng.choice(((77, 190), (255, 1), (1, 1)))
                message = self._mission_message(to, item_bad=False)
                mav = rng.choice((self._hostile, self._vehicle))
                if mav is self._vehicle and to[0] == GCS[0] and to[1] in (0, GCS[1]):
                    mav = self._hostile
                data = message.pack(mav)
                kind = "other_system" if mav is self._hostile else "other_target"
            return kind, data
        message = self._mission_message(GCS, item_bad=rng.random() < 0.7)
        return f"spoof_{message.get_type().lower()}", message.pack(self._vehicle)


# -- the injector ------------------------------------------------------------------------------


class Injector:
    """A thread sending frames from its own UDP socket to one port, draining any replies."""

    def __init__(self, port: int, make, *, interval_s: float, limit: int) -> None:
        self._port = port
        self._make = make
        self._interval_s = interval_s
        self._limit = limit
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fuzz-injector", daemon=True)
        self.sent: dict[str, int] = {}
        self.replies = 0
        self.error: BaseException | None = None
        self.replay_pending: bytes | None = None

    @property
    def total(self) -> int:
        return sum(self.sent.values())

    def start(self) -> Injector:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.ident is not None:  # also used unstarted, as a plain sender
            self._thread.join(10.0)
        self._sock.close()

    def _send(self, kind: str, data: bytes) -> None:
        self._sock.sendto(data, ("127.0.0.1", self._port))
        self.sent[kind] = self.sent.get(kind, 0) + 1

    def _run(self) -> None:
        try:
            while not self._stop.is_set() and self.total < self._limit:
                kind, data = self._make()
                self._send(kind, data)
                if kind == "replay":
                    self._send("replay", data)  # the second copy is the replay
                while select.select([self._sock], [], [], 0)[0]:
                    self._sock.recv(65535)
                    self.replies += 1
                self._stop.wait(self._interval_s)
        except BaseException as exc:  # reported by the case, never silently lost
            self.error = exc


# -- checks ------------------------------------------------------------------------------------


def _finite(item: MissionItem) -> bool:
    return math.isfinite(item.z) and not any(math.isinf(p) for p in item.params)


def _plain(items) -> tuple:
    return tuple(replace(i, current=0) for i in items)


class StoreMonitor:
    """Records every state of the vehicle's store (each write, exactly) and checks it.

    The store's three write methods are wrapped on this one vehicle, so no state is missed
    between samples; each is checked when it is made: numbered 0..n-1, of the right type, no
    non-finite value, and for PX4 a whole plan (old, one being uploaded, or empty) or, for
    ArduPilot (which writes item by item), items that some uploaded plan has at that seq.
    """

    def __init__(self, vehicle: LoopbackAutopilot, profile: str) -> None:
        self._vehicle = vehicle
        self._profile = profile
        self._store = vehicle._store
        self.allowed: list[tuple] = [_plain(vehicle.stored(0))]
        self.history: list[tuple[float, tuple]] = [(time.monotonic(), self.allowed[0])]
        self.samples = 0
        self.problems: list[str] = []
        self._lock = threading.Lock()
        self._originals = {}

    def expect(self, items) -> None:
        """`items` (as the vehicle will store them) may appear from now on."""
        with self._lock:
            self.allowed.append(_plain(items))

    def since(self, t: float) -> list[tuple]:
        """Mission states recorded at or after monotonic time `t` (and the one in force then)."""
        with self._lock:
            before = [snap for stamp, snap in self.history if stamp < t][-1:]
            return before + [snap for stamp, snap in self.history if stamp >= t]

    def start(self) -> StoreMonitor:
        for name in ("replace_items", "truncate", "write_item"):
            original = getattr(self._store, name)
            self._originals[name] = original

            def wrapped(*args, _original=original, **kwargs):
                result = _original(*args, **kwargs)
                self.check()
                return result

            setattr(self._store, name, wrapped)
        return self

    def stop(self) -> None:
        for name in self._originals:
            delattr(self._store, name)  # the instance attribute: back to the class method
        self.check()

    def check(self) -> None:
        self.samples += 1
        problems = []
        for kind in (0, 1, 2):
            stored = self._vehicle.stored(kind)
            if [i.seq for i in stored] != list(range(len(stored))):
                problems.append(f"type {kind}: misnumbered {[i.seq for i in stored]}")
            if any(i.mission_type != kind for i in stored):
                problems.append(f"type {kind}: an item of another type")
            if not all(_finite(i) for i in stored):
                problems.append(f"type {kind}: a non-finite item was stored")
        stored = _plain(self._vehicle.stored(0))
        with self._lock:
            allowed = list(self.allowed)
            if stored != self.history[-1][1]:
                self.history.append((time.monotonic(), stored))
        if self._profile == "px4":
            # PX4 swaps in a complete new plan atomically: old, new or cleared, never a mix.
            if stored and stored not in allowed:
                problems.append(f"px4 stored a mixed or foreign plan of {len(stored)} items")
        else:
            # ArduPilot writes item by item: each item (past its home) is one some plan had.
            for item in stored[1:]:
                if not any(len(a) > item.seq and a[item.seq] == item for a in allowed):
                    problems.append(f"ardupilot seq {item.seq} is from no uploaded plan")
                    break
        if problems and len(self.problems) < 20:
            self.problems.extend(problems[: 20 - len(self.problems)])


def _ardupilot_stored_view(mission, vehicle_home_item):
    from _bridge_bench import _ardupilot_view

    items = mission.for_firmware("ardupilot").items
    return (vehicle_home_item, *(_ardupilot_view(i) for i in items[1:]))


def _expected_store(profile: str, mission, vehicle: LoopbackAutopilot):
    if profile == "px4":
        return mission.for_firmware("px4").items
    from mavlink_bridge.loopback.transfer import home_item

    return _ardupilot_stored_view(mission, home_item(vehicle._vehicle.home()))


def _alive(vehicle: LoopbackAutopilot) -> bool:
    return vehicle.alive and vehicle.error is None


def _timings(profile: str) -> VehicleTimings:
    # The firmware's own re-request interval, a shorter give-up so a trial that the hostile
    # sender derailed does not hold the next one for 5-8 s.
    interval = 0.25 if profile == "px4" else 1.0
    return VehicleTimings(request_interval_s=interval, transfer_timeout_s=3.0)


# Spec-like patience (a loaded CI machine must not turn noise into timeouts), shorter grace.
_CLIENT = TransferConfig(timeout_s=1.0, item_timeout_s=0.25, max_retries=5,
                         statustext_grace_s=0.1, not_ready_timeout_s=1.0)


def _upload_trials(profile, vehicle, link, trials, monitor, outcomes, rng_variant) -> None:
    """`trials` uploads of 3-20 items; a success must be matched by the vehicle's store."""
    for trial in range(trials):
        wait_idle(vehicle, 6.0)
        mission = make_mission(3 + (trial * 7) % 18, variant=rng_variant + trial)
        if monitor is not None:
            monitor.expect(_expected_store(profile, mission, vehicle))
        started = time.monotonic()
        try:
            result = upload_mission(link, mission, verify=True, config=_CLIENT)
        except BridgeError as exc:
            outcomes[type(exc).__name__] = outcomes.get(type(exc).__name__, 0) + 1
            continue
        except Exception as exc:  # not typed: a client crash
            outcomes["crash"] = outcomes.get("crash", 0) + 1
            outcomes.setdefault("crash_details", []).append(repr(exc)[:300])
            continue
        stored = vehicle.stored(0)
        if result.verified and stored_matches(profile, mission, stored):
            outcomes["success"] = outcomes.get("success", 0) + 1
        elif monitor is not None and any(
            stored_matches(profile, mission, snap) for snap in monitor.since(started)
        ):
            # The plan was stored as reported, then the second GCS changed it (a MISSION_COUNT
            # or CLEAR_ALL it may send, unsigned, to an idle vehicle): not a false success.
            outcomes["success"] = outcomes.get("success", 0) + 1
            outcomes["changed_after_success"] = outcomes.get("changed_after_success", 0) + 1
        else:
            outcomes["false_success"] = outcomes.get("false_success", 0) + 1


def _round_trip(link, limit_s: float = 5.0) -> bool:
    """Ask the vehicle for its mission count and wait for the answer (a MISSION_COUNT, or a
    MISSION_ACK if it is busy), re-asking each second (UDP may drop the request). False if
    nothing came within `limit_s` (the caller goes on; the row records it)."""
    deadline = time.monotonic() + limit_s
    asked = -math.inf
    while time.monotonic() < deadline:
        if time.monotonic() - asked > 1.0:
            link.send(mavlink.MAVLink_mission_request_list_message(*VEHICLE, 0))
            asked = time.monotonic()
        message = link.recv(0.2)
        if message is None or message.get_srcSystem() != VEHICLE[0]:
            continue
        name = message.get_type()
        if name == "MISSION_COUNT":
            # End the download we started: PX4 stays busy until it times out otherwise.
            link.send(mavlink.MAVLink_mission_ack_message(*VEHICLE, 0, 0))
            return True
        if name == "MISSION_ACK":
            return True
    return False


def _still_works(vehicle: LoopbackAutopilot, signed: bool) -> bool:
    """A fresh client hears a heartbeat and uploads a 3-item mission that is stored exactly."""
    wait_idle(vehicle, 6.0)
    signing = SigningConfig(key=KEY) if signed else None
    try:
        with connect(vehicle.address, heartbeat_timeout_s=5.0, signing=signing,
                     source_system=250) as link:
            mission = make_mission(3, variant=999)
            result = upload_mission(link, mission, verify=True, config=_CLIENT)
    except BridgeError:
        return False
    return result.verified and stored_matches(vehicle.profile, mission, vehicle.stored(0))


def _client_counts(link) -> dict:
    """What our client's pymavlink parser refused (bad CRC / framing, signatures)."""
    mav = link._conn.mav
    return {
        "receive_errors": int(mav.total_receive_errors),
        "bad_signatures": int(mav.signing.badsig_count),
        "unsigned_refused": int(mav.signing.unsigned_count),
        "packets_received": int(mav.total_packets_received),
    }


def _delta(before, after) -> dict:
    return {k: v - getattr(before, k) for k, v in asdict(after).items()}


@dataclass(frozen=True, kw_only=True)
class Case:
    name: str  # vehicle-idle / vehicle-upload / client-upload
    profile: str
    signed: bool
    kind: str  # noise / hostile / spoof
    frames: int
    trials: int


def run_case(case: Case, seed: int) -> dict:
    """One case; returns its result row (see the module docstring)."""
    rng = random.Random(f"{seed}:{case.name}:{case.profile}:{case.signed}:{case.kind}")
    maker = FrameMaker(rng, signed=case.signed)
    make = {"noise": maker.noise, "hostile": maker.hostile, "spoof": maker.spoof}[case.kind]
    key = KEY if case.signed else None
    outcomes: dict = {}
    t0 = time.perf_counter()
    # udp_peers "all": the second ground station and our client share the vehicle like two
    # GCSs behind a router; with "last" a well-formed hostile frame would steal the replies.
    with LoopbackAutopilot(case.profile, signing_key=key, timings=_timings(case.profile),
                           heartbeat_hz=5.0, udp_peers="all") as vehicle:
        signing = SigningConfig(key=KEY) if case.signed else None
        with connect(vehicle.address, heartbeat_timeout_s=5.0, signing=signing) as link:
            # A first plan, so there is an "old" mission to keep or replace.
            _upload_trials(case.profile, vehicle, link, 1, None, {}, 500)
            before = vehicle.counters()
            client_before = _client_counts(link)
            monitor = StoreMonitor(vehicle, case.profile).start()
            if case.name == "client-upload":
                port = link._conn.port.getsockname()[1]
            else:
                port = vehicle.port
            interval = 0.0005 if case.name == "vehicle-idle" else 0.002
            injector = Injector(port, make, interval_s=interval, limit=case.frames).start()
            if case.name == "vehicle-idle":
                deadline = time.monotonic() + 120
                while injector.total < case.frames and time.monotonic() < deadline:
                    time.sleep(0.01)
            else:
                while injector.total < case.frames:
                    _upload_trials(case.profile, vehicle, link, case.trials, monitor, outcomes,
                                   rng.randrange(10**4))
                    if injector.error is not None:
                        break
            injector.stop()
            # Round trip so the vehicle has processed every frame before counters are read
            # (and before the after-check uploads): its socket queue is FIFO across senders,
            # so an answer to a request sent now comes after every injected frame. On a
            # loaded machine the vehicle thread can lag the injector by many frames.
            barrier = _round_trip(link)
            wait_idle(vehicle, 6.0)
            monitor.stop()
            after = vehicle.counters()
            client_counts = {k: v - client_before[k] for k, v in _client_counts(link).items()}
            beat = link._heartbeat_thread
            client_alive = beat is not None and beat.is_alive()
        alive = _alive(vehicle)
        works = alive and _still_works(vehicle, case.signed)
        alive_after = _alive(vehicle)
    counters = _delta(before, after)
    rejected = sum(v for k, v in counters.items() if k not in ("packets_accepted", "send_errors"))
    uploads = sum(v for k, v in outcomes.items()
                  if k not in ("crash_details", "changed_after_success"))
    return {
        "case": case.name,
        "profile": case.profile,
        "signed": case.signed,
        "kind": case.kind,
        "frames_sent": injector.total,
        "frames_by_kind": dict(sorted(injector.sent.items())),
        "replies_to_injector": injector.replies,
        "vehicle_counters": counters,
        "vehicle_rejected": rejected,
        "client_counters": client_counts,
        "uploads": uploads,
        "outcomes": outcomes,
        "client_crashes": outcomes.get("crash", 0),
        "false_successes": outcomes.get("false_success", 0),
        "vehicle_alive": alive and alive_after,
        "client_heartbeat_alive": client_alive,
        "vehicle_still_works": works,
        "store_samples": monitor.samples,
        "store_problems": monitor.problems,
        "injector_error": repr(injector.error) if injector.error else None,
        "round_trip_before_counters": barrier,
        "seconds": time.perf_counter() - t0,
    }


def cases(quick: bool) -> list[Case]:
    """The case matrix: every case x profile x signing x frame kind that applies."""
    frames = {"vehicle-idle": 300, "vehicle-upload": 150, "client-upload": 150} if quick else {
        "vehicle-idle": 20000, "vehicle-upload": 4000, "client-upload": 3000}
    trials = 2 if quick else 5
    out = []
    for profile in PROFILES:
        for signed in (False, True):
            for name, kinds in (("vehicle-idle", ("noise", "hostile")),
                                ("vehicle-upload", ("noise", "hostile")),
                                ("client-upload", ("noise", "spoof"))):
                for kind in kinds:
                    out.append(Case(name=name, profile=profile, signed=signed, kind=kind,
                                    frames=frames[name], trials=trials))
    return out


def violations(row: dict) -> list[str]:
    """What in `row` breaks a property (empty: all held)."""
    bad = []
    if row["client_crashes"]:
        bad.append(f"{row['client_crashes']} client crashes {row['outcomes'].get('crash_details')}")
    if row["false_successes"]:
        bad.append(f"{row['false_successes']} false successes")
    if not row["vehicle_alive"]:
        bad.append("vehicle loop thread died")
    if not row["client_heartbeat_alive"]:
        bad.append("our client's heartbeat thread died")
    if not row["vehicle_still_works"]:
        bad.append("vehicle no longer answers a heartbeat / upload")
    # A vehicle impersonated to our client (no signing) can make the client abandon a transfer
    # the real vehicle still runs; PX4 may then complete it with the client's next plan cut to
    # the first count (a prefix). The client reports that upload as failed (typed), so this is
    # recorded ("desync") rather than a violation; with signing it must never happen.
    spoofed = row["case"] == "client-upload" and row["kind"] == "spoof" and not row["signed"]
    if row["store_problems"] and not spoofed:
        bad.append(f"store: {row['store_problems'][:3]}")
    if row["injector_error"]:
        bad.append(f"injector: {row['injector_error']}")
    # Noise must change nothing; with signing every hostile or spoofed frame (no key) is noise.
    harmless = row["kind"] == "noise" or row["signed"]
    if harmless and row["uploads"] and row["outcomes"].get("success", 0) != row["uploads"]:
        bad.append(f"noise disturbed uploads: {row['outcomes']}")
    if harmless and row["outcomes"].get("changed_after_success"):
        bad.append("the store changed with nobody entitled to change it")
    return bad


def client_rejected(row: dict) -> int:
    """Frames our client's parser refused during the case."""
    c = row["client_counters"]
    return c["receive_errors"] + c["bad_signatures"] + c["unsigned_refused"]


def _markdown(rows: list[dict], note: str) -> str:
    lines = [
        "# MAVLink fuzzing",
        "",
        note,
        "",
        "| case | profile | signed | kind | frames sent | rejected (vehicle / client) | uploads ok "
        "| typed failures | crashes | false ok | store problems | still works |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        failures = ", ".join(
            f"{k} {v}" for k, v in sorted(r["outcomes"].items())
            if k not in ("success", "crash", "false_success", "crash_details",
                         "changed_after_success")
        ) or "-"  # fmt: skip
        ok = f"{r['outcomes'].get('success', 0)}/{r['uploads']}" if r["uploads"] else "-"
        lines.append(
            f"| {r['case']} | {r['profile']} | {'yes' if r['signed'] else 'no'} | "
            f"{r['kind']} | {r['frames_sent']} | {r['vehicle_rejected']} / {client_rejected(r)} "
            f"| {ok} "
            f"| {failures} | {r['client_crashes'] + (0 if r['vehicle_alive'] else 1)} "
            f"| {r['false_successes']} | {len(r['store_problems'])} "
            f"| {'yes' if r['vehicle_still_works'] else 'NO'} |"
        )
    return "\n".join(lines) + "\n"


def run(quick: bool, seed: int, out: Path | None, only: str | None = None) -> dict:
    rows = []
    t0 = time.perf_counter()
    for case in cases(quick):
        if only and case.name != only:
            continue
        row = run_case(case, seed)
        row["violations"] = violations(row)
        rows.append(row)
        sys.stderr.write(
            f"{case.name} {case.profile} signed={case.signed} {case.kind}: "
            f"{row['frames_sent']} frames, {row['vehicle_rejected']} rejected, "
            f"uploads {row['outcomes']}, violations {row['violations']}\n"
        )
    data = {
        "benchmark": "fuzz_mavlink",
        "quick": quick,
        "seed": seed,
        "python": platform.python_version(),
        "seconds": time.perf_counter() - t0,
        "rows": rows,
        "total_frames": sum(r["frames_sent"] for r in rows),
        "total_vehicle_rejected": sum(r["vehicle_rejected"] for r in rows),
        "total_uploads": sum(r["uploads"] for r in rows),
        "total_crashes": sum(r["client_crashes"] + (0 if r["vehicle_alive"] else 1)
                             for r in rows),
        "total_false_successes": sum(r["false_successes"] for r in rows),
        "total_violations": sum(len(r["violations"]) for r in rows),
    }
    if out is not None:
        note = (
            f"Seed {seed}. Frames over real UDP on 127.0.0.1 into the loopback autopilot (idle and "
            "during our client's uploads) and into our client's port; 'vehicle rejected' sums the "
            "autopilot's bad CRC / bad data / truncated / unknown / signing counters. Total "
            f"{data['total_frames']} frames, {data['total_uploads']} uploads, "
            f"{data['total_crashes']} crashes, {data['total_false_successes']} false successes."
        )
        write_results(out, "fuzz_mavlink", data, _markdown(rows, note))
    return data


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small seeded run for CI")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--only", choices=("vehicle-idle", "vehicle-upload", "client-upload"))
    parser.add_argument("--out", type=Path, default=RESULTS)
    args = parser.parse_args(argv)
    data = run(args.quick, args.seed, args.out, args.only)
    sys.stdout.write(_markdown(data["rows"], f"seed {args.seed}"))
    return 1 if data["total_violations"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
