"""Planning on a site end to end: the CLI contract, the flown legs against shapely on the source
polygons, fly-over versus go-round, no-fly exclusion fences in the .plan and on the wire, and
the KML and GeoJSON copies of one site flying the same route."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import shapely

from mavlink_bridge import connect, download_mission, upload_mission
from mavlink_bridge.loopback import LoopbackAutopilot
from missionctl.cli import main
from missionctl.pipeline import plan_scenario
from missions import ScenarioError, load_scenario, parse_scenario
from missions.items import Command, MissionType
from missions.scenario import DroneSettings, Scenario, resolve_scenario

from ._site_helpers import (
    CITY,
    CITY_KML,
    ORIGIN,
    blocks,
    feature,
    flown_legs_enu,
    latlon_of,
    rect,
    source_polygons_enu,
    write_geojson,
)

CITY_START = (47.397814, 8.5457)
CITY_GOAL = (47.3989652, 8.5488793)


def plan_cli(capsys, site: Path, out: Path, start, goal, *extra: str, altitude: float = 30.0):
    argv = ["plan", "--map", str(site), "--resolution", "1",
            "--start-latlon", f"{start[0]},{start[1]}", "--goal-latlon", f"{goal[0]},{goal[1]}",
            "--drone-radius", "1", "--safety-margin", "1", "--altitude", str(altitude),
            "--out", str(out), "--json", "--flight-envelope", "none", *extra]  # fmt: skip
    code = main(argv)
    out_text, err = capsys.readouterr()
    return code, (json.loads(out_text) if code == 0 else None), err


def min_distance_to_blocking(legs, source, altitude, margin=1.0) -> float:
    polygons = [p for props, p in source if blocks(props, altitude, margin)]
    return min(float(shapely.distance(leg, polygon)) for leg in legs for polygon in polygons)


@pytest.fixture(scope="module")
def city_plan(tmp_path_factory):
    out = tmp_path_factory.mktemp("city")
    code = main(["plan", "--map", str(CITY), "--resolution", "1",
                 "--start-latlon", f"{CITY_START[0]},{CITY_START[1]}",
                 "--goal-latlon", f"{CITY_GOAL[0]},{CITY_GOAL[1]}", "--drone-radius", "1",
                 "--safety-margin", "1", "--altitude", "30", "--out", str(out), "--json",
                 "--flight-envelope", "none"])
    assert code == 0
    return out


def test_the_contract_command_writes_plan_waypoints_geojson_and_figure(city_plan):
    for suffix in (".plan", ".waypoints", ".geojson", ".png"):
        assert (city_plan / f"city_site{suffix}").stat().st_size > 0
    assert (city_plan / "city_site.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_flown_legs_keep_the_drone_radius_from_every_blocking_source_polygon(city_plan):
    legs = flown_legs_enu(city_plan / "city_site.plan")
    source = source_polygons_enu(CITY)
    assert len(legs) >= 3
    assert min_distance_to_blocking(legs, source, altitude=30.0) >= 1.0
    # ... and the route does fly over footprints that are low enough (it is not a 2-D plan).
    low = [p for props, p in source if not blocks(props, 30.0, 1.0)]
    assert any(leg.intersects(p) for leg in legs for p in low)


def test_no_fly_zone_is_an_exclusion_fence_in_the_plan_file(city_plan):
    doc = json.loads((city_plan / "city_site.plan").read_text())
    polygons = doc["geoFence"]["polygons"]
    inclusion = [p for p in polygons if p["inclusion"]]
    exclusion = [p for p in polygons if not p["inclusion"]]
    assert len(inclusion) == 1 and len(exclusion) == 1
    to_lonlat = [(lon, lat) for lat, lon in exclusion[0]["polygon"]]
    zone = next(item for item in json.loads(CITY.read_text())["features"]
                if item["properties"].get("no_fly"))
    zone_polygon = shapely.Polygon(zone["geometry"]["coordinates"][0])
    assert shapely.Polygon(to_lonlat).contains(zone_polygon)
    # The inclusion fence is the site's bounds: every feature inside it.
    bounds = shapely.Polygon([(lon, lat) for lat, lon in inclusion[0]["polygon"]])
    for item in json.loads(CITY.read_text())["features"]:
        assert bounds.contains(shapely.Polygon(item["geometry"]["coordinates"][0]))


def test_kml_and_geojson_copies_of_the_site_give_the_same_route(capsys, tmp_path):
    code_g, from_geojson, _ = plan_cli(capsys, CITY, tmp_path / "g", CITY_START, CITY_GOAL,
                                       "--no-figure")
    code_k, from_kml, _ = plan_cli(capsys, CITY_KML, tmp_path / "k", CITY_START, CITY_GOAL,
                                   "--no-figure")
    assert code_g == code_k == 0
    assert from_geojson["waypoints_wgs84"] == from_kml["waypoints_wgs84"]
    assert from_geojson["site"]["exclusion_fences"] == from_kml["site"]["exclusion_fences"] == 1


def wall_site(tmp_path: Path, height: float) -> Path:
    # A 60 m wide, 10 m deep building between the endpoints.
    return write_geojson(tmp_path / f"wall{height:g}.geojson",
                         [feature([rect(-30, 20, 30, 30)], height=height, name="Wall")])


@pytest.mark.parametrize(("altitude", "flies_over"), [(30.0, True), (20.0, False)])
def test_a_building_is_flown_over_above_its_height_and_gone_round_below(
    capsys, tmp_path, altitude, flies_over
):
    site = wall_site(tmp_path, 25.0)
    start, goal = latlon_of(0, 0), latlon_of(0, 50)
    code, result, err = plan_cli(capsys, site, tmp_path / "out", start, goal, "--no-figure",
                                 altitude=altitude)
    assert code == 0, err
    legs = flown_legs_enu(Path(result["files"]["plan"]))
    wall = shapely.box(-30, 20, 30, 30)
    crosses = any(leg.intersects(wall) for leg in legs)
    assert crosses is flies_over
    length = sum(leg.length for leg in legs)
    if flies_over:
        assert length == pytest.approx(50.0, abs=1.5)
    else:
        assert length > 2 * 30.0 + 10.0  # round an end of the wall and back
        assert min(float(shapely.distance(leg, wall)) for leg in legs) >= 1.0


def test_negative_latitudes_parse_and_plan_in_the_southern_hemisphere(capsys, tmp_path):
    canberra = (-35.2809, 149.1300)
    site = write_geojson(tmp_path / "act.geojson", [
        feature([rect(-10, 10, 10, 20, canberra)], height=40),
    ])  # fmt: skip
    start, goal = latlon_of(0, 0, canberra), latlon_of(0, 35, canberra)
    assert start[0] < 0
    code, result, err = plan_cli(capsys, site, tmp_path / "out", start, goal, "--no-figure")
    assert code == 0, err
    legs = flown_legs_enu(Path(result["files"]["plan"]), canberra)
    assert min(float(shapely.distance(leg, shapely.box(-10, 10, 10, 20))) for leg in legs) >= 1


def test_an_endpoint_in_a_footprint_exits_2_naming_it(capsys, tmp_path):
    site = wall_site(tmp_path, 25.0)
    code, _, err = plan_cli(capsys, site, tmp_path / "out", latlon_of(0, 0), latlon_of(0, 25))
    assert code == 2
    assert "goal 1" in err and "inside footprint feature 0 'Wall'" in err


def test_a_site_map_needs_lat_lon_endpoints(capsys, tmp_path):
    site = wall_site(tmp_path, 25.0)
    code = main(["plan", "--map", str(site), "--start", "3,3", "--goal", "5,5",
                 "--drone-radius", "1", "--safety-margin", "1", "--out", str(tmp_path)])
    _, err = capsys.readouterr()
    assert code == 2 and "start_latlon" in err


# -- scenarios and the Python API --------------------------------------------------------------


def test_the_bundled_site_scenario_loads_with_lat_lon_endpoints():
    scenario = load_scenario(resolve_scenario("city_site"))
    assert scenario.start is None and scenario.start_latlon == CITY_START
    assert scenario.goals_latlon == (CITY_GOAL,)
    assert scenario.map_path == CITY


@pytest.mark.parametrize(("text", "key", "words"), [
    ("map: s.geojson\nstart: [1, 2]\ngoals: [[3, 4]]\n", "start", "start_latlon and goals"),
    ("map: m.map\nstart: [1, 2]\nstart_latlon: [47, 8]\ngoals: [[3, 4]]\n", "start_latlon",
     "not both"),
    ("map: s.geojson\nstart_latlon: [47, 8, 3]\ngoals_latlon: [[47, 8]]\n", "start_latlon",
     "[lat, lon]"),
    ("map: s.geojson\nstart_latlon: [95, 8]\ngoals_latlon: [[47, 8]]\n", "start_latlon[0]",
     "must be < 90"),
    ("map: s.geojson\nstart_latlon: [47, 8]\n", "goals", "goals_latlon"),
    ("map: s.kml\ngeoref:\n  origin_lat_deg: 47\n  origin_lon_deg: 8\nstart_latlon: [47, 8]\n"
     "goals_latlon: [[47, 8]]\n", "georef.origin_lat_deg", "does not apply to a site map"),
])  # fmt: skip
def test_scenario_lat_lon_endpoint_errors_name_the_key(text, key, words):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, base_dir=".", source="s.yaml", check_files=False)
    assert info.value.key == key and words in str(info.value)


def test_python_api_plans_a_site_from_a_scenario_built_in_code():
    scenario = Scenario(name="api", map_path=CITY_KML, start_latlon=CITY_START,
                        goals_latlon=(CITY_GOAL,), resolution_m=1.0,
                        drone=DroneSettings(radius_m=1.0, safety_margin_m=1.0, altitude_m=30.0))
    result = plan_scenario(scenario, None, flight_envelope="none")
    assert result.site is not None and result.scenario.start == result.site.start_cell
    assert len(result.site.site.no_fly_zones) == 1
    lat, lon = result.georef.cell_to_geodetic([result.path.waypoints[0]])
    # The route starts at the centre of the cell holding the start: within half a diagonal.
    e = np.subtract(result.site.cell_to_en_m([result.path.waypoints[0]])[0],
                    result.site.start_en_m)
    assert np.hypot(*e) <= np.sqrt(0.5) + 1e-9
    assert abs(lat[0] - CITY_START[0]) < 1e-5 and abs(lon[0] - CITY_START[1]) < 1e-5


def test_lat_lon_endpoints_on_a_grid_map_are_placed_by_its_georef(tmp_path):
    (tmp_path / "m.map").write_text("type octile\nheight 8\nwidth 12\nmap\n" +
                                    "............\n" * 8)
    scenario = Scenario(name="g", map_path=tmp_path / "m.map", start_latlon=latlon_of(2.5, 2.5),
                        goals_latlon=(latlon_of(9.5, 6.5),),
                        drone=DroneSettings(radius_m=0.2))
    scenario = replace(scenario, georef=replace(scenario.georef, origin_lat_deg=ORIGIN[0],
                                                origin_lon_deg=ORIGIN[1]))
    result = plan_scenario(scenario, None, flight_envelope="none")
    assert result.scenario.start == (2, 5) and result.scenario.goals == ((9, 1),)


# -- the fence on the wire ---------------------------------------------------------------------


@pytest.mark.parametrize("profile", ["px4", "ardupilot"])
def test_no_fly_exclusion_fence_uploads_and_reads_back_in_both_profiles(profile):
    scenario = replace(load_scenario(resolve_scenario("city_site")), firmware=profile)
    mission = plan_scenario(scenario, None, flight_envelope="none").mission
    exclusion = int(Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
    vertices = sum(1 for i in mission.fence if i.command == exclusion)
    assert vertices >= 8  # the octagon, its corners bevelled when grown
    with LoopbackAutopilot(profile, readback="firmware") as vehicle, \
            connect(vehicle.address) as link:
        result = upload_mission(link, mission)
        assert result.verified
        stored = vehicle.stored(MissionType.FENCE)
        back = download_mission(link, MissionType.FENCE)
    assert [i.command for i in stored] == [i.command for i in mission.fence]
    fence = back.mission.fence
    assert sum(1 for i in fence if i.command == exclusion) == vertices
    sent = [(i.x, i.y) for i in mission.fence if i.command == exclusion]
    got = [(i.x, i.y) for i in fence if i.command == exclusion]
    assert got == sent


def test_demo_of_the_bundled_site_flies_it_end_to_end(capsys, tmp_path):
    code = main(["demo", "city_site", "--out", str(tmp_path), "--speedup", "50", "--json",
                 "--flight-envelope", "none"])
    out, err = capsys.readouterr()
    assert code == 0, err
    report = json.loads(out)
    assert report["upload"]["verified"] and report["flight"]["finished"]
    assert report["flight"]["flown_min_clearance_m"] >= report["flight"]["drone_radius_m"]
    # Against the source polygons too; the grid's cells cover them, so never less.
    polygon = report["flight"]["site_polygon_clearance_m"]
    assert polygon >= report["flight"]["flown_min_clearance_m"] - 1e-6 >= 1.0 - 1e-6
    assert report["plan"]["site"]["exclusion_fences"] == 1
    assert (tmp_path / "city_site_flight.png").stat().st_size > 0
