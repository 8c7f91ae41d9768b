"""Scenario YAML: parsing, schema validation, error locations, bundled scenarios."""

from __future__ import annotations

from pathlib import Path

import pytest

from missions.errors import MissionError, MissionFileError, ScenarioError
from missions.scenario import (
    DEFAULT_SCENARIO,
    Scenario,
    bundled_scenarios,
    bundled_scenarios_dir,
    load_scenario,
    parse_scenario,
    resolve_scenario,
    scenario_schema,
)

MINIMAL = "map: m.map\nstart: [1, 2]\ngoals: [[3, 4]]\n"


@pytest.fixture()
def scenario_dir(tmp_path: Path) -> Path:
    (tmp_path / "m.map").write_text("type octile\nheight 1\nwidth 1\nmap\n.\n")
    return tmp_path


def write(directory: Path, text: str, name: str = "s.yaml") -> Path:
    path = directory / name
    path.write_text(text)
    return path


def error_for(directory: Path, text: str) -> ScenarioError:
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(directory, text))
    return info.value


def test_minimal_scenario_gets_documented_defaults(scenario_dir):
    s = load_scenario(write(scenario_dir, MINIMAL))
    assert s.name == "s"
    assert s.map_path == (scenario_dir / "m.map").resolve()
    assert s.start == (1, 2) and s.goals == ((3, 4),)
    assert (s.mode, s.edge, s.firmware, s.end_action, s.hold_s) == (
        "local", "open", "px4", "land", 0.0
    )
    assert s.profile == "px4"
    assert s.resolution_m is None
    assert not s.link.has_faults


def test_every_key_is_read(scenario_dir):
    (scenario_dir / "key.bin").write_bytes(bytes(range(32)))
    text = """
name: full
description: every key
map: m.map
resolution_m: 0.25
georef: {origin_lat_deg: 52.5, origin_lon_deg: 13.4, rotation_deg: 30, home_alt_amsl_m: 34}
drone: {radius_m: 0.3, safety_margin_m: 0.2, cruise_speed_m_s: 4, max_accel_m_s2: 2.5,
        altitude_m: 12}
inflation: {mode: obstacle, edge: wall, compare: [uniform, local]}
start: [0, 0]
goals: [[1, 1], [2, 2]]
firmware: ardupilot
end_action: rtl
hold_s: 2.5
link: {connect: "tcp:127.0.0.1:5760", signing_key: key.bin, profile: px4, loss: 0.1, dup: 0.05,
       reorder: 0.05, corrupt: 0.01, latency_ms: 20, seed: 7, capacity: 200, timeout_s: 3}
"""
    s = load_scenario(write(scenario_dir, text))
    assert s.name == "full" and s.description == "every key"
    assert s.resolution_m == 0.25
    assert (s.georef.origin_lat_deg, s.georef.rotation_deg, s.georef.home_alt_amsl_m) == (
        52.5, 30, 34
    )
    assert s.drone.radius_m == 0.3 and s.drone.altitude_m == 12
    assert (s.mode, s.edge, s.compare_modes) == ("obstacle", "wall", ("uniform", "local"))
    assert s.goals == ((1, 1), (2, 2))
    assert (s.firmware, s.end_action, s.hold_s) == ("ardupilot", "rtl", 2.5)
    assert s.link.signing_key == str((scenario_dir / "key.bin").resolve())
    assert s.profile == "px4"  # link.profile overrides the firmware
    assert s.link.has_faults and s.link.seed == 7 and s.link.capacity == 200


def test_unknown_key_names_key_line_and_suggestion(scenario_dir):
    err = error_for(scenario_dir, MINIMAL + "drone:\n  radius_m: 0.3\n  raduis_m: 0.1\n")
    assert err.key == "drone.raduis_m"
    assert err.line == 6
    assert "unknown key" in str(err) and "radius_m" in str(err)
    assert str(err).startswith(f"{scenario_dir / 's.yaml'}:6: drone.raduis_m")


def test_unknown_top_level_key(scenario_dir):
    err = error_for(scenario_dir, "colour: red\n" + MINIMAL)
    assert (err.key, err.line) == ("colour", 1)


def test_misspelt_required_key_reports_the_misspelling_not_the_missing_key(scenario_dir):
    err = error_for(scenario_dir, MINIMAL + "drone:\n  radius: 0.3\n")
    assert err.key == "drone.radius" and err.line == 5
    assert "did you mean 'radius_m'" in str(err)


@pytest.mark.parametrize(
    "extra, key, line, words",
    [
        ("drone: {radius_m: abc}\n", "drone.radius_m", 4, "expected a number"),
        ("drone: {radius_m: -1}\n", "drone.radius_m", 4, ">= 0"),
        ("hold_s: true\n", "hold_s", 4, "expected a number"),
        ("firmware: px5\n", "firmware", 4, "not one of"),
        ("inflation: {mode: huge}\n", "inflation.mode", 4, "not one of"),
        ("link: {loss: 1.5}\n", "link.loss", 4, "<= 1"),
        ("link: {seed: 1.5}\n", "link.seed", 4, "integer"),
        ("georef: {origin_lat_deg: 91}\n", "georef.origin_lat_deg", 4, "<= 90"),
    ],
)
def test_wrong_type_or_range_names_key_path(scenario_dir, extra, key, line, words):
    err = error_for(scenario_dir, MINIMAL + extra)
    assert err.key == key
    assert err.line == line
    assert words in str(err)


def test_bad_goal_cell_names_its_index(scenario_dir):
    err = error_for(scenario_dir, "map: m.map\nstart: [1, 2]\ngoals:\n  - [3, 4]\n  - [a, 4]\n")
    assert err.key == "goals[1][0]" and err.line == 5


def test_cell_with_three_numbers(scenario_dir):
    err = error_for(scenario_dir, "map: m.map\nstart: [1, 2, 3]\ngoals: [[3, 4]]\n")
    assert err.key == "start" and "[x, y]" in str(err)


def test_missing_required_key(scenario_dir):
    err = error_for(scenario_dir, "map: m.map\nstart: [1, 2]\n")
    assert err.key == "goals" and "missing" in str(err)


def test_malformed_yaml_gives_line(scenario_dir):
    err = error_for(scenario_dir, "map: m.map\nstart: [1, 2\ngoals: [[3, 4]]\n")
    assert "malformed YAML" in str(err)
    assert err.line is not None and err.line >= 2


def test_duplicate_key_is_an_error_not_silently_overwritten(scenario_dir):
    err = error_for(scenario_dir, MINIMAL + "start: [5, 5]\n")
    assert (err.key, err.line) == ("start", 4) and "duplicate" in str(err)


def test_document_must_be_a_mapping(scenario_dir):
    assert "mapping" in str(error_for(scenario_dir, "- 1\n- 2\n"))
    assert "mapping" in str(error_for(scenario_dir, ""))


def test_missing_map_file_points_at_map_key(scenario_dir):
    err = error_for(scenario_dir, "start: [1, 2]\ngoals: [[3, 4]]\nmap: nowhere.map\n")
    assert (err.key, err.line) == ("map", 3) and "nowhere.map" in str(err)


def test_signing_key_hex_kept_and_missing_file_rejected(scenario_dir):
    hexkey = "ab" * 32
    s = load_scenario(write(scenario_dir, MINIMAL + f"link: {{signing_key: {hexkey}}}\n"))
    assert s.link.signing_key == hexkey
    err = error_for(scenario_dir, MINIMAL + "link: {signing_key: nokey.txt}\n")
    assert err.key == "link.signing_key" and err.line == 4


def test_missing_scenario_file(tmp_path):
    with pytest.raises(ScenarioError, match="not found"):
        load_scenario(tmp_path / "absent.yaml")


def test_errors_are_in_the_missions_tree():
    assert issubclass(ScenarioError, MissionFileError)
    assert issubclass(ScenarioError, MissionError) and issubclass(ScenarioError, ValueError)


def test_scenario_built_in_code_is_validated_like_a_file(tmp_path):
    with pytest.raises(ScenarioError) as info:
        Scenario(name="x", map_path=tmp_path / "m.map", start=(0, 0), goals=[(1, 1)],
                 firmware="betaflight")
    assert info.value.key == "firmware"


@pytest.mark.parametrize("cell", [(1, 2, 3), (1.5, 2), "ab", None])
def test_scenario_built_in_code_rejects_bad_cells(tmp_path, cell):
    with pytest.raises(ScenarioError, match=r"\[x, y\]"):
        Scenario(name="x", map_path=tmp_path / "m.map", start=cell, goals=[(1, 1)])


def test_every_schema_property_has_a_description():
    def walk(node, path):
        for key, sub in node.get("properties", {}).items():
            assert "description" in sub, f"{path}.{key} lacks a description"
            walk(sub, f"{path}.{key}")

    walk(scenario_schema(), "")


def test_bundled_scenarios_are_found_and_valid():
    directory = bundled_scenarios_dir()
    assert directory is not None
    names = bundled_scenarios()
    for expected in ("warehouse", "city_block", "paper_figure5", "narrow_passage"):
        assert expected in names
    for name in names:
        s = load_scenario(resolve_scenario(name))
        assert s.map_path.is_file()
        assert s.map_path.is_relative_to(directory)


def test_resolve_scenario_by_name_path_and_default(tmp_path, monkeypatch):
    assert resolve_scenario().stem == DEFAULT_SCENARIO
    assert resolve_scenario("narrow_passage").name == "narrow_passage.yaml"
    own = write(tmp_path, MINIMAL, "own.yaml")
    assert resolve_scenario(own) == own
    monkeypatch.chdir(tmp_path)  # the lookup must not depend on the working directory
    assert resolve_scenario("warehouse.yaml").is_file()
    with pytest.raises(ScenarioError, match=r"bundled scenarios: .*warehouse"):
        resolve_scenario("no_such_scenario")


def test_parse_text_without_a_file_resolves_against_base_dir(scenario_dir):
    s = parse_scenario(MINIMAL, base_dir=scenario_dir)
    assert s.source is None and s.name == "scenario"
    assert s.map_path == (scenario_dir / "m.map").resolve()
    with pytest.raises(ScenarioError) as info:
        parse_scenario(MINIMAL + "hold_s: -1\n", base_dir=scenario_dir)
    assert info.value.path is None and info.value.line == 4
