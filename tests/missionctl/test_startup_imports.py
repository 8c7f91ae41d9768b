"""What a ``missionctl`` process loads: ``plan`` must not pay for the link, pymavlink or, with
``--no-figure``, matplotlib (together about 0.5 s of a 1 s command).

Each check runs a fresh interpreter, because `sys.modules` of the test process has long been
filled by other tests. The checks are on behaviour (which modules a real run loaded, and that
the run did its work), not on timing.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# Run `main(argv)` in a fresh interpreter, then report the exit code, the top-level packages
# and the mavlink_bridge and missionctl modules that are loaded.
_PROBE = """
import json, os, sys
from missionctl.cli import main
code = main(json.loads(sys.argv[1])) if len(sys.argv) > 1 else None
loaded = sorted(m for m in sys.modules
                if "." not in m or m.startswith(("mavlink_bridge.", "missionctl.")))
# Linux: one entry per OS thread. A thread Python has joined may still be listed for a moment
# while the OS tears it down (seen under load), so wait up to 5 s for transient threads to go;
# a BLAS pool's workers never exit, so they are still counted.
import time
for _ in range(250):
    threads = len(os.listdir("/proc/self/task"))
    if threads == 1:
        break
    time.sleep(0.02)
print(json.dumps({"code": code, "loaded": loaded, "threads": threads}))
"""

MAP = """\
type octile
height 6
width 10
map
..........
..........
...@@@....
...@@@....
..........
..........
"""


def probe(*argv: str) -> tuple[int | None, set[str], str]:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    args = [json.dumps(list(argv))] if argv else []
    done = subprocess.run(
        [sys.executable, "-c", _PROBE, *args],
        capture_output=True, text=True, cwd=REPO, env=env, timeout=120, check=False,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout.strip().splitlines()[-1])
    return report["code"], set(report["loaded"]), done.stdout + done.stderr


def probe_threads(*argv: str, env: dict) -> int:
    done = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(list(argv))],
                          capture_output=True, text=True, cwd=REPO, env=env, timeout=120,
                          check=False)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])["threads"]


@pytest.fixture()
def map_file(tmp_path: Path) -> Path:
    path = tmp_path / "room.map"
    path.write_text(MAP)
    return path


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _plan_argv(map_file: Path, out: Path, *extra: str) -> list[str]:
    return ["plan", "--map", str(map_file), "--start", "0,0", "--goal", "9,5",
            "--drone-radius", "0.3", "--safety-margin", "0.2", "--origin", "47.4,8.5",
            "--out", str(out), "--flight-envelope", "none", *extra]


def test_importing_the_cli_loads_none_of_the_heavy_packages():
    _, loaded, _ = probe()
    heavy = {"numpy", "numba", "scipy", "matplotlib", "pymavlink", "mavsdk", "planner",
             "missions", "mavlink_bridge"}
    assert not loaded & heavy


def test_plan_without_figure_loads_neither_pymavlink_nor_matplotlib(map_file, tmp_path):
    out = tmp_path / "out"
    code, loaded, output = probe(*_plan_argv(map_file, out, "--no-figure"))
    assert code == 0, output
    # It did plan: the three mission files, no figure.
    assert sorted(p.name for p in out.iterdir()) == ["room.geojson", "room.plan",
                                                     "room.waypoints"]
    assert {"planner", "missions", "numba"} <= loaded
    assert not loaded & {"pymavlink", "matplotlib", "mavsdk"}
    # Only the planning half of the pipeline: no link, client, loopback or transfers.
    assert "mavlink_bridge" not in loaded
    application = {m for m in loaded if m.startswith("missionctl.")}
    assert application - {"missionctl.cli", "missionctl._console", "missionctl._dash_values",
                          "missionctl._help"} == {"missionctl.pipeline", "missionctl._plan_files",
                                                  "missionctl._output_set"}


def test_plan_runs_on_one_thread_unless_the_user_asks_for_blas_threads(map_file, tmp_path):
    # OpenBLAS pools (numpy's and scipy's) would otherwise start idle workers that spin at
    # import; the user's own OPENBLAS_NUM_THREADS still wins. (Threads as Linux lists them.)
    argv = _plan_argv(map_file, tmp_path / "out", "--no-figure")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    assert probe_threads(*argv, env=env) == 1
    assert probe_threads(*argv, env={**env, "OPENBLAS_NUM_THREADS": "3"}) > 1


def test_plan_with_figure_loads_matplotlib_but_not_pymavlink(map_file, tmp_path):
    out = tmp_path / "out"
    code, loaded, output = probe(*_plan_argv(map_file, out))
    assert code == 0, output
    assert (out / "room.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "matplotlib" in loaded
    assert "pymavlink" not in loaded


def test_a_bad_plan_input_is_exit_2_without_loading_pymavlink(map_file, tmp_path):
    # The goal is inside the obstacle: a PlannerError, mapped to its exit code without
    # importing mavlink_bridge.errors (and pymavlink with it) to rule out a BridgeError.
    argv = _plan_argv(map_file, tmp_path / "out", "--no-figure")
    argv[argv.index("9,5")] = "4,2"
    code, loaded, output = probe(*argv)
    assert code == 2, output
    assert "pymavlink" not in loaded


def test_upload_still_loads_the_link_and_maps_its_errors(map_file, tmp_path):
    out = tmp_path / "out"
    assert probe(*_plan_argv(map_file, out, "--no-figure"))[0] == 0
    # Nobody answers on 127.0.0.1 at this port: a link error (exit 4) from the lazily
    # imported client, mapped through mavlink_bridge.errors.
    code, loaded, output = probe("upload", str(out / "room.plan"), "--connect",
                                 f"udpout:127.0.0.1:{_free_udp_port()}", "--timeout", "0.3")
    assert code == 4, output
    assert {"pymavlink", "mavlink_bridge.link", "mavlink_bridge.errors"} <= loaded


def test_every_public_name_of_the_lazy_packages_resolves():
    import mavlink_bridge
    import missionctl.pipeline as pipeline

    for package in (mavlink_bridge, pipeline):
        for name in package.__all__:
            value = getattr(package, name)
            assert getattr(value, "__name__", name) == name
        assert set(package.__all__) <= set(dir(package))
        with pytest.raises(AttributeError):
            package.no_such_name  # noqa: B018 - the attribute access is the test
    namespace: dict = {}
    exec("from mavlink_bridge import *", namespace)
    assert set(namespace) - {"__builtins__"} == set(mavlink_bridge.__all__)
    # The names are the submodules' own objects, not copies.
    from mavlink_bridge.client import upload_mission
    from mavlink_bridge.errors import BridgeError

    assert mavlink_bridge.upload_mission is upload_mission
    assert mavlink_bridge.BridgeError is BridgeError
    # Submodules stay reachable as attributes, as with the former eager imports.
    assert mavlink_bridge.client.MissionClient is mavlink_bridge.MissionClient


def test_importing_mavlink_bridge_still_chooses_mavlink_2():
    code = ("import os; os.environ.pop('MAVLINK20', None); import mavlink_bridge, sys; "
            "assert 'pymavlink' not in sys.modules; "
            "from pymavlink import mavutil; print(mavutil.mavlink.WIRE_PROTOCOL_VERSION)")
    env = {k: v for k, v in os.environ.items() if k != "MAVLINK20"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=REPO, env=env, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "2.0"


def test_uploading_a_mission_file_loads_no_planner_numba_scipy_matplotlib_or_shapely(tmp_path):
    # A real upload and readback to a loopback autopilot (in this process); the uploading
    # process is fresh and reports what it loaded. Sending a file needs the mission model, the
    # file reader and the ground station, nothing of the planner (README "Architecture").
    from mavlink_bridge.loopback import LoopbackAutopilot
    from missions import HomePosition, Mission, MissionItem, write_mission

    home = HomePosition(lat_deg=47.3977, lon_deg=8.5456, alt_amsl_m=488.0)
    items = tuple(MissionItem(seq=i, command=16, frame=3, x=473977000 + 100 * i, y=85456000,
                              z=10.0, autocontinue=1) for i in range(3))
    plan = tmp_path / "three.plan"
    write_mission(Mission(items=items, planned_home=home), plan)
    with LoopbackAutopilot(profile="px4") as vehicle:
        code, loaded, output = probe("upload", str(plan), "--connect", vehicle.address, "-q")
        assert code == 0, output
        assert len(vehicle.stored(0)) == 3  # it did upload
    assert {"pymavlink", "missions", "mavlink_bridge.client"} <= loaded
    heavy = {"planner", "numba", "llvmlite", "scipy", "matplotlib", "shapely", "mavsdk"}
    assert not loaded & heavy
    assert not any(m.startswith("mavlink_bridge.loopback") for m in loaded)
