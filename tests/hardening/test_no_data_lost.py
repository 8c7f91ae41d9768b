"""No data lost on our side: mission files are replaced atomically, a failed run never truncates
an existing file, ``--out`` directories are created as the CLI documents, and the bridge refuses
to act for a vehicle whose system id is not the one asked for."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

import missions.formats._common as common
from mavlink_bridge import WrongSystemError
from mavlink_bridge.loopback import LoopbackAutopilot
from missionctl import pipeline
from missionctl.cli import main
from missions import (
    HomePosition,
    Mission,
    MissionFileError,
    MissionItem,
    read_mission,
    write_mission,
)

ROOM = """\
type octile
height 12
width 16
map
................
................
....@@@@@@@@....
................
................
................
................
................
....@@@@@@@@....
................
................
................
"""
FORMATS = (".plan", ".waypoints", ".geojson")


def mission(variant: int = 0) -> Mission:
    items = (
        MissionItem(seq=0, frame=3, command=22, z=10.0, current=1, x=473977000, y=85456000),
        MissionItem(seq=1, frame=3, command=16, param2=1.0, x=473978000 + variant, y=85457000,
                    z=10.0),
        MissionItem(seq=2, frame=3, command=21, x=473978000, y=85457000, z=0.0),
    )  # fmt: skip
    return Mission(items=items, planned_home=HomePosition(lat_deg=47.3977, lon_deg=8.5456))


def leftovers(directory: Path) -> list[str]:
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".tmp"))


def run(capsys, *argv) -> tuple[int, str, str]:
    # These check how files are written, not the flight envelope (tests/missions/test_flown.py):
    # `plan` flies the drawn route here, as a firmware without a measured envelope would.
    if argv and argv[0] == "plan":
        argv = (*argv, "--flight-envelope", "none")
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


# -- atomic writes ---------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", FORMATS)
def test_a_failure_after_the_temp_file_is_written_keeps_the_old_file(tmp_path, monkeypatch,
                                                                    suffix):
    target = tmp_path / f"route{suffix}"
    write_mission(mission(0), target)
    before = target.read_bytes()
    seen = []

    def failing_fsync(fd):
        # The new content is already in the temp file when the disk gives up.
        seen.append(os.fstat(fd).st_size)
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(common.os, "fsync", failing_fsync)
    with pytest.raises(MissionFileError) as info:
        write_mission(mission(1), target)
    assert "Input/output error" in str(info.value) and info.value.path == str(target)
    assert seen and seen[0] > 0
    assert target.read_bytes() == before
    assert leftovers(tmp_path) == []
    monkeypatch.undo()
    assert read_mission(target, firmware="px4").items == mission(0).items  # the whole old one


def test_an_interrupt_mid_write_keeps_the_old_file_and_removes_the_temp(tmp_path, monkeypatch):
    target = tmp_path / "route.plan"
    write_mission(mission(0), target)
    before = target.read_bytes()

    def interrupted(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(common.os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        write_mission(mission(1), target)
    assert target.read_bytes() == before and leftovers(tmp_path) == []


def test_a_directory_we_may_not_write_into_is_a_clear_error(tmp_path, monkeypatch):
    # chmod cannot stop root (CI containers often run as root), so the OS refusal is injected
    # where write_atomic meets it: creating the temporary file.
    target = tmp_path / "route.geojson"
    write_mission(mission(0), target)
    before = target.read_bytes()

    def refused(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tempfile, "mkstemp", refused)
    with pytest.raises(MissionFileError) as info:
        write_mission(mission(1), target)
    assert "Permission denied" in str(info.value) and str(tmp_path) in str(info.value)
    assert target.read_bytes() == before


def test_a_serializer_failure_never_opens_the_target(tmp_path, monkeypatch):
    target = tmp_path / "route.waypoints"
    target.write_text("precious")
    opened = []
    real_mkstemp = tempfile.mkstemp

    def watched(*args, **kwargs):
        opened.append(args)
        return real_mkstemp(*args, **kwargs)

    def broken_dumps(_mission):
        raise MissionFileError("serializer failed")

    monkeypatch.setattr(tempfile, "mkstemp", watched)
    monkeypatch.setattr("missions.formats.wpl.dumps", broken_dumps)
    with pytest.raises(MissionFileError, match="serializer failed"):
        write_mission(mission(), target)
    assert target.read_text() == "precious" and opened == [] and leftovers(tmp_path) == []


# -- the CLI -----------------------------------------------------------------------------------


@pytest.fixture()
def room_scenario(tmp_path: Path) -> Path:
    (tmp_path / "room.map").write_text(ROOM)
    path = tmp_path / "room.yaml"
    path.write_text(
        "name: room\nmap: room.map\nresolution_m: 0.5\n"
        "georef: {origin_lat_deg: 47.397742, origin_lon_deg: 8.545594}\n"
        "drone: {radius_m: 0.2, safety_margin_m: 0.2}\n"
        "start: [1, 1]\ngoals: [[14, 10]]\n"
    )
    return path


def test_plan_into_a_missing_nested_directory_creates_it(capsys, room_scenario, tmp_path):
    out = tmp_path / "a" / "b" / "c"
    code, _, err = run(capsys, "plan", room_scenario, "--out", out, "--no-figure")
    assert code == 0, err
    assert sorted(p.name for p in out.iterdir()) == ["room.geojson", "room.plan", "room.waypoints"]
    for suffix in FORMATS:
        assert read_mission(out / f"room{suffix}").items


def test_plan_with_out_naming_a_file_is_a_clear_error_and_touches_nothing(capsys, room_scenario,
                                                                         tmp_path):
    blocker = tmp_path / "taken"
    blocker.write_text("not a directory")
    code, _, err = run(capsys, "plan", room_scenario, "--out", blocker, "--no-figure")
    assert code == 2
    assert "taken" in err and len(err.strip().splitlines()) == 1
    assert blocker.read_text() == "not a directory"


def test_a_failed_plan_leaves_the_previous_mission_files_untouched(capsys, room_scenario,
                                                                  tmp_path):
    out = tmp_path / "out"
    assert run(capsys, "plan", room_scenario, "--out", out, "--no-figure")[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # Same scenario name, the goal corner now walled in: no route (exit 3), nothing rewritten.
    rows = ROOM.splitlines()
    rows[4 + 9] = "............@@@@"
    rows[4 + 10] = "............@..."
    rows[4 + 11] = "............@..."
    (tmp_path / "room.map").write_text("\n".join(rows) + "\n")
    code, _, err = run(capsys, "plan", room_scenario, "--out", out, "--no-figure")
    assert code == 3, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert leftovers(out) == []


def test_download_into_a_missing_directory_creates_it(capsys, tmp_path):
    with LoopbackAutopilot("px4") as vehicle:
        source = tmp_path / "up.plan"
        write_mission(mission(), source)
        assert run(capsys, "upload", source, "--connect", vehicle.address)[0] == 0
        out = tmp_path / "new" / "dir" / "down.geojson"
        code, _, err = run(capsys, "download", "--connect", vehicle.address, "--out", out)
        assert code == 0, err
        assert read_mission(out).items == read_mission(source).items


def test_a_failed_download_never_truncates_the_existing_file(capsys, tmp_path):
    target = tmp_path / "keep.plan"
    write_mission(mission(), target)
    before = target.read_bytes()
    with LoopbackAutopilot("px4", system_id=3) as vehicle:
        # Nobody answers as system 9: the link error comes before any write.
        code, _, err = run(capsys, "download", "--connect", vehicle.address, "--out", target,
                           "--target-system", "9", "--timeout", "1")
    assert code == 4 and "system 9" in err
    assert target.read_bytes() == before and leftovers(tmp_path) == []


# -- system id -------------------------------------------------------------------------------


def test_upload_refuses_a_vehicle_with_another_system_id(capsys, tmp_path):
    source = tmp_path / "up.plan"
    write_mission(mission(), source)
    with LoopbackAutopilot("ardupilot", system_id=3) as vehicle:
        code, _, err = run(capsys, "upload", source, "--connect", vehicle.address,
                           "--target-system", "9", "--timeout", "1")
        assert code == 4
        assert "system 9" in err and "[3]" in err
        with pytest.raises(WrongSystemError) as info:
            pipeline.upload_file(source, connect=vehicle.address, target_system=9, timeout_s=1.0)
        assert info.value.expected_system == 9 and info.value.seen_systems == (3,)
        # Refused before any mission traffic: the vehicle heard no MISSION_COUNT.
        assert vehicle.stored(0) == () and not vehicle.busy
        code, _, err = run(capsys, "upload", source, "--connect", vehicle.address,
                           "--target-system", "3")
        assert code == 0, err
        assert len(vehicle.stored(0)) == 4  # ArduPilot: home + 3 items
