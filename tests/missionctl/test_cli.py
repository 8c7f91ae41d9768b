"""``missionctl`` end to end through ``main(argv)``: every subcommand, its output and exit codes."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from mavlink_bridge.loopback import LoopbackAutopilot
from missionctl.cli import main
from missions import HomePosition, Mission, MissionItem, read_mission, write_mission

REPO = Path(__file__).resolve().parents[2]

# A 12 x 8 room; the goal pocket at the right is walled in (unreachable), '@' = blocked.
ROOM = """\
............
............
..@@........
..@@.....@@@
.........@..
.........@.@
.........@@@
............
"""


def write_map(directory: Path, rows: str, name: str = "room.map") -> Path:
    lines = rows.strip("\n").split("\n")
    path = directory / name
    path.write_text(
        f"type octile\nheight {len(lines)}\nwidth {len(lines[0])}\nmap\n" + "\n".join(lines) + "\n"
    )
    return path


def write_scenario(directory: Path, text: str, name: str = "s.yaml") -> Path:
    path = directory / name
    path.write_text(text)
    return path


SCENARIO = """\
name: room
map: room.map
resolution_m: 1.0
drone: {radius_m: 0.3, safety_margin_m: 0.2, altitude_m: 5, cruise_speed_m_s: 3}
start: [0, 0]
goals: [[11, 7]]
end_action: land
georef: {origin_lat_deg: 47.397742, origin_lon_deg: 8.545594}
"""


@pytest.fixture()
def room(tmp_path: Path) -> Path:
    write_map(tmp_path, ROOM)
    return write_scenario(tmp_path, SCENARIO)


def run(capsys, *argv) -> tuple[int, str, str]:
    # These tests are about the command line's mechanics on small maps; missions flown under
    # the measured tracking envelope (the default) are tested in tests/missions/test_flown.py.
    if argv and argv[0] in ("plan", "demo", "upload") and "--help" not in argv:
        argv = (*argv, "--flight-envelope", "none")
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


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


# -- arguments -----------------------------------------------------------------------------------


def test_help_exits_zero_and_lists_every_exit_code(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "plan" in out and "demo" in out and "exit codes:" in out
    table = out.split("exit codes:")[1].split("examples:")[0]
    listed = {int(m) for m in re.findall(r"^  (\d+) ", table, re.MULTILINE)}
    assert listed == {0, 1, 2, 3, 4, 5, 130, 143}


@pytest.mark.parametrize(
    "argv",
    [
        (),
        ("fly",),
        ("plan", "--start", "a,b"),
        ("plan", "--start", "1,2,3"),
        ("sim", "--loss", "1.5"),
        ("sim", "--listen", "nohost"),
        ("upload", "x.plan", "--connect", "udpout:127.0.0.1:9", "--timeout", "-1"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(capsys, argv):
    code, _, err = run(capsys, *argv)
    assert code == 2
    assert err.startswith("error: ") and err.count("\n") == 1


# -- plan ---------------------------------------------------------------------------------------


def test_plan_scenario_writes_every_file_and_summary(capsys, room, tmp_path):
    out_dir = tmp_path / "new" / "dir"  # created when missing
    code, out, err = run(capsys, "plan", str(room), "--out", str(out_dir))
    assert code == 0, err
    assert out.startswith("scenario room:")
    for suffix in (".plan", ".waypoints", ".geojson", ".png"):
        assert (out_dir / f"room{suffix}").is_file()
    assert "waypoints" in out and "min clearance" in out
    mission = read_mission(out_dir / "room.plan")
    assert mission.items[0].command == 22 and mission.items[-1].command == 21
    assert read_mission(out_dir / "room.waypoints").for_firmware("px4").items == mission.items


def test_plan_json_is_one_object_with_the_documented_keys(capsys, room, tmp_path):
    code, out, _ = run(capsys, "plan", str(room), "--out", str(tmp_path / "o"), "--json")
    assert code == 0
    data = json.loads(out)
    for key in ("cells", "waypoints", "length_m", "min_clearance_m", "coefficients",
                "timings_s", "files", "mission", "drone"):
        assert key in data
    assert data["cells"] >= 12 and data["waypoint_count"] == len(data["waypoints"])
    assert data["waypoints"][0] == [0.0, 0.0] and data["waypoints"][-1] == [11.0, 7.0]
    # The same points on the Earth; the first is the takeoff item's position.
    first = read_mission(tmp_path / "o" / "room.plan").items[0]
    assert data["waypoints_wgs84"][0] == pytest.approx([first.x * 1e-7, first.y * 1e-7], abs=1e-7)
    assert data["min_clearance_m"] >= 0.3
    assert set(data["files"]) == {"plan", "waypoints", "geojson", "figure"}
    assert all(Path(f).is_file() for f in data["files"].values())
    assert {"load", "inflate", "plan", "build", "write"} <= set(data["timings_s"])


def test_plan_json_on_an_empty_map_reports_infinite_clearance_as_null(capsys, tmp_path):
    map_path = write_map(tmp_path, "......\n......\n......\n", name="empty.map")
    code, out, err = run(capsys, "plan", "--map", str(map_path), "--start", "0,0", "--goal",
                         "5,2", "--drone-radius", "0.3", "--safety-margin", "0.2", "--out",
                         str(tmp_path / "o"), "--json", "--no-figure", "--origin", "47.4,8.5")
    assert code == 0, err
    data = json.loads(out)  # strict JSON: no Infinity / NaN tokens
    assert data["min_clearance_m"] is None
    assert "Infinity" not in out and "NaN" not in out


def test_plan_from_flags_only(capsys, tmp_path):
    map_path = write_map(tmp_path, ROOM)
    code, out, err = run(
        capsys, "plan", "--map", str(map_path), "--start", "0,0", "--goal", "11,0",
        "--goal", "0,7", "--drone-radius", "0.3", "--safety-margin", "0.2",
        "--inflation", "obstacle", "--origin", "52.5,13.4,34", "--rotation", "15",
        "--altitude", "12", "--speed", "4", "--firmware", "ardupilot", "--end", "rtl",
        "--out", str(tmp_path / "flags"), "--json",
    )
    assert code == 0, err
    data = json.loads(out)
    assert data["mode"] == "obstacle" and data["goals"] == [[11, 0], [0, 7]]
    assert len(data["legs"]) == 2 and data["mission"]["firmware"] == "ardupilot"
    mission = read_mission(tmp_path / "flags" / "room.plan")
    assert mission.firmware == "ardupilot" and mission.items[-1].command == 20
    assert mission.planned_home.alt_amsl_m == 34


def test_plan_flags_without_scenario_must_name_what_is_missing(capsys, tmp_path):
    code, _, err = run(capsys, "plan", "--map", str(write_map(tmp_path, ROOM)), "--out",
                       str(tmp_path))
    assert code == 2 and "--start" in err and "--drone-radius" in err
    assert "<mission>" not in err


def test_out_of_range_origin_exits_2_naming_the_key(capsys, room, tmp_path):
    code, _, err = run(capsys, "plan", str(room), "--origin", "95,10", "--out", str(tmp_path))
    assert code == 2 and "georef.origin_lat_deg" in err and "<= 90" in err


def test_missing_scenario_file_exits_2(capsys, tmp_path):
    code, _, err = run(capsys, "plan", str(tmp_path / "absent.yaml"))
    assert code == 2 and "absent" in err


def test_malformed_yaml_exits_2_naming_the_line(capsys, tmp_path):
    bad = write_scenario(tmp_path, "map: room.map\nstart: [0, 0\ngoals: [[1, 1]]\n")
    code, _, err = run(capsys, "plan", str(bad))
    assert code == 2 and "malformed YAML" in err and re.search(r"s\.yaml:\d+", err)
    assert "Traceback" not in err


def test_unknown_key_exits_2_naming_key_and_line(capsys, tmp_path):
    write_map(tmp_path, ROOM)
    bad = write_scenario(tmp_path, SCENARIO + "wind_m_s: 3\n")
    code, _, err = run(capsys, "plan", str(bad))
    assert code == 2 and "s.yaml:9: wind_m_s: unknown key" in err  # SCENARIO has 8 lines


def test_start_in_an_obstacle_exits_2(capsys, room, tmp_path):
    code, _, err = run(capsys, "plan", str(room), "--start", "2,2", "--out", str(tmp_path))
    assert code == 2 and "start" in err and "blocked" in err


def test_unreachable_goal_exits_3_with_the_reason(capsys, room, tmp_path):
    code, _, err = run(capsys, "plan", str(room), "--goal", "10,5", "--out", str(tmp_path))
    assert code == 3
    assert err.startswith("error: ") and err.count("\n") == 1
    assert "(10, 5)" in err or "10, 5" in err


def test_debug_shows_the_traceback(room, tmp_path):
    from planner import NoPathError

    with pytest.raises(NoPathError):
        main(["plan", str(room), "--goal", "10,5", "--out", str(tmp_path), "--debug"])


# -- upload / download / clear -------------------------------------------------------------------


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_upload_download_clear_against_a_loopback_autopilot(capsys, tmp_path, profile):
    plan_file = small_mission_file(tmp_path)
    with LoopbackAutopilot(profile, "127.0.0.1:0") as autopilot:
        url = autopilot.address
        code, out, err = run(capsys, "upload", str(plan_file), "--connect", url, "--json")
        assert code == 0, err
        data = json.loads(out)
        assert data["verified"] is True and data["firmware"] == profile
        assert data["items"] == (3 if profile == "px4" else 4)
        assert {"retries", "seconds", "items", "verified"} <= set(data)
        assert "upload: " in err  # the progress line
        stored = autopilot.stored()
        assert len(stored) == data["items"]

        back = tmp_path / "back" / "vehicle.waypoints"
        code, out, err = run(capsys, "download", "--connect", url, "--out", str(back))
        assert code == 0, err
        assert f"downloaded {data['items']} mission" in out
        assert read_mission(back).real_items[1].x == 473978000

        code, out, _ = run(capsys, "clear", "--connect", url, "--json")
        assert code == 0 and json.loads(out)["operation"] == "clear"
        assert autopilot.stored() == ()


def test_upload_no_verify_and_explicit_firmware(capsys, tmp_path):
    plan_file = small_mission_file(tmp_path)
    with LoopbackAutopilot("ardupilot", "127.0.0.1:0") as autopilot:
        code, out, _ = run(capsys, "upload", str(plan_file), "--connect", autopilot.address,
                           "--no-verify", "--firmware", "ardupilot")
        assert code == 0 and "not verified" in out
        assert len(autopilot.stored()) == 4  # home placeholder + 3


def test_upload_says_which_nan_params_ardupilot_was_sent_as_zero(capsys, tmp_path):
    # A PX4-style plan (QGC writes NaN for "keep yaw") ending in LOITER_UNLIM: ArduPilot refuses
    # a NaN loiter yaw, so the upload sends 0 there and the operator is told where.
    nan = float("nan")
    items = (
        MissionItem(seq=0, frame=3, command=22, param4=nan, z=10.0, x=473977000, y=85456000),
        MissionItem(seq=1, frame=3, command=17, param4=nan, x=473978000, y=85457000, z=10.0),
    )
    path = tmp_path / "loiter.plan"
    write_mission(Mission(items=items, planned_home=HomePosition(lat_deg=47.3977, lon_deg=8.5456)),
                  path)
    with LoopbackAutopilot("ardupilot", "127.0.0.1:0", readback="firmware") as autopilot:
        code, out, err = run(capsys, "upload", str(path), "--connect", autopilot.address)
        assert code == 0, err
        assert "verified: read back equal" in out
        (note,) = [line for line in out.splitlines() if line.startswith("note: sent 0")]
        assert note.endswith(": item 2 param4")  # seq 2 on ArduPilot (home at 0); takeoff kept
        assert autopilot.stored()[2].param4 == 0.0


def test_signed_vehicle_rejects_an_unsigned_upload_and_accepts_a_signed_one(capsys, tmp_path):
    key = "5a" * 32
    plan_file = small_mission_file(tmp_path)
    with LoopbackAutopilot("px4", "127.0.0.1:0", signing_key=bytes.fromhex(key)) as autopilot:
        code, _, err = run(capsys, "upload", str(plan_file), "--connect", autopilot.address,
                           "--timeout", "1")
        assert code == 4 and autopilot.stored() == ()
        key_file = tmp_path / "key.hex"
        key_file.write_text(key + "\n")
        code, _, err = run(capsys, "upload", str(plan_file), "--connect", autopilot.address,
                             "--signing-key", str(key_file))
        assert code == 0, err
        assert len(autopilot.stored()) == 3


def test_upload_a_scenario_plans_it_and_uses_its_link_section(capsys, room, tmp_path):
    key = "7e" * 32
    with LoopbackAutopilot("px4", "127.0.0.1:0", signing_key=bytes.fromhex(key)) as autopilot:
        scenario = room.read_text() + (
            f"link: {{connect: '{autopilot.address}', signing_key: '{key}', timeout_s: 3}}\n"
        )
        room.write_text(scenario)
        code, out, err = run(capsys, "upload", str(room), "--json")
        assert code == 0, err
        data = json.loads(out)
        assert data["verified"] and data["url"] == autopilot.address
        stored = autopilot.stored()
        assert stored[0].command == 22 and stored[-1].command == 21  # takeoff ... land
        assert data["per_type"]["mission"] == len(stored)


def test_upload_of_a_mission_file_needs_connect(capsys, tmp_path):
    code, _, err = run(capsys, "upload", str(small_mission_file(tmp_path)))
    assert code == 2 and "--connect" in err


def test_nobody_listening_exits_4_naming_the_url(capsys, tmp_path):
    # How soon it gives up is measured by bench/timing_checks.py.
    plan_file = small_mission_file(tmp_path)
    code, _, err = run(capsys, "upload", str(plan_file), "--connect", "udpout:127.0.0.1:9",
                       "--timeout", "0.5")
    assert code == 4
    assert "no heartbeat" in err and "udpout:127.0.0.1:9" in err
    code, _, _ = run(capsys, "download", "--connect", "udpout:127.0.0.1:9", "--timeout", "0.3",
                     "--out", str(tmp_path / "x.plan"))
    assert code == 4
    code, _, _ = run(capsys, "clear", "--connect", "udpout:127.0.0.1:9", "--timeout", "0.3")
    assert code == 4


def test_download_to_an_unknown_format_exits_2_before_connecting(capsys, tmp_path):
    # Before connecting: nobody listens there, and no heartbeat wait or link error came first.
    code, _, err = run(capsys, "download", "--connect", "udpout:127.0.0.1:9", "--timeout", "5",
                       "--out", str(tmp_path / "mission.kml"))
    assert code == 2 and ".kml" in err and "heartbeat" not in err


def test_upload_of_a_missing_file_exits_2(capsys, tmp_path):
    code, _, err = run(capsys, "upload", str(tmp_path / "none.plan"), "--connect",
                       "udpout:127.0.0.1:9", "--timeout", "0.3")
    assert code == 2 and "none.plan" in err


# -- sim --------------------------------------------------------------------------------------


def start_sim(*extra: str) -> tuple[subprocess.Popen, str, int]:
    process = subprocess.Popen(
        [sys.executable, "-m", "missionctl", "sim", "--listen", "127.0.0.1:0", *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO,
    )
    line = process.stdout.readline()  # bounded: the process prints it or exits
    match = re.search(r"udpout:127\.0\.0\.1:(\d+)", line)
    if not match:
        process.kill()
        _, stderr = process.communicate()
        raise AssertionError(f"sim did not start: {line!r} {stderr}")
    return process, line, int(match.group(1))


def stop_sim(process: subprocess.Popen, sig: int) -> tuple[str, str]:
    try:
        process.send_signal(sig)
        return process.communicate(timeout=15)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()


def test_sim_process_answers_an_upload_and_exits_0_on_sigint(capsys, tmp_path):
    plan_file = small_mission_file(tmp_path)
    process, line, port = start_sim("--profile", "ardupilot", "--loss", "0.05", "--seed", "1",
                                    "--map", "warehouse")
    try:
        assert "ardupilot autopilot" in line and "loss=0.05" in line
        # --map: home is the scenario's start cell, (4, 20) of the warehouse at 0.5 m/cell.
        lat, lon = (float(v) for v in re.search(r"home ([\d.]+), ([\d.]+)", line).groups())
        assert abs(lat - 47.397742) < 1e-3 and abs(lon - 8.545594) < 1e-3
        code, out, err = run(capsys, "upload", str(plan_file), "--connect",
                             f"udpout:127.0.0.1:{port}", "--json")
        assert code == 0, err
        assert json.loads(out)["verified"] is True
    finally:
        stdout, stderr = stop_sim(process, signal.SIGINT)
    assert process.returncode == 0, stderr
    assert "simulator stopped" in stdout and "Traceback" not in stderr


def test_sim_on_a_busy_port_exits_4_naming_the_address(capsys):
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as busy:
        busy.bind(("127.0.0.1", 0))
        port = busy.getsockname()[1]
        code, _, err = run(capsys, "sim", "--listen", f"127.0.0.1:{port}")
        assert code == 4 and f"127.0.0.1:{port}" in err and err.count("\n") == 1
        code, _, err = run(capsys, "sim", "--listen", f"127.0.0.1:{port}", "--loss", "0.1")
        assert code == 4  # the relay in front takes the address


def test_sim_process_exits_0_on_sigterm():
    process, _, _ = start_sim()
    stdout, stderr = stop_sim(process, signal.SIGTERM)
    assert process.returncode == 0, stderr
    assert "simulator stopped" in stdout
