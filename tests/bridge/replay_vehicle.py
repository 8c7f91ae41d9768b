"""A vehicle that answers with what a real autopilot said: a recorded transcript, replayed.

`ReplayVehicle` serves UDP on 127.0.0.1 (connect with ``udpout:127.0.0.1:PORT``). It sends the
recorded vehicle's HEARTBEAT twice a second and answers each mission-protocol message of ours
with the vehicle messages that followed the same request in the recording:

- a request is matched by its kind and key fields (``MISSION_COUNT``: mission type and count;
  ``MISSION_ITEM_INT`` / ``MISSION_REQUEST_INT``: mission type and seq; ``MISSION_ACK``: mission
  type and result; ``COMMAND_LONG``: command and param1; ...), in recorded order per key, so
  our timing and retransmissions do not matter: a request asked again after its recorded
  answers are used up gets the last of them again;
- a recorded request that had no answer before the same request was sent again (a
  retransmission in the recording) is merged with that next one;
- every ``MISSION_ITEM_INT`` we send is compared with the recorded one it is matched with (the
  same seq, in recorded order: a session that uploads twice, e.g. an interrupted upload and
  the previous mission written back, has two items per seq); a difference, or a request the
  recording never saw, is kept in `divergences`.

The answers are the real firmware's bytes as decoded by pymavlink, rebuilt field for field.
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field

from transcript import Entry, Transcript

from mavlink_bridge._mavlink import mavlink

# What a vehicle answers a request with (streamed telemetry and HEARTBEAT are not answers).
ANSWER_TYPES = frozenset(
    {
        "MISSION_REQUEST",
        "MISSION_REQUEST_INT",
        "MISSION_ITEM",
        "MISSION_ITEM_INT",
        "MISSION_COUNT",
        "MISSION_ACK",
        "COMMAND_ACK",
        "STATUSTEXT",
    }
)
# MISSION_CURRENT and HOME_POSITION are streamed; they are answers only to a set-current
# request and to MAV_CMD_REQUEST_MESSAGE.
_SET_CURRENT_KEYS = ("MISSION_SET_CURRENT", "COMMAND_LONG")
# Fields of our MISSION_ITEM_INT that must equal the recording's (targets and `current` vary).
ITEM_FIELDS = (
    "seq", "frame", "command", "autocontinue", "param1", "param2", "param3", "param4",
    "x", "y", "z", "mission_type",
)  # fmt: skip


def request_key(msg: dict) -> tuple | None:
    """The matching key of a GCS message, or None for messages that ask for nothing."""
    kind = msg["mavpackettype"]
    mission_type = msg.get("mission_type", 0)
    if kind == "MISSION_COUNT":
        return (kind, mission_type, msg["count"])
    if kind in ("MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_INT", "MISSION_REQUEST"):
        return (kind, mission_type, msg["seq"])
    if kind in ("MISSION_REQUEST_LIST", "MISSION_CLEAR_ALL"):
        return (kind, mission_type)
    if kind == "MISSION_ACK":
        return (kind, mission_type, msg["type"])
    if kind == "MISSION_SET_CURRENT":
        return (kind, msg["seq"])
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        return (kind, msg["command"], round(float(msg["param1"]), 3))
    return None


@dataclass
class Exchange:
    key: tuple
    request: dict
    answers: list[dict] = field(default_factory=list)


def exchanges(transcript: Transcript) -> list[Exchange]:
    """The recording as (request, answers) pairs, retransmissions merged."""
    result: list[Exchange] = []
    current: Exchange | None = None
    for entry in transcript.entries:
        if entry.direction == "gcs":
            key = request_key(entry.msg)
            if key is None:
                continue
            if current is not None and current.key == key and not current.answers:
                continue  # sent again before any answer: the same exchange
            current = Exchange(key=key, request=entry.msg)
            result.append(current)
        elif current is not None and _is_answer(entry, current):
            current.answers.append(entry.msg)
    return result


def _is_answer(entry: Entry, exchange: Exchange) -> bool:
    if entry.type in ANSWER_TYPES:
        return True
    if entry.type == "HOME_POSITION":  # streamed too; an answer to MAV_CMD_REQUEST_MESSAGE
        return exchange.key[:2] in (("COMMAND_LONG", 512), ("COMMAND_INT", 512))
    return entry.type == "MISSION_CURRENT" and exchange.key[0] in _SET_CURRENT_KEYS


def build_message(msg: dict):
    """A pymavlink message from a transcript dict."""
    kind = msg["mavpackettype"]
    cls = getattr(mavlink, f"MAVLink_{kind.lower()}_message")
    values = []
    for name in cls.fieldnames:
        value = msg[name]
        if isinstance(value, str):
            value = value.encode()
        values.append(value)
    return cls(*values)


def _same_value(a, b) -> bool:
    if isinstance(a, float) or isinstance(b, float):
        fa, fb = float(a), float(b)
        return (math.isnan(fa) and math.isnan(fb)) or fa == fb
    return a == b


class ReplayVehicle:
    """Serve `transcript`'s vehicle side on UDP 127.0.0.1 (see the module doc)."""

    def __init__(self, transcript: Transcript, *, heartbeat_hz: float = 2.0) -> None:
        self.transcript = transcript
        self.queues: dict[tuple, list[Exchange]] = defaultdict(list)
        for exchange in exchanges(transcript):
            self.queues[exchange.key].append(exchange)
        self.last_used: dict[tuple, Exchange] = {}
        heartbeats = [transcript.header.get("heartbeat") or {}]
        heartbeats += [e.msg for e in transcript.of("vehicle", "HEARTBEAT")]
        vehicle = transcript.header["vehicle"]
        self.heartbeat = next(
            (h for h in heartbeats if h.get("autopilot", 8) != mavlink.MAV_AUTOPILOT_INVALID),
            None,
        )
        if self.heartbeat is None:
            raise ValueError("the transcript has no autopilot HEARTBEAT")
        self.divergences: list[str] = []
        self.answered = 0
        self._mav = mavlink.MAVLink(None, srcSystem=vehicle[0], srcComponent=vehicle[1])
        self._mav.robust_parsing = True
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self._period = 1.0 / heartbeat_hz
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._peer: tuple[str, int] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="replay-vehicle", daemon=True)
        self._lock = threading.Lock()

    @property
    def port(self) -> int:
        return int(self._sock.getsockname()[1])

    def __enter__(self) -> ReplayVehicle:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(5)
        self._sock.close()

    def _send(self, msg: dict) -> None:
        if self._peer is None:
            return
        self._sock.sendto(build_message(msg).pack(self._mav), self._peer)

    def _run(self) -> None:
        next_heartbeat = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_heartbeat:
                self._send(self.heartbeat)
                next_heartbeat = now + self._period
            ready, _, _ = select.select([self._sock], [], [], 0.02)
            if not ready:
                continue
            try:
                data, addr = self._sock.recvfrom(65535)
            except OSError:
                continue
            self._peer = addr
            for message in self._parser.parse_buffer(data) or []:
                if message.get_type() != "BAD_DATA":
                    self._handle(message.to_dict())

    def _handle(self, msg: dict) -> None:
        key = request_key(msg)
        if key is None:
            return
        queue = self.queues.get(key)
        if queue:
            exchange = queue.pop(0)
            self.last_used[key] = exchange
        elif key in self.last_used:
            exchange = self.last_used[key]
        else:
            with self._lock:
                self.divergences.append(f"request never recorded: {key}")
            return
        if msg["mavpackettype"] == "MISSION_ITEM_INT":
            self._check_item(msg, exchange.request)
        for answer in exchange.answers:
            self._send(answer)
        with self._lock:
            self.answered += 1

    def _check_item(self, msg: dict, recorded: dict) -> None:
        for name in ITEM_FIELDS:
            if not _same_value(msg[name], recorded[name]):
                with self._lock:
                    self.divergences.append(
                        f"item {msg['mission_type']}:{msg['seq']} {name}: sent {msg[name]!r}, "
                        f"recorded {recorded[name]!r}"
                    )
