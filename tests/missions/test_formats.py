"""File formats: exact round trips, the key sets QGC writes, typed errors with locations,
atomic writes, and fuzzing (any bytes give a Mission or a MissionError)."""

from __future__ import annotations

import json
import math
import os
from dataclasses import replace
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import missions.formats._common as common
from missions import (
    FlightSettings,
    Mission,
    MissionError,
    MissionFileError,
    MissionValueError,
    build_mission,
    dumps_mission,
    loads_mission,
    read_mission,
    write_mission,
)

from ._helpers import block_world
from .strategies import missions

FORMATS = (".plan", ".waypoints", ".geojson")


def built(firmware="px4", fence="boundary") -> Mission:
    inflated, georef, drone, path = block_world()
    return build_mission(
        path,
        inflated,
        georef,
        drone,
        FlightSettings(cruise_alt_m=15, cruise_speed_m_s=4, firmware=firmware, fence=fence),
    )


def same_in_format(original: Mission, back: Mission, fmt: str) -> None:
    """What each format promises to keep (see missions.formats)."""
    assert back.items == original.items
    assert back.planned_home == original.planned_home
    assert back.firmware == original.firmware
    if fmt == ".waypoints":
        return
    assert back.fence == original.fence and back.rally == original.rally
    assert (back.vehicle_type, back.cruise_speed_m_s, back.hover_speed_m_s) == (
        original.vehicle_type,
        original.cruise_speed_m_s,
        original.hover_speed_m_s,
    )
    if fmt == ".geojson":
        assert back == original


# -- round trips -------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", FORMATS)
@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_built_mission_reads_back_equal_item_for_item(tmp_path, fmt, firmware):
    mission = built(firmware)
    path = tmp_path / f"route{fmt}"
    write_mission(mission, path)
    same_in_format(mission, read_mission(path, firmware=firmware), fmt)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mission=missions(), fmt=st.sampled_from(FORMATS))
def test_write_then_read_returns_the_same_mission(mission, fmt):
    text = dumps_mission(mission, fmt)
    back = loads_mission(text, fmt, firmware=mission.firmware)
    same_in_format(mission, back, fmt)


def test_unknown_commands_and_nan_params_survive_every_format():
    mission = built()
    odd = replace(mission.items[2], command=31010, frame=6, param3=float("nan"), param4=-2.5)
    mission = replace(mission, items=(*mission.items[:2], odd, *mission.items[3:]))
    for fmt in FORMATS:
        back = loads_mission(dumps_mission(mission, fmt), fmt, firmware="px4")
        assert back.items[2] == odd
        assert math.isnan(back.items[2].param3)


# -- what the files look like ------------------------------------------------------------------


def test_plan_has_the_keys_qgc_writes():
    document = json.loads(dumps_mission(built("ardupilot"), ".plan"))
    assert set(document) == {
        "fileType",
        "version",
        "groundStation",
        "mission",
        "geoFence",
        "rallyPoints",
    }
    assert (document["fileType"], document["version"]) == ("Plan", 1)
    mission = document["mission"]
    assert {
        "version",
        "firmwareType",
        "vehicleType",
        "cruiseSpeed",
        "hoverSpeed",
        "items",
        "plannedHomePosition",
    } <= set(mission)
    assert (mission["version"], mission["firmwareType"], mission["vehicleType"]) == (2, 3, 2)
    takeoff, speed = mission["items"][0], mission["items"][1]
    assert set(takeoff) == {
        "type",
        "command",
        "frame",
        "params",
        "autoContinue",
        "doJumpId",
        "Altitude",
        "AltitudeMode",
        "AMSLAltAboveTerrain",
    }
    assert set(speed) == {"type", "command", "frame", "params", "autoContinue", "doJumpId"}
    # The ArduPilot home placeholder is plannedHomePosition, not an item; ids are 1-based.
    assert takeoff["command"] == 22 and takeoff["doJumpId"] == 1
    assert takeoff["params"][3] is None  # NaN yaw
    assert takeoff["AltitudeMode"] == 1 and takeoff["AMSLAltAboveTerrain"] is None
    assert len(mission["plannedHomePosition"]) == 3
    assert document["geoFence"]["version"] == 2 and document["geoFence"]["circles"] == []
    assert document["geoFence"]["polygons"][0]["inclusion"] is True
    assert len(document["geoFence"]["polygons"][0]["polygon"]) == 4
    assert document["rallyPoints"] == {"points": [], "version": 2}


def test_waypoints_rows_are_twelve_tab_columns_with_home_first():
    mission = built("px4")
    lines = dumps_mission(mission, ".waypoints").splitlines()
    assert lines[0] == "QGC WPL 110"
    rows = [line.split("\t") for line in lines[1:]]
    assert all(len(r) == 12 for r in rows)
    assert [int(r[0]) for r in rows] == list(range(len(mission.items) + 1))
    assert rows[0][2:4] == ["0", "16"]  # home: frame 0, command 16
    assert rows[1][3] == "22"  # PX4 seq 0 (takeoff) is row 1
    lat = rows[1][8]
    assert len(lat.split(".")[1]) >= 8


def test_geojson_route_is_lon_lat_alt():
    mission = built()
    document = json.loads(dumps_mission(mission, ".geojson"))
    route = next(f for f in document["features"] if f["properties"]["role"] == "route")
    first = route["geometry"]["coordinates"][0]
    takeoff = mission.items[0]
    assert first == [takeoff.y / 1e7, takeoff.x / 1e7, takeoff.z]
    waypoint = next(
        f
        for f in document["features"]
        if f["properties"].get("command") == 16 and f["properties"]["role"] == "mission_item"
    )
    assert waypoint["properties"]["acceptance_radius_m"] == mission.items[2].param2
    assert document["mission"]["notes"] == list(mission.notes)


# -- bad input ---------------------------------------------------------------------------------


def _plan_document():
    return json.loads(dumps_mission(built(), ".plan"))


def test_plan_with_a_missing_key_names_its_pointer():
    document = _plan_document()
    del document["mission"]["items"][2]["command"]
    with pytest.raises(MissionFileError) as info:
        loads_mission(json.dumps(document), ".plan", source="x.plan")
    assert info.value.pointer == "/mission/items/2"
    assert "missing key 'command'" in str(info.value) and "x.plan" in str(info.value)


@pytest.mark.parametrize(
    "edit, pointer",
    [
        (
            lambda d: d["mission"]["items"][0]["params"].__setitem__(4, 91.0),
            "/mission/items/0/params/4",
        ),
        (
            lambda d: d["mission"]["items"][2]["params"].__setitem__(5, -181.0),
            "/mission/items/2/params/5",
        ),
        (
            lambda d: d["mission"]["items"][2]["params"].__setitem__(6, None),
            "/mission/items/2/params/6",
        ),
        (lambda d: d["mission"]["items"][1].__setitem__("frame", "3"), "/mission/items/1/frame"),
        (lambda d: d["mission"]["items"][1]["params"].pop(), "/mission/items/1/params"),
        (lambda d: d["mission"].__setitem__("firmwareType", 9), "/mission/firmwareType"),
        (
            lambda d: d["mission"]["plannedHomePosition"].__setitem__(0, 100),
            "/mission/plannedHomePosition/0",
        ),
        (
            lambda d: d["geoFence"]["polygons"][0]["polygon"].__delitem__(slice(2, None)),
            "/geoFence/polygons/0/polygon",
        ),
        (lambda d: d.__setitem__("version", 2), "/version"),
        (
            lambda d: d["mission"]["items"][0].__setitem__("type", "ComplexItem"),
            "/mission/items/0/type",
        ),
    ],
)
def test_bad_plan_values_raise_with_the_json_pointer(edit, pointer):
    document = _plan_document()
    edit(document)
    with pytest.raises(MissionFileError) as info:
        loads_mission(json.dumps(document), ".plan")
    assert info.value.pointer == pointer


def test_json_nan_and_broken_json_are_mapped():
    with pytest.raises(MissionFileError, match="NaN"):
        loads_mission('{"fileType": "Plan", "version": NaN}', ".plan")
    with pytest.raises(MissionFileError) as info:
        loads_mission('{\n"fileType": "Plan",\n', ".plan", source="cut.plan")
    assert info.value.line == 3
    with pytest.raises(MissionFileError, match="nested too deeply"):
        loads_mission("[" * 100_000, ".geojson")
    with pytest.raises(MissionFileError, match="UTF-8"):
        loads_mission(b'{"a": "\xff"}', ".plan")


def _waypoints_lines():
    return dumps_mission(built(), ".waypoints").splitlines()


def test_waypoints_line_with_eleven_columns_names_the_line():
    lines = _waypoints_lines()
    lines[3] = "\t".join(lines[3].split("\t")[:11])
    with pytest.raises(MissionFileError) as info:
        loads_mission("\n".join(lines), ".waypoints", source="m.waypoints")
    assert info.value.line == 4 and "11 columns" in str(info.value)


@pytest.mark.parametrize(
    "column, value, message",
    [
        (8, "95.0", "latitude 95.0 is outside"),
        (9, "-200.5", "longitude -200.5 is outside"),
        (10, "nan", "altitude is NaN"),
        (10, "inf", "altitude is infinite"),
        (3, "abc", "command: 'abc' is not an integer"),
        (0, "7", "index 7 out of order"),
        (5, "1,5", "param2: '1,5' is not a number"),
    ],
)
def test_bad_waypoints_values_name_the_line(column, value, message):
    lines = _waypoints_lines()
    fields = lines[4].split("\t")
    fields[column] = value
    lines[4] = "\t".join(fields)
    with pytest.raises(MissionFileError) as info:
        loads_mission("\n".join(lines), ".waypoints")
    assert info.value.line == 5 and message in str(info.value)


def test_waypoints_header_is_checked():
    with pytest.raises(MissionFileError) as info:
        loads_mission("QGC WPL 100\n", ".waypoints")
    assert info.value.line == 1


def test_geojson_bad_values_name_the_pointer():
    document = json.loads(dumps_mission(built(), ".geojson"))
    index = next(
        i
        for i, f in enumerate(document["features"])
        if f["properties"]["role"] == "mission_item" and f["properties"]["seq"] == 2
    )
    document["features"][index]["properties"]["z"] = None
    with pytest.raises(MissionFileError) as info:
        loads_mission(json.dumps(document), ".geojson")
    assert info.value.pointer == f"/features/{index}/properties/z"
    document["features"][index]["properties"]["z"] = 10.0
    document["features"][index]["properties"]["x"] = 950_000_000
    with pytest.raises(MissionFileError, match="latitude"):
        loads_mission(json.dumps(document), ".geojson")


# -- files -------------------------------------------------------------------------------------


def test_unknown_extension_and_missing_directory_are_clear_errors(tmp_path):
    with pytest.raises(MissionFileError, match="extension"):
        write_mission(built(), tmp_path / "route.kml")
    with pytest.raises(MissionFileError, match="extension"):
        read_mission(tmp_path / "route.txt")
    with pytest.raises(MissionFileError, match="does not exist"):
        write_mission(built(), tmp_path / "no" / "such" / "route.plan")
    with pytest.raises(MissionFileError, match="no such file"):
        read_mission(tmp_path / "absent.plan")
    (tmp_path / "dir.plan").mkdir()
    with pytest.raises(MissionFileError):
        read_mission(tmp_path / "dir.plan")


def test_a_failed_write_leaves_the_existing_file_and_no_temporary(tmp_path, monkeypatch):
    target = tmp_path / "route.plan"
    write_mission(built(), target)
    before = target.read_bytes()

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", broken_replace)
    with pytest.raises(MissionFileError, match="No space left"):
        write_mission(built("ardupilot"), target)
    assert target.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["route.plan"]


def test_an_unrepresentable_mission_never_touches_the_file(tmp_path):
    target = tmp_path / "route.plan"
    target.write_text("precious")
    mission = built()
    bad_fence = (replace(mission.fence[0], command=5000), *mission.fence[1:])
    with pytest.raises(MissionValueError):
        write_mission(replace(mission, fence=bad_fence), target)
    assert target.read_text() == "precious"


def test_oversized_files_are_refused_before_reading(tmp_path, monkeypatch):
    target = tmp_path / "big.waypoints"
    target.write_text("QGC WPL 110\n" + "#" * 200)
    monkeypatch.setattr(common, "MAX_FILE_BYTES", 100)
    with pytest.raises(MissionFileError, match="bytes"):
        read_mission(target)


# -- fuzzing -----------------------------------------------------------------------------------


def _reader_never_escapes(data, fmt):
    try:
        result = loads_mission(data, fmt, source="fuzz")
    except MissionError:
        return
    assert isinstance(result, Mission)


@settings(max_examples=200, deadline=None)
@given(data=st.binary(max_size=3000), fmt=st.sampled_from(FORMATS))
def test_any_bytes_give_a_mission_or_a_mission_error(data, fmt):
    _reader_never_escapes(data, fmt)


_SAMPLES = {fmt: dumps_mission(built(fence="boundary"), fmt) for fmt in FORMATS}
_json_leaf = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=5),
    st.lists(st.integers(), max_size=3),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _paths(node, prefix=()):
    yield prefix
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for index, value in enumerate(node):
            yield from _paths(value, (*prefix, index))


@settings(max_examples=300, deadline=None)
@given(data=st.data(), fmt=st.sampled_from([".plan", ".geojson"]))
def test_any_value_anywhere_in_a_json_file_gives_a_mission_or_a_mission_error(data, fmt):
    document = json.loads(_SAMPLES[fmt])
    paths = [p for p in _paths(document) if p]
    for _ in range(data.draw(st.integers(1, 3))):
        path = data.draw(st.sampled_from(paths))
        node = document
        for key in path[:-1]:
            node = node[key]
        if data.draw(st.booleans()) and isinstance(node, dict):
            node.pop(path[-1], None)
        else:
            node[path[-1]] = data.draw(_json_leaf)
        paths = [p for p in _paths(document) if p]
    _reader_never_escapes(json.dumps(document), fmt)


@settings(max_examples=300, deadline=None)
@given(data=st.data(), fmt=st.sampled_from(FORMATS))
def test_mutated_files_give_a_mission_or_a_mission_error(data, fmt):
    text = _SAMPLES[fmt]
    for _ in range(data.draw(st.integers(1, 4))):
        at = data.draw(st.integers(0, len(text)))
        cut = data.draw(st.integers(0, 8))
        insert = data.draw(st.text(alphabet='\t\n 0123456789.-eEnaN{}[]",:', max_size=6))
        text = text[:at] + insert + text[at + cut :]
    _reader_never_escapes(text, fmt)


def test_readers_refuse_huge_inputs():
    with pytest.raises(MissionFileError):
        loads_mission(b" " * (common.MAX_FILE_BYTES + 1), ".plan")


def test_readme_example_paths_are_plain_files(tmp_path):
    # A Path and a str both work, and the format follows the extension case-insensitively.
    mission = built()
    write_mission(mission, str(tmp_path / "A.PLAN"))
    assert read_mission(Path(tmp_path / "A.PLAN")).items == mission.items


def test_write_mission_says_what_the_format_cannot_keep(tmp_path):
    mission = built("ardupilot")
    assert write_mission(mission, tmp_path / "a.geojson") == ()
    lost = write_mission(mission, tmp_path / "a.waypoints")
    assert any("geofence (4 items)" in x for x in lost) and any("firmware" in x for x in lost)
    lost = write_mission(mission, tmp_path / "a.plan")
    assert lost == (f"{len(mission.notes)} builder notes",)
    assert write_mission(replace(mission, notes=()), tmp_path / "b.plan") == ()


def test_mission_planner_file_read_as_px4_gets_one_current_item():
    # Mission Planner flags its home row current; read as PX4 that row becomes the home.
    text = (
        "QGC WPL 110\n"
        "0\t1\t0\t16\t0\t0\t0\t0\t47.3977420\t8.5455940\t488.000000\t1\n"
        "1\t0\t3\t22\t0.000000\t0.000000\t0.000000\t0.000000\t47.3977420\t8.5455940\t10\t1\n"
        "2\t0\t3\t16\t0.000000\t1.000000\t0.000000\t0.000000\t47.3979000\t8.5456000\t10\t1\n"
    )
    px4 = loads_mission(text, ".waypoints", firmware="px4")
    assert [i.current for i in px4.items] == [1, 0]
    assert px4.planned_home.alt_amsl_m == 488.0
    ardupilot = loads_mission(text, ".waypoints")
    assert [i.current for i in ardupilot.items] == [1, 0, 0]


def test_replacing_a_file_keeps_its_permissions(tmp_path):
    target = tmp_path / "route.geojson"
    target.write_text("old")
    target.chmod(0o640)
    write_mission(built(), target)
    assert target.stat().st_mode & 0o777 == 0o640
    fresh = tmp_path / "new.geojson"
    write_mission(built(), fresh)
    assert fresh.stat().st_mode & 0o777 == 0o644


# -- files written by other tools ---------------------------------------------------------------


def test_reads_a_qgc_written_plan(data_dir):
    mission = read_mission(data_dir / "missions" / "qgc_px4_sample.plan")
    assert mission.firmware == "px4"
    assert [i.command for i in mission.items] == [22, 178, 16, 530, 21]
    assert [i.current for i in mission.items] == [1, 0, 0, 0, 0]
    takeoff, speed, waypoint, unknown, land = mission.items
    assert (takeoff.x, takeoff.y, takeoff.z, takeoff.frame) == (473977419, 85455938, 20.0, 3)
    assert math.isnan(takeoff.param4)
    assert speed.params == (1.0, 6.0, -1.0, 0.0) and (speed.x, speed.y, speed.z) == (0, 0, 0.0)
    # A non-positional item with null params: NaN params, 0 position (as MAVSDK reads it).
    assert unknown.param2 == 1.0 and math.isnan(unknown.param3) and unknown.z == 0.0
    assert (waypoint.x, waypoint.y) == (473981234, 85461234)
    assert land.z == 0.0
    assert mission.planned_home.alt_amsl_m == 488.1
    assert [(i.command, i.param1) for i in mission.fence] == [(5003, 150.5)]
    assert [(i.command, i.x, i.z) for i in mission.rally] == [(5100, 473979000, 30.0)]
    assert (mission.cruise_speed_m_s, mission.hover_speed_m_s) == (15.0, 5.0)


def test_reads_a_mission_planner_file(data_dir):
    mission = read_mission(data_dir / "missions" / "mission_planner_sample.waypoints")
    assert mission.firmware == "ardupilot"
    assert [i.command for i in mission.items] == [16, 22, 16, 183, 20]
    assert mission.planned_home.lat_deg == -35.363262
    assert mission.planned_home.alt_amsl_m == 584.09
    # DO_SET_SERVO in frame 3 with 0 / 0 coordinates: kept as written.
    assert mission.items[3].params == (9.0, 1500.0, 0.0, 0.0)
