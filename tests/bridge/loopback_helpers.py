"""A scripted raw-pymavlink ground station and a fake clock, for testing the loopback autopilot.

Deliberately independent of our own client (`mavlink_bridge.client`): these tests check the
vehicle against the MAVLink spec and the firmware sources, not against our GCS's habits.
Loaded by ``tests/bridge/conftest.py`` (fixtures ``raw_gcs`` and ``fake_clock``).
"""

from __future__ import annotations

import math
import threading
import time

from mavlink_bridge._mavlink import mavlink, mavutil
from missions.items import MissionItem

REQUESTS = ("MISSION_REQUEST", "MISSION_REQUEST_INT")


class FakeClock:
    """A monotonic clock that only moves when told (thread-safe)."""

    def __init__(self, start: float = 1000.0) -> None:
        self._now = start
        self._lock = threading.Lock()

    def __call__(self) -> float:
        with self._lock:
            return self._now

    def advance(self, seconds: float) -> None:
        with self._lock:
            self._now += seconds


class RawGcs:
    """A ground station made of bare pymavlink calls, talking UDP to one autopilot port."""

    def __init__(
        self,
        port: int,
        *,
        system_id: int = 255,
        component_id: int = 190,
        signing_key: bytes | None = None,
        link_id: int = 0,
    ) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}",
            source_system=system_id,
            source_component=component_id,
        )
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True, link_id=link_id)
        self.mav = self.conn.mav
        self.received: list = []

    def close(self) -> None:
        self.conn.close()

    def hello(self, timeout: float = 3.0):
        """Send a heartbeat (so a udpin vehicle learns our address) and wait for its heartbeat."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = self.recv("HEARTBEAT", timeout=0.3)
            if hb is not None:
                return hb
        return None

    def recv(self, types, timeout: float = 2.0, where=None):
        """The next message of `types` (str or tuple) satisfying `where`, or None after timeout."""
        types = (types,) if isinstance(types, str) else tuple(types)
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            msg = self.conn.recv_match(blocking=True, timeout=min(left, 0.2))
            if msg is None:
                continue
            self.received.append(msg)
            if msg.get_type() in types and (where is None or where(msg)):
                return msg

    def saw(self, types, where=None) -> bool:
        """Whether a message of `types` satisfying `where` was received already (or arrives)."""
        types = (types,) if isinstance(types, str) else tuple(types)
        if any(m.get_type() in types and (where is None or where(m)) for m in self.received):
            return True
        return self.recv(types, timeout=1.0, where=where) is not None

    def expect_none(self, types, timeout: float = 0.3, where=None) -> None:
        """Fail if a message of `types` arrives within `timeout`."""
        msg = self.recv(types, timeout=timeout, where=where)
        assert msg is None, f"unexpected {msg}"

    def send_item(self, item: MissionItem, *, target=(1, 1), as_int: bool = True) -> None:
        if as_int:
            self.mav.mission_item_int_send(
                target[0], target[1], item.seq, item.frame, item.command, item.current,
                item.autocontinue, item.param1, item.param2, item.param3, item.param4,
                item.x, item.y, item.z, item.mission_type,
            )  # fmt: skip
        else:
            scale = 1e-7 if item.frame in (0, 3, 5, 6, 10, 11) else 1.0
            self.mav.mission_item_send(
                target[0], target[1], item.seq, item.frame, item.command, item.current,
                item.autocontinue, item.param1, item.param2, item.param3, item.param4,
                item.x * scale, item.y * scale, item.z, item.mission_type,
            )  # fmt: skip

    def upload(
        self, items, *, mission_type: int = 0, target=(1, 1), as_int: bool = True, timeout=5.0
    ):
        """Upload `items` answering every request; the final MISSION_ACK (or None)."""
        self.mav.mission_count_send(target[0], target[1], len(items), mission_type)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            msg = self.recv((*REQUESTS, "MISSION_ACK"), timeout=deadline - time.monotonic())
            if msg is None:
                return None
            if msg.get_type() == "MISSION_ACK":
                return msg
            self.send_item(items[msg.seq], target=target, as_int=as_int)
        return None

    def download(self, *, mission_type: int = 0, target=(1, 1), as_int: bool = True):
        """Download all items (requests answered in order); list of `MissionItem`."""
        self.mav.mission_request_list_send(target[0], target[1], mission_type)
        count = self.recv("MISSION_COUNT", where=lambda m: m.mission_type == mission_type)
        assert count is not None, "no MISSION_COUNT"
        items = []
        for seq in range(count.count):
            for _attempt in range(5):
                if as_int:
                    self.mav.mission_request_int_send(target[0], target[1], seq, mission_type)
                else:
                    self.mav.mission_request_send(target[0], target[1], seq, mission_type)
                kind = "MISSION_ITEM_INT" if as_int else "MISSION_ITEM"
                msg = self.recv(kind, timeout=0.5, where=lambda m, s=seq: m.seq == s)
                if msg is not None:
                    break
            assert msg is not None, f"no item {seq}"
            items.append(wire_item(msg))
        self.mav.mission_ack_send(target[0], target[1], 0, mission_type)
        return items


def wire_item(msg) -> MissionItem:
    """`MissionItem` from a received item message (float degrees -> degE7)."""
    if msg.get_type() == "MISSION_ITEM_INT":
        x, y = msg.x, msg.y
    else:
        scale = 1e7 if msg.frame in (0, 3, 5, 6, 10, 11) else 1.0
        x, y = round(msg.x * scale), round(msg.y * scale)
    return MissionItem(
        seq=msg.seq, frame=msg.frame, command=msg.command, current=msg.current,
        autocontinue=msg.autocontinue, param1=msg.param1, param2=msg.param2,
        param3=msg.param3, param4=msg.param4, x=x, y=y, z=msg.z, mission_type=msg.mission_type,
    )  # fmt: skip


def waypoints(n: int, *, mission_type: int = 0, frame: int = 6, first_current: bool = True):
    """`n` distinct NAV_WAYPOINTs (NaN yaw, float32-exact values)."""
    return [
        MissionItem(
            seq=i, frame=frame, command=16, current=int(first_current and i == 0),
            param1=0.0, param2=1.5, param4=math.nan, x=473_977_000 + 10 * i,
            y=85_455_000 + 7 * i, z=10.0 + 0.5 * i, mission_type=mission_type,
        )
        for i in range(n)
    ]  # fmt: skip


def fence_polygon(n_vertices: int, *, declared: int | None = None):
    """An inclusion polygon of `n_vertices` (param1 = `declared` or the real count)."""
    return [
        MissionItem(
            seq=i, frame=3, command=5001, param1=float(declared or n_vertices),
            x=473_970_000 + 1000 * (i % 2), y=85_450_000 + 1000 * (i // 2), mission_type=1,
        )
        for i in range(n_vertices)
    ]  # fmt: skip


def rally_points(n: int):
    return [
        MissionItem(seq=i, frame=3, command=5100, x=473_960_000 + i, y=85_440_000, z=20.0,
                    mission_type=2)
        for i in range(n)
    ]  # fmt: skip
