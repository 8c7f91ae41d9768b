"""A fault-injecting UDP relay between a ground station and a vehicle (any vehicle: our loopback
autopilot or a real SITL).

::

    GCS  --udp-->  FaultyRelay(listen)  --udp-->  vehicle (forward_to)
         <--------                      <--------

Each datagram passing through may be dropped, corrupted (bytes flipped), held back and
released after the next one (reordering), duplicated and delayed, each with its own probability
per direction, drawn from a seeded RNG per direction so runs are reproducible. One thread, one
``select`` loop. Run standalone in front of a SITL::

    python -m mavlink_bridge.loopback.relay --listen 127.0.0.1:14551 --forward 127.0.0.1:14550 \\
        --loss 0.2 --dup 0.05 --reorder 0.05 --seed 1

The GCS side behaves like a "udpin" endpoint (replies go to the last GCS address heard from);
the vehicle side sends from one ephemeral port, so the vehicle sees one stable peer.
"""

from __future__ import annotations

import argparse
import heapq
import math
import random
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, fields

from mavlink_bridge.errors import BridgeValueError
from mavlink_bridge.loopback._loop_thread import LoopThread
from mavlink_bridge.loopback._process import run_until_signalled

__all__ = ["FaultSpec", "FaultyRelay", "RelayCounters", "main"]

_LOOP_PERIOD_S = 0.002
UPLINK, DOWNLINK = "uplink", "downlink"  # GCS -> vehicle, vehicle -> GCS


def _probability(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
        raise BridgeValueError(f"{name} must be a probability in [0, 1], got {value!r}")
    return float(value)


@dataclass(frozen=True, kw_only=True)
class FaultSpec:
    """Faults applied to one direction.

    Attributes
    ----------
    loss : float
        Probability a datagram is dropped.
    dup : float
        Probability it is sent twice.
    reorder : float
        Probability it is held back and sent right after the next datagram of its direction
        (or after `reorder_hold_ms` if no next datagram comes).
    corrupt : float
        Probability 1-3 of its bytes are flipped (a MAVLink parser sees a bad CRC or a bad
        frame).
    delay_ms : float
        Fixed latency added to every datagram.
    jitter_ms : float
        Extra uniform random latency in [0, jitter_ms] (can reorder on its own).
    reorder_hold_ms : float
        Longest a held datagram waits for a successor.
    """

    loss: float = 0.0
    dup: float = 0.0
    reorder: float = 0.0
    corrupt: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    reorder_hold_ms: float = 100.0

    def __post_init__(self) -> None:
        for name in ("loss", "dup", "reorder", "corrupt"):
            _probability(name, getattr(self, name))
        for name in ("delay_ms", "jitter_ms", "reorder_hold_ms"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise BridgeValueError(f"{name} must be a finite number >= 0, got {value!r}")


@dataclass(frozen=True, kw_only=True)
class RelayCounters:
    """What happened to the datagrams of one direction.

    ``received = dropped + (sent - duplicated)`` once nothing is in flight.
    """

    received: int = 0
    sent: int = 0
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    corrupted: int = 0
    send_errors: int = 0


class _Direction:
    def __init__(self, spec: FaultSpec, rng: random.Random) -> None:
        self.spec = spec
        self.rng = rng
        self.counts = {f.name: 0 for f in fields(RelayCounters)}
        self.held: tuple[float, bytes] | None = None  # (hold deadline, data)


class FaultyRelay:
    """Relay UDP datagrams between a GCS and a vehicle, injecting seeded faults.

    Parameters
    ----------
    listen : str
        ``host:port`` the GCS sends to (port 0 = any free port; see `port`).
    forward_to : str or None
        ``host:port`` of the vehicle. None: the vehicle sends first (ArduPilot SITL's
        ``udpclient:`` serial ports) and uplink goes to the address it was last heard from
        (uplink datagrams before that are dropped, not counted as faults).
    vehicle_listen : int, optional
        Bind the vehicle-side socket to this port (where such a vehicle sends); default any.
    loss, dup, reorder, corrupt, delay_ms : float
        Faults for both directions (see `FaultSpec`).
    seed : int
        RNG seed; each direction draws from its own generator.
    uplink, downlink : FaultSpec, optional
        Override the faults of one direction (uplink = GCS -> vehicle).
    clock : callable
        Monotonic seconds (delays and reorder holds).
    """

    def __init__(
        self,
        listen: str = "127.0.0.1:0",
        forward_to: str | None = "127.0.0.1:14550",
        *,
        vehicle_listen: int = 0,
        loss: float = 0.0,
        dup: float = 0.0,
        reorder: float = 0.0,
        corrupt: float = 0.0,
        delay_ms: float = 0.0,
        seed: int = 0,
        uplink: FaultSpec | None = None,
        downlink: FaultSpec | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        both = FaultSpec(loss=loss, dup=dup, reorder=reorder, corrupt=corrupt, delay_ms=delay_ms)
        self._listen = _parse_address(listen)
        self._forward = None if forward_to is None else _parse_address(forward_to)
        self._learn_vehicle = forward_to is None
        self._vehicle_listen = int(vehicle_listen)
        self._clock = clock
        self._dirs = {
            UPLINK: _Direction(uplink or both, random.Random(f"{seed}:{UPLINK}")),
            DOWNLINK: _Direction(downlink or both, random.Random(f"{seed}:{DOWNLINK}")),
        }
        self._gcs_addr: tuple[str, int] | None = None
        self._gcs_sock: socket.socket | None = None
        self._vehicle_sock: socket.socket | None = None
        self._queue: list[tuple[float, int, str, bytes]] = []  # (due, order, direction, data)
        self._order = 0
        self._loop = LoopThread("FaultyRelay")
        self._lock = threading.Lock()

    @property
    def error(self) -> BaseException | None:
        """An exception that stopped the relay thread (None while healthy)."""
        return self._loop.error

    @property
    def port(self) -> int:
        """The port the GCS should send to."""
        if self._gcs_sock is None:
            raise RuntimeError("FaultyRelay is not started")
        return self._gcs_sock.getsockname()[1]

    @property
    def vehicle_side_port(self) -> int:
        """The port the vehicle sees datagrams come from."""
        if self._vehicle_sock is None:
            raise RuntimeError("FaultyRelay is not started")
        return self._vehicle_sock.getsockname()[1]

    def counters(self, direction: str) -> RelayCounters:
        """Counters of ``"uplink"`` (GCS -> vehicle) or ``"downlink"``."""
        with self._lock:
            return RelayCounters(**self._dirs[direction].counts)

    def start(self) -> FaultyRelay:
        """Bind both sockets and start the relay thread. Returns self."""
        if self._loop.started:
            raise RuntimeError("FaultyRelay already started")
        gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            gcs.bind(self._listen)
            vehicle.bind((self._listen[0], self._vehicle_listen))
        except OSError:
            gcs.close()
            vehicle.close()
            raise
        for sock in (gcs, vehicle):
            sock.setblocking(False)
            # Bursts (a GCS streaming a mission) must not overflow the kernel buffer: the
            # relay's losses are meant to be the ones it chose.
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        self._gcs_sock, self._vehicle_sock = gcs, vehicle
        self._loop.start(self._run, name=f"relay-{self.port}")
        return self

    def stop(self) -> None:
        """Stop the thread, drop whatever is in flight, close the sockets (idempotent)."""
        self._loop.stop()
        for sock in (self._gcs_sock, self._vehicle_sock):
            if sock is not None:
                sock.close()
        self._gcs_sock = self._vehicle_sock = None

    def __enter__(self) -> FaultyRelay:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- loop -----------------------------------------------------------------------------------

    def _run(self) -> None:
        gcs, vehicle = self._gcs_sock, self._vehicle_sock
        assert gcs is not None and vehicle is not None  # bound by start() before the thread
        while not self._loop.stopping.is_set():
            timeout = _LOOP_PERIOD_S if self._queue or self._holding() else 0.02
            ready, _, _ = select.select([gcs, vehicle], [], [], timeout)
            for sock in ready:
                self._drain(sock)
            self._release_due()

    def _holding(self) -> bool:
        return any(d.held is not None for d in self._dirs.values())

    def _drain(self, sock: socket.socket) -> None:
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return  # ICMP unreachable from a peer that is not up yet
            if sock is self._gcs_sock:
                self._gcs_addr = addr
                self._inject(UPLINK, data)
            else:
                if self._learn_vehicle:
                    self._forward = addr
                self._inject(DOWNLINK, data)

    def _inject(self, direction: str, data: bytes) -> None:
        d = self._dirs[direction]
        spec, rng = d.spec, d.rng
        # Draw every number for every packet, in a fixed order, so one fault's probability
        # does not shift the random stream of the others.
        r_loss, r_corrupt, r_reorder, r_dup = (rng.random() for _ in range(4))
        flips = [(rng.randrange(max(1, len(data))), rng.randrange(1, 256)) for _ in range(3)]
        n_flips = rng.randrange(1, 4)
        jitter = rng.random() * spec.jitter_ms
        now = self._clock()
        with self._lock:
            d.counts["received"] += 1
            if r_loss < spec.loss:
                d.counts["dropped"] += 1
                return
            if r_corrupt < spec.corrupt and data:
                buf = bytearray(data)
                for index, mask in flips[:n_flips]:
                    buf[index] ^= mask
                data = bytes(buf)
                d.counts["corrupted"] += 1
            copies = 2 if r_dup < spec.dup else 1
            if copies == 2:
                d.counts["duplicated"] += 1
            held = d.held
            if r_reorder < spec.reorder and held is None:
                d.counts["reordered"] += 1
                d.held = (now + spec.reorder_hold_ms / 1000.0, data)
                if copies == 2:
                    self._schedule(now + (spec.delay_ms + jitter) / 1000.0, direction, data)
                return
        due = now + (spec.delay_ms + jitter) / 1000.0
        for _ in range(copies):
            self._schedule(due, direction, data)
        if held is not None:  # the held one goes right after its successor
            with self._lock:
                d.held = None
            self._schedule(due, direction, held[1])

    def _schedule(self, due: float, direction: str, data: bytes) -> None:
        self._order += 1
        heapq.heappush(self._queue, (due, self._order, direction, data))

    def _release_due(self) -> None:
        now = self._clock()
        for direction, d in self._dirs.items():
            if d.held is not None and now >= d.held[0]:
                data = d.held[1]
                with self._lock:
                    d.held = None
                self._schedule(now + d.spec.delay_ms / 1000.0, direction, data)
        while self._queue and self._queue[0][0] <= now:
            _, _, direction, data = heapq.heappop(self._queue)
            self._deliver(direction, data)

    def _deliver(self, direction: str, data: bytes) -> None:
        d = self._dirs[direction]
        gcs, vehicle = self._gcs_sock, self._vehicle_sock
        if gcs is None or vehicle is None:
            return  # stopped: the sockets are closed
        if direction == UPLINK:
            sock, address = vehicle, self._forward  # None: the vehicle has not been heard yet
        else:
            sock, address = gcs, self._gcs_addr  # None: nobody to deliver to yet
        if address is None:
            return  # the datagram is lost, as on a real link
        # Counted before the send: the receiver may read the datagram (and a test the
        # counters) before sendto even returns here.
        with self._lock:
            d.counts["sent"] += 1
        try:
            sock.sendto(data, address)
        except OSError:
            with self._lock:
                d.counts["sent"] -= 1
                d.counts["send_errors"] += 1


def _parse_address(text: str) -> tuple[str, int]:
    host, sep, port = text.removeprefix("udp:").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise BridgeValueError(f"address must be 'host:port', got {text!r}")
    return host, int(port)


def main(argv: list[str] | None = None) -> int:
    """Run a relay until SIGINT / SIGTERM; prints ``relaying <listen port> -> <forward>``."""
    parser = argparse.ArgumentParser(
        prog="python -m mavlink_bridge.loopback.relay", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--listen", default="127.0.0.1:14551")
    parser.add_argument("--forward", default="127.0.0.1:14550")
    for name in ("loss", "dup", "reorder", "corrupt", "delay-ms"):
        parser.add_argument(f"--{name}", type=float, default=0.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        relay = FaultyRelay(
            args.listen, args.forward, loss=args.loss, dup=args.dup, reorder=args.reorder,
            corrupt=args.corrupt, delay_ms=args.delay_ms, seed=args.seed,
        )  # fmt: skip
    except ValueError as exc:
        parser.error(str(exc))
    return run_until_signalled(relay, "relaying {service.port} -> " + f"{args.forward}")


if __name__ == "__main__":
    raise SystemExit(main())
