"""MAVLink session transcripts: record a link both ways, write and read the JSON-lines format.

The format is documented in ``tests/data/transcripts/README.md``. One file is one session
(connect, one or more mission operations, close):

- line 1, the header: ``{"format": "mavlink-transcript/1", "firmware": ..., "firmware_version":
  ..., "session": ..., "recorded_utc": ..., "gcs": [sys, comp], "vehicle": [sys, comp],
  "heartbeat": {...}, "operations": [...], "omitted": {TYPE: count}}`` (``heartbeat``: the
  vehicle's HEARTBEAT the connection found before recording started);
- then one line per message, in the order our link saw them:
  ``{"t": seconds since the session started, "dir": "gcs" | "vehicle", "msg": {...}}`` where
  ``msg`` is pymavlink's ``to_dict()`` (``mavpackettype`` plus every field by name).

NaN floats are written as JSON's non-standard ``NaN`` (Python's `json` reads them back).
Telemetry streamed by the vehicle that the mission protocol never answers with (ATTITUDE,
GLOBAL_POSITION_INT, SYS_STATUS, ...) is counted in ``omitted`` instead of stored, which keeps a
PX4 session (about 300 such messages a second) small; everything the GCS sent and every
HEARTBEAT, MISSION_*, COMMAND_*, STATUSTEXT, HOME_POSITION and PARAM_VALUE is kept (sessions
recorded before PARAM_VALUE was kept count it in ``omitted``).
"""

from __future__ import annotations

import json
import os
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

FORMAT = "mavlink-transcript/1"

KEPT_PREFIXES = ("MISSION_", "COMMAND_")
KEPT_TYPES = frozenset({"HEARTBEAT", "STATUSTEXT", "HOME_POSITION", "SETUP_SIGNING",
                        "PARAM_VALUE"})


def kept(message_type: str) -> bool:
    """Whether a vehicle message of this type is stored (else only counted)."""
    return message_type in KEPT_TYPES or message_type.startswith(KEPT_PREFIXES)


def _plain(value):
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def message_dict(message) -> dict:
    """pymavlink message -> plain dict (``mavpackettype`` + fields), JSON-ready."""
    return {key: _plain(value) for key, value in message.to_dict().items()}


@dataclass
class Entry:
    t: float
    direction: str  # "gcs" (sent by us) or "vehicle"
    msg: dict

    @property
    def type(self) -> str:
        return str(self.msg["mavpackettype"])


@dataclass
class Transcript:
    header: dict
    entries: list[Entry] = field(default_factory=list)

    @property
    def firmware(self) -> str:
        return str(self.header["firmware"])

    def of(self, direction: str, *types: str) -> Iterator[Entry]:
        for entry in self.entries:
            if entry.direction == direction and (not types or entry.type in types):
                yield entry

    def dump(self, path: str | os.PathLike) -> None:
        lines = [json.dumps(self.header, sort_keys=True)]
        for entry in self.entries:
            record = {"t": round(entry.t, 4), "dir": entry.direction, "msg": entry.msg}
            lines.append(json.dumps(record, sort_keys=True))
        target = Path(path)
        tmp = target.with_suffix(target.suffix + ".tmp")
        tmp.write_text("\n".join(lines) + "\n")
        os.replace(tmp, target)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Transcript:
        lines = Path(path).read_text().splitlines()
        header = json.loads(lines[0])
        if header.get("format") != FORMAT:
            raise ValueError(f"{path}: not a {FORMAT} file")
        entries = []
        for number, line in enumerate(lines[1:], start=2):
            record = json.loads(line)
            if record.get("dir") not in ("gcs", "vehicle") or "msg" not in record:
                raise ValueError(f"{path}:{number}: expected t, dir and msg")
            entries.append(Entry(t=float(record["t"]), direction=record["dir"], msg=record["msg"]))
        return cls(header=header, entries=entries)


class Recorder:
    """Records every message a `mavlink_bridge.MavlinkLink` sends and receives.

    Hooks pymavlink's send callback (our heartbeat thread included) and the connection's
    message hooks (every parsed message, whoever reads it).
    """

    def __init__(self, link) -> None:
        self.link = link
        self.start = time.monotonic()
        self.entries: list[Entry] = []
        self.omitted: Counter[str] = Counter()
        self._lock = threading.Lock()
        conn = link._conn
        # The vehicle's HEARTBEAT that `connect` found (recording starts after it).
        last = conn.messages.get("HEARTBEAT")
        self.heartbeat = message_dict(last) if last is not None else None
        conn.mav.set_send_callback(self._on_send)
        conn.message_hooks.append(self._on_receive)

    def _now(self) -> float:
        return time.monotonic() - self.start

    def _on_send(self, message, *args, **kwargs) -> None:
        with self._lock:
            self.entries.append(Entry(self._now(), "gcs", message_dict(message)))

    def _on_receive(self, _conn, message) -> None:
        kind = message.get_type()
        if kind == "BAD_DATA":
            return
        with self._lock:
            if kept(kind):
                self.entries.append(Entry(self._now(), "vehicle", message_dict(message)))
            else:
                self.omitted[kind] += 1

    def detach(self) -> None:
        conn = self.link._conn
        conn.mav.set_send_callback(None)
        if self._on_receive in conn.message_hooks:
            conn.message_hooks.remove(self._on_receive)

    def transcript(self, **header) -> Transcript:
        with self._lock:
            entries = list(self.entries)
            omitted = dict(sorted(self.omitted.items()))
        target = self.link.target
        head = {
            "format": FORMAT,
            "recorded_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "gcs": [self.link.source_system, self.link.source_component],
            "vehicle": [target.system, target.component] if target else None,
            "omitted": omitted,
            "heartbeat": self.heartbeat,
        }
        head.update(header)
        return Transcript(header=head, entries=entries)
