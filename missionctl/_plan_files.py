"""Scenario -> inflated grid -> JPS legs -> mission -> files (the ``plan`` subcommand).

Part of `missionctl.pipeline`; see there.
"""

from __future__ import annotations

import itertools
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

import planner
from missionctl._output_set import OutputSet, output_directory
from missions import (
    FlightSettings,
    GeoReference,
    Mission,
    MissionFileError,
    build_mission_flown,
    plan_legs,
    write_mission,
)
from missions.firmware import profile_of
from missions.formats import write_atomic
from missions.items import Command
from missions.scenario import (
    DroneSettings,
    GeoSettings,
    Scenario,
    ScenarioError,
    is_site_map,
    load_scenario,
    resolve_scenario,
)

if TYPE_CHECKING:
    from missions.site import SiteGrid

# ---------------------------------------------------------------------------------------------
# Scenarios from files and flags


def scenario_from_options(
    scenario: str | os.PathLike | None = None,
    *,
    bundled_default: bool = False,
    map_path: str | os.PathLike | None = None,
    resolution_m: float | None = None,
    start: tuple[int, int] | None = None,
    goals: list[tuple[int, int]] | None = None,
    start_latlon: tuple[float, float] | None = None,
    goals_latlon: list[tuple[float, float]] | None = None,
    radius_m: float | None = None,
    safety_margin_m: float | None = None,
    mode: str | None = None,
    edge: str | None = None,
    origin: tuple[float, ...] | None = None,
    rotation_deg: float | None = None,
    altitude_m: float | None = None,
    cruise_speed_m_s: float | None = None,
    hold_s: float | None = None,
    firmware: str | None = None,
    end_action: str | None = None,
) -> Scenario:
    """A scenario from a file (or bundled name) with flag overrides, or from flags alone.

    Parameters
    ----------
    scenario : path-like or str, optional
        Scenario YAML, or the name of a bundled scenario (``"warehouse"``).
    bundled_default : bool
        With no `scenario`, use the bundled default instead of requiring flags.
    map_path, start, goals, radius_m, safety_margin_m, ...
        Override the scenario's values; without a scenario `map_path`, `start` (or
        `start_latlon`), `goals` (or `goals_latlon`), `radius_m` and `safety_margin_m` are
        required.
    start_latlon, goals_latlon : (lat, lon) degrees, optional
        Endpoints in WGS84 instead of cells (required with a site map, .geojson / .kml);
        they replace the scenario's cell endpoints.

    Raises
    ------
    ScenarioError
        A missing required flag, a missing file, or an invalid value (names the key).
    """
    if scenario is not None or bundled_default:
        base = load_scenario(resolve_scenario(scenario))
    else:
        missing = [
            flag
            for flag, value in (
                ("--map", map_path),
                ("--start or --start-latlon", start if start_latlon is None else start_latlon),
                ("--goal or --goal-latlon", goals or goals_latlon or None),
                ("--drone-radius", radius_m),
                ("--safety-margin", safety_margin_m),
            )
            if value is None
        ]
        if missing:
            raise ScenarioError(
                f"without a scenario file these are required: {', '.join(missing)}"
            )
        # (for the type checker: `missing` was empty)
        assert map_path is not None and radius_m is not None
        path = Path(map_path)
        base = Scenario(
            name=path.stem,
            map_path=path.resolve(),
            start=start,
            goals=tuple(goals or ()),
            start_latlon=start_latlon,
            goals_latlon=tuple(goals_latlon or ()),
            drone=DroneSettings(radius_m=radius_m),
        )
    if map_path is not None:
        path = Path(map_path).resolve()
        base = replace(base, map_path=path)
    if not base.map_path.is_file():
        raise ScenarioError(f"map file not found: {base.map_path}", key="map")
    drone = base.drone
    drone = replace(
        drone,
        **{
            k: v
            for k, v in (
                ("radius_m", radius_m),
                ("safety_margin_m", safety_margin_m),
                ("altitude_m", altitude_m),
                ("cruise_speed_m_s", cruise_speed_m_s),
            )
            if v is not None
        },
    )
    if start_latlon is not None:
        base = replace(base, start=None, start_latlon=start_latlon)
    elif start is not None:
        base = replace(base, start=start, start_latlon=None)
    if goals_latlon:
        base = replace(base, goals=(), goals_latlon=tuple(goals_latlon))
    elif goals:
        base = replace(base, goals=tuple(goals), goals_latlon=())
    if is_site_map(base.map_path) and (origin is not None or rotation_deg is not None):
        raise ScenarioError(
            "--origin / --rotation do not apply to a site map: its grid is laid north-up "
            "from its own south-west corner", key="georef",
        )
    georef = base.georef
    if origin is not None:
        georef = replace(georef, origin_lat_deg=origin[0], origin_lon_deg=origin[1])
        if len(origin) > 2:
            georef = replace(georef, home_alt_amsl_m=origin[2])
    if rotation_deg is not None:
        georef = replace(georef, rotation_deg=rotation_deg)
    changes: dict[str, Any] = {
        k: v
        for k, v in (
            ("resolution_m", resolution_m),
            ("mode", mode),
            ("edge", edge),
            ("hold_s", hold_s),
            ("firmware", firmware),
            ("end_action", end_action),
        )
        if v is not None
    }
    return replace(base, drone=drone, georef=georef, **changes)


# ---------------------------------------------------------------------------------------------
# Planning


def _grid_path_of_legs(legs: tuple[planner.GridPath, ...]) -> planner.GridPath:
    """One GridPath for a multi-leg route (for the figure): arrays joined without repeats."""
    if len(legs) == 1:
        return legs[0]

    def join(name: str) -> np.ndarray:
        parts = [np.asarray(getattr(legs[0], name))]
        parts += [np.asarray(getattr(leg, name))[1:] for leg in legs[1:]]
        return np.concatenate(parts)

    return replace(
        legs[0],
        cells=join("cells"),
        jump_points=join("jump_points"),
        waypoints=join("waypoints"),
        waypoint_clearance_m=join("waypoint_clearance_m"),
        length_cells=float(sum(leg.length_cells for leg in legs)),
        length_m=float(sum(leg.length_m for leg in legs)),
        waypoints_length_m=float(sum(leg.waypoints_length_m for leg in legs)),
        expansions=int(sum(leg.expansions for leg in legs)),
        min_clearance_m=float(min(leg.min_clearance_m for leg in legs)),
    )


@dataclass(frozen=True, kw_only=True)
class PlanResult:
    """A planned scenario and the files written for it.

    Attributes
    ----------
    scenario : Scenario
    grid : planner.OccupancyGrid
    drone : planner.DroneSpec
    inflated : planner.InflatedGrid
    georef : GeoReference
    legs : tuple of planner.GridPath
        One per goal.
    path : planner.GridPath
        The legs joined.
    mission : Mission
    files : dict
        ``{"plan": Path, "waypoints": Path, "geojson": Path, "figure": Path}`` (figure absent
        when not drawn).
    timings_s : dict
        Seconds spent loading the map, inflating, planning, building, writing, drawing.
    rtl_line_clearance_m : float or None
        For end action RTL: clearance of the straight line from the last goal home, which is
        what the vehicle flies (unless its RTL altitude clears the obstacles).
    site : missions.site.SiteGrid or None
        For a site map (GeoJSON / KML): the features in metres, which of them block, the
        endpoints; ``scenario`` then has its lat/lon endpoints resolved to cells.
    flown : missions.flown.FlownPlan or None
        The speeds, radii and stops chosen under the firmware's tracking envelope, and the
        worst-case flown clearance under it; None without a measured envelope.
    """

    scenario: Scenario
    grid: planner.OccupancyGrid
    drone: planner.DroneSpec
    inflated: planner.InflatedGrid
    georef: GeoReference
    legs: tuple[planner.GridPath, ...]
    path: planner.GridPath
    mission: Mission
    files: dict[str, Path] = field(default_factory=dict)
    timings_s: dict[str, float] = field(default_factory=dict)
    rtl_line_clearance_m: float | None = None
    site: SiteGrid | None = None
    flown: Any = None

    @property
    def coefficient_range(self) -> tuple[float, float]:
        """Smallest and largest inflation coefficient k in force on free cells."""
        free = ~np.asarray(self.grid.blocked)
        k = np.asarray(self.inflated.coefficient)[free]
        if k.size == 0:
            return (1.0, 1.0)
        return (float(np.min(k)), float(np.max(k)))

    def as_dict(self) -> dict:
        """The result as JSON-ready data (what ``missionctl plan --json`` prints)."""
        s = self.scenario
        k_low, k_high = self.coefficient_range
        obstacle_k = np.asarray(self.inflated.obstacle_coefficients, dtype=float)[1:]
        return {
            "scenario": s.name,
            "map": str(s.map_path),
            "map_size_cells": [self.grid.width, self.grid.height],
            "resolution_m": self.grid.resolution_m,
            "mode": s.mode,
            "edge": s.edge,
            "drone": {
                "radius_m": self.drone.radius_m,
                "safety_margin_m": self.drone.safety_margin_m,
                "inflation_m": self.drone.inflation_m,
                "min_coefficient": self.drone.min_coefficient,
            },
            "start": list(s.start) if s.start is not None else None,
            "goals": [list(g) for g in s.goals],
            "cells": len(self.path.cells),
            "jump_points": len(self.path.jump_points),
            "waypoints": np.asarray(self.path.waypoints, dtype=float).round(4).tolist(),
            "waypoint_count": len(self.path.waypoints),
            "waypoints_wgs84": self._waypoints_wgs84(),
            "length_m": float(self.path.waypoints_length_m),
            "grid_length_m": float(self.path.length_m),
            "min_clearance_m": finite_or_none(self.path.min_clearance_m),
            "worst_case_flown_clearance_m": (
                None if self.flown is None else round(self.flown.worst_clearance_m, 4)
            ),
            "expansions": int(self.path.expansions),
            "legs_below_radius": int(sum(getattr(leg, "legs_below_radius", 0) for leg in
                                         self.legs)),
            "legs": [
                {
                    "cells": len(leg.cells),
                    "waypoints": len(leg.waypoints),
                    "length_m": float(leg.waypoints_length_m),
                    "min_clearance_m": finite_or_none(leg.min_clearance_m),
                }
                for leg in self.legs
            ],
            "coefficients": {
                "min": k_low,
                "max": k_high,
                "obstacles": int(obstacle_k.size),
                "per_obstacle_min": float(obstacle_k.min()) if obstacle_k.size else None,
            },
            "mission": {
                "firmware": self.mission.firmware,
                "items": len(self.mission.items),
                "fence_items": len(self.mission.fence),
                "notes": list(self.mission.notes),
            },
            "rtl_line_clearance_m": finite_or_none(self.rtl_line_clearance_m),
            "site": self._site_dict(),
            "timings_s": {k: round(v, 6) for k, v in self.timings_s.items()},
            "files": {k: str(v) for k, v in self.files.items()},
        }

    def _site_dict(self) -> dict | None:
        site = self.site
        if site is None:
            return None
        s = self.scenario
        return {
            "features": len(site.site.features),
            "footprints": len(site.site.footprints),
            "no_fly_zones": len(site.site.no_fly_zones),
            "blocking": int(sum(site.blocking)),
            "flown_over": len(site.flown_over),
            "altitude_m": site.altitude_m,
            "padding_m": site.padding_m,
            "origin_wgs84": [site.georef.origin_lat_deg, site.georef.origin_lon_deg],
            "start_latlon": list(s.start_latlon) if s.start_latlon else None,
            "goals_latlon": [list(g) for g in s.goals_latlon],
            "exclusion_fences": _exclusion_polygons(self.mission.fence),
        }

    def _waypoints_wgs84(self) -> list[list[float]]:
        lat, lon = self.georef.cell_to_geodetic(np.asarray(self.path.waypoints, dtype=float))
        return [[round(float(a), 8), round(float(b), 8)] for a, b in zip(lat, lon, strict=True)]

    def summary_lines(self) -> list[str]:
        """A short human report."""
        s, p = self.scenario, self.path
        k_low, k_high = self.coefficient_range
        # A plan from flags alone has no scenario: it is named after its map file.
        what = "scenario" if s.source is not None else "map"
        lines = [
            f"{what} {s.name}: {self.grid.width} x {self.grid.height} cells of "
            f"{self.grid.resolution_m:g} m, mode {s.mode}, edge {s.edge}",
            f"drone r = {self.drone.radius_m:g} m, D = {self.drone.inflation_m:g} m "
            f"(k >= {self.drone.min_coefficient:.3f}); k in force {k_low:.3f}..{k_high:.3f}",
            f"route {_endpoint_text(s)}: {len(p.cells)} cells, "
            f"{len(p.waypoints)} waypoints, {p.waypoints_length_m:.2f} m, "
            f"min clearance {p.min_clearance_m:.3f} m",
            f"mission: {len(self.mission.items)} items for {self.mission.firmware}, "
            f"{len(self.mission.fence)} fence items",
        ]
        if self.flown is not None:
            lines.append(
                f"worst-case flown clearance {self.flown.worst_clearance_m:.3f} m under the "
                f"tracking envelope of {self.flown.envelope_version} (r = "
                f"{self.drone.radius_m:g} m)"
            )
        else:
            lines.append(
                f"WARNING flown clearance not guaranteed for {self.mission.firmware}: the min "
                "clearance above is for the drawn route (no tracking envelope applied)"
            )
        below = sum(getattr(leg, "legs_below_radius", 0) for leg in self.legs)
        if below:
            lines.append(
                f"WARNING: {below} flown leg(s) pass closer to an obstacle than the drone radius "
                "(a grid step cutting a corner that could not be repaired): see the figure"
            )
        if self.rtl_line_clearance_m is not None and self.rtl_line_clearance_m < (
            self.drone.radius_m
        ):
            lines.append(
                f"WARNING: RTL flies straight home; that line passes "
                f"{self.rtl_line_clearance_m:.2f} m from an obstacle (< radius "
                f"{self.drone.radius_m:g} m): it is safe only if the RTL altitude clears it"
            )
        lines += [f"note: {n}" for n in self.mission.notes]
        timing = ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in self.timings_s.items())
        lines.append(f"timings: {timing}")
        lines += [f"wrote {kind}: {path}" for kind, path in self.files.items()]
        return lines


def _exclusion_polygons(fence) -> int:
    """Number of exclusion polygons in a fence item list (p1 = vertex count of each)."""
    count = index = 0
    while index < len(fence):
        item = fence[index]
        polygon = item.command in (Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                                   Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
        count += int(item.command == Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION)
        index += max(int(item.param1), 1) if polygon else 1
    return count


def _endpoint_text(s: Scenario) -> str:
    if s.start_latlon is not None and s.goals_latlon:
        points = [s.start_latlon, *s.goals_latlon]
        return " -> ".join(f"({lat:.6f}, {lon:.6f})" for lat, lon in points)
    return f"{s.start} -> {' -> '.join(str(g) for g in s.goals)}"


def finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def require_origin(scenario: Scenario) -> None:
    """Refuse a scenario whose map is not placed on the Earth (no silent default origin).

    Raises
    ------
    ScenarioError
        Naming ``--origin`` and the scenario key: a mission at a made-up position would be
        flown there.
    """
    if not scenario.georef.has_origin:
        raise ScenarioError(
            f"{scenario.name}: the map has no geographic origin, so a mission cannot be placed "
            "on the Earth; give --origin LAT,LON[,ALT] (the south-west corner of the map) or "
            "georef.origin_lat_deg / georef.origin_lon_deg in the scenario",
            path=str(scenario.source) if scenario.source is not None else None,
        )


def georef_for(scenario: Scenario, grid: planner.OccupancyGrid) -> GeoReference:
    require_origin(scenario)
    g: GeoSettings = scenario.georef
    assert g.origin_lat_deg is not None and g.origin_lon_deg is not None  # require_origin
    return GeoReference.for_grid(
        grid,
        origin_lat_deg=g.origin_lat_deg,
        origin_lon_deg=g.origin_lon_deg,
        rotation_deg=g.rotation_deg,
        home_alt_amsl_m=g.home_alt_amsl_m,
    )


def ensure_dir(path: Path) -> Path:
    """The output directory `path`, created with its parents if missing (see
    `missionctl._output_set.output_directory`)."""
    return output_directory(path)[0]


StageCallback = Callable[[str], None]


def _stage(on_stage: StageCallback | None, name: str) -> None:
    if on_stage is not None:
        on_stage(name)


@dataclass(frozen=True, kw_only=True)
class LoadedMap:
    """A scenario's map as the planner sees it.

    ``scenario`` has cell endpoints (lat/lon ones resolved); ``site`` is set for a site map.
    """

    scenario: Scenario
    grid: planner.OccupancyGrid
    georef: GeoReference
    site: SiteGrid | None = None


def load_scenario_map(scenario: Scenario) -> LoadedMap:
    """Load `scenario`'s map (grid or site) and resolve lat/lon endpoints to cells.

    A site map (``.geojson`` / ``.json`` / ``.kml``) is rasterised at the scenario's
    resolution (default 1 m) for its cruise altitude, with the grid laid round the features
    and endpoints (`missions.site.site_grid`). A grid map with lat/lon endpoints places them
    with the scenario's geo-reference.

    Raises
    ------
    ScenarioError
        Lat/lon endpoints missing for a site map, or off a grid map.
    missions.SiteFileError, missions.SiteEndpointError, planner.PlannerError
    """
    if is_site_map(scenario.map_path):
        from missions.site import read_site, site_grid

        if scenario.start_latlon is None or not scenario.goals_latlon:
            raise ScenarioError(
                "a site map (GeoJSON / KML) needs lat/lon endpoints: start_latlon and "
                "goals_latlon (--start-latlon, --goal-latlon)", key="start_latlon",
            )
        site = site_grid(
            read_site(scenario.map_path),
            resolution_m=scenario.resolution_m or 1.0,
            altitude_m=scenario.drone.altitude_m,
            radius_m=scenario.drone.radius_m,
            safety_margin_m=scenario.drone.safety_margin_m,
            start_latlon=scenario.start_latlon,
            goals_latlon=scenario.goals_latlon,
            home_alt_amsl_m=scenario.georef.home_alt_amsl_m,
        )
        resolved = replace(scenario, start=site.start_cell, goals=site.goal_cells)
        return LoadedMap(scenario=resolved, grid=site.grid, georef=site.georef, site=site)
    grid = planner.load_map(scenario.map_path, resolution_m=scenario.resolution_m)
    georef = georef_for(scenario, grid)
    if scenario.start_latlon is not None or scenario.goals_latlon:
        scenario = _cells_from_latlon(scenario, grid, georef)
    return LoadedMap(scenario=scenario, grid=grid, georef=georef)


def _cells_from_latlon(scenario: Scenario, grid: planner.OccupancyGrid,
                       georef: GeoReference) -> Scenario:
    def cell(latlon: tuple[float, float], key: str) -> tuple[int, int]:
        xy = georef.geodetic_to_cell([latlon[0]], [latlon[1]])[0]
        x, y = (int(v) for v in np.floor(xy + 0.5))
        if not grid.contains((x, y)):
            raise ScenarioError(
                f"({latlon[0]:.7f}, {latlon[1]:.7f}) falls at cell ({x}, {y}), off the "
                f"{grid.width} x {grid.height} map", key=key,
            )
        return (x, y)

    changes: dict[str, Any] = {}
    if scenario.start_latlon is not None:
        changes["start"] = cell(scenario.start_latlon, "start_latlon")
    if scenario.goals_latlon:
        changes["goals"] = tuple(
            cell(g, f"goals_latlon[{i}]") for i, g in enumerate(scenario.goals_latlon)
        )
    return replace(scenario, **changes)


def _plan_core(scenario: Scenario, mode: str | None = None, grid=None, *,
               on_stage: StageCallback | None = None):
    """(grid, drone, inflated, legs, timings) for `scenario` in `mode`.

    `scenario` must have cell endpoints when `grid` is given (`load_scenario_map`).
    """
    timings: dict[str, float] = {}
    t = time.perf_counter()
    if grid is None:
        _stage(on_stage, "load")
        loaded = load_scenario_map(scenario)
        grid, scenario = loaded.grid, loaded.scenario
        timings["load"] = time.perf_counter() - t
    drone = planner.DroneSpec(
        radius_m=scenario.drone.radius_m, safety_margin_m=scenario.drone.safety_margin_m
    )
    # An `on_stage` with a `fraction(done)` method (missionctl's StageProgress) also hears
    # how far the running stage got.
    fraction = getattr(on_stage, "fraction", None)
    _stage(on_stage, "inflate")
    t = time.perf_counter()
    inflated = planner.inflate(grid, drone, mode=mode or scenario.mode, edge=scenario.edge,
                               progress=fraction)
    timings["inflate"] = time.perf_counter() - t
    _stage(on_stage, "plan")
    t = time.perf_counter()
    start, goals = scenario.route_cells()
    legs = plan_legs(inflated, start, goals, progress=fraction)
    timings["plan"] = time.perf_counter() - t
    return grid, drone, inflated, legs, timings


def plan_scenario(scenario: Scenario, out_dir: str | os.PathLike | None, *,
                  figure: bool = True, trajectory_xy=None, remove_stale_figure: bool = False,
                  on_stage: StageCallback | None = None,
                  flight_envelope: str = "measured") -> PlanResult:
    """Plan `scenario` and write its mission files (and figure) into `out_dir`.

    Files are named after the scenario: ``NAME.plan``, ``NAME.waypoints``, ``NAME.geojson``,
    ``NAME.png``. They are written all-or-nothing (`OutputSet`): staged in a temporary
    directory inside `out_dir`, then renamed into place together, so a failure part-way
    leaves the previous set as it was. A missing `out_dir` is created (with its parents);
    None plans without writing anything.

    Parameters
    ----------
    figure : bool
        Draw ``NAME.png``.
    remove_stale_figure : bool
        Without a figure, delete an old ``NAME.png`` in `out_dir` (it would show another
        plan than the files beside it). ``missionctl plan --no-figure`` does.
    on_stage : callable(stage), optional
        Called as each stage starts: ``"load"``, ``"inflate"``, ``"plan"``, ``"build"``,
        ``"write"``, ``"figure"`` (for progress on large maps).
    flight_envelope : {"measured", "none"}
        ``measured``: the mission keeps clearance >= r under the firmware's measured tracking
        envelope, or planning is refused (`missions.flown.FlownClearanceError`); ``none``: the
        drawn route only, and the summary says the flown clearance is not guaranteed.

    Raises
    ------
    planner.PlannerError
        Bad map, unusable start/goal (`EndpointError`), no route (`NoPathError`).
    missions.MissionError
        Bad geo-reference or settings, unwritable output.
    """
    if not is_site_map(scenario.map_path):  # a site is placed by its own coordinates
        require_origin(scenario)  # before the planning work: a quick, clear refusal
    out = None if out_dir is None else ensure_dir(Path(out_dir))
    _stage(on_stage, "load")
    t = time.perf_counter()
    loaded = load_scenario_map(scenario)
    load_s = time.perf_counter() - t
    scenario, site = loaded.scenario, loaded.site
    grid, drone, inflated, legs, timings = _plan_core(scenario, grid=loaded.grid,
                                                      on_stage=on_stage)
    timings = {"load": load_s, **timings}
    georef = loaded.georef
    _stage(on_stage, "build")
    t = time.perf_counter()
    settings = FlightSettings(
        cruise_alt_m=scenario.drone.altitude_m,
        cruise_speed_m_s=scenario.drone.cruise_speed_m_s,
        firmware=scenario.firmware,
        end_action=scenario.end_action,
        hold_s=scenario.hold_s,
        # The flown track keeps r under the measured envelope, or planning is refused.
        envelope={"measured": "auto", "none": "none"}[flight_envelope],
    )
    mission, flown = build_mission_flown(legs, inflated, georef, drone, settings)
    if scenario.hold_s > 0 and len(mission.items):
        mission = _hold_at_final_goal(mission, scenario.hold_s)
    path = _grid_path_of_legs(legs)
    if site is not None:
        mission = _with_site_fences(mission, site, path, drone.radius_m,
                                    drone.safety_margin_m)
    timings["build"] = time.perf_counter() - t
    rtl_clearance = None
    if scenario.end_action == "rtl":
        from planner.clearance import segment_clearance_m

        last = np.asarray(path.waypoints[-1], dtype=float)
        first = np.asarray(path.waypoints[0], dtype=float)
        rtl_clearance = float(segment_clearance_m(grid, last, first, edge=scenario.edge))

    files: dict[str, Path] = {}
    if out is not None:
        _stage(on_stage, "write")
        t = time.perf_counter()
        kinds = [("plan", ".plan"), ("waypoints", ".waypoints"), ("geojson", ".geojson")]
        if figure:
            kinds.append(("figure", ".png"))
        with OutputSet(out, scenario.name) as staged:
            for kind, suffix in kinds:
                filename = f"{scenario.name}{suffix}"
                if kind == "figure":
                    timings["write"] = time.perf_counter() - t
                    _stage(on_stage, "figure")
                    t = time.perf_counter()
                    draw_plan(inflated, path, staged.path(filename), scenario,
                              trajectory_xy=trajectory_xy, legs=legs, grid=grid, site=site)
                else:
                    write_mission(mission, staged.path(filename))
                files[kind] = out / filename
            stale = (f"{scenario.name}.png",) if remove_stale_figure and not figure else ()
            staged.commit(remove=stale)
        timings["figure" if figure else "write"] = time.perf_counter() - t
    return PlanResult(
        scenario=scenario,
        grid=grid,
        drone=drone,
        inflated=inflated,
        georef=georef,
        legs=legs,
        path=path,
        mission=mission,
        files=files,
        timings_s=timings,
        rtl_line_clearance_m=rtl_clearance,
        site=site,
        flown=flown,
    )


def _with_site_fences(mission: Mission, site: SiteGrid, path: planner.GridPath,
                      radius_m: float, margin_m: float) -> Mission:
    """The no-fly zones as exclusion polygons after the builder's inclusion fence."""
    from missions.site import add_no_fly_fences

    route = site.cell_to_en_m(np.asarray(path.waypoints, dtype=float))
    fenced, notes = add_no_fly_fences(mission, site, route, radius_m, margin_m)
    site_notes = [f"site: {n}" for n in site.notes()]
    return replace(fenced, notes=(*fenced.notes, *site_notes, *notes))


def _hold_at_final_goal(mission: Mission, hold_s: float) -> Mission:
    """The scenario's hold applies at every goal; the builder holds at intermediate ones."""
    items = list(mission.items)
    waypoints = [i for i, item in enumerate(items) if item.command == Command.NAV_WAYPOINT
                 and not (profile_of(mission.firmware).home_row and i == 0)]
    if not waypoints:
        return mission
    last = waypoints[-1]
    if items[last].param1 == 0:
        items[last] = replace(items[last], param1=float(hold_s))
    return replace(mission, items=tuple(items))


def draw_plan(inflated, path, out_png: Path, scenario: Scenario, *, trajectory_xy=None,
              title: str | None = None, legs=None, grid=None, lowest=None,
              site: SiteGrid | None = None) -> Path:
    """Draw the plan figure: goals numbered in visit order, the lowest clearance marked.

    `lowest` is ``(x, y, clearance_m)``; by default it is found on the planned waypoint
    polyline (`lowest_clearance_point`) when `grid` is given. With `site` (a site map) the
    figure is the site's: footprints by height, no-fly zones hatched, axes in metres.
    """
    from planner.plot import plot_plan

    title = title or (
        f"{scenario.name}: {scenario.mode} inflation, r = {scenario.drone.radius_m:g} m, "
        f"D = {scenario.drone.radius_m + scenario.drone.safety_margin_m:g} m"
    )
    goals = None
    if legs:
        goals = [np.asarray(leg.waypoints, dtype=float)[-1] for leg in legs]
    if lowest is None and grid is not None and path is not None:
        lowest = lowest_clearance_point(grid, path.waypoints, edge=scenario.edge)
    try:
        if site is not None:
            from missions.site.figure import plot_site_plan

            write_atomic(out_png, lambda fh: plot_site_plan(
                site, inflated, path, fh, title=title, trajectory_xy=trajectory_xy))
            return out_png
        write_atomic(out_png, lambda fh: plot_plan(
            inflated, path, fh, title=title, trajectory=trajectory_xy, goals=goals,
            lowest_clearance=lowest))
    except OSError as exc:
        raise MissionFileError(f"cannot write the figure: {exc.strerror or exc}",
                               path=str(out_png)) from exc
    return out_png


def lowest_clearance_point(grid, points_xy, *, edge: str | None = None,
                           samples: int = 64) -> tuple[float, float, float] | None:
    """``(x, y, clearance_m)`` where the polyline `points_xy` comes closest to an obstacle.

    The segment with the lowest exact clearance is found first, then the point on it by
    sampling; None when nothing is blocked (clearance infinite).
    """
    from planner.clearance import point_clearance_m, segment_clearance_m

    pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return None
    if len(pts) == 1:
        value = float(point_clearance_m(grid, pts, edge=edge)[0])
        return (float(pts[0, 0]), float(pts[0, 1]), value) if math.isfinite(value) else None
    per_segment = [segment_clearance_m(grid, a, b, edge=edge) for a, b in itertools.pairwise(pts)]
    worst = int(np.argmin(per_segment))
    if not math.isfinite(per_segment[worst]):
        return None
    t = np.linspace(0.0, 1.0, samples)[:, None]
    along = pts[worst] + t * (pts[worst + 1] - pts[worst])
    at = int(np.argmin(point_clearance_m(grid, along, edge=edge)))
    return (float(along[at, 0]), float(along[at, 1]), float(per_segment[worst]))


# ---------------------------------------------------------------------------------------------
# Mode comparison (the demo's "why uniform fails here")


@dataclass(frozen=True, kw_only=True)
class ModeComparison:
    """How one inflation mode fares on the scenario's route.

    Attributes
    ----------
    mode : str
    ok : bool
    length_m, min_clearance_m : float or None
        Of the reduced route, when found.
    waypoints : int or None
    cause : str or None
        `planner.NoPathError.cause` when no route (``safety_margin``, ``drone_too_wide``,
        ``disconnected``), or ``endpoint`` for an unusable start/goal.
    message : str or None
        The planner's explanation.
    narrowest_passage_m : float or None
    inflation_m : float
        D, for comparison with the passage width.
    """

    mode: str
    ok: bool
    inflation_m: float
    length_m: float | None = None
    min_clearance_m: float | None = None
    waypoints: int | None = None
    cause: str | None = None
    message: str | None = None
    narrowest_passage_m: float | None = None

    def as_dict(self) -> dict:
        return {
            "mode": self.mode,
            "ok": self.ok,
            "length_m": self.length_m,
            "min_clearance_m": finite_or_none(self.min_clearance_m),
            "waypoints": self.waypoints,
            "cause": self.cause,
            "message": self.message,
            "narrowest_passage_m": self.narrowest_passage_m,
            "inflation_m": self.inflation_m,
        }

    def summary(self) -> str:
        if self.ok:
            return (
                f"{self.mode:>8}: route found, {self.length_m:.2f} m, {self.waypoints} "
                f"waypoints, min clearance {self.min_clearance_m:.3f} m"
            )
        text = f"{self.mode:>8}: NO ROUTE ({self.cause}) - {self.message}"
        if self.narrowest_passage_m is not None and "narrowest passage" not in (self.message or ""):
            text += (
                f" [narrowest passage {self.narrowest_passage_m:.2f} m vs 2D = "
                f"{2 * self.inflation_m:.2f} m]"
            )
        return text


def compare_mode(scenario: Scenario, mode: str, grid=None) -> ModeComparison:
    """Plan `scenario` with inflation `mode` and say how it went (never raises NoPathError)."""
    inflation = scenario.drone.radius_m + scenario.drone.safety_margin_m
    try:
        _, _, _, legs, _ = _plan_core(scenario, mode, grid=grid)
    except planner.NoPathError as exc:
        return ModeComparison(
            mode=mode,
            ok=False,
            inflation_m=inflation,
            cause=exc.cause,
            message=" ".join(str(exc).split()),
            narrowest_passage_m=exc.narrowest_passage_m,
        )
    except planner.EndpointError as exc:
        return ModeComparison(mode=mode, ok=False, inflation_m=inflation, cause="endpoint",
                              message=" ".join(str(exc).split()))
    path = _grid_path_of_legs(legs)
    return ModeComparison(
        mode=mode,
        ok=True,
        inflation_m=inflation,
        length_m=float(path.waypoints_length_m),
        min_clearance_m=float(path.min_clearance_m),
        waypoints=len(path.waypoints),
    )
