"""Wall-clock limits that used to be asserted in unit tests, measured here instead.

A loaded CI machine is not a benchmark: the tests now check the behaviour (the error, the
exit code, the guarantees) and this script measures how long it took, against the limit the
test once asserted. Run it side by side with peers, not inside the test suite.

    python bench/timing_checks.py          # prints one line per check, exit 1 if one is over

Checks (limit, from the test it came from):

- ``segment_clears`` per call on a 512 x 512 random map, 400 random segments (2 ms;
  tests/planner/test_clearance.py);
- ``reduce_path`` of a >1000-cell maze512 path (1 s; tests/planner/test_reduction.py);
- ``connect`` with nobody listening, ``heartbeat_timeout_s=0.3`` (2 s; tests/bridge/test_link.py);
- ``missionctl upload``, nobody listening, ``--timeout 0.5`` (3 s; tests/missionctl/test_cli.py);
- ``missionctl download --out x.kml`` refused before connecting (2 s; tests/missionctl/test_cli.py);
- a 500-item upload + verify to the loopback (10 s; tests/bridge/test_client_loopback.py; see
  also bench/bench_upload.py);
- five GCS heartbeats at 20 Hz (2 s; tests/bridge/test_link.py);
- an upload whose link dies mid-transfer gives up within ``stall_s`` + 1 s
  (tests/bridge/test_client_loopback.py).
"""

from __future__ import annotations

import socket
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:  # run as a script from anywhere
    sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def segment_clears_per_call() -> float:
    from planner import OccupancyGrid
    from planner.clearance import segment_clears

    rng = np.random.default_rng(3)
    grid = OccupancyGrid(blocked=rng.random((512, 512)) < 0.1)
    segment_clears(grid, (0, 0), (10, 10), 1.0)  # compile + field
    pts = rng.uniform(0, 511, (400, 4))
    t0 = time.perf_counter()
    for ax, ay, bx, by in pts:
        segment_clears(grid, (ax, ay), (bx, by), 0.6)
    return (time.perf_counter() - t0) / len(pts)


def reduce_long_maze_path() -> float:
    from planner import DroneSpec, inflate
    from planner.jps import jps_search
    from planner.movingai import read_movingai_map
    from planner.reduction import reduce_path

    grid = read_movingai_map(REPO / "tests" / "data" / "movingai" / "maze512-8-0.map")
    inf = inflate(grid, DroneSpec(radius_m=1.0, safety_margin_m=1.5), "obstacle")
    free = np.argwhere(inf.traversable)
    start, goal = (int(free[0][1]), int(free[0][0])), (int(free[-1][1]), int(free[-1][0]))
    found = jps_search(inf.traversable, start, goal)
    reduce_path(inf, found.cells[:50], None)  # compile
    t0 = time.perf_counter()
    reduce_path(inf, found.cells, found.jump_points)
    return time.perf_counter() - t0


def connect_without_heartbeat() -> float:
    from mavlink_bridge import LinkError, connect

    t0 = time.monotonic()
    try:
        connect(f"udpout:127.0.0.1:{_free_udp_port()}", heartbeat_timeout_s=0.3)
    except LinkError:
        return time.monotonic() - t0
    raise SystemExit("connect found a heartbeat where nobody listens")


def _cli(*argv: str) -> tuple[int, float]:
    from missionctl.cli import main

    t0 = time.monotonic()
    code = main(["-q", *argv])
    return code, time.monotonic() - t0


def upload_to_nobody(tmp: Path) -> float:
    from missions import HomePosition, Mission, MissionItem, write_mission

    plan = tmp / "one.plan"
    write_mission(Mission(items=(MissionItem(seq=0, frame=3, command=22, z=10.0,
                                             x=473977000, y=85456000),),
                          planned_home=HomePosition(lat_deg=47.3977, lon_deg=8.5456,
                                                    alt_amsl_m=488.0)), plan)
    code, seconds = _cli("upload", str(plan), "--connect",
                         f"udpout:127.0.0.1:{_free_udp_port()}", "--timeout", "0.5")
    if code != 4:
        raise SystemExit(f"upload to nobody exited {code}, not 4")
    return seconds


def download_unknown_format(tmp: Path) -> float:
    code, seconds = _cli("download", "--connect", f"udpout:127.0.0.1:{_free_udp_port()}",
                         "--timeout", "5", "--out", str(tmp / "mission.kml"))
    if code != 2:
        raise SystemExit(f"download to .kml exited {code}, not 2")
    return seconds


def upload_500_items() -> float:
    from _bridge_bench import make_mission

    from mavlink_bridge import connect, upload_mission
    from mavlink_bridge.loopback import LoopbackAutopilot

    worst = 0.0
    for profile in ("px4", "ardupilot"):
        with LoopbackAutopilot(profile) as vehicle, connect(vehicle.address) as link:
            t0 = time.monotonic()
            result = upload_mission(link, make_mission(500))
            worst = max(worst, time.monotonic() - t0)
            if not result.verified:
                raise SystemExit(f"{profile}: 500-item upload not verified")
    return worst


def gcs_heartbeats_5_at_20_hz() -> float:
    from pymavlink import mavutil

    from mavlink_bridge import MavlinkLink

    port = _free_udp_port()
    listener = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
    link = MavlinkLink.open(f"udpout:127.0.0.1:{port}", heartbeat_rate_hz=20.0)
    try:
        link.start_heartbeat()
        t0, got = time.monotonic(), 0
        while got < 5 and time.monotonic() - t0 < 10.0:
            got += listener.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is not None
        return time.monotonic() - t0
    finally:
        link.close()
        listener.close()


def upload_stall_detected() -> float:
    import threading

    from _bridge_bench import make_mission

    from mavlink_bridge import TransferConfig, TransferTimeout, connect, upload_mission
    from mavlink_bridge.loopback import FaultyRelay, LoopbackAutopilot

    fast = TransferConfig(timeout_s=0.3, item_timeout_s=0.1, max_retries=4)
    with LoopbackAutopilot(profile="px4") as vehicle:
        relay = FaultyRelay(forward_to=f"127.0.0.1:{vehicle.port}").start()
        try:
            with connect(f"udpout:127.0.0.1:{relay.port}", heartbeat_timeout_s=5) as link:
                dead = threading.Event()

                def kill_at_10(done, total):
                    if done >= 10 and not dead.is_set():
                        dead.set()
                        relay.stop()

                t0 = time.monotonic()
                try:
                    upload_mission(link, make_mission(40), progress=kill_at_10, config=fast)
                except TransferTimeout:
                    return time.monotonic() - t0 - fast.stall_s  # beyond the stall limit
                raise SystemExit("the upload through a dead relay succeeded")
        finally:
            relay.stop()


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    with tempfile.TemporaryDirectory() as name:
        tmp = Path(name)
        checks = [
            ("segment_clears per call", segment_clears_per_call, 2e-3),
            ("reduce_path, long maze path", reduce_long_maze_path, 1.0),
            ("connect, no heartbeat (0.3 s)", connect_without_heartbeat, 2.0),
            ("missionctl upload, nobody listening", lambda: upload_to_nobody(tmp), 3.0),
            ("missionctl download --out .kml", lambda: download_unknown_format(tmp), 2.0),
            ("500-item upload + verify (worst profile)", upload_500_items, 10.0),
            ("5 GCS heartbeats at 20 Hz", gcs_heartbeats_5_at_20_hz, 2.0),
            ("dead link mid-upload: time beyond stall_s", upload_stall_detected, 1.0),
        ]
        over = 0
        for label, measure, limit in checks:
            seconds = measure()
            over += seconds > limit
            verdict = "ok" if seconds <= limit else "OVER"
            print(f"{label:45s} {seconds * 1e3:10.2f} ms  (limit {limit * 1e3:g} ms)  {verdict}")
    return 1 if over else 0


if __name__ == "__main__":
    raise SystemExit(main())
