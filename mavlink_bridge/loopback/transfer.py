"""Vehicle side of the MAVLink mission protocol, as PX4 and ArduPilot implement it.

Two explicit state machines with an injected clock (``now`` arguments) and transport (a
``send(message)`` callable), so every timeout and retry is testable without sleeping:

- `Px4MissionServer` follows PX4 ``src/modules/mavlink/mavlink_mission.cpp``: one transfer at a
  time (IDLE / GETLIST / SENDLIST), uploads written to an inactive buffer and swapped in on
  success, 250 ms re-requests, 5 s protocol timeout (STATUSTEXT "Operation timeout" and back to
  idle - PX4 sends no MISSION_ACK when it gives up), requests mirroring the item message kind.
- `ArduPilotMissionServer` follows ArduPilot ``libraries/GCS_MAVLink/MissionItemProtocol*.cpp``:
  one independent upload per mission type, MISSION_REQUEST (40) requests, 1 s re-requests,
  8 s without items -> ACK OPERATION_CANCELLED, INVALID_SEQUENCE for a wrong item (the transfer
  continues), the mission truncated at MISSION_COUNT and written item by item (not atomic; the
  fence is atomic), downloads answered statelessly, item 0 reported as the vehicle's home.

Quirks of the real stacks are kept on purpose (and commented where they are surprising), because
the point of the loopback autopilot is that a ground station tested against it works against the
real thing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace
from typing import ClassVar

from mavlink_bridge._mavlink import GLOBAL_FRAMES, item_from_message, mavlink
from mavlink_bridge.errors import BridgeValueError
from mavlink_bridge.loopback.vehicle import MissionStore
from missions.items import MissionItem

__all__ = [
    "ARDUPILOT_TIMINGS",
    "PX4_TIMINGS",
    "ArduPilotMissionServer",
    "Px4MissionServer",
    "VehicleTimings",
    "WritableMissionStore",
]

ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
ERROR = mavlink.MAV_MISSION_ERROR
UNSUPPORTED_FRAME = mavlink.MAV_MISSION_UNSUPPORTED_FRAME
UNSUPPORTED = mavlink.MAV_MISSION_UNSUPPORTED
NO_SPACE = mavlink.MAV_MISSION_NO_SPACE
INVALID = mavlink.MAV_MISSION_INVALID
INVALID_PARAM1 = mavlink.MAV_MISSION_INVALID_PARAM1
INVALID_SEQUENCE = mavlink.MAV_MISSION_INVALID_SEQUENCE
DENIED = mavlink.MAV_MISSION_DENIED
OPERATION_CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED

MISSION, FENCE, RALLY, ALL = 0, 1, 2, 255
MP_COMPONENT = 190  # MAV_COMP_ID_MISSIONPLANNER: PX4 accepts mission traffic addressed to it

SEVERITY_CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
SEVERITY_WARNING = mavlink.MAV_SEVERITY_WARNING
SEVERITY_INFO = mavlink.MAV_SEVERITY_INFO

_GLOBAL_FRAMES = GLOBAL_FRAMES
_FENCE_POLYGON = (5001, 5002)


@dataclass(frozen=True, kw_only=True)
class VehicleTimings:
    """How patient the vehicle is during an upload.

    Attributes
    ----------
    request_interval_s : float
        Re-send the outstanding MISSION_REQUEST after this long without the item.
    transfer_timeout_s : float
        Abandon the transfer after this long without a message of it.
    """

    request_interval_s: float
    transfer_timeout_s: float

    def __post_init__(self) -> None:
        for name in ("request_interval_s", "transfer_timeout_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise BridgeValueError(f"VehicleTimings.{name} must be a positive number,"
                                       f" got {value!r}")


# MAVLINK_MISSION_RETRY_TIMEOUT_DEFAULT / MAVLINK_MISSION_PROTOCOL_TIMEOUT_DEFAULT in PX4.
PX4_TIMINGS = VehicleTimings(request_interval_s=0.25, transfer_timeout_s=5.0)
# wp_recv_timeout_ms (1000 + link slowdown) / upload_timeout_ms in ArduPilot.
ARDUPILOT_TIMINGS = VehicleTimings(request_interval_s=1.0, transfer_timeout_s=8.0)


class WritableMissionStore(MissionStore):
    """`MissionStore` plus the writes only the transfer code performs."""

    def replace_items(
        self, mission_type: int, items: tuple[MissionItem, ...], *, current: int | None = None
    ) -> None:
        """Swap in a whole list (atomic upload); `current` sets the current item (mission only)."""
        with self._lock:
            kind = self._check_type(mission_type)
            self._items[kind] = tuple(replace(item, seq=seq) for seq, item in enumerate(items))
            self._versions[kind] += 1
            if kind == MISSION:
                if current is not None:
                    self._current = current
                if not 0 <= self._current < max(1, len(items)):
                    self._current = 0
                self._flag_current()

    def truncate(self, mission_type: int, count: int) -> None:
        """Drop items from `count` on (ArduPilot does this on MISSION_COUNT)."""
        with self._lock:
            kind = self._check_type(mission_type)
            if len(self._items[kind]) > count:
                self._items[kind] = self._items[kind][:count]
                self._versions[kind] += 1
                if kind == MISSION and self._current >= max(1, count):
                    self._current = 0
                    self._flag_current()

    def write_item(self, mission_type: int, item: MissionItem) -> bool:
        """Replace item ``item.seq`` or append it; False if it would leave a gap."""
        with self._lock:
            kind = self._check_type(mission_type)
            items = self._items[kind]
            if item.seq < len(items):
                items = (*items[: item.seq], item, *items[item.seq + 1 :])
            elif item.seq == len(items):
                items = (*items, item)
            else:
                return False
            self._items[kind] = items
            self._versions[kind] += 1
            if kind == MISSION:
                self._flag_current()
            return True


Send = Callable[[object], None]
StatusText = Callable[[int, str], None]


def _src(message) -> tuple[int, int]:
    return (message.get_srcSystem(), message.get_srcComponent())


def item_from_wire(message) -> MissionItem:
    """A `MissionItem` from ``MISSION_ITEM_INT`` or ``MISSION_ITEM``, as a vehicle reads it.

    Raises ValueError for values a `MissionItem` cannot hold (infinite params, NaN altitude,
    non-finite ``MISSION_ITEM`` coordinates).
    """
    return item_from_message(message, strict=True)


def item_to_wire(item: MissionItem, *, as_int: bool, target: tuple[int, int]):
    """``MISSION_ITEM_INT`` (or deprecated float ``MISSION_ITEM``) carrying `item`."""
    x: float
    y: float
    if as_int:
        x, y = item.x, item.y
        cls = mavlink.MAVLink_mission_item_int_message
    else:
        scale = 1e-7 if item.frame in _GLOBAL_FRAMES else 1.0
        x, y = item.x * scale, item.y * scale
        cls = mavlink.MAVLink_mission_item_message
    return cls(
        target[0], target[1], item.seq, item.frame, item.command, item.current,
        item.autocontinue, item.param1, item.param2, item.param3, item.param4,
        x, y, item.z, item.mission_type,
    )  # fmt: skip


# --------------------------------------------------------------------------------------------
# PX4
# --------------------------------------------------------------------------------------------

# Commands PX4's parse_mavlink_mission_item accepts, by frame family; anything else is
# MAV_MISSION_UNSUPPORTED. Global frames: 0/3 always, 5/6 only from MISSION_ITEM_INT.
_PX4_GLOBAL_COMMANDS = frozenset(
    {16, 17, 19, 21, 22, 31, 80, 84, 85, 195, 201, 400, 212, 4501,
     5000, 5001, 5002, 5003, 5004, 5100}
)  # fmt: skip
_PX4_MISSION_FRAME_COMMANDS = frozenset(
    {20, 80, 93, 112, 114, 177, 178, 179, 187, 189, 196, 197, 200, 201, 203, 204, 205, 206,
     211, 212, 214, 260, 400, 530, 531, 532, 534, 1000, 1001, 2000, 2001, 2003, 2500, 2501,
     3000, 42600}
)  # fmt: skip
_PX4_NOT_MISSION_COMMANDS = frozenset({5001, 5002, 5003, 5004, 5100})

_IDLE, _GETLIST, _SENDLIST = "idle", "getlist", "sendlist"


class Px4MissionServer:
    """PX4's ``MavlinkMissionManager`` for one link.

    Parameters
    ----------
    store : WritableMissionStore
    send : callable
        Sends one pymavlink message to the ground station.
    statustext : callable
        ``statustext(severity, text)``.
    system_id, component_id : int
        The vehicle's ids (mission traffic must target them; component 0 and 190 also accepted).
    capacity : mapping
        Maximum item count per mission type.
    timings : VehicleTimings
    readback : callable, optional
        Maps a received item to what PX4 stores (`_vehicle_storage.px4_firmware_readback`);
        default: stored exactly as received.
    """

    def __init__(
        self,
        *,
        store: WritableMissionStore,
        send: Send,
        statustext: StatusText,
        system_id: int,
        component_id: int,
        capacity: Mapping[int, int],
        timings: VehicleTimings = PX4_TIMINGS,
        readback: Callable[[MissionItem], MissionItem] | None = None,
    ) -> None:
        self._readback = readback  # None: store exactly what arrived
        self._store = store
        self._send = send
        self._text = statustext
        self._ids = (system_id, component_id)
        self._capacity = dict(capacity)
        self._timings = timings
        self._state = _IDLE
        self._type = MISSION
        self._seq = 0
        self._count = 0
        self._partner: tuple[int, int] = (0, 0)
        # mavlink_mission.h: `bool _int_mode{false}`, and only the items / requests a GCS sends
        # change it: so the first item of the first upload after boot is asked for with the
        # deprecated MISSION_REQUEST (seen on PX4 v1.15.2 SITL), later ones as they came.
        self._int_mode = False
        self._buffer: list[MissionItem] = []
        self._transfer_current = -1
        self._last_sent: float | None = None
        self._last_recv: float | None = None
        self.ignored_not_for_us = 0
        self.ignored_out_of_sequence = 0

    @property
    def busy(self) -> bool:
        """Whether a transfer is in progress."""
        return self._state != _IDLE

    # -- helpers -------------------------------------------------------------------------------

    def _for_us(self, message) -> bool:
        # CHECK_SYSID_COMPID_MISSION: the exact system id; component ours, 190 or broadcast.
        ok = message.target_system == self._ids[0] and message.target_component in (
            self._ids[1],
            MP_COMPONENT,
            0,
        )
        if not ok:
            self.ignored_not_for_us += 1
        return ok

    def _ack(self, target: tuple[int, int], result: int) -> None:
        self._send(mavlink.MAVLink_mission_ack_message(target[0], target[1], result, self._type))

    def _request(self, now: float) -> None:
        self._last_sent = now
        cls = (
            mavlink.MAVLink_mission_request_int_message
            if self._int_mode
            else mavlink.MAVLink_mission_request_message
        )
        self._send(cls(self._partner[0], self._partner[1], self._seq, self._type))

    def _item_count(self, mission_type: int) -> int:
        return self._store.count(mission_type) if mission_type in (0, 1, 2) else 0

    def _idle(self) -> None:
        self._state = _IDLE

    # -- protocol -------------------------------------------------------------------------------

    def handle(self, message, now: float) -> None:
        """Process one received message (any type; non-mission messages are ignored)."""
        handler = self._HANDLERS.get(message.get_type())
        if handler is not None and self._for_us(message):
            handler(self, message, now)

    def update(self, now: float) -> None:
        """Re-request and time out; call often (the loopback calls it every loop)."""
        if (
            self._state == _GETLIST
            and self._last_sent is not None
            and now - self._last_sent > self._timings.request_interval_s
        ):
            self._request(now)
        elif (
            self._state != _IDLE
            and self._last_recv is not None
            and now - self._last_recv > self._timings.transfer_timeout_s
        ):
            # PX4 only tells the operator; it sends no MISSION_ACK when it gives up.
            self._idle()
            self._text(SEVERITY_CRITICAL, "Operation timeout")

    def _on_count(self, message, now: float) -> None:
        src = _src(message)
        if self._state == _IDLE:
            self._last_recv = now
            self._partner = src
            self._type = int(message.mission_type)
            capacity = self._capacity.get(self._type, 0)
            if message.count > capacity:
                self._ack(src, NO_SPACE)
                return
            if message.count == 0:
                if self._type in (0, 1, 2):
                    self._store.replace_items(self._type, (), current=0)
                self._ack(src, ACCEPTED)
                return
            if self._type not in (0, 1, 2):
                self._ack(src, INVALID)
                return
            self._state = _GETLIST
            self._seq = 0
            self._count = int(message.count)
            self._buffer = []
            self._transfer_current = -1
        elif self._state == _GETLIST:
            self._last_recv = now
            if src != self._partner:
                self._ack(src, ERROR)
                return
            if self._seq != 0:
                self._text(SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
                self._ack(src, ERROR)
                return
            # Item 0 never came: our request was lost. PX4 re-requests and keeps the count it
            # got first, even if this MISSION_COUNT carries a different one.
        else:
            self._text(SEVERITY_CRITICAL, "WPM: IGN MISSION_COUNT: Busy")
            self._ack(src, ERROR)
            return
        self._request(now)

    def _check_item(self, item: MissionItem, as_int: bool) -> int:
        if item.frame in (0, 3) or (as_int and item.frame in (5, 6)):
            if item.command not in _PX4_GLOBAL_COMMANDS:
                return UNSUPPORTED
        elif item.frame == 2:
            if item.command not in _PX4_MISSION_FRAME_COMMANDS:
                return UNSUPPORTED
        else:
            return UNSUPPORTED_FRAME
        if self._type == MISSION and item.command in _PX4_NOT_MISSION_COMMANDS:
            return ERROR  # "hardening against wrong client implementations"
        if (
            self._type == FENCE
            and item.command in _FENCE_POLYGON
            and int(item.param1 + 0.5 if math.isfinite(item.param1) else 0) < 3
        ):
            return ERROR  # "Fence: too few vertices"
        return ACCEPTED

    def _on_item(self, message, now: float) -> None:
        as_int = message.get_type() == "MISSION_ITEM_INT"
        self._int_mode = as_int
        src = _src(message)
        if src != self._partner:
            self._text(SEVERITY_CRITICAL, "REJ. MIS ITEM: partner id mismatch")
            return
        if message.mission_type != self._type:
            self._ack(src, ERROR)
            return
        if self._state == _GETLIST:
            self._last_recv = now
            if message.seq != self._seq:
                self.ignored_out_of_sequence += 1  # duplicates and reordering: dropped silently
                return
        elif self._state == _IDLE:
            if self._seq == message.seq + 1:
                # The last item again: the GCS missed our final ACK.
                self._ack(src, ACCEPTED)
            else:
                self._text(SEVERITY_CRITICAL, "IGN MISSION_ITEM: No transfer")
                self._ack(src, ERROR)
            return
        else:
            self._text(SEVERITY_CRITICAL, "IGN MISSION_ITEM: Busy")
            self._ack(src, ERROR)
            return
        try:
            item = item_from_wire(message)
        except ValueError:
            result = INVALID
        else:
            result = self._check_item(item, as_int)
        if result != ACCEPTED:
            self._idle()  # state first: observers see the ACK only after the change
            self._text(SEVERITY_CRITICAL, "IGN MISSION_ITEM: Invalid item")
            self._ack(src, result)
            return
        if item.current:
            self._transfer_current = item.seq
        stored = self._readback(item) if self._readback is not None else item
        self._buffer.append(replace(stored, current=0))
        self._seq += 1
        if self._seq < self._count:
            self._request(now)
            return
        new = tuple(self._buffer)
        # PX4 only switches buffers when the CRC of the plan changed; an identical re-upload
        # keeps the current item.
        if new != tuple(replace(i, current=0) for i in self._store.stored(self._type)):
            self._store.replace_items(self._type, new, current=max(self._transfer_current, 0))
        self._idle()
        self._ack(src, ACCEPTED)

    def _on_request_list(self, message, now: float) -> None:
        src = _src(message)
        if self._seq == self._item_count(self._type):
            # PX4: "all items sent and a new request list comes in" -> go idle. It checks this in
            # any state, so it can also abandon an upload that happens to be at that seq.
            self._idle()
        same_download = (
            self._state == _SENDLIST
            and self._type == message.mission_type
            and src == self._partner
        )
        if self._state == _IDLE or same_download:
            self._last_recv = now
            self._state = _SENDLIST
            self._type = int(message.mission_type)
            self._seq = 0
            self._count = self._item_count(self._type)
            self._partner = src
            self._send(
                mavlink.MAVLink_mission_count_message(src[0], src[1], self._count, self._type)
            )
        else:
            self._text(SEVERITY_INFO, "Mission download request ignored, already active")

    def _on_request(self, message, now: float) -> None:
        self._int_mode = message.get_type() == "MISSION_REQUEST_INT"
        src = _src(message)
        if src != self._partner:
            self._text(SEVERITY_CRITICAL, "WPM: REJ. CMD: partner id mismatch")
            return
        if self._state == _IDLE:
            return  # PX4 ignores stray requests silently (buggy OSDs send them)
        if self._state != _SENDLIST:
            self._text(SEVERITY_CRITICAL, "WPM: REJ. CMD: Busy")
            return
        if message.mission_type != self._type:
            return
        self._last_recv = now
        if message.seq == self._seq and self._seq < self._count:
            self._seq += 1
        elif message.seq != self._seq - 1:
            self._idle()
            self._ack(self._partner, ERROR)
            self._text(SEVERITY_CRITICAL, "WPM: REJ. CMD: Req. WP was unexpected")
            return
        items = self._store.stored(self._type)
        if message.seq < len(items):
            item = items[message.seq]
            if not self._int_mode and self._readback is not None and item.frame in (5, 6):
                item = replace(item, frame=item.frame - 5)  # float mode: frames 0 / 3
            self._send(item_to_wire(item, as_int=self._int_mode, target=src))
        else:
            self._idle()
            self._ack(self._partner, ERROR)
            self._text(SEVERITY_CRITICAL, "WPM: REJ. CMD: Req. WP was unexpected")

    def _on_ack(self, message, now: float) -> None:
        if _src(message) != self._partner:
            self._text(SEVERITY_CRITICAL, "REJ. WP CMD: partner id mismatch")
            return
        if self._state == _SENDLIST and self._type == message.mission_type:
            self._last_recv = now
            self._idle()
        elif self._state == _GETLIST:
            if message.type == mavlink.MAV_MISSION_UNSUPPORTED:
                self._int_mode = not self._int_mode  # the GCS cannot do this item kind
                self._request(now)
            elif message.type == OPERATION_CANCELLED:
                self._idle()

    def _on_clear_all(self, message, now: float) -> None:
        if self._state != _IDLE:
            self._text(SEVERITY_CRITICAL, "WPM: IGN CLEAR CMD: Busy")
            return
        self._last_recv = now
        self._type = int(message.mission_type)
        kinds = (0, 1, 2) if self._type == ALL else (self._type,)
        for kind in kinds:
            if kind in (0, 1, 2):
                self._store.replace_items(kind, (), current=0)
        self._ack(_src(message), ACCEPTED)

    def _on_set_current(self, message, now: float) -> None:
        if self._state != _IDLE:
            self._text(SEVERITY_CRITICAL, "WPM: IGN WP CURR CMD: Busy")
            return
        self._last_recv = now
        if not self._store.set_current(int(message.seq)):
            self._text(SEVERITY_CRITICAL, "WPM: WP CURR CMD: Not in list")

    _HANDLERS: ClassVar[dict[str, Callable]] = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM": _on_item,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST": _on_request,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_ACK": _on_ack,
        "MISSION_CLEAR_ALL": _on_clear_all,
        "MISSION_SET_CURRENT": _on_set_current,
    }


# --------------------------------------------------------------------------------------------
# ArduPilot
# --------------------------------------------------------------------------------------------

# Commands whose location ArduPilot stores (frame matters, INT frames come back as float ones).
_AP_LOCATION_COMMANDS = frozenset({16, 17, 18, 19, 21, 22, 30, 31, 82, 84, 85, 94, 5100})
_AP_FRAME_ON_READBACK = {5: 0, 6: 3, 11: 10}
# sanity_check_params: NaN is allowed in param4 (yaw) of these commands only, and in
# param3 of NAV_VTOL_LAND (85).
_AP_NAN_PARAM4_OK = frozenset({16, 21, 22, 84, 85})


def ardupilot_check(item: MissionItem) -> int:
    """``MAV_MISSION_RESULT`` ArduPilot's ``mavlink_int_to_mission_cmd`` gives `item`."""
    for index, value in enumerate(item.params):
        nan_ok = (index == 3 and item.command in _AP_NAN_PARAM4_OK) or (
            index == 2 and item.command == 85
        )
        if math.isnan(value) and not nan_ok:
            return INVALID_PARAM1 + index
    if item.command in (0, 1):
        return INVALID  # reserved for 16-bit command storage
    if item.command in _AP_LOCATION_COMMANDS and item.frame not in _GLOBAL_FRAMES:
        return UNSUPPORTED_FRAME
    return ACCEPTED


def ardupilot_readback(item: MissionItem) -> MissionItem:
    """What ArduPilot returns for a stored `item`.

    Locations lose the ``_INT`` frame flavour (6 -> 3, 5 -> 0, 11 -> 10), NaN params come back
    as 0.0, autocontinue is always 1 and current is 0 (ArduPilot only flags the running item).
    """
    frame = item.frame
    if item.command in _AP_LOCATION_COMMANDS:
        frame = _AP_FRAME_ON_READBACK.get(frame, frame)
    params = [0.0 if math.isnan(p) else p for p in item.params]
    return replace(
        item,
        frame=frame,
        current=0,
        autocontinue=1,
        param1=params[0],
        param2=params[1],
        param3=params[2],
        param4=params[3],
    )


def home_item(home) -> MissionItem:
    """Item 0 of an ArduPilot mission: NAV_WAYPOINT, frame GLOBAL, at `home` (AMSL)."""
    return MissionItem(
        seq=0,
        frame=0,
        command=16,
        current=0,
        autocontinue=1,
        x=round(home.lat_deg * 1e7),
        y=round(home.lon_deg * 1e7),
        z=float(home.alt_amsl_m),
    )


class _ApItemProtocol:
    """ArduPilot's ``MissionItemProtocol`` for one mission type (upload state only)."""

    def __init__(self, mission_type: int, atomic: bool) -> None:
        self.mission_type = mission_type
        self.atomic = atomic  # the fence is written at the end; mission and rally as they arrive
        self.receiving = False
        self.request_i = 0
        self.request_last = 0
        self.dest: tuple[int, int] = (0, 0)
        self.time_last_receive = 0.0
        self.time_last_request = 0.0
        self.buffer: list[MissionItem] = []


class ArduPilotMissionServer:
    """ArduPilot's mission, fence and rally item protocols for one link.

    Parameters
    ----------
    store : WritableMissionStore
    send, statustext : callable
    system_id, component_id : int
        Messages must target them or broadcast (0).
    capacity : mapping
        Maximum item count per mission type.
    home : callable
        ``home() -> HomePosition``: the vehicle's home, reported as mission item 0.
    timings : VehicleTimings
    ready_at_s : float
        Before this time (the vehicle clock) mission storage is "initialising": MISSION_COUNT
        gets NO_SPACE and "Only 0 items are supported", as a real ArduPilot does after boot.
    mission_readback : callable, optional
        Maps a received item (any mission type) to what ArduPilot stores; default
        `ardupilot_readback` (the documented changes), stricter:
        `_vehicle_storage.ardupilot_firmware_readback`.
    """

    def __init__(
        self,
        *,
        store: WritableMissionStore,
        send: Send,
        statustext: StatusText,
        system_id: int,
        component_id: int,
        capacity: Mapping[int, int],
        home: Callable[[], object],
        timings: VehicleTimings = ARDUPILOT_TIMINGS,
        ready_at_s: float = -math.inf,
        mission_readback: Callable[[MissionItem], MissionItem] | None = None,
    ) -> None:
        self._mission_readback = mission_readback or ardupilot_readback
        self._store = store
        self._send = send
        self._text = statustext
        self._ids = (system_id, component_id)
        self._capacity = dict(capacity)
        self._home = home
        self._timings = timings
        self._ready_at_s = ready_at_s
        self._protocols = {
            MISSION: _ApItemProtocol(MISSION, atomic=False),
            FENCE: _ApItemProtocol(FENCE, atomic=True),
            RALLY: _ApItemProtocol(RALLY, atomic=False),
        }
        self.ignored_not_for_us = 0
        self.ignored_out_of_sequence = 0

    @property
    def busy(self) -> bool:
        """Whether any upload is in progress."""
        return any(p.receiving for p in self._protocols.values())

    def _for_us(self, message) -> bool:
        ok = message.target_system in (0, self._ids[0]) and message.target_component in (
            0,
            self._ids[1],
        )
        if not ok:
            self.ignored_not_for_us += 1
        return ok

    def _ack(self, target: tuple[int, int], result: int, mission_type: int) -> None:
        self._send(mavlink.MAVLink_mission_ack_message(target[0], target[1], result, mission_type))

    def _request(self, prot: _ApItemProtocol, now: float) -> None:
        prot.time_last_request = now
        self._send(
            mavlink.MAVLink_mission_request_message(
                prot.dest[0], prot.dest[1], prot.request_i, prot.mission_type
            )
        )

    def _max_items(self, mission_type: int, now: float) -> int:
        if now < self._ready_at_s:
            return 0
        return self._capacity.get(mission_type, 0)

    def _stop(self, prot: _ApItemProtocol) -> None:
        prot.receiving = False
        prot.buffer = []

    def handle(self, message, now: float) -> None:
        """Process one received message (any type; non-mission messages are ignored)."""
        handler = self._HANDLERS.get(message.get_type())
        if handler is None or not self._for_us(message):
            return
        mission_type = int(getattr(message, "mission_type", MISSION))
        prot = self._protocols.get(mission_type)
        if prot is None:
            # Also MISSION_CLEAR_ALL for 255 (MAV_MISSION_TYPE_ALL): there is no protocol for
            # "all" (GCS_MAVLINK::handle_mission_clear_all; seen on ArduCopter 4.7.0-dev SITL).
            self._ack(_src(message), UNSUPPORTED, mission_type)
            return
        handler(self, message, prot, now)

    def update(self, now: float) -> None:
        """Re-request and time out each receiving protocol."""
        for prot in self._protocols.values():
            if not prot.receiving:
                continue
            if now - prot.time_last_receive > self._timings.transfer_timeout_s:
                self._stop(prot)
                # The ACK goes out at once, the text after it (GCS_SEND_TEXT is queued):
                # recorded in ardupilot_stalled_upload.jsonl.
                self._ack(prot.dest, OPERATION_CANCELLED, prot.mission_type)
                self._text(SEVERITY_WARNING, "Mission upload timeout")
            elif now - prot.time_last_request > self._timings.request_interval_s:
                self._request(prot, now)

    def _on_count(self, message, prot: _ApItemProtocol, now: float) -> None:
        src = _src(message)
        if prot.receiving:
            if src != prot.dest:
                self._ack(src, DENIED, prot.mission_type)
                return
            self._stop(prot)  # the same GCS starts over: free and allocate again
        max_items = self._max_items(prot.mission_type, now)
        if message.count > max_items:
            self._ack(src, NO_SPACE, prot.mission_type)
            self._text(SEVERITY_WARNING, f"Only {max_items} items are supported")
            return
        if not prot.atomic:
            # Non-atomic: the old plan is cut to the new length before any item arrives.
            self._store.truncate(prot.mission_type, int(message.count))
        if message.count == 0:
            if prot.atomic:
                self._store.replace_items(prot.mission_type, ())
            self._complete(prot, src)
            return
        prot.receiving = True
        prot.request_i = 0
        prot.request_last = int(message.count) - 1
        prot.dest = src
        prot.buffer = []
        prot.time_last_receive = now
        self._request(prot, now)

    def _complete(self, prot: _ApItemProtocol, src: tuple[int, int]) -> None:
        if prot.atomic:
            self._store.replace_items(prot.mission_type, tuple(prot.buffer))
        self._stop(prot)
        if prot.mission_type == MISSION:
            self._text(SEVERITY_INFO, "Flight plan received")
        self._ack(src, ACCEPTED, prot.mission_type)

    def _on_item(self, message, prot: _ApItemProtocol, now: float) -> None:
        src = _src(message)
        if not prot.receiving:
            # GCS_MAVLINK::handle_mission_item: no upload in progress -> ERROR. So a GCS whose
            # final ACK was lost and that re-sends the last item hears ERROR, not ACCEPTED
            # (unlike PX4); it has to read the mission back to learn that it arrived.
            self._ack(src, ERROR, prot.mission_type)
            return
        if message.seq != prot.request_i:
            self.ignored_out_of_sequence += 1
            self._ack(src, INVALID_SEQUENCE, prot.mission_type)  # and keep going
            return
        if src != prot.dest:
            self._ack(src, DENIED, prot.mission_type)
            return
        try:
            item = item_from_wire(message)
        except ValueError:
            result = INVALID_PARAM1  # an infinite param
        else:
            result = ardupilot_check(item)
        if result == ACCEPTED:
            stored = self._mission_readback(item)  # per mission type (fence, rally too)
            if prot.mission_type == MISSION and item.seq == 0:
                stored = home_item(self._home())  # seq 0 is home, whatever was sent
            if prot.atomic:
                prot.buffer.append(stored)
            elif not self._store.write_item(prot.mission_type, stored):
                result = ERROR
        if result != ACCEPTED:
            self._stop(prot)
            self._ack(src, result, prot.mission_type)
            return
        prot.time_last_receive = now
        prot.request_i += 1
        if prot.request_i > prot.request_last:
            self._complete(prot, src)
        else:
            self._request(prot, now)

    def _on_request_list(self, message, prot: _ApItemProtocol, now: float) -> None:
        src = _src(message)
        if prot.receiving:
            self._ack(src, DENIED, prot.mission_type)
            return
        count = self._store.count(prot.mission_type)
        self._send(mavlink.MAVLink_mission_count_message(src[0], src[1], count, prot.mission_type))

    def _on_request(self, message, prot: _ApItemProtocol, now: float) -> None:
        src = _src(message)
        if prot.receiving:
            self._ack(src, DENIED, prot.mission_type)
            return
        items = self._store.stored(prot.mission_type)
        seq = int(message.seq)
        is_home = prot.mission_type == MISSION and seq == 0  # "always allow HOME to be read"
        if seq >= len(items) and not is_home:
            # "try to educate the GCS on the actual size of the mission"
            self._send(
                mavlink.MAVLink_mission_count_message(
                    src[0], src[1], len(items), prot.mission_type
                )
            )
            self._ack(src, ERROR, prot.mission_type)
            return
        item = home_item(self._home()) if is_home else items[seq]
        as_int = message.get_type() == "MISSION_REQUEST_INT"
        self._send(item_to_wire(item, as_int=as_int, target=src))

    def _on_clear_all(self, message, prot: _ApItemProtocol, now: float) -> None:
        src = _src(message)
        if prot.receiving:
            self._ack(src, ERROR, prot.mission_type)
            return
        self._store.replace_items(prot.mission_type, (), current=0)
        self._ack(src, ACCEPTED, prot.mission_type)

    def _on_set_current(self, message, prot: _ApItemProtocol, now: float) -> None:
        self._store.set_current(int(message.seq))

    def _on_ack(self, message, prot: _ApItemProtocol, now: float) -> None:
        return  # downloads are stateless on ArduPilot: the final ACK changes nothing

    _HANDLERS: ClassVar[dict[str, Callable]] = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM": _on_item,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST": _on_request,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_ACK": _on_ack,
        "MISSION_CLEAR_ALL": _on_clear_all,
        "MISSION_SET_CURRENT": _on_set_current,
    }
