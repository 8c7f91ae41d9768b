"""A MAVLink 2 connection to one vehicle: open, find the autopilot, keep our heartbeat going.

`MavlinkLink` wraps a pymavlink connection and is the real `~mavlink_bridge.transfer.Transport`.
`connect` is the usual entry point::

    with connect("udpin:0.0.0.0:14540") as link:       # PX4 SITL offboard port
        print(link.vehicle.firmware, link.target.system)

Connection strings are pymavlink's: ``udpin:HOST:PORT`` (listen; SITL and most telemetry
radios via mavlink-router), ``udpout:HOST:PORT`` (send first), ``tcp:HOST:PORT`` (ArduPilot
SITL 5760), ``tcpin:HOST:PORT``, or a serial device (``/dev/ttyUSB0``, ``COM3``) with `baud`.
"""

from __future__ import annotations

import collections
import contextlib
import errno
import math
import os
import re
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from mavlink_bridge._mavlink import mavlink, mavutil
from mavlink_bridge.errors import (
    BridgeValueError,
    ConnectionStringError,
    LinkError,
    SigningError,
    WrongSystemError,
)
from mavlink_bridge.signing import SigningConfig, apply_signing
from mavlink_bridge.transfer import Target
from missions.firmware import by_autopilot

__all__ = ["MavlinkLink", "VehicleInfo", "connect", "firmware_for_autopilot", "parse_url"]

_NETWORK = re.compile(r"^(udpin|udpout|udp|udpbcast|tcp|tcpin):(\[[0-9a-fA-F:]+\]|[\w.-]+):(\d+)$")


def firmware_for_autopilot(autopilot: int) -> str | None:
    """``"px4"`` / ``"ardupilot"`` for a HEARTBEAT.autopilot value (12 / 3), else None."""
    profile = by_autopilot(int(autopilot))
    return None if profile is None else profile.name


def parse_url(url: str) -> tuple[str, str, int | None]:
    """``(kind, host_or_device, port)`` for a connection string, or `ConnectionStringError`
    (a `LinkError` and a `BridgeValueError`) saying why.

    Examples
    --------
    >>> parse_url("udpin:0.0.0.0:14550")
    ('udpin', '0.0.0.0', 14550)
    >>> parse_url("/dev/ttyACM0")
    ('serial', '/dev/ttyACM0', None)
    """
    if not isinstance(url, str) or not url.strip():
        raise ConnectionStringError(f"empty connection string {url!r}", url=str(url))
    url = url.strip()
    match = _NETWORK.match(url)
    if match:
        kind, host, port = match.group(1), match.group(2), int(match.group(3))
        if not 0 <= port <= 65535:
            raise ConnectionStringError(f"{url}: port {port} is outside 0..65535", url=url)
        return kind, host, port
    head = url.split(":", 1)[0]
    if "://" in url:
        raise ConnectionStringError(
            f"{url}: pymavlink strings have no '//' (MAVSDK's udpin://0.0.0.0:14540 is "
            "udpin:0.0.0.0:14540 here)",
            url=url,
        )
    if head in ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin"):
        raise ConnectionStringError(
            f"{url}: expected {head}:HOST:PORT (e.g. {head}:127.0.0.1:14550)", url=url
        )
    if url.startswith("/") or re.match(r"^COM\d+$", url, re.IGNORECASE):
        return "serial", url, None
    raise ConnectionStringError(
        f"{url!r} is not a connection string: use udpin:HOST:PORT, udpout:HOST:PORT, "
        "tcp:HOST:PORT, tcpin:HOST:PORT or a serial device such as /dev/ttyUSB0",
        url=url,
    )


@dataclass(frozen=True, kw_only=True)
class VehicleInfo:
    """What the autopilot's HEARTBEAT told us.

    Attributes
    ----------
    system, component : int
        Its MAVLink ids.
    autopilot : int
        ``MAV_AUTOPILOT`` (12 PX4, 3 ArduPilot).
    vehicle_type : int
        ``MAV_TYPE`` (2 quadrotor).
    firmware : str or None
        ``"px4"``, ``"ardupilot"`` or None for other autopilots.
    signed : bool
        Whether its packets carry a signature.
    """

    system: int
    component: int
    autopilot: int
    vehicle_type: int
    firmware: str | None
    signed: bool = False


class MavlinkLink:
    """A pymavlink connection as a `Transport`, with our heartbeat and vehicle discovery.

    Parameters
    ----------
    connection
        An open pymavlink connection (``mavutil.mavlink_connection(...)``).
    url : str
        For messages.
    heartbeat_rate_hz : float
        Our GCS heartbeat rate (1 Hz: what autopilots use to detect the GCS link).
    signing : SigningConfig, optional
        Applied at once; see `mavlink_bridge.signing`.

    Use `open` / `connect` rather than the constructor.
    """

    def __init__(
        self,
        connection,
        *,
        url: str,
        heartbeat_rate_hz: float = 1.0,
        signing: SigningConfig | None = None,
    ) -> None:
        if not (math.isfinite(heartbeat_rate_hz) and heartbeat_rate_hz > 0):
            raise BridgeValueError(f"heartbeat_rate_hz must be > 0, got {heartbeat_rate_hz!r}")
        self._conn = connection
        self.url = url
        self.source_system = int(connection.mav.srcSystem)
        self.source_component = int(connection.mav.srcComponent)
        self._send_lock = threading.Lock()
        self._period = 1.0 / heartbeat_rate_hz
        self._stop = threading.Event()
        self._heartbeat_thread: threading.Thread | None = None
        self.heartbeats_sent = 0
        self.signature_failures = 0
        self.signing = signing
        if signing is not None:
            apply_signing(connection, signing)
        self.vehicle: VehicleInfo | None = None
        self.target: Target | None = None
        # UDP: every datagram is parsed on its own (see `_recv_udp`).
        self._udp = isinstance(connection, mavutil.mavudp)
        self._pending: collections.deque = collections.deque()

    @classmethod
    def open(
        cls,
        url: str,
        *,
        baud: int = 57600,
        source_system: int = 255,
        source_component: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
        heartbeat_rate_hz: float = 1.0,
        signing: SigningConfig | None = None,
    ) -> MavlinkLink:
        """Open `url` (MAVLink 2).

        Raises
        ------
        ConnectionStringError
            `url` is not a connection string.
        LinkError
            Opening failed; ``reason`` says why (``name_not_resolved``, ``refused``,
            ``no_device``, ``device_error``, ``open_failed``) and the message names the URL.
        """
        kind, where, port = parse_url(url)
        ids = (("source_system", source_system), ("source_component", source_component))
        for name, value in ids:
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 255:
                raise BridgeValueError(f"{name} must be an int in 1..255, got {value!r}")
        if kind == "serial":
            _check_serial_device(url, where)
        else:
            _resolve(url, where.strip("[]"), port)
        try:
            connection = mavutil.mavlink_connection(
                url,
                baud=baud,
                source_system=source_system,
                source_component=source_component,
                autoreconnect=False,
                retries=0,  # one TCP connect attempt: pymavlink would print and sleep between
            )
        except ImportError as exc:  # pyserial is a dependency; a broken install still says so
            raise LinkError(
                f"cannot open {url}: serial links need pyserial ({exc}); pip install pyserial",
                url=url, reason="open_failed",
            ) from exc
        except (OSError, ValueError) as exc:  # sockets, serial (SerialException is an OSError)
            raise _open_error(url, kind, exc) from exc
        if isinstance(connection, mavutil.mavtcp):
            _raise_on_tcp_close(connection, url)
        return cls(connection, url=url, heartbeat_rate_hz=heartbeat_rate_hz, signing=signing)

    # -- Transport --------------------------------------------------------------------------

    def send(self, message) -> None:
        """Send a pymavlink message object (thread-safe: the heartbeat thread sends too)."""
        with self._send_lock:
            try:
                self._conn.mav.send(message)
            except LinkError:
                raise  # already ours (a TCP peer that closed: `_raise_on_tcp_close`)
            except OSError as exc:
                raise LinkError(f"{self.url}: send failed: {exc}", url=self.url) from exc

    def recv(self, timeout_s: float):
        """The next valid message within `timeout_s`, or None. BAD_DATA is counted, not returned."""
        deadline = time.monotonic() + max(0.0, timeout_s)
        while True:
            try:
                message = self._recv_udp() if self._udp else self._conn.recv_msg()
            except LinkError:
                raise
            except OSError as exc:
                raise LinkError(f"{self.url}: receive failed: {exc}", url=self.url) from exc
            if message is not None:
                if message.get_type() != "BAD_DATA":
                    return message
                if "signature" in str(getattr(message, "reason", "")).lower():
                    self.signature_failures += 1
                continue
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            self._conn.select(min(remaining, 0.05))

    def _recv_udp(self):
        """The next message of the received datagrams, or None when none is waiting.

        pymavlink's stream parser carries a partial frame over into the next datagram, so one
        truncated or corrupt datagram (noise, a fuzzer, a flipped length byte) swallowed the
        genuine datagram after it. A MAVLink frame never spans UDP datagrams: each one is
        parsed whole and a frame it leaves unfinished is dropped.
        """
        conn = self._conn
        while not self._pending:
            data = conn.recv()
            if not data:
                return None
            if conn.first_byte:
                conn.auto_mavlink_version(data)
            mav = conn.mav
            try:
                messages = mav.parse_buffer(data) or []
            except mavlink.MAVError:  # robust parsing reports most errors as BAD_DATA
                messages = []
            if mav.buf_len() > 0:
                mav.buf = bytearray()
                mav.buf_index = 0
                mav.expected_length = mavlink.HEADER_LEN_V1 + 2
            for message in messages:
                conn.post_message(message)
            self._pending.extend(messages)
        return self._pending.popleft()

    # -- our heartbeat ----------------------------------------------------------------------

    def send_heartbeat(self) -> None:
        """One GCS HEARTBEAT (type GCS, autopilot INVALID)."""
        self.send(
            mavlink.MAVLink_heartbeat_message(
                mavlink.MAV_TYPE_GCS,
                mavlink.MAV_AUTOPILOT_INVALID,
                0,
                0,
                mavlink.MAV_STATE_ACTIVE,
                3,
            )
        )
        self.heartbeats_sent += 1

    def start_heartbeat(self) -> None:
        """Send our heartbeat now and then at the configured rate from a daemon thread.

        The first one goes out at once: on ``udpout`` / ``tcp`` links the vehicle only learns
        of us from our first packet.
        """
        if self._heartbeat_thread is not None:
            return
        self._stop.clear()
        self.send_heartbeat()

        def run() -> None:
            while not self._stop.wait(self._period):
                try:
                    self.send_heartbeat()
                except LinkError:
                    return  # the link is gone; the transfer loop reports it

        self._heartbeat_thread = threading.Thread(
            target=run, name=f"gcs-heartbeat {self.url}", daemon=True
        )
        self._heartbeat_thread.start()

    def stop_heartbeat(self) -> None:
        """Stop the heartbeat thread (waits for it)."""
        self._stop.set()
        thread = self._heartbeat_thread
        # A thread whose start() was interrupted (Ctrl-C, SIGTERM) never ran: join() would
        # raise RuntimeError and hide the interrupt.
        if thread is not None and thread.is_alive():
            thread.join(timeout=2.0)
        self._heartbeat_thread = None

    # -- vehicle discovery ------------------------------------------------------------------

    def wait_heartbeat(
        self,
        timeout_s: float = 10.0,
        *,
        target_system: int | None = None,
        target_component: int | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> VehicleInfo:
        """Wait for an autopilot's HEARTBEAT and make it this link's `target`.

        Ground stations (``MAV_TYPE_GCS``) and components without an autopilot
        (``MAV_AUTOPILOT_INVALID``: cameras, gimbals, companions) are skipped. With
        `target_system`, only that system id is accepted.

        Raises
        ------
        WrongSystemError
            Autopilots answered, but not `target_system` (lists those seen).
        SigningError
            Only packets that failed the signature check arrived (wrong key?).
        LinkError
            Nothing answered within `timeout_s` (names the URL and the wait).
        """
        if target_system is not None and not 1 <= int(target_system) <= 255:
            raise BridgeValueError(f"target_system must be 1..255, got {target_system!r}")
        start = clock()
        deadline = start + timeout_s
        seen: set[int] = set()
        failures_before = self.signature_failures
        signed_before = self._conn.mav.signing.sig_count
        while True:
            remaining = deadline - clock()
            if remaining <= 0:
                break
            message = self.recv(min(remaining, 0.25))
            if message is None or message.get_type() != "HEARTBEAT":
                continue
            if (
                message.type == mavlink.MAV_TYPE_GCS
                or message.autopilot == mavlink.MAV_AUTOPILOT_INVALID
            ):
                continue
            system = message.get_srcSystem()
            if target_system is not None and system != int(target_system):
                seen.add(system)
                continue
            component = message.get_srcComponent() if target_component is None else target_component
            info = VehicleInfo(
                system=system,
                component=int(component),
                autopilot=int(message.autopilot),
                vehicle_type=int(message.type),
                firmware=firmware_for_autopilot(message.autopilot),
                signed=self._conn.mav.signing.sig_count > signed_before,
            )
            self.vehicle = info
            self.target = Target(
                system=system,
                component=int(component),
                own_system=self.source_system,
                own_component=self.source_component,
            )
            return info
        waited = clock() - start
        if seen and target_system is not None:  # only a wrong target fills `seen`
            raise WrongSystemError(
                f"{self.url}: no heartbeat from system {target_system} within {waited:.1f} s; "
                f"autopilots seen: {sorted(seen)} (check --target-system)",
                expected_system=int(target_system),
                seen_systems=tuple(sorted(seen)),
                url=self.url,
                timeout_s=timeout_s,
            )
        failures = self.signature_failures - failures_before
        if failures:
            hint = (
                "the signing key differs from the vehicle's"
                if self.signing is not None
                else "the vehicle signs and we have no key"
            )
            raise SigningError(
                f"{self.url}: {failures} packets failed the MAVLink 2 signature check and no "
                f"valid heartbeat arrived within {waited:.1f} s ({hint}; or unsigned packets "
                "are not allowed)",
                bad_signatures=int(self._conn.mav.signing.badsig_count),
                unsigned_rejected=max(0, failures - int(self._conn.mav.signing.badsig_count)),
                url=self.url,
                timeout_s=timeout_s,
            )
        hint = "is the vehicle or SITL running, and sending to this address?"
        if self.signing is not None:
            hint += " With signing on, a wrong key looks like silence to a UDP vehicle"
        raise LinkError(
            f"no heartbeat from an autopilot on {self.url} within {timeout_s:g} s ({hint})",
            url=self.url,
            timeout_s=timeout_s,
            reason="no_heartbeat",
        )

    # -- lifetime ---------------------------------------------------------------------------

    def close(self) -> None:
        """Stop the heartbeat and close the connection."""
        self.stop_heartbeat()
        with contextlib.suppress(OSError):  # already gone; nothing left to release
            self._conn.close()

    def __enter__(self) -> MavlinkLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _resolve(url: str, host: str, port: int | None) -> None:
    """Look the host up first: pymavlink's ``udpout`` resolves only when it sends, and then
    fails silently, so a typo in the name would look like "no heartbeat"."""
    try:
        socket.getaddrinfo(host, port)
    except (socket.gaierror, UnicodeError) as exc:
        detail = getattr(exc, "strerror", None) or str(exc)
        raise LinkError(
            f"cannot open {url}: host name {host!r} not resolved ({detail})",
            url=url, reason="name_not_resolved",
        ) from exc


def _check_serial_device(url: str, device: str) -> None:
    if device.startswith("/") and not os.path.exists(device):
        raise LinkError(
            f"cannot open {url}: no such serial device {device} (is the radio or autopilot "
            "plugged in? ls /dev/ttyUSB* /dev/ttyACM*)",
            url=url, reason="no_device",
        )


def _open_error(url: str, kind: str, exc: BaseException) -> LinkError:
    """The one-line `LinkError` for a failure while opening, with its true cause."""
    number = getattr(exc, "errno", None)
    if isinstance(exc, socket.gaierror):
        return LinkError(f"cannot open {url}: host name not resolved ({exc.strerror})",
                         url=url, reason="name_not_resolved")
    if isinstance(exc, ConnectionRefusedError) or number == errno.ECONNREFUSED:
        return LinkError(f"cannot open {url}: connection refused (nothing listens there)",
                         url=url, reason="refused")
    if kind == "serial":
        if number == errno.ENOENT:
            return LinkError(f"cannot open {url}: no such serial device", url=url,
                             reason="no_device")
        return LinkError(f"cannot open serial device {url}: {_strerror(exc)}", url=url,
                         reason="device_error")
    return LinkError(f"cannot open {url}: {_strerror(exc)}", url=url, reason="open_failed")


def _strerror(exc: BaseException) -> str:
    return getattr(exc, "strerror", None) or " ".join(str(exc).split()) or type(exc).__name__


def _raise_on_tcp_close(connection, url: str) -> None:
    """Make a TCP peer's close an error instead of pymavlink's print-and-carry-on.

    Without autoreconnect, pymavlink's `mavtcp` prints "EOF on TCP socket" and returns no
    data on every read of a closed socket: a peer that accepts and closes at once gave some
    300,000 such lines on stdout in 3 s of busy loop, then "no heartbeat". Its two hooks are
    replaced on this instance so the first EOF or reset ends the link with the true cause.
    """

    def closed() -> None:
        raise LinkError(f"{url}: the peer closed the TCP connection", url=url,
                        reason="peer_closed")

    def reset() -> None:
        raise LinkError(f"{url}: the peer closed the TCP connection (connection reset)",
                        url=url, reason="peer_closed")

    connection.handle_eof = closed
    connection.handle_disconnect = reset


def connect(
    url: str,
    *,
    target_system: int | None = None,
    target_component: int | None = None,
    baud: int = 57600,
    source_system: int = 255,
    source_component: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
    heartbeat_timeout_s: float = 10.0,
    heartbeat_rate_hz: float = 1.0,
    signing: SigningConfig | None = None,
) -> MavlinkLink:
    """Open `url`, start our 1 Hz heartbeat, and wait for the autopilot's heartbeat.

    Returns a link whose `target` is the vehicle (the first autopilot heard, or
    `target_system`). On failure the connection is closed and the error re-raised.

    Raises
    ------
    LinkError, WrongSystemError, SigningError
    """
    link = MavlinkLink.open(
        url,
        baud=baud,
        source_system=source_system,
        source_component=source_component,
        heartbeat_rate_hz=heartbeat_rate_hz,
        signing=signing,
    )
    try:
        link.start_heartbeat()
        link.wait_heartbeat(
            heartbeat_timeout_s, target_system=target_system, target_component=target_component
        )
    except BaseException:
        link.close()
        raise
    return link
