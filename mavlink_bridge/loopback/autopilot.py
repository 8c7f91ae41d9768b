"""A loopback autopilot: a PX4- or ArduPilot-like vehicle on a real 127.0.0.1 socket.

It speaks the vehicle side of the MAVLink mission protocol exactly as the profile's firmware
does (see `mavlink_bridge.loopback.transfer`) and its parameter protocol over the firmware's
parameter table (`mavlink_bridge.loopback.params`), sends HEARTBEATs, answers commands, signs and
checks signatures, and hands everything that is not the mission protocol to a pluggable
`~mavlink_bridge.loopback.vehicle.VehicleModel`. Ground stations, MAVSDK, QGroundControl and
MAVProxy can all connect to it, so uploads are tested without hardware::

    with LoopbackAutopilot(profile="px4") as vehicle:
        upload_somehow(f"udpout:127.0.0.1:{vehicle.port}")
        vehicle.stored(0)

Run as a process (for manual tests or other tools)::

    python -m mavlink_bridge.loopback --listen 127.0.0.1:14550 --profile px4

UDP behaves like a SITL "udpin" endpoint: it answers whoever last sent it a valid (and, with
signing, correctly signed) packet. TCP serves one client at a time, like ArduPilot SITL ports.
"""

from __future__ import annotations

import argparse
import math
import select
import socket
import time
from collections.abc import Callable, Mapping
from typing import Any

from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.errors import BridgeValueError, SigningError
from mavlink_bridge.loopback._loop_thread import LoopThread
from mavlink_bridge.loopback._process import run_until_signalled
from mavlink_bridge.loopback.link import LinkCounters, PacketGate, signing_timestamp_now
from mavlink_bridge.loopback.params import PARAM_MESSAGES, ParameterServer
from mavlink_bridge.loopback.storage import (
    ardupilot_firmware_readback,
    px4_firmware_readback,
)
from mavlink_bridge.loopback.transfer import (
    ARDUPILOT_TIMINGS,
    PX4_TIMINGS,
    ArduPilotMissionServer,
    Px4MissionServer,
    VehicleTimings,
    WritableMissionStore,
)
from mavlink_bridge.loopback.vehicle import MissionStore, StationaryVehicle, VehicleModel
from mavlink_bridge.signing import load_key
from missions.firmware import FIRMWARES, PX4, profile_of
from missions.items import MissionItem

__all__ = [
    "ARDUPILOT_TIMINGS",
    "DEFAULT_CAPACITY",
    "PROFILES",
    "PX4_TIMINGS",
    "LinkCounters",
    "LoopbackAutopilot",
    "VehicleTimings",
    "main",
]

PROFILES = FIRMWARES  # ("px4", "ardupilot"): the firmware profiles of missions.firmware

# Item limits per mission type (mission, fence, rally). PX4: dataman sizes of a typical build;
# ArduPilot: a Pixhawk's storage (724 commands of 15 bytes), 70 fence points, 10 rally points.
DEFAULT_CAPACITY = {
    "px4": {0: 2000, 1: 64, 2: 8},
    "ardupilot": {0: 724, 1: 70, 2: 10},
}

_CAPABILITIES = (
    mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
_CMD_DO_SET_MISSION_CURRENT = 224
# Whether the firmware takes MAV_CMD_DO_SET_MISSION_CURRENT: the profile's
# accepts_do_set_mission_current (PX4 v1.15.2 SITL answers COMMAND_ACK UNSUPPORTED).
_CMD_DO_SET_MODE = 176
_CMD_REQUEST_MESSAGE = 512
_CMD_GET_HOME_POSITION = 410  # deprecated, still answered by both stacks
# HOME_POSITION, as the firmwares send it once home is set: PX4 streams it (mavlink_main.cpp,
# configure_stream_local("HOME_POSITION", 0.5f): every 2 s); ArduPilot sends it when home is
# set or moves (AP_AHRS::set_home -> GCS_SEND_MESSAGE(MSG_HOME)) and on request, no stream.
# Both answer MAV_CMD_REQUEST_MESSAGE(242) / MAV_CMD_GET_HOME_POSITION, and neither sends it
# while home is unset (home 0, 0 here, as StationaryVehicle reports before a GPS fix).
_HOME_STREAM_PERIOD_S = {"px4": 2.0, "ardupilot": None}
_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
_LOOP_PERIOD_S = 0.005  # select timeout: bounds timer jitter, costs ~nothing when idle


def _parse_listen(listen: str) -> tuple[str, str, int]:
    """``"[udp:|tcp:]host:port"`` -> (scheme, host, port)."""
    scheme = "udp"
    rest = listen
    for prefix in ("udp:", "udpin:", "tcp:", "tcpin:"):
        if listen.startswith(prefix):
            scheme = prefix.rstrip(":").removesuffix("in")
            rest = listen[len(prefix) :]
            break
    host, sep, port_text = rest.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 <= int(port_text) <= 65535:
        raise BridgeValueError(f"listen must be '[udp:|tcp:]host:port', got {listen!r}")
    return scheme, host, int(port_text)


class _Sink:
    """File-like target for pymavlink's ``MAVLink.send``: writes go to the current peer."""

    def __init__(self, autopilot: LoopbackAutopilot) -> None:
        self._autopilot = autopilot

    def write(self, data: bytes) -> None:
        self._autopilot._write(data)


class LoopbackAutopilot:
    """A simulated PX4 / ArduPilot flight controller on a local socket, run by one thread.

    Parameters
    ----------
    profile : {"px4", "ardupilot"}
        Which firmware's mission protocol behaviour to reproduce.
    listen : str
        ``"127.0.0.1:0"`` (UDP, port 0 = any free port) or ``"tcp:127.0.0.1:0"``.
    system_id, component_id : int
        The vehicle's MAVLink ids.
    capacity : int or mapping, optional
        Maximum items: one number for the mission (fence / rally keep their defaults) or
        ``{mission_type: count}``. Default `DEFAULT_CAPACITY` of the profile.
    signing_key : bytes, optional
        32-byte MAVLink 2 signing secret. When set, every packet sent is signed and every
        packet received must be signed with it and fresh, otherwise it is dropped and counted.
    vehicle : VehicleModel, optional
        The aircraft behind the protocol; default `StationaryVehicle`.
    clock : callable, optional
        Monotonic seconds; inject a fake clock to test timeouts without waiting.
    timings : VehicleTimings, optional
        Upload re-request interval and timeout; default the profile's firmware values.
    not_ready_s : float
        ArduPilot only: for this long after `start` mission storage is "initialising".
    tick_hz : float
        How often `VehicleModel.tick` runs.
    heartbeat_hz : float
        HEARTBEAT (and MISSION_CURRENT) rate.
    link_id : int
        Signing link id used for outgoing packets.
    udp_peers : {"last", "all"}
        UDP only. ``"last"`` (default): reply to the last address heard from, like a SITL
        "udpin" port. ``"all"``: send to every address heard from in the last
        `peer_timeout_s`, like a telemetry radio or mavlink-router shared by several ground
        stations (MAVSDK and our bridge on one vehicle).
    peer_timeout_s : float
        How long a silent UDP peer keeps receiving with ``udp_peers="all"``.
    readback : {"documented", "firmware"}
        What a download returns. ``"documented"`` (default): PX4 returns items exactly as
        uploaded; ArduPilot applies the changes the project reference documents (frame 6 -> 3,
        NaN -> 0.0, autocontinue 1, home at 0). ``"firmware"``: the per-command storage of the
        real firmware (`mavlink_bridge.loopback.storage`): PX4 drops unused params, wraps yaw
        and answers in the ``_INT`` frames; ArduCopter keeps only what its 15-byte commands
        hold (integer hold time, centimetre altitudes, ...). Use it to prove a GCS's
        verification tolerates real vehicles.
    params : mapping, optional
        Parameter values at boot instead of the firmware defaults of
        ``missions.firmware.profile_of(profile).params`` (like SITL's ``--defaults`` file);
        the system id parameter always holds `system_id`. Unknown names raise
        `BridgeValueError`. Ground stations read and change them with the MAVLink parameter
        protocol; `params` (the property) returns the current values.
    on_params : callable, optional
        Called with the current values (a dict) once at `start` and after every PARAM_SET
        that changes one, on the autopilot's thread: how a flight model follows
        ``WPNAV_SPEED`` / ``MPC_XY_CRUISE`` and the acceptance radius
        (``profile_of(profile).params.flight_model_values`` converts them).
    """

    def __init__(
        self,
        profile: str = "px4",
        listen: str = "127.0.0.1:0",
        *,
        system_id: int = 1,
        component_id: int = 1,
        capacity: int | Mapping[int, int] | None = None,
        signing_key: bytes | None = None,
        vehicle: VehicleModel | None = None,
        clock: Callable[[], float] = time.monotonic,
        timings: VehicleTimings | None = None,
        not_ready_s: float = 0.0,
        tick_hz: float = 20.0,
        heartbeat_hz: float = 1.0,
        link_id: int = 0,
        udp_peers: str = "last",
        peer_timeout_s: float = 10.0,
        readback: str = "documented",
        params: Mapping[str, float] | None = None,
        on_params: Callable[[dict[str, int | float]], None] | None = None,
    ) -> None:
        if readback not in ("documented", "firmware"):
            raise BridgeValueError(f"readback must be 'documented' or 'firmware', got {readback!r}")
        self._firmware_readback = readback == "firmware"
        if profile not in PROFILES:
            raise BridgeValueError(f"profile must be one of {PROFILES}, got {profile!r}")
        for name, value in (("system_id", system_id), ("component_id", component_id)):
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 255:
                raise BridgeValueError(f"{name} must be an int in [1, 255], got {value!r}")
        if signing_key is not None and (
            not isinstance(signing_key, (bytes, bytearray)) or len(signing_key) != 32
        ):
            raise BridgeValueError("signing_key must be 32 bytes")
        for name, rate in (("tick_hz", tick_hz), ("heartbeat_hz", heartbeat_hz)):
            if not (isinstance(rate, (int, float)) and math.isfinite(rate) and rate > 0):
                raise BridgeValueError(f"{name} must be a positive number, got {rate!r}")
        if not (isinstance(not_ready_s, (int, float)) and not_ready_s >= 0):
            raise BridgeValueError(f"not_ready_s must be >= 0, got {not_ready_s!r}")
        if udp_peers not in ("last", "all"):
            raise BridgeValueError(f"udp_peers must be 'last' or 'all', got {udp_peers!r}")
        self._scheme, self._host, self._port = _parse_listen(listen)
        self._all_peers = udp_peers == "all"
        self._peer_timeout_s = float(peer_timeout_s)
        self._peers: dict[tuple[str, int], float] = {}  # address -> last heard (clock)
        self.profile = profile
        self.system_id = system_id
        self.component_id = component_id
        caps = dict(DEFAULT_CAPACITY[profile])
        if isinstance(capacity, bool):
            raise BridgeValueError(f"capacity must be an int or a mapping, got {capacity!r}")
        if isinstance(capacity, int):
            caps[0] = capacity
        elif capacity is not None:
            caps.update({int(k): int(v) for k, v in capacity.items()})
        if any(v < 0 for v in caps.values()):
            raise BridgeValueError(f"capacity must be >= 0, got {caps}")
        self.capacity = caps
        self._vehicle = vehicle if vehicle is not None else StationaryVehicle()
        self._clock = clock
        self._firmware = profile_of(profile)
        self._timings = timings or (PX4_TIMINGS if self._firmware is PX4 else ARDUPILOT_TIMINGS)
        self._not_ready_s = float(not_ready_s)
        self._tick_period = 1.0 / tick_hz
        self._heartbeat_period = 1.0 / heartbeat_hz
        self._store = WritableMissionStore(marks_current=self._firmware.marks_current)

        self._mav = mavlink.MAVLink(_Sink(self), srcSystem=system_id, srcComponent=component_id)
        self._signing_key = bytes(signing_key) if signing_key is not None else None
        if self._signing_key is not None:
            self._mav.signing.secret_key = self._signing_key
            self._mav.signing.sign_outgoing = True
            self._mav.signing.link_id = link_id
            self._mav.signing.timestamp = signing_timestamp_now()
        self._gate = PacketGate(signing_key=self._signing_key, own_signing=self._mav.signing)
        self._params = ParameterServer(
            self._firmware.params, send=self._send, system_id=system_id,
            component_id=component_id, overrides=params, on_change=on_params,
        )  # fmt: skip
        self._on_params = on_params

        self._sock: socket.socket | None = None
        self._conn: socket.socket | None = None  # TCP client
        self._conn_parser = None
        self._peer: tuple[str, int] | None = None
        self._server: Px4MissionServer | ArduPilotMissionServer | None = None
        self._loop = LoopThread("LoopbackAutopilot")
        self._sent_current: int | None = None
        self._sent_home: tuple[float, float, float] | None = None

    # -- public API -----------------------------------------------------------------------------

    @property
    def port(self) -> int:
        """The bound port (after `start`)."""
        if self._sock is None:
            raise RuntimeError("LoopbackAutopilot is not started")
        return self._sock.getsockname()[1]

    @property
    def address(self) -> str:
        """``"udpout:127.0.0.1:PORT"`` / ``"tcp:127.0.0.1:PORT"``: a pymavlink connection string."""
        kind = "udpout" if self._scheme == "udp" else "tcp"
        return f"{kind}:{self._host}:{self.port}"

    @property
    def missions(self) -> MissionStore:
        """The stored missions (read view, thread-safe)."""
        return self._store

    @property
    def peer(self) -> tuple[str, int] | None:
        """Address replies go to (the last ground station that sent a valid packet)."""
        return self._peer

    def stored(self, mission_type: int = 0) -> tuple[MissionItem, ...]:
        """The items of `mission_type` the vehicle holds now (0 mission, 1 fence, 2 rally)."""
        return self._store.stored(mission_type)

    @property
    def params(self) -> dict[str, int | float]:
        """The vehicle's parameters now, by name (a copy: ints for integer parameters,
        floats as float32 holds them). Ground stations change them with PARAM_SET."""
        return self._params.values()

    def counters(self) -> LinkCounters:
        """Received / rejected packet counters."""
        return self._gate.counters()

    @property
    def busy(self) -> bool:
        """Whether a mission transfer is in progress on the vehicle."""
        return self._server is not None and self._server.busy

    @property
    def error(self) -> BaseException | None:
        """An exception that stopped the loop thread (None while healthy)."""
        return self._loop.error

    @property
    def alive(self) -> bool:
        """Whether the loop thread runs (started, not stopped, not ended by an error)."""
        return self._loop.alive

    def start(self) -> LoopbackAutopilot:
        """Bind the socket and start the loop thread. Returns self."""
        if self._loop.started:
            raise RuntimeError("LoopbackAutopilot already started")
        if self._scheme == "udp":
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        else:
            sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((self._host, self._port))
            if self._scheme == "tcp":
                sock.listen(1)
        except OSError:
            sock.close()
            raise
        sock.setblocking(False)
        self._sock = sock
        now = self._clock()
        common: dict[str, Any] = {
            "store": self._store,
            "send": self._send,
            "statustext": self._statustext,
            "system_id": self.system_id,
            "component_id": self.component_id,
            "capacity": self.capacity,
            "timings": self._timings,
        }
        if self._firmware is PX4:
            self._server = Px4MissionServer(
                **common, readback=px4_firmware_readback if self._firmware_readback else None
            )
        else:
            self._server = ArduPilotMissionServer(
                **common,
                home=self._vehicle.home,
                ready_at_s=now + self._not_ready_s,
                mission_readback=(
                    ardupilot_firmware_readback if self._firmware_readback else None
                ),
            )
        if self._on_params is not None:
            self._on_params(self._params.values())  # before the thread: nothing runs yet
        self._loop.start(self._run, name=f"loopback-{self.profile}-{self.port}")
        return self

    def stop(self) -> None:
        """Stop the thread and close the sockets (idempotent)."""
        self._loop.stop()
        for sock in (self._conn, self._sock):
            if sock is not None:
                sock.close()
        self._conn = None
        self._sock = None

    def __enter__(self) -> LoopbackAutopilot:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- the loop -------------------------------------------------------------------------------

    def _run(self) -> None:
        next_heartbeat = next_tick = next_home = self._clock()
        home_period = _HOME_STREAM_PERIOD_S[self.profile]
        while not self._loop.stopping.is_set():
            readable = [s for s in (self._sock, self._conn) if s is not None]
            ready, _, _ = select.select(readable, [], [], _LOOP_PERIOD_S)
            for sock in ready:
                self._receive(sock)
            now = self._clock()
            self._mission_server.update(now)
            self._params.update(now)
            if now >= next_heartbeat:
                next_heartbeat = max(next_heartbeat + self._heartbeat_period, now)
                self._send_heartbeat()
                self._send_mission_current()
            elif self._store.current_seq != self._sent_current:
                self._send_mission_current()
            if home_period is not None and now >= next_home:
                next_home = max(next_home + home_period, now)
                self._send_home_position()
            elif home_period is None and self._home_key() != self._sent_home:
                self._send_home_position()  # ArduPilot: when home is set or moves
            if now >= next_tick:
                next_tick = max(next_tick + self._tick_period, now)
                for message in self._vehicle.tick(now, self._store) or ():
                    self._send(message)

    def _receive(self, sock: socket.socket) -> None:
        if self._scheme == "udp":
            while True:
                try:
                    data, addr = sock.recvfrom(65535)
                except (BlockingIOError, InterruptedError):
                    return
                except OSError:
                    return  # e.g. ICMP port unreachable from a vanished peer
                accepted = self._gate.feed(PacketGate.new_parser(), data, datagram=True)
                if accepted:
                    self._peer = addr
                    self._peers[addr] = self._clock()
                for message in accepted:
                    self._dispatch(message)
        elif sock is self._sock:  # TCP listener: newest client replaces the old one
            try:
                conn, addr = sock.accept()
            except OSError:
                return
            if self._conn is not None:
                self._conn.close()
            conn.setblocking(False)
            self._conn, self._peer = conn, addr
            self._conn_parser = PacketGate.new_parser()
        else:
            try:
                data = sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                data = b""
            if not data:
                sock.close()
                self._conn = None
                return
            for message in self._gate.feed(self._conn_parser, data, datagram=False):
                self._dispatch(message)

    def _write(self, data: bytes) -> None:
        try:
            if self._scheme == "udp":
                if self._sock is None:
                    return
                if not self._all_peers:
                    if self._peer is not None:
                        self._sock.sendto(data, self._peer)
                    return
                now = self._clock()
                for addr, heard in list(self._peers.items()):
                    if now - heard > self._peer_timeout_s:
                        del self._peers[addr]
                    else:
                        self._sock.sendto(data, addr)
            elif self._conn is not None:
                self._conn.sendall(data)
        except OSError:
            self._gate.count("send_errors")

    def _send(self, message) -> None:
        self._mav.send(message)

    def _statustext(self, severity: int, text: str) -> None:
        self._send(mavlink.MAVLink_statustext_message(severity, text.encode()[:50]))

    def _send_heartbeat(self) -> None:
        state = self._vehicle.heartbeat_state()
        self._send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_QUADROTOR,
                self._firmware.mav_autopilot,
                state.base_mode,
                state.custom_mode,
                state.system_status,
                3,
            )
        )

    def _send_mission_current(self) -> None:
        seq = self._store.current_seq
        count = self._store.count(0)
        self._sent_current = seq
        self._send(mavlink.MAVLink_mission_current_message(seq, count if count else 65535))

    def _home_key(self) -> tuple[float, float, float] | None:
        home = self._vehicle.home()
        if home.lat_deg == 0.0 and home.lon_deg == 0.0:
            return None  # not set yet
        return (home.lat_deg, home.lon_deg, home.alt_amsl_m)

    def _send_home_position(self) -> bool:
        """HOME_POSITION if home is set (False, and nothing sent, otherwise)."""
        key = self._home_key()
        self._sent_home = key
        if key is None:
            return False
        lat, lon, alt = key
        self._send(
            mavlink.MAVLink_home_position_message(
                round(lat * 1e7), round(lon * 1e7), round(alt * 1000), 0.0, 0.0, 0.0,
                [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, 0,
            )
        )  # fmt: skip
        return True

    def _send_autopilot_version(self) -> None:
        version = self._firmware.firmware_version
        self._send(
            mavlink.MAVLink_autopilot_version_message(
                _CAPABILITIES | self._firmware.params.capabilities, version, 0, 0, 0,
                [0] * 8, [0] * 8, [0] * 8, 0, 0,
                0x4C4F4F50_00000000 | self.system_id,  # "LOOP": a recognisable uid
            )
        )  # fmt: skip

    # -- dispatch -------------------------------------------------------------------------------

    @property
    def _mission_server(self) -> Px4MissionServer | ArduPilotMissionServer:
        if self._server is None:
            raise RuntimeError("the loopback autopilot is not started")
        return self._server

    def _addressed_to_me(self, target_system: int, target_component: int) -> bool:
        return target_system in (0, self.system_id) and target_component in (0, self.component_id)

    def _dispatch(self, message) -> None:
        if message.get_srcSystem() == self.system_id and message.get_srcComponent() == (
            self.component_id
        ):
            return  # our own packets echoed back (e.g. by a relay loop)
        kind = message.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._on_command(message)
        elif kind == "SET_MODE":
            if message.target_system == self.system_id:
                result = self._vehicle.on_set_mode(
                    int(message.base_mode), int(message.custom_mode), self._store
                )
                self._ack_command(
                    message,
                    _CMD_DO_SET_MODE,
                    mavlink.MAV_RESULT_UNSUPPORTED if result is None else result,
                )
        elif kind in PARAM_MESSAGES:
            self._params.handle(message, self._clock())
        else:
            self._mission_server.handle(message, self._clock())

    def _ack_command(self, message, command: int, result: int) -> None:
        self._send(
            mavlink.MAVLink_command_ack_message(
                command, result, 0, 0, message.get_srcSystem(), message.get_srcComponent()
            )
        )

    def _on_command(self, message) -> None:
        if not self._addressed_to_me(message.target_system, message.target_component):
            return
        command = int(message.command)
        if message.get_type() == "COMMAND_LONG":
            params = tuple(float(getattr(message, f"param{i}")) for i in range(1, 8))
        else:
            params = (
                float(message.param1), float(message.param2), float(message.param3),
                float(message.param4), float(message.x), float(message.y), float(message.z),
            )  # fmt: skip
        if command == _CMD_DO_SET_MISSION_CURRENT and \
                not self._firmware.accepts_do_set_mission_current:
            self._ack_command(message, command, mavlink.MAV_RESULT_UNSUPPORTED)
            return
        if command == _CMD_DO_SET_MISSION_CURRENT:
            seq = params[0]
            ok = (
                math.isfinite(seq)
                and seq == int(seq)
                and not self._mission_server.busy
                and self._store.set_current(int(seq))
            )
            self._ack_command(
                message, command, mavlink.MAV_RESULT_ACCEPTED if ok else mavlink.MAV_RESULT_FAILED
            )
            if ok:
                self._send_mission_current()
            return
        result = self._vehicle.on_command(command, params, self._store)
        if result is not None:
            self._ack_command(message, command, int(result))
            return
        if command == _CMD_REQUEST_AUTOPILOT_CAPABILITIES or (
            command == _CMD_REQUEST_MESSAGE
            and params[0] == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        ):
            self._ack_command(message, command, mavlink.MAV_RESULT_ACCEPTED)
            self._send_autopilot_version()
        elif command == _CMD_REQUEST_MESSAGE and params[0] == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            self._ack_command(message, command, mavlink.MAV_RESULT_ACCEPTED)
            self._send_heartbeat()
        elif command == _CMD_GET_HOME_POSITION or (
            command == _CMD_REQUEST_MESSAGE
            and params[0] == mavlink.MAVLINK_MSG_ID_HOME_POSITION
        ):
            if self._home_key() is None:
                self._ack_command(message, command, mavlink.MAV_RESULT_FAILED)
            else:
                self._ack_command(message, command, mavlink.MAV_RESULT_ACCEPTED)
                self._send_home_position()
        elif command == _CMD_REQUEST_MESSAGE and (
            params[0] == mavlink.MAVLINK_MSG_ID_MISSION_CURRENT
        ):
            self._ack_command(message, command, mavlink.MAV_RESULT_ACCEPTED)
            self._send_mission_current()
        else:
            self._ack_command(message, command, mavlink.MAV_RESULT_UNSUPPORTED)


def main(argv: list[str] | None = None) -> int:
    """Run one loopback autopilot until SIGINT / SIGTERM.

    Prints one line ``listening <profile> <address>`` once the socket is bound, so a parent
    process can read the port when ``--listen`` used port 0.
    """
    parser = argparse.ArgumentParser(
        prog="python -m mavlink_bridge.loopback", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--listen", default="127.0.0.1:14550", help="[udp:|tcp:]host:port")
    parser.add_argument("--profile", choices=PROFILES, default="px4")
    parser.add_argument("--sysid", type=int, default=1)
    parser.add_argument("--compid", type=int, default=1)
    parser.add_argument("--capacity", type=int, default=None, help="max mission items")
    parser.add_argument(
        "--signing-key", default=None, help="64 hex digits, or a file holding the key"
    )
    parser.add_argument("--not-ready-s", type=float, default=0.0)
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="a parameter's value at boot instead of the firmware default")
    args = parser.parse_args(argv)
    params: dict[str, float] = {}
    for text in args.param:
        name, sep, value = text.partition("=")
        try:
            params[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name.strip():
            parser.error(f"--param must be NAME=VALUE, got {text!r}")
    try:
        key = load_key(args.signing_key) if args.signing_key else None
    except SigningError as exc:
        parser.error(str(exc))
    try:
        autopilot = LoopbackAutopilot(
            args.profile,
            args.listen,
            system_id=args.sysid,
            component_id=args.compid,
            capacity=args.capacity,
            signing_key=key,
            not_ready_s=args.not_ready_s,
            params=params,
        )
    except BridgeValueError as exc:
        parser.error(str(exc))
    return run_until_signalled(autopilot, f"listening {args.profile} " + "{service.address}")


if __name__ == "__main__":
    raise SystemExit(main())
