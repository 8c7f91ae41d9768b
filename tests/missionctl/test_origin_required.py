"""No silent default origin: a mission file is written only for a map placed on the Earth."""

from __future__ import annotations

from pathlib import Path

import pytest

from missionctl.cli import main
from missions.scenario import bundled_scenarios, is_site_map, load_scenario, resolve_scenario

MAP = "type octile\nheight 4\nwidth 8\nmap\n........\n........\n........\n........\n"
FLAGS = ["--start", "0,0", "--goal", "7,3", "--drone-radius", "0.3", "--safety-margin", "0.2"]


@pytest.fixture()
def map_file(tmp_path: Path) -> Path:
    path = tmp_path / "room.map"
    path.write_text(MAP)
    return path


def run(capsys, *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_plan_without_an_origin_is_refused_naming_the_flag(capsys, map_file, tmp_path):
    out = tmp_path / "out"
    code, _, err = run(capsys, "plan", "--map", str(map_file), *FLAGS, "--out", str(out))
    assert code == 2
    line = err.strip().splitlines()[-1]  # (after "creating output directory ..." if any)
    assert "no geographic origin" in line and "--origin LAT,LON" in line
    assert not out.exists() or not any(out.iterdir())  # nothing written


def test_a_scenario_without_an_origin_is_refused_for_plan_and_upload(capsys, map_file):
    scenario = map_file.with_name("s.yaml")
    scenario.write_text("map: room.map\nstart: [0, 0]\ngoals: [[7, 3]]\n")
    code, _, err = run(capsys, "plan", str(scenario), "--out", str(map_file.parent / "o"))
    assert code == 2 and "--origin" in err and "georef.origin_lat_deg" in err
    code, _, err = run(capsys, "upload", str(scenario))
    assert code == 2 and "--origin" in err


def test_origin_flag_places_the_map(capsys, map_file, tmp_path):
    # (--flight-envelope none: the 4 m room leaves less than PX4's measured tracking error)
    code, _, err = run(capsys, "plan", "--map", str(map_file), *FLAGS, "--origin",
                       "-33.45,-70.66", "--out", str(tmp_path / "o"), "--no-figure",
                       "--flight-envelope", "none")
    assert code == 0, err
    assert (tmp_path / "o" / "room.plan").is_file()


def test_half_an_origin_is_a_scenario_error(capsys, map_file):
    scenario = map_file.with_name("s.yaml")
    scenario.write_text(
        "map: room.map\nstart: [0, 0]\ngoals: [[7, 3]]\ngeoref: {origin_lat_deg: 10}\n"
    )
    code, _, err = run(capsys, "plan", str(scenario))
    assert code == 2 and "origin_lon_deg" in err


@pytest.mark.parametrize("name", bundled_scenarios())
def test_every_bundled_scenario_has_its_origin(name):
    scenario = load_scenario(resolve_scenario(name))
    if is_site_map(scenario.map_path):
        # A site is placed on the Earth by its own coordinates: no origin, lat/lon endpoints.
        assert not scenario.georef.has_origin and scenario.start_latlon is not None
    else:
        assert scenario.georef.has_origin
