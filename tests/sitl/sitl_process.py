"""Start a real PX4 or ArduPilot SITL binary on loopback ports in a temporary directory.

This runs binaries someone built; it does not build anything. Point it at them with

    export PX4_SITL=/path/to/PX4-Autopilot/build/px4_sitl_default/bin/px4
    export ARDUPILOT_SITL=/path/to/ardupilot/build/sitl/bin/arducopter

- **PX4** (v1.15, SIH quadrotor, no Gazebo): ``px4 -d -i N ROMFS`` in a fresh working directory
  with ``PX4_SIM_MODEL=sihsim_quadx``. The rcS script sources ``px4-rc.mavlink`` and
  ``px4-rc.params`` from ``PATH`` before its own copies, so we put ours first: one GCS MAVLink
  instance on UDP port L that sends to our UDP port R (``-o R``) from boot, GLOBAL_POSITION_INT at
  20 Hz, and no other links (the stock file starts four links on fixed ports and 50 Hz streams).
  PX4 then locks that link to the first peer that sends to it. The instance number N picks
  PX4's lock file and server socket (``/tmp/px4_lock-N``) so another PX4 on this machine is left
  alone; MAV_SYS_ID is N + 1 (rcS). SIH home: ``PX4_HOME_LAT`` / ``PX4_HOME_LON`` in 1e-7 degrees
  (an integer parameter in 1.15).
- **ArduPilot** (ArduCopter): ``arducopter --model + -I N -w --serial0 tcp:0`` in a fresh
  directory (eeprom.bin and logs land there; ``-w`` wipes parameters). SERIAL0 is TCP
  5760 + 10 N; ``tcp:0`` (without ``:wait``) boots without waiting for a client. SERIAL1 is a
  UDP client that sends to a port of ours (``udpclient:127.0.0.1:P``) for the lossy-relay
  tests. Defaults come from ``Tools/autotest/default_params/copter.parm`` next to the build (or
  ``ARDUPILOT_DEFAULTS``).

Each process is stopped by its PID (SIGTERM, then SIGKILL) and its output is kept in
``sitl.log`` in the working directory for the failure message.
"""

from __future__ import annotations

import contextlib
import os
import random
import signal
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path

ENV_PX4 = "PX4_SITL"
ENV_ARDUPILOT = "ARDUPILOT_SITL"
ENV_ARDUPILOT_DEFAULTS = "ARDUPILOT_DEFAULTS"


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _tcp_port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@dataclass
class SitlProcess:
    """A running SITL.

    Attributes
    ----------
    firmware : {"px4", "ardupilot"}
    process : subprocess.Popen
    workdir : Path
    connect_url : str
        For `mavlink_bridge.connect` (one client at a time).
    vehicle_udp : tuple of (host, port) or None
        PX4: the UDP port the vehicle listens on (a relay forwards there).
    udp_listen_port : int or None
        The UDP port the vehicle sends to from boot (PX4 ``-o``, ArduPilot SERIAL1).
    home : tuple (lat_deg, lon_deg, alt_m)
    """

    firmware: str
    process: subprocess.Popen
    workdir: Path
    connect_url: str
    home: tuple[float, float, float]
    vehicle_udp: tuple[str, int] | None = None
    udp_listen_port: int | None = None
    log_path: Path = field(default_factory=Path)

    @property
    def pid(self) -> int:
        return int(self.process.pid)

    def alive(self) -> bool:
        return self.process.poll() is None

    def log_tail(self, lines: int = 40) -> str:
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return "(no log)"
        return "\n".join(text.splitlines()[-lines:])

    def stop(self) -> None:
        """SIGTERM to the process group we started (its PID), then SIGKILL after 10 s."""
        if self.process.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.pid, signal.SIGTERM)
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.pid, signal.SIGKILL)
            self.process.wait(10)


_PX4_MAVLINK_RC = """#!/bin/sh
# written by tests/sitl/sitl_process.py: one GCS link on loopback ports of the test's choosing
mavlink start -x -u {local} -r 4000000 -o {remote}
mavlink stream -r 20 -s GLOBAL_POSITION_INT -u {local}
"""

# No RC in SIH: stick input off (no RC-loss failsafe), no data-link-loss action while a test
# leaves the link quiet between steps.
_PX4_PARAMS_RC = """#!/bin/sh
param set COM_RC_IN_MODE 4
param set NAV_DLL_ACT 0
param set NAV_RCL_ACT 0
param set COM_DISARM_PRFLT -1
"""


def _nice_by(increment: int | None):
    """A `preexec_fn` that changes the child's niceness (negative raises it: root only; where
    that is not allowed the child runs as we do)."""
    if not increment:
        return None

    def apply() -> None:
        with contextlib.suppress(OSError):
            os.nice(increment)

    return apply


def start_px4(
    binary: str | os.PathLike,
    workdir: Path,
    *,
    home: tuple[float, float, float] = (47.397742, 8.545594, 488.0),
    instance: int | None = None,
    params: dict[str, float] | None = None,
    nice: int | None = None,
    speed_factor: float | None = None,
) -> SitlProcess:
    """Start PX4 SITL (SIH) in `workdir`; returns once the process runs (not yet booted).

    `params` are set after ours in ``px4-rc.params`` (e.g. ``SDLOG_MODE -1``: no flight log).
    `nice` changes the process's niceness: SIH simulates in real time and, starved of CPU on
    a loaded machine, its estimator fails; bench/sitl_tracks.py raises it a little (-5).
    """
    binary = Path(binary).resolve()
    romfs = binary.parent.parent / "etc"
    if not (romfs / "init.d-posix" / "rcS").is_file():
        raise FileNotFoundError(f"{romfs}/init.d-posix/rcS not found next to {binary}")
    workdir.mkdir(parents=True, exist_ok=True)
    local, remote = free_udp_port(), free_udp_port()
    rc_dir = workdir / "rc"
    rc_dir.mkdir(exist_ok=True)
    (rc_dir / "px4-rc.mavlink").write_text(_PX4_MAVLINK_RC.format(local=local, remote=remote))
    extra = "".join(f"param set {name} {value:g}\n" for name, value in (params or {}).items())
    (rc_dir / "px4-rc.params").write_text(_PX4_PARAMS_RC + extra)
    if instance is None:
        instance = random.Random().randrange(20, 200)
    env = dict(os.environ)
    env.update(
        PX4_SIM_MODEL="sihsim_quadx",
        PX4_SIMULATOR="sihsim",
        PX4_HOME_LAT=str(round(home[0] * 1e7)),
        PX4_HOME_LON=str(round(home[1] * 1e7)),
        PX4_HOME_ALT=str(home[2]),
        PATH=f"{rc_dir}:{env.get('PATH', '/usr/bin:/bin')}",
    )
    if speed_factor is not None:
        env["PX4_SIM_SPEED_FACTOR"] = f"{speed_factor:g}"
    log_path = workdir / "sitl.log"
    rootfs = workdir / "rootfs"
    rootfs.mkdir(exist_ok=True)
    with open(log_path, "wb") as log:
        process = subprocess.Popen(
            [str(binary), "-d", "-i", str(instance), "-w", str(rootfs), str(romfs)],
            cwd=rootfs,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group, killed by its PID
            preexec_fn=_nice_by(nice),
        )
    return SitlProcess(
        firmware="px4",
        process=process,
        workdir=workdir,
        connect_url=f"udpin:127.0.0.1:{remote}",
        home=home,
        vehicle_udp=("127.0.0.1", local),
        udp_listen_port=remote,
        log_path=log_path,
    )


def ardupilot_defaults(binary: Path) -> Path:
    configured = os.environ.get(ENV_ARDUPILOT_DEFAULTS)
    if configured:
        return Path(configured)
    # <root>/build/sitl/bin/arducopter -> <root>/Tools/autotest/default_params/copter.parm
    return binary.parents[3] / "Tools" / "autotest" / "default_params" / "copter.parm"


def start_ardupilot(
    binary: str | os.PathLike,
    workdir: Path,
    *,
    home: tuple[float, float, float] = (-35.363262, 149.165237, 584.0),
    instance: int | None = None,
    speedup: float = 1.0,
    params: dict[str, float] | None = None,
    nice: int | None = None,
) -> SitlProcess:
    """Start ArduCopter SITL in `workdir`; returns once the process runs (not yet booted).

    `params` are loaded after the copter defaults (a second ``--defaults`` file); SERIAL1 speaks
    MAVLink 2 (its default would be MAVLink 1, which has no mission_type field). `nice` as for
    `start_px4`.
    """
    binary = Path(binary).resolve()
    defaults = ardupilot_defaults(binary)
    if not defaults.is_file():
        raise FileNotFoundError(
            f"ArduCopter defaults {defaults} not found (set {ENV_ARDUPILOT_DEFAULTS})"
        )
    workdir.mkdir(parents=True, exist_ok=True)
    rng = random.Random()
    if instance is None:
        for _ in range(100):
            # SITL keeps its instance in a uint8_t: -I 282 listens on 5760 + 10 * 26 (seen on
            # 4.7.0-dev: the tier waited for a port that was never opened). Stay below 256.
            instance = rng.randrange(5, 256)
            # SERIAL0..2 TCP ports and the simulator's UDP ports all move by 10 per instance.
            if all(_tcp_port_free(5760 + 10 * instance + k) for k in range(3)):
                break
    assert instance is not None
    if not 0 <= instance <= 255:
        raise ValueError(f"ArduPilot SITL instance {instance} is not in 0..255 (a uint8_t)")
    udp_port = free_udp_port()
    extra = workdir / "extra.parm"
    values = {"SERIAL1_PROTOCOL": 2, **(params or {})}
    extra.write_text("".join(f"{name} {value:g}\n" for name, value in values.items()))
    log_path = workdir / "sitl.log"
    command = [
        str(binary),
        "--model", "+",
        "--speedup", f"{speedup:g}",
        "--home", f"{home[0]:.7f},{home[1]:.7f},{home[2]:g},0",
        "--defaults", f"{defaults},{extra}",
        "-I", str(instance),
        "-w",
        "--serial0", "tcp:0",
        "--serial1", f"udpclient:127.0.0.1:{udp_port}",
    ]  # fmt: skip
    with open(log_path, "wb") as log:
        process = subprocess.Popen(
            command,
            cwd=workdir,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            preexec_fn=_nice_by(nice),
        )
    return SitlProcess(
        firmware="ardupilot",
        process=process,
        workdir=workdir,
        connect_url=f"tcp:127.0.0.1:{5760 + 10 * instance}",
        home=home,
        udp_listen_port=udp_port,
        log_path=log_path,
    )


def wait_port(process: SitlProcess, timeout_s: float = 180.0) -> None:
    """For TCP SITLs: wait until the port accepts (the process is listening)."""
    if not process.connect_url.startswith("tcp:"):
        return
    host, port = process.connect_url[4:].rsplit(":", 1)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not process.alive():
            raise RuntimeError(f"SITL exited ({process.process.returncode}):\n{process.log_tail()}")
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.settimeout(0.5)
            # Probing takes SITL's one TCP client slot for a moment; it accepts the next one.
            if probe.connect_ex((host, int(port))) == 0:
                return
        time.sleep(0.5)
    raise TimeoutError(f"{process.connect_url} did not open within {timeout_s:g} s")


def autopilot_version(link, timeout_s: float = 5.0) -> str:
    """``"4.7.0 dev (90700977)"``-style version from AUTOPILOT_VERSION (MAV_CMD_REQUEST_MESSAGE),
    ``"unknown"`` if the vehicle does not answer within `timeout_s`."""
    from mavlink_bridge._mavlink import mavlink

    target = link.target
    deadline = time.monotonic() + timeout_s
    next_request = 0.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_request:
            link.send(
                mavlink.MAVLink_command_long_message(
                    target.system, target.component, 512, 0, 148, 0, 0, 0, 0, 0, 0
                )
            )
            next_request = time.monotonic() + 1.0
        message = link.recv(0.2)
        if message is None or message.get_type() != "AUTOPILOT_VERSION":
            continue
        sw = int(message.flight_sw_version)
        raw = bytes(message.flight_custom_version)
        text = raw.split(b"\0")[0]
        # ArduPilot: the git hash as ASCII; PX4: its first 8 bytes as binary, reversed.
        printable = text and all(32 <= b < 127 for b in text)
        digits = text.decode() if printable else raw[::-1].hex()
        kind = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "official"}.get(sw & 0xFF, "")
        return f"{sw >> 24}.{(sw >> 16) & 0xFF}.{(sw >> 8) & 0xFF} {kind} ({digits[:8]})"
    return "unknown"
