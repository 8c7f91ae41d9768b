"""The vehicle side of the MAVLink parameter protocol, as PX4 and ArduCopter answer it.

A sans-I/O server like the mission servers of `mavlink_bridge.loopback.transfer`: the
autopilot hands it PARAM_REQUEST_LIST, PARAM_REQUEST_READ and PARAM_SET with the time, and it
sends PARAM_VALUE through the ``send`` callback. The table and every firmware difference come
from the profile's `missions.firmware.ParamProtocol`; what follows is read off PX4
``src/modules/mavlink/mavlink_parameters.cpp`` (v1.15.2) and ArduPilot
``libraries/GCS_MAVLink/GCS_Param.cpp`` / ``libraries/AP_Param/AP_Param.cpp`` (4.7.0-dev):

- PX4 answers only requests addressed to its own system id; ArduPilot's routing also takes
  broadcasts (target system 0).
- Unknown names, unknown indexes and (ArduPilot) NaN / infinite values get no answer at all:
  PX4 logs "unknown param" on its console, ArduPilot returns silently.
- PX4 takes a PARAM_SET only when its ``param_type`` matches the parameter (INT32 for an
  integer, REAL32 for a float) and reads an integer's four bytes from ``param_value``
  (bytewise); ArduPilot takes any type, converts the float the way ``AP_Param::set_float``
  does (+-0.01, clamped to the integer type, truncated) and answers integers cast to float.
- The PARAM_VALUE echo: PX4 carries the parameter's index, ArduPilot -1 after a set and the
  requested index (-1 when asked by name) after a read. PX4 also resends every changed,
  unsaved parameter soon after a change (``send_untransmitted``, 5 ms after the
  parameter_update; 11-20 ms in the recorded v1.15.2 SITL session). That SITL kept the
  parameters "unsaved" for the whole session (the source's autosave 300 ms later would clear
  them; it did not), so every later change resends all of them: so does the loopback.
- PARAM_REQUEST_LIST: PX4 first sends ``_HASH_CHECK`` (index -1, UINT32, a CRC-32 of the
  names and values), then the parameters in name order, 20 per loop; a second request while
  one runs restarts at index 0 without the hash, and PARAM_SET ``_HASH_CHECK`` stops it.
  ArduPilot streams its ``var_info`` order, 5 per loop (no flow control), and restarts on
  every request. ArduPilot's banner STATUSTEXTs before the list are not reproduced.

`ParameterServer.values` is a plain dict of the current values (ints for integer types),
safe to read from any thread.
"""

from __future__ import annotations

import math
import struct
import threading
import zlib
from collections.abc import Callable, Mapping

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.errors import BridgeValueError
from missions.firmware import PARAM_INT8, PARAM_INT16, PARAM_INT32, PARAM_REAL32, ParamProtocol

__all__ = ["PARAM_MESSAGES", "ParameterServer", "px4_param_hash"]

PARAM_MESSAGES = frozenset({"PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"})

_INT_RANGES = {
    PARAM_INT8: (-(2**7), 2**7 - 1),
    PARAM_INT16: (-(2**15), 2**15 - 1),
    PARAM_INT32: (-(2**31), 2**31 - 1),
}
_HASH_NAME = "_HASH_CHECK"
_MAV_PARAM_TYPE_UINT32 = 5
_MASK32 = 0xFFFFFFFF
_FLT_EPSILON = 1.1920928955078125e-07

Value = int | float


def _f32(value: float) -> float:
    return struct.unpack("<f", struct.pack("<f", value))[0]


def _raw_bytes(type_: int, value: Value) -> bytes:
    """The four bytes a parameter holds (PX4 hashes and sends these)."""
    return struct.pack("<i", int(value)) if type_ in _INT_RANGES else struct.pack("<f", value)


def px4_param_hash(table: Mapping[str, tuple[int, Value]]) -> int:
    """PX4's ``param_hash_check``: CRC-32 (NuttX ``crc32part``: no pre / post inversion) over
    each used parameter's name and its four value bytes, in index order.

    `table`: name -> (type, value).
    """
    crc = 0
    for name, (type_, value) in table.items():
        for chunk in (name.encode(), _raw_bytes(type_, value)):
            crc = zlib.crc32(chunk, crc ^ _MASK32) ^ _MASK32
    return crc & _MASK32


class _RawParamValue(mavlink.MAVLink_param_value_message):
    """PARAM_VALUE whose ``param_value`` goes out as exactly these four bytes.

    pymavlink packs the field from a Python float, which can change the payload of a NaN
    bit pattern (an int32 such as -4194305 sent bytewise); PX4 memcpy's the integer.
    """

    def __init__(self, name: bytes, raw: bytes, type_: int, count: int, index: int) -> None:
        super().__init__(name, struct.unpack("<f", raw)[0], type_, count, index & 0xFFFF)
        self._raw_value = raw

    def pack(self, mav, force_mavlink1: bool = False) -> bytes:
        payload = self._raw_value + struct.pack(
            "<HH16sB", self.param_count, self.param_index, self._param_id_raw,
            self.param_type,
        )  # fmt: skip
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)


def _checked(name: str, type_: int, value: object) -> Value:
    """An override given to the vehicle, as the parameter stores it."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise BridgeValueError(f"parameter {name} must be a finite number, got {value!r}")
    if type_ in _INT_RANGES:
        low, high = _INT_RANGES[type_]
        if value != int(value) or not low <= value <= high:
            raise BridgeValueError(
                f"parameter {name} is an integer in [{low}, {high}], got {value!r}")
        return int(value)
    return _f32(float(value))


def _first_field_bytes(message) -> bytes:
    """The four bytes of a received PARAM_SET's first field (``param_value``), as sent.

    From the packet itself: pymavlink's ``get_payload`` slices a MAVLink 2 packet from the
    wrong offset, and its float can change a NaN bit pattern.
    """
    buf = message.get_msgbuf()
    if not buf:  # a message built here, never packed
        return struct.pack("<f", float(message.param_value))
    header = 10 if buf[0] == 0xFD else 6  # MAVLink 2 / MAVLink 1 header length
    length = buf[1]
    # MAVLink 2 drops trailing zero bytes of the payload; they read as zeros.
    return (bytes(buf[header : header + min(length, 4)]) + bytes(4))[:4]


class ParameterServer:
    """The parameter store of one loopback vehicle and its side of the parameter protocol.

    Parameters
    ----------
    protocol : ParamProtocol
        The firmware's table and wire behaviour (``profile_of(name).params``).
    send : callable
        Sends one pymavlink message to the ground station.
    system_id, component_id : int
        The vehicle's ids (the system id is also the value of ``protocol.sysid_param``).
    overrides : mapping, optional
        Name -> value at boot instead of the firmware default (like SITL's ``--defaults``
        file or PX4's ``param set``). Unknown names and values the type cannot hold raise
        `BridgeValueError`.
    on_change : callable, optional
        Called with `values` after every PARAM_SET that changes a value (on the caller's
        thread: the autopilot's loop), e.g. to feed a flight model the new speed or radius.
    """

    def __init__(
        self,
        protocol: ParamProtocol,
        *,
        send: Callable[[object], None],
        system_id: int,
        component_id: int,
        overrides: Mapping[str, float] | None = None,
        on_change: Callable[[dict[str, Value]], None] | None = None,
    ) -> None:
        self._protocol = protocol
        self._on_change = on_change
        self._send = send
        self._system_id = system_id
        self._component_id = component_id
        self._names = tuple(protocol.defaults)
        self._index = {name: i for i, name in enumerate(self._names)}
        self._types = {name: type_ for name, (type_, _) in protocol.defaults.items()}
        self._lock = threading.Lock()
        self._values: dict[str, Value] = {
            name: _checked(name, type_, default)
            for name, (type_, default) in protocol.defaults.items()
        }
        self._values[protocol.sysid_param] = system_id
        for name, value in (overrides or {}).items():
            if name not in self._types:
                raise BridgeValueError(
                    f"unknown parameter {name!r} (this vehicle has {', '.join(self._names)})")
            self._values[name] = _checked(name, self._types[name], value)
        self._list_next: int | None = None  # next index to stream; -1: the PX4 hash first
        self._unsaved: set[str] = set()  # PX4: changed since boot, resent after each change
        self._resend_at: float | None = None

    # -- the store ------------------------------------------------------------------------------

    def values(self) -> dict[str, Value]:
        """The current values by name (a copy; ints for integer parameters)."""
        with self._lock:
            return dict(self._values)

    @property
    def count(self) -> int:
        """``param_count`` of every PARAM_VALUE."""
        return len(self._names)

    @property
    def streaming(self) -> bool:
        """Whether a PARAM_REQUEST_LIST answer is still being sent."""
        return self._list_next is not None

    # -- the protocol ---------------------------------------------------------------------------

    def handle(self, message, now_s: float) -> None:
        """Answer one PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET (others are ignored)."""
        kind = message.get_type()
        if kind not in PARAM_MESSAGES or not self._addressed_to_me(message):
            return
        if kind == "PARAM_REQUEST_LIST":
            self._start_list()
        elif kind == "PARAM_REQUEST_READ":
            self._read(message)
        else:
            self._set(message, now_s)

    def update(self, now_s: float) -> None:
        """Stream the next burst of a list, and PX4's resend of changed parameters."""
        if self._resend_at is not None and now_s >= self._resend_at:
            self._resend_at = None
            for name in self._names:
                if name in self._unsaved:
                    self._send_value(name, self._index[name])
        for _ in range(self._protocol.list_burst):
            if self._list_next is None:
                break
            if self._list_next < 0:
                self._send_hash()
                self._list_next = 0
                continue
            index = self._list_next
            self._list_next = index + 1 if index + 1 < len(self._names) else None
            self._send_value(self._names[index], index)

    def _addressed_to_me(self, message) -> bool:
        system, component = int(message.target_system), int(message.target_component)
        systems = (0, self._system_id) if self._protocol.answers_broadcast else (
            self._system_id,)
        return system in systems and component in (0, self._component_id)

    def _start_list(self) -> None:
        if self._protocol.list_starts_with_hash and self._list_next is None:
            self._list_next = -1
        else:
            self._list_next = 0 if self._names else None

    def _read(self, message) -> None:
        index = int(message.param_index)
        if index >= 0:
            if index < len(self._names):
                self._send_value(self._names[index], index)
            return
        name = message.param_id
        if self._protocol.list_starts_with_hash and name == _HASH_NAME:
            self._send_hash()
        elif name in self._index:
            self._send_value(name, self._index[name] if self._protocol.echo_index_known else -1)

    def _set(self, message, now_s: float) -> None:
        name = message.param_id
        if self._protocol.list_starts_with_hash and name == _HASH_NAME:
            self._list_next = None  # the ground station has the cached copy
            return
        type_ = self._types.get(name)
        if type_ is None:
            return
        # PX4: INT32 for an integer parameter, REAL32 for a float one, else dropped.
        wanted = PARAM_INT32 if type_ in _INT_RANGES else PARAM_REAL32
        if self._protocol.set_type_must_match and int(message.param_type) != wanted:
            return
        value: Value | None
        if self._protocol.int_bytewise:
            value = self._bytewise_value(message, type_)
        else:
            value = self._c_cast_value(float(message.param_value), type_)
        if value is None:
            return
        with self._lock:
            old = self._values[name]
            self._values[name] = value
        # param_set_internal (PX4): an int changed if different, a float if by > FLT_EPSILON.
        changed = old != value if type_ in _INT_RANGES else abs(old - value) > _FLT_EPSILON
        self._send_value(name, self._index[name] if self._protocol.echo_index_known else -1)
        resend_after_s = self._protocol.resend_changed_after_s
        if changed and resend_after_s is not None:
            self._unsaved.add(name)
            self._resend_at = now_s + resend_after_s
        if old != value and self._on_change is not None:
            self._on_change(self.values())

    @staticmethod
    def _bytewise_value(message, type_: int) -> Value:
        # PX4 param_set(param, &set.param_value): the four bytes, as the parameter's type.
        raw = _first_field_bytes(message)
        if type_ in _INT_RANGES:
            return struct.unpack("<i", raw)[0]
        return struct.unpack("<f", raw)[0]

    @staticmethod
    def _c_cast_value(value: float, type_: int) -> Value | None:
        # ArduPilot AP_Param::set_float (and handle_param_set's NaN / inf check).
        if not math.isfinite(value):
            return None
        if type_ not in _INT_RANGES:
            return _f32(value)
        low, high = _INT_RANGES[type_]
        value = _f32(value + (0.01 if value >= 0 else -0.01))
        return int(min(max(value, low), high))  # the C conversion truncates toward zero

    def _send_hash(self) -> None:
        with self._lock:
            table = {name: (self._types[name], self._values[name]) for name in self._names}
        raw = struct.pack("<I", px4_param_hash(table))
        self._send(_RawParamValue(_HASH_NAME.encode(), raw, _MAV_PARAM_TYPE_UINT32,
                                  self.count, -1))

    def _send_value(self, name: str, index: int) -> None:
        type_ = self._types[name]
        with self._lock:
            value = self._values[name]
        if self._protocol.int_bytewise and type_ in _INT_RANGES:
            raw = _raw_bytes(type_, value)
        else:
            raw = struct.pack("<f", float(value))
        self._send(_RawParamValue(name.encode(), raw, type_, self.count, index))
