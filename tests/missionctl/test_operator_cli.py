"""``missionctl`` as an operator meets it: help and version, one true line per failure with
the documented exit code, bounded output, all-or-nothing files, progress, signals, figures.

Link failures run the real CLI in a subprocess against real sockets on 127.0.0.1: a TCP
server that accepts and closes at once, a port nobody listens on, a missing serial device, and
a UDP "vehicle" that answers a download with an infinite parameter.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import signal
import socket
import stat
import subprocess
import sys
import threading
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from mavlink_bridge._mavlink import item_from_message, mavlink
from mavlink_bridge.errors import VehicleDataError
from mavlink_bridge.loopback import LoopbackAutopilot
from missionctl import _console
from missionctl.cli import main
from missions import HomePosition, Mission, MissionItem, read_mission, write_mission

REPO = Path(__file__).resolve().parents[2]

ROOM = """\
type octile
height 8
width 12
map
............
............
..@@........
..@@.....@@@
.........@..
............
............
............
"""

SCENARIO = """\
name: room
map: room.map
resolution_m: 0.5
drone: {radius_m: 0.3, safety_margin_m: 0.2, altitude_m: 5, cruise_speed_m_s: 3}
start: [0, 0]
goals: [[11, 7], [11, 0]]
end_action: land
georef: {origin_lat_deg: 47.397742, origin_lon_deg: 8.545594}
"""

# Generous bounds on what a failing command may print: one line, not 300,000.
MAX_ERR_BYTES = 600


@pytest.fixture()
def room(tmp_path: Path) -> Path:
    (tmp_path / "room.map").write_text(ROOM)
    path = tmp_path / "s.yaml"
    path.write_text(SCENARIO)
    return path


def run(capsys, *argv) -> tuple[int, str, str]:
    # These tests are about the command line's mechanics on small maps; missions flown under
    # the measured tracking envelope (the default) are tested in tests/missions/test_flown.py.
    if argv and argv[0] in ("plan", "demo", "upload") and "--help" not in argv:
        argv = (*argv, "--flight-envelope", "none")
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def cli(*argv: str, timeout: float = 60, **kw) -> subprocess.CompletedProcess:
    """The real console entry point in a fresh interpreter (stdout, stderr captured)."""
    return subprocess.run(
        [sys.executable, "-m", "missionctl", *argv], capture_output=True, text=True,
        cwd=REPO, timeout=timeout, env={**os.environ, "MPLBACKEND": "Agg"}, check=False, **kw,
    )


def small_mission_file(directory: Path) -> Path:
    items = (
        MissionItem(seq=0, frame=3, command=22, z=10.0, current=1, x=473977000, y=85456000),
        MissionItem(seq=1, frame=3, command=16, param2=1.0, x=473978000, y=85457000, z=10.0),
        MissionItem(seq=2, frame=3, command=21, x=473978000, y=85457000, z=0.0),
    )
    mission = Mission(items=items, planned_home=HomePosition(lat_deg=47.3977, lon_deg=8.5456))
    path = directory / "small.plan"
    write_mission(mission, path)
    return path


# -- 1. help, version, exit codes -----------------------------------------------------------


def test_version_prints_the_installed_version_and_exits_0(capsys):
    code, out, _ = run(capsys, "--version")
    assert code == 0 and re.fullmatch(r"missionctl \S+.*\n", out)


@pytest.mark.parametrize("command", ["plan", "upload", "download", "clear", "sim", "demo"])
def test_every_subcommand_help_has_a_description_examples_and_defaults(capsys, command):
    code, out, _ = run(capsys, command, "--help")
    assert code == 0
    description = out.partition("\n\n")[2].split("\n\n")[0]
    assert not description.lstrip().startswith(("positional", "options")), out
    examples = out.split("examples:")[1]
    assert f"missionctl {command}" in examples
    assert "(default:" in out


def test_plan_help_shows_the_defaults_a_scenario_falls_back_to(capsys):
    _, out, _ = run(capsys, "plan", "--help")
    flat = " ".join(out.split())
    for option, default in (("--inflation", "local"), ("--altitude M", "10"),
                            ("--speed M/S", "3"), ("--firmware", "px4"), ("--end", "land")):
        text = flat.split(option, 2)[-1][:250]  # the option's help entry, after the usage
        assert f"(default: the scenario's, else {default})" in text, (option, text)


# -- 2. link failures: one true line, exit 4; argument problems, exit 2 --------------------


def _accept_and_close_server():
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    server.settimeout(0.2)
    stop = threading.Event()
    accepted = []

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            accepted.append(1)
            conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    return server, stop, thread, accepted


def test_a_tcp_peer_that_accepts_and_closes_at_once_is_one_line_exit_4():
    server, stop, thread, accepted = _accept_and_close_server()
    port = server.getsockname()[1]
    try:
        # A heartbeat timeout far beyond the subprocess bound: only the close ends the run.
        done = cli("clear", "--connect", f"tcp:127.0.0.1:{port}", "--timeout", "300")
    finally:
        stop.set()
        thread.join(timeout=5)
        server.close()
    assert accepted, "the CLI never connected"
    assert done.returncode == 4, done.stderr
    assert done.stdout == ""  # no pymavlink "EOF on TCP socket" flood
    assert len(done.stderr) < MAX_ERR_BYTES and done.stderr.count("\n") == 1
    assert "closed" in done.stderr and "no heartbeat" not in done.stderr


def test_a_missing_serial_device_is_one_line_exit_4(tmp_path):
    done = cli("download", "--connect", "/dev/ttyNOSUCH7", "--out", str(tmp_path / "x.plan"))
    assert done.returncode == 4, done.stderr
    assert done.stdout == "" and done.stderr.count("\n") == 1
    assert "no such serial device /dev/ttyNOSUCH7" in done.stderr
    assert "ModuleNotFoundError" not in done.stderr  # pyserial is a dependency
    assert not (tmp_path / "x.plan").exists()


def test_pyserial_is_installed_and_a_declared_dependency():
    import serial  # noqa: F401 - the import is the check

    text = (REPO / "pyproject.toml").read_text()
    assert re.search(r'"pyserial>=\d', text)


def test_a_refused_tcp_connection_says_refused_exit_4(capsys):
    with socket.socket() as holder:  # bound, never listening: the kernel refuses
        holder.bind(("127.0.0.1", 0))
        port = holder.getsockname()[1]
        code, out, err = run(capsys, "clear", "--connect", f"tcp:127.0.0.1:{port}")
    assert code == 4 and out == "" and "connection refused" in err and err.count("\n") == 1


def test_a_name_that_does_not_resolve_says_so_exit_4(capsys, monkeypatch):
    # The resolver is replaced: no DNS query leaves the machine.
    def no_such_name(host, port, *args, **kwargs):
        raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")

    monkeypatch.setattr(socket, "getaddrinfo", no_such_name)
    for url in ("udpout:vehicle.example:14550", "tcp:vehicle.example:5760"):
        code, out, err = run(capsys, "clear", "--connect", url, "--timeout", "0.2", "--json")
        assert code == 4, err
        assert "host name 'vehicle.example' not resolved" in err
        data = json.loads(out)
        assert data["exit_code"] == 4 and data["reason"] == "name_not_resolved"


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (("clear", "--connect", "bogus"), "not a connection string"),
        (("clear", "--connect", "udpout:127.0.0.1:9", "--signing-key", "abc"), "signing key"),
        (("clear", "--connect", "udpout:127.0.0.1:9", "--target-system", "300"), "<= 255"),
        (("clear", "--connect", "tcp:127.0.0.1"), "expected tcp:HOST:PORT"),
    ],
)
def test_argument_and_format_problems_exit_2(capsys, argv, says):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    assert says in err and err.count("\n") == 1


# -- 3. values from a vehicle are validated at the boundary -------------------------------


def _item_message(**fields):
    values = {"target_system": 255, "target_component": 190, "seq": 0, "frame": 3,
              "command": 16, "current": 0, "autocontinue": 1, "param1": 0.0, "param2": 0.0,
              "param3": 0.0, "param4": 0.0, "x": 473977000, "y": 85456000, "z": 10.0,
              "mission_type": 0}
    values.update(fields)
    return mavlink.MAVLink_mission_item_int_message(**values)


@pytest.mark.parametrize(("field", "value"), [("param1", math.inf), ("param4", -math.inf),
                                              ("z", math.nan), ("z", math.inf)])
def test_a_non_finite_value_from_the_vehicle_is_a_typed_error_naming_message_and_field(
        field, value):
    with pytest.raises(VehicleDataError) as caught:
        item_from_message(_item_message(seq=4, **{field: value}))
    err = caught.value
    assert (err.message_type, err.field, err.seq) == ("MISSION_ITEM_INT", field, 4)
    assert "MISSION_ITEM_INT item 4" in str(err) and field in str(err)


def test_nan_params_are_valid_and_a_float_mission_item_is_checked_too():
    item = item_from_message(_item_message(param4=math.nan))  # NaN yaw: "keep heading"
    assert math.isnan(item.param4)
    legacy = mavlink.MAVLink_mission_item_message(255, 190, 2, 3, 16, 0, 1, 0, 0, 0, 0,
                                                  math.inf, 8.5, 10.0, 0)
    with pytest.raises(VehicleDataError) as caught:
        item_from_message(legacy)
    assert caught.value.field == "x" and caught.value.message_type == "MISSION_ITEM"
    far = mavlink.MAVLink_mission_item_message(255, 190, 2, 3, 16, 0, 1, 0, 0, 0, 0,
                                               500.0, 8.5, 10.0, 0)
    with pytest.raises(VehicleDataError, match="int32"):
        item_from_message(far)  # 500 degrees does not fit MISSION_ITEM_INT's degE7


class _HostileVehicle:
    """A UDP "autopilot" on 127.0.0.1 that heartbeats and answers every mission item request
    with ``param1 = inf``."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.1)
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.mav.robust_parsing = True
        self.stop = threading.Event()
        self.acks: list[int] = []
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _send(self, message, peer) -> None:
        self.sock.sendto(message.pack(self.mav), peer)

    def _run(self) -> None:
        heartbeat = mavlink.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3)
        while not self.stop.is_set():
            try:
                data, peer = self.sock.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:
                return
            for message in self.mav.parse_buffer(data) or []:
                name = message.get_type()
                if name == "HEARTBEAT":
                    self._send(heartbeat, peer)
                elif name == "MISSION_REQUEST_LIST":
                    self._send(mavlink.MAVLink_mission_count_message(
                        255, 190, 2, message.mission_type), peer)
                elif name in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                    self._send(_item_message(seq=message.seq, param1=math.inf,
                                             mission_type=message.mission_type), peer)
                elif name == "MISSION_ACK":
                    self.acks.append(int(message.type))

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.sock.close()


def test_a_vehicle_sending_infinity_in_a_download_is_exit_4_naming_message_and_field(tmp_path):
    out = tmp_path / "vehicle.plan"
    with _HostileVehicle() as vehicle:
        done = cli("download", "--connect", f"udpout:127.0.0.1:{vehicle.port}", "--timeout",
                   "10", "--out", str(out))
    assert done.returncode == 4, done.stderr
    # One error line (a periodic progress line may precede it on a slow machine).
    errors = [line for line in done.stderr.splitlines() if not line.startswith("download: ")]
    assert done.stdout == "" and len(errors) == 1 and errors[0].startswith("error: ")
    assert len(done.stderr) < MAX_ERR_BYTES
    assert "MISSION_ITEM_INT item 0" in done.stderr and "param1 = inf" in done.stderr
    assert "internal error" not in done.stderr
    assert not out.exists()  # nothing half-downloaded is written
    assert vehicle.acks and vehicle.acks[-1] == mavlink.MAV_MISSION_INVALID  # told, too


# -- 4. outputs all-or-nothing, modes, --no-figure, missing directories --------------------


def test_plan_files_are_0644_and_no_staging_directory_is_left(capsys, room, tmp_path):
    out = tmp_path / "out"
    old = os.umask(0o077)  # even with a strict umask: the documented mode
    try:
        code, _, err = run(capsys, "plan", str(room), "--out", str(out))
    finally:
        os.umask(old)
    assert code == 0, err
    names = sorted(p.name for p in out.iterdir())
    assert names == ["room.geojson", "room.plan", "room.png", "room.waypoints"]
    for path in out.iterdir():
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path


def test_a_failing_figure_leaves_the_previous_set_untouched(capsys, room, tmp_path,
                                                            monkeypatch):
    out = tmp_path / "out"
    assert run(capsys, "plan", str(room), "--out", str(out))[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    room.write_text(SCENARIO.replace("[11, 0]", "[0, 7]"))  # another route

    import planner.plot

    def disk_full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(planner.plot, "plot_plan", disk_full)
    code, out_text, err = run(capsys, "plan", str(room), "--out", str(out))
    assert code == 2 and "No space left on device" in err and out_text == ""
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no hidden temp dir


def test_no_figure_removes_a_stale_png_of_another_plan(capsys, room, tmp_path):
    out = tmp_path / "out"
    assert run(capsys, "plan", str(room), "--out", str(out))[0] == 0
    assert (out / "room.png").exists()
    code, _, err = run(capsys, "plan", str(room), "--out", str(out), "--no-figure")
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["room.geojson", "room.plan",
                                                     "room.waypoints"]


def test_out_rules_are_the_same_for_every_subcommand(capsys, room, tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    code, _, err = run(capsys, "plan", str(room), "--out", str(afile))
    assert code == 2 and "is a file, not a directory" in err and afile.read_text() == "x"
    code, _, err = run(capsys, "download", "--connect", "udpout:127.0.0.1:9", "--out",
                       str(afile / "x.plan"))
    assert code == 2 and "is a file" in err
    code, _, err = run(capsys, "demo", str(room), "--out", str(afile / "sub"))
    assert code == 2 and "is a file" in err
    # A missing directory is created with its parents, for every subcommand, and said so.
    code, _, err = run(capsys, "plan", str(room), "--out", str(tmp_path / "a" / "b"),
                       "--no-figure")
    assert code == 0 and f"creating output directory {tmp_path / 'a' / 'b'}" in err
    plan_file = small_mission_file(tmp_path)
    with LoopbackAutopilot("px4", "127.0.0.1:0") as autopilot:
        assert run(capsys, "upload", str(plan_file), "--connect", autopilot.address)[0] == 0
        back = tmp_path / "new" / "dir" / "vehicle.plan"
        code, _, err = run(capsys, "download", "--connect", autopilot.address, "--out",
                           str(back))
    assert code == 0, err
    assert f"creating output directory {back.parent}" in err
    assert read_mission(back).real_items[-1].command == 21
    assert stat.S_IMODE(back.stat().st_mode) == 0o644


# -- 5. progress, -q / -v, signals, --json -------------------------------------------------


class _Clock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_progress_without_a_terminal_writes_periodic_lines_not_only_the_last():
    clock, stream = _Clock(), io.StringIO()
    progress = _console.Progress("upload", stream, clock=clock, tty=False)
    for done in range(0, 101):
        clock.now += 0.5  # one item every half second: 50 s in all
        progress(done, 100)
    progress.close()
    lines = stream.getvalue().splitlines()
    assert len(lines) == 50 // 5 + 1  # every 5 s, and the last
    assert lines[0] == "upload: 10/100 items, 5 s" and lines[-1].startswith("upload: 100/100")
    assert "\r" not in stream.getvalue()


def test_progress_on_a_terminal_redraws_one_line_and_is_silent_when_quiet():
    clock, stream = _Clock(), io.StringIO()
    progress = _console.Progress("readback", stream, clock=clock, tty=True)
    for done in range(11):
        clock.now += 0.2
        progress(done, 10)
    progress.close()
    text = stream.getvalue()
    assert text.count("\n") == 1 and text.endswith("[" + "#" * 30 + "] 10/10\n")
    quiet = io.StringIO()
    console = _console.Console(_console.QUIET, err=quiet)
    silent = console.progress("upload")
    silent(5, 10)
    silent.close()
    assert quiet.getvalue() == ""


def test_stage_progress_is_silent_for_quick_stages_and_reports_slow_ones_periodically():
    clock, stream = _Clock(), io.StringIO()
    stages = _console.StageProgress("plan", stream, clock=clock, tty=False)
    stages("load")
    clock.now += 0.5
    stages.tick()
    stages("inflate")
    for _ in range(50):  # 25 s of inflating
        clock.now += 0.5
        stages.tick()
    stages.close()
    lines = stream.getvalue().splitlines()
    assert lines == ["plan: inflating obstacles, 2 s", "plan: inflating obstacles, 7 s",
                     "plan: inflating obstacles, 12 s", "plan: inflating obstacles, 17 s",
                     "plan: inflating obstacles, 22 s"]


def test_stage_progress_on_a_terminal_redraws_one_line_and_ends_it():
    clock, stream = _Clock(), io.StringIO()
    stages = _console.StageProgress("plan", stream, clock=clock, tty=True)
    stages("plan")
    for _ in range(20):
        clock.now += 0.25
        stages.tick()
    stages("figure")  # a new stage ends the redrawn line first
    stages.close()
    text = stream.getvalue()
    assert text.count("\n") == 1 and text.endswith("plan: searching routes, 5 s\033[K\n")
    assert text.count("\r") == 13  # redrawn from 2 s on, every tick


def test_foreign_prints_are_bounded_and_off_stdout():
    err = io.StringIO()
    console = _console.Console(_console.VERBOSE, out=io.StringIO(), err=err)
    with console.foreign_output():
        for _ in range(100_000):
            print("EOF on TCP socket")
    lines = err.getvalue().splitlines()
    assert len(lines) == 21 and lines[-1] == "pymavlink: ... 99980 more lines not shown"
    quiet_err = io.StringIO()
    with _console.Console(_console.NORMAL, err=quiet_err).foreign_output():
        print("EOF on TCP socket")
    assert quiet_err.getvalue() == ""


def test_upload_shows_upload_and_readback_progress_and_quiet_shows_nothing(capsys, tmp_path):
    plan_file = small_mission_file(tmp_path)
    with LoopbackAutopilot("px4", "127.0.0.1:0") as autopilot:
        code, out, err = run(capsys, "upload", str(plan_file), "--connect", autopilot.address)
        assert code == 0, err
        assert re.search(r"^upload: 3/3 items", err, re.MULTILINE)
        assert re.search(r"^readback: 3/3 items", err, re.MULTILINE)
        code, out, err = run(capsys, "upload", "-q", str(plan_file), "--connect",
                             autopilot.address)
        assert code == 0 and out == "" and err == ""


def test_json_errors_are_one_object_on_stdout(capsys, tmp_path):
    code, out, err = run(capsys, "plan", str(tmp_path / "none.yaml"), "--json")
    assert code == 2 and err.startswith("error: ")
    data = json.loads(out)
    assert data["exit_code"] == 2 and "none.yaml" in data["error"]
    code, out, _ = run(capsys, "sim", "--loss", "2", "--json")  # an argparse error
    assert code == 2 and json.loads(out)["exit_code"] == 2


def _silent_vehicle():
    """A UDP socket that receives the CLI's heartbeat and never answers."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(30)
    return sock


@pytest.mark.parametrize(("sig", "code", "says"), [(signal.SIGTERM, 143, "terminated (SIGTERM)"),
                                                   (signal.SIGINT, 130, "interrupted")])
def test_a_signal_while_waiting_for_the_vehicle_exits_with_its_code_and_a_message(
        tmp_path, sig, code, says):
    plan_file = small_mission_file(tmp_path)
    with _silent_vehicle() as vehicle:
        process = subprocess.Popen(
            [sys.executable, "-m", "missionctl", "upload", str(plan_file), "--connect",
             f"udpout:127.0.0.1:{vehicle.getsockname()[1]}", "--timeout", "300", "--json"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
        )
        try:
            vehicle.recvfrom(2048)  # its first heartbeat: it is waiting for ours now
            process.send_signal(sig)
            stdout, stderr = process.communicate(timeout=30)
        finally:
            if process.poll() is None:
                process.kill()
                process.communicate()
    assert process.returncode == code, stderr
    assert stderr.strip().splitlines()[-1] == says
    assert json.loads(stdout)["exit_code"] == code


def test_sim_json_prints_the_address_it_listens_on_and_stops_on_sigterm():
    process = subprocess.Popen(
        [sys.executable, "-m", "missionctl", "sim", "--listen", "127.0.0.1:0", "--json"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
    )
    try:
        ready = json.loads(process.stdout.readline())
        assert ready["event"] == "listening" and ready["host"] == "127.0.0.1"
        assert ready["port"] > 0 and ready["connect"] == f"udpout:127.0.0.1:{ready['port']}"
        process.send_signal(signal.SIGTERM)
        stdout, stderr = process.communicate(timeout=15)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 0, stderr
    assert json.loads(stdout) == {"event": "stopped"}


# -- 6. figures and summaries ---------------------------------------------------------------


def _captured_figure(monkeypatch):
    """Record the matplotlib Figure plot_plan saves, to read its axes and legend."""
    from matplotlib.figure import Figure

    figures = []
    real = Figure.savefig

    def capture(self, *args, **kwargs):
        figures.append(self)
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Figure, "savefig", capture)
    return figures


def test_plan_figure_is_in_metres_numbers_every_goal_and_marks_the_lowest_clearance(
        capsys, room, tmp_path, monkeypatch):
    figures = _captured_figure(monkeypatch)
    code, out, err = run(capsys, "plan", str(room), "--out", str(tmp_path / "o"), "--json")
    assert code == 0, err
    data = json.loads(out)
    (fig,) = figures
    ax = fig.axes[0]
    assert "(m" in ax.get_xlabel() and "(m" in ax.get_ylabel()
    labels = [t.get_text() for t in ax.get_xticklabels()]
    assert labels[0] == "0" and float(labels[-1]) <= 12 * 0.5  # metres: 12 cells of 0.5 m
    assert ax.get_xticks()[0] == pytest.approx(-0.5)  # 0 m is the map's west edge
    numbers = sorted(t.get_text() for t in ax.texts)
    assert numbers == ["1", "2"]  # both goals, in visit order
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    lowest = f"lowest clearance {data['min_clearance_m']:.2f} m"
    assert lowest in legend and "goal (n = visit order)" in legend


def test_the_legend_band_colour_is_a_colour_the_band_has(capsys, monkeypatch, tmp_path):
    # paper_figure5 plans in obstacle mode: its whole band has k < 1 (teal, not yellow).
    from matplotlib.axes import Axes

    images = []
    real = Axes.imshow

    def capture(self, data, *args, **kwargs):
        images.append(data)
        return real(self, data, *args, **kwargs)

    monkeypatch.setattr(Axes, "imshow", capture)
    figures = _captured_figure(monkeypatch)
    code, _, err = run(capsys, "plan", "paper_figure5", "--out", str(tmp_path / "o"))
    assert code == 0, err
    raster = images[0].reshape(-1, 4)
    colours = {tuple(int(c) for c in px) for px in raster}
    legend = figures[0].legends[0]
    for handle, text in zip(legend.legend_handles, legend.get_texts(), strict=True):
        if text.get_text().startswith(("safety band", "obstacle")):
            rgba = tuple(round(c * 255) for c in handle.get_facecolor())
            assert any(max(abs(a - b) for a, b in zip(rgba, c, strict=True)) <= 1
                       for c in colours), (text.get_text(), rgba)


def test_a_plan_from_a_plain_map_is_not_called_a_scenario(capsys, tmp_path):
    (tmp_path / "room.map").write_text(ROOM)
    code, out, err = run(capsys, "plan", "--map", str(tmp_path / "room.map"), "--start", "0,0",
                         "--goal", "11,7", "--drone-radius", "0.3", "--safety-margin", "0.2",
                         "--origin", "47.4,8.5", "--out", str(tmp_path / "o"), "--no-figure")
    assert code == 0, err
    assert out.startswith("map room: ") and "scenario" not in out.splitlines()[0]


def test_upload_accepts_a_bundled_scenario_name(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no file called "narrow_passage" here
    with LoopbackAutopilot("px4", "127.0.0.1:0") as autopilot:
        code, out, err = run(capsys, "upload", "narrow_passage", "--connect",
                             autopilot.address, "--json")
        assert code == 0, err
        assert json.loads(out)["verified"] is True and autopilot.stored()


def test_demo_json_failing_its_flight_check_is_one_object_with_the_error(capsys, tmp_path):
    # RTL flies straight home, through the block at (2..3, 2..3): exit 5, and with --json the
    # report itself carries the error (one object on stdout, not two).
    (tmp_path / "room.map").write_text(ROOM)
    (tmp_path / "rtl.yaml").write_text(
        "map: room.map\ndrone: {radius_m: 0.3, safety_margin_m: 0.2, altitude_m: 4}\n"
        "start: [0, 0]\ngoals: [[11, 7]]\nend_action: rtl\n"
        "georef: {origin_lat_deg: 47.397742, origin_lon_deg: 8.545594}\n"
    )
    code, out, err = run(capsys, "demo", str(tmp_path / "rtl.yaml"), "--out",
                         str(tmp_path / "o"), "--json")
    assert code == 5
    data = json.loads(out)
    assert data["exit_code"] == 5 and "FLOWN CLEARANCE" in data["error"]
    assert data["flight"]["clearance_ok"] is False
    assert err.splitlines()[-1].startswith("error: FLOWN CLEARANCE")


# -- 5. planning progress on a large map --------------------------------------------------------

# The CLI in a fresh interpreter, with the stage display's quiet period and line period at 0 so
# that every fraction the planner reports is shown: what an operator sees on a map big enough
# to take seconds, without needing that map here.
_EVERY_FRACTION = (
    "import sys; from missionctl import _console; "
    "_console.StageProgress.quiet_s = 0.0; _console.StageProgress.period_s = 0.0; "
    "from missionctl.cli import main; sys.exit(main(sys.argv[1:]))"
)


@pytest.fixture(scope="module")
def city_map(tmp_path_factory) -> tuple[Path, tuple[int, int], tuple[int, int]]:
    import planner
    from bench.bench_scale import city

    blocked = city(1500, seed=7)
    path = tmp_path_factory.mktemp("city") / "city.npy"
    np.save(path, blocked)
    inflated = planner.inflate(planner.OccupancyGrid(blocked=blocked),
                               planner.DroneSpec(radius_m=0.3, safety_margin_m=0.5))
    labels, _ = ndimage.label(inflated.traversable)
    cells = np.argwhere(labels == np.bincount(labels.ravel())[1:].argmax() + 1)
    start = cells[np.argmin(cells.sum(axis=1))]
    goal = cells[np.argmax(cells.sum(axis=1))]
    return path, (int(start[1]), int(start[0])), (int(goal[1]), int(goal[0]))


def _plan_argv(city_map, out: Path) -> list[str]:
    path, start, goal = city_map
    return ["plan", "--map", str(path), "--resolution", "1", "--drone-radius", "0.3",
            "--safety-margin", "0.5", "--start", f"{start[0]},{start[1]}",
            "--goal", f"{goal[0]},{goal[1]}", "--origin", "47.397742,8.545594",
            "--no-figure", "--flight-envelope", "none", "--out", str(out)]


def _percentages(lines: list[str], words: str) -> list[int]:
    found = []
    for line in lines:
        m = re.fullmatch(rf"plan: {words}, (\d+) %, \d+ s", line)
        if m:
            found.append(int(m.group(1)))
    return found


def test_planning_progress_without_a_terminal_is_lines_with_a_rising_percentage(city_map,
                                                                               tmp_path):
    done = subprocess.run(
        [sys.executable, "-c", _EVERY_FRACTION, *_plan_argv(city_map, tmp_path / "out")],
        capture_output=True, text=True, cwd=REPO, timeout=300,
        env={**os.environ, "MPLBACKEND": "Agg"}, check=False,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert "\r" not in done.stderr and "\033" not in done.stderr  # plain lines in a log
    lines = done.stderr.splitlines()
    inflating = _percentages(lines, "inflating obstacles")
    # Many intermediate values (the sliced kernels report as they go), rising to 100.
    assert len(set(inflating)) >= 5, lines
    assert inflating == sorted(inflating) and inflating[-1] == 100
    assert any(0 < p < 100 for p in inflating)
    assert _percentages(lines, "searching routes")[-1] == 100
    assert (tmp_path / "out" / "city.plan").exists()


def test_planning_progress_on_a_terminal_redraws_one_line_with_the_percentage(city_map,
                                                                             tmp_path):
    import pty

    main_fd, child_fd = pty.openpty()
    process = subprocess.Popen(
        [sys.executable, "-c", _EVERY_FRACTION, *_plan_argv(city_map, tmp_path / "out")],
        stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=child_fd, cwd=REPO,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    os.close(child_fd)
    chunks = []
    while True:
        try:
            data = os.read(main_fd, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(main_fd)
    process.stdout.read()
    assert process.wait(timeout=300) == 0
    text = b"".join(chunks).decode()
    # Redrawn in place: carriage returns and erase-to-end, one finished line per stage.
    redraws = re.findall(r"\rplan: inflating obstacles, (\d+) %, \d+ s\033\[K", text)
    values = [int(v) for v in redraws]
    assert len(set(values)) >= 5, text[-2000:]
    assert values == sorted(values) and values[-1] == 100
    stage_lines = [line for line in text.replace("\r\n", "\n").split("\n") if "inflating" in line]
    assert len(stage_lines) == 1  # one terminal line, redrawn, not one line per update
