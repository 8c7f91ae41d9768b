"""Fakes for the GCS-side state machines: a fake clock and a scripted vehicle transport.

Imported by the test_transfer_* / test_client_* modules (conftest.py puts this directory on
sys.path).

`FakeVehicle` is the far end of a `Transport`: what the GCS sends is packed and decoded by
pymavlink (so field ranges and MAVLink 2 extensions are real), handled by a small PX4-like
mission server, and the replies are queued with due times on the fake clock. `recv` advances
the clock to the next due reply or vehicle timer instead of sleeping. Faults are scripted:
drop or duplicate the next messages matching a predicate, in either direction.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

from mavlink_bridge._mavlink import item_from_message, item_to_message, mavlink
from mavlink_bridge.transfer import Target
from missions.items import MissionItem


class FakeClock:
    """Monotonic seconds that only move when told (or when `FakeVehicle.recv` waits)."""

    def __init__(self, start: float = 1000.0) -> None:
        self.now = start

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


def wire(message, encoder):
    """`message` as it arrives after packing by `encoder` (real header, real field types)."""
    decoder = mavlink.MAVLink(None)
    return decoder.decode(bytearray(message.pack(encoder)))


Predicate = Callable[[object], bool]


def kind(name: str, **fields) -> Predicate:
    """A predicate: message type `name` with the given field values."""

    def match(message) -> bool:
        return message.get_type() == name and all(
            getattr(message, k) == v for k, v in fields.items()
        )

    return match


class FakeVehicle:
    """A scripted vehicle implementing `Transport` for the GCS under test.

    Behaviour (PX4-like unless configured): requests with MISSION_REQUEST_INT (or
    MISSION_REQUEST with ``deprecated_requests``), ignores duplicate items (or answers
    INVALID_SEQUENCE with ``ardupilot_duplicates``), re-ACKs a duplicate of the last item after
    completion, re-requests every ``rerequest_s`` (None: never), answers downloads from
    `stored`, clears, and handles MAV_CMD_DO_SET_MISSION_CURRENT / MISSION_SET_CURRENT.

    Hooks: ``handlers[type] = fn(vehicle, message)`` replaces the default handling of a
    message type; `drop_up` / `drop_down` / `dup_down` take ``(predicate, times)``.
    """

    def __init__(
        self,
        clock: FakeClock,
        *,
        system: int = 1,
        component: int = 1,
        rerequest_s: float | None = 0.25,
        deprecated_requests: bool = False,
        ardupilot_duplicates: bool = False,
        float_replies: bool = False,
        reply_delay_s: float = 0.01,
    ) -> None:
        self.clock = clock
        self.system = system
        self.component = component
        self.rerequest_s = rerequest_s
        self.deprecated_requests = deprecated_requests
        self.ardupilot_duplicates = ardupilot_duplicates
        self.float_replies = float_replies
        self.reply_delay_s = reply_delay_s
        self.stored: dict[int, list[MissionItem]] = {0: [], 1: [], 2: []}
        self.sent: list = []  # everything the GCS sent, decoded
        self.replies: list = []  # everything the vehicle put on the wire
        self.handlers: dict[str, Callable] = {}
        self.drop_up: list[list] = []
        self.drop_down: list[list] = []
        self.dup_down: list[list] = []
        self.current = 0
        self.set_current_result: int | None = mavlink.MAV_RESULT_ACCEPTED
        self.upload: dict | None = None
        self.completed: dict | None = None
        self._outbox: list[tuple[float, int, object]] = []
        self._order = itertools.count()
        self._enc = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        self._gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
        self._last_request_at = 0.0

    # -- Transport (the GCS's view) -------------------------------------------------------

    def send(self, message) -> None:
        decoded = wire(message, self._gcs)
        self.sent.append(decoded)
        if self._consume(self.drop_up, decoded):
            return
        handler = self.handlers.get(decoded.get_type()) or getattr(
            self, "on_" + decoded.get_type().lower(), None
        )
        if handler is not None:
            if decoded.get_type() in self.handlers:
                handler(self, decoded)
            else:
                handler(decoded)

    def recv(self, timeout_s: float):
        message = self._pop_due()
        if message is not None:
            return message
        now = self.clock()
        horizon = now + timeout_s
        candidates = [horizon]
        if self._outbox:
            candidates.append(min(t for t, _, _ in self._outbox))
        timer = self._next_timer()
        if timer is not None:
            candidates.append(timer)
        self.clock.now = max(now, min(candidates))
        self._run_timers()
        return self._pop_due()

    # -- scripting --------------------------------------------------------------------------

    def reply(self, message, *, delay_s: float | None = None, source: tuple | None = None) -> None:
        """Put `message` on the vehicle -> GCS wire after `delay_s`."""
        encoder = self._enc
        if source is not None:
            encoder = mavlink.MAVLink(None, srcSystem=source[0], srcComponent=source[1])
        decoded = wire(message, encoder)
        self.replies.append(decoded)
        if self._consume(self.drop_down, decoded):
            return
        due = self.clock() + (self.reply_delay_s if delay_s is None else delay_s)
        self._outbox.append((due, next(self._order), decoded))
        if self._consume(self.dup_down, decoded):
            self._outbox.append((due + 0.001, next(self._order), decoded))

    def ack(self, result: int, mission_type: int, **kw) -> None:
        self.reply(mavlink.MAVLink_mission_ack_message(255, 190, result, mission_type), **kw)

    def text(self, text: str, **kw) -> None:
        self.reply(mavlink.MAVLink_statustext_message(4, text.encode()), **kw)

    def sent_of(self, name: str) -> list:
        return [m for m in self.sent if m.get_type() == name]

    @staticmethod
    def _consume(rules: list[list], message) -> bool:
        for rule in rules:
            predicate, times = rule
            if times > 0 and predicate(message):
                rule[1] -= 1
                return True
        return False

    def _pop_due(self):
        now = self.clock()
        due = [entry for entry in self._outbox if entry[0] <= now]
        if not due:
            return None
        entry = min(due, key=lambda e: (e[0], e[1]))
        self._outbox.remove(entry)
        return entry[2]

    def _next_timer(self) -> float | None:
        if self.upload is None or self.rerequest_s is None:
            return None
        return self._last_request_at + self.rerequest_s

    def _run_timers(self) -> None:
        timer = self._next_timer()
        if timer is not None and self.clock() >= timer:
            self._request(self.upload["next"])

    # -- default vehicle behaviour ------------------------------------------------------------

    def _request(self, seq: int) -> None:
        kind_ = self.upload["type"]
        if self.deprecated_requests:
            message = mavlink.MAVLink_mission_request_message(255, 190, seq, kind_)
        else:
            message = mavlink.MAVLink_mission_request_int_message(255, 190, seq, kind_)
        self._last_request_at = self.clock()
        self.reply(message)

    def on_mission_count(self, message) -> None:
        if message.count == 0:
            self.stored[message.mission_type] = []
            self.ack(mavlink.MAV_MISSION_ACCEPTED, message.mission_type)
            return
        self.upload = {"type": message.mission_type, "count": message.count, "next": 0, "items": []}
        self._request(0)

    def on_mission_item_int(self, message) -> None:
        up = self.upload
        if up is None:
            done = self.completed
            if done and message.mission_type == done["type"] and message.seq == done["count"] - 1:
                self.ack(mavlink.MAV_MISSION_ACCEPTED, done["type"])  # PX4: re-ACK
            return
        if message.mission_type != up["type"]:
            return
        if message.seq != up["next"]:
            if self.ardupilot_duplicates:
                self.ack(mavlink.MAV_MISSION_INVALID_SEQUENCE, up["type"])
            return
        up["items"].append(item_from_message(message))
        up["next"] += 1
        if up["next"] == up["count"]:
            self.stored[up["type"]] = up["items"]
            self.completed = {"type": up["type"], "count": up["count"]}
            self.upload = None
            self.ack(mavlink.MAV_MISSION_ACCEPTED, up["type"])
        else:
            self._request(up["next"])

    def on_mission_request_list(self, message) -> None:
        items = self.stored[message.mission_type]
        count = mavlink.MAVLink_mission_count_message(255, 190, len(items), message.mission_type)
        self.reply(count)

    def on_mission_request_int(self, message) -> None:
        items = self.stored[message.mission_type]
        if message.seq >= len(items):
            self.ack(mavlink.MAV_MISSION_INVALID_SEQUENCE, message.mission_type)
            return
        self.reply(self.item_message(items[message.seq]))

    def item_message(self, item: MissionItem):
        if self.float_replies:
            scale = 1.0 if item.frame == 2 else 1e-7
            return mavlink.MAVLink_mission_item_message(
                255, 190, item.seq, item.frame, item.command, item.current, item.autocontinue,
                item.param1, item.param2, item.param3, item.param4,
                item.x * scale, item.y * scale, item.z, item.mission_type,
            )  # fmt: skip
        return item_to_message(item, target_system=255, target_component=190)

    def on_mission_clear_all(self, message) -> None:
        kinds = (0, 1, 2) if message.mission_type == 255 else (message.mission_type,)
        for k in kinds:
            self.stored[k] = []
        self.ack(mavlink.MAV_MISSION_ACCEPTED, message.mission_type)

    def on_command_long(self, message) -> None:
        if message.command != mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            return
        if self.set_current_result is None:
            return  # a vehicle that ignores the command
        self.reply(
            mavlink.MAVLink_command_ack_message(
                message.command, self.set_current_result, 0, 0, 255, 190
            )
        )
        if self.set_current_result == mavlink.MAV_RESULT_ACCEPTED:
            self.current = int(message.param1)
            self.reply(mavlink.MAVLink_mission_current_message(self.current))

    def on_mission_set_current(self, message) -> None:
        self.current = int(message.seq)
        self.reply(mavlink.MAVLink_mission_current_message(self.current))


def make_items(n: int, mission_type: int = 0) -> tuple[MissionItem, ...]:
    """`n` distinct waypoints (takeoff first for missions)."""
    return tuple(
        MissionItem(
            seq=i,
            frame=6,
            command=22 if (i == 0 and mission_type == 0) else (16 if mission_type == 0 else 5100),
            param1=float(i % 3),
            param2=0.5,
            param4=float("nan"),
            x=473977420 + 111 * i,
            y=85455940 - 37 * i,
            z=10.0 + 0.25 * i,
            mission_type=mission_type,
        )
        for i in range(n)
    )


def rig(**vehicle_options) -> tuple[FakeClock, FakeVehicle, Target]:
    """A fake clock, a fake vehicle on it, and the GCS's target for that vehicle."""
    clock = FakeClock()
    return clock, FakeVehicle(clock, **vehicle_options), Target(system=1, component=1)
