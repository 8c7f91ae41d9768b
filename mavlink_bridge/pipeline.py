"""The orchestration behind ``missionctl``: one function per subcommand.

- `plan_scenario`: map -> inflation -> JPS legs -> mission -> ``.plan`` / ``.waypoints`` /
  ``.geojson`` files and a PNG figure (`PlanResult`).
- `upload_file`, `download_to_file`, `clear_vehicle`: mission transfers over a MAVLink link
  (`TransferReport`).
- `run_simulator`: a loopback autopilot with a `FlightSimulator` (and a fault-injecting relay
  in front when faults are asked for) until a stop event.
- `run_demo`: all of it in one process: plan, write, start an autopilot, upload, verify, arm,
  start the mission, fly it (faster than real time), and measure the flown trajectory's
  clearance against the real obstacles (`DemoReport`; `DemoReport.check` raises
  `FlightCheckError` when it is below the drone radius).

Everything here calls the packages' public APIs; the only protocol code of its own is the
short ``COMMAND_LONG`` / ``COMMAND_ACK`` exchange used to arm and start the mission.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

import planner
from mavlink_bridge._mavlink import mavlink
from mavlink_bridge.client import clear_mission, download_mission, upload_mission
from mavlink_bridge.errors import (
    BridgeValueError,
    CommandRejected,
    FlightCheckError,
    LinkError,
    TransferTimeout,
)
from mavlink_bridge.flight import FlightParams, FlightSimulator, trajectory_clearance
from mavlink_bridge.link import connect
from mavlink_bridge.signing import SigningConfig, load_key
from missions import (
    FORMATS,
    FlightSettings,
    GeoReference,
    HomePosition,
    Mission,
    MissionFileError,
    build_mission,
    plan_legs,
    read_mission,
    write_mission,
)
from missions.items import Command
from missions.scenario import (
    DroneSettings,
    GeoSettings,
    Scenario,
    ScenarioError,
    load_scenario,
    resolve_scenario,
)

__all__ = [
    "DemoReport",
    "ModeComparison",
    "PlanResult",
    "SimulatorOptions",
    "TransferReport",
    "clear_vehicle",
    "compare_mode",
    "download_to_file",
    "plan_scenario",
    "run_demo",
    "run_simulator",
    "scenario_from_options",
    "split_listen",
    "upload_file",
]

_MISSION_TYPES = (0, 1, 2)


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
        Override the scenario's values; without a scenario `map_path`, `start`, `goals`,
        `radius_m` and `safety_margin_m` are required.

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
                ("--start", start),
                ("--goal", goals),
                ("--drone-radius", radius_m),
                ("--safety-margin", safety_margin_m),
            )
            if value is None
        ]
        if missing:
            raise ScenarioError(
                f"without a scenario file these are required: {', '.join(missing)}"
            )
        path = Path(map_path)
        base = Scenario(
            name=path.stem,
            map_path=path.resolve(),
            start=start,
            goals=tuple(goals),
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
    georef = base.georef
    if origin is not None:
        georef = replace(georef, origin_lat_deg=origin[0], origin_lon_deg=origin[1])
        if len(origin) > 2:
            georef = replace(georef, home_alt_amsl_m=origin[2])
    if rotation_deg is not None:
        georef = replace(georef, rotation_deg=rotation_deg)
    changes = {
        k: v
        for k, v in (
            ("resolution_m", resolution_m),
            ("start", start),
            ("goals", tuple(goals) if goals else None),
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
            "start": list(s.start),
            "goals": [list(g) for g in s.goals],
            "cells": len(self.path.cells),
            "jump_points": len(self.path.jump_points),
            "waypoints": np.asarray(self.path.waypoints, dtype=float).round(4).tolist(),
            "waypoint_count": len(self.path.waypoints),
            "waypoints_wgs84": self._waypoints_wgs84(),
            "length_m": float(self.path.waypoints_length_m),
            "grid_length_m": float(self.path.length_m),
            "min_clearance_m": _finite_or_none(self.path.min_clearance_m),
            "expansions": int(self.path.expansions),
            "legs_below_radius": int(sum(getattr(leg, "legs_below_radius", 0) for leg in
                                         self.legs)),
            "legs": [
                {
                    "cells": len(leg.cells),
                    "waypoints": len(leg.waypoints),
                    "length_m": float(leg.waypoints_length_m),
                    "min_clearance_m": _finite_or_none(leg.min_clearance_m),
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
            "rtl_line_clearance_m": _finite_or_none(self.rtl_line_clearance_m),
            "timings_s": {k: round(v, 6) for k, v in self.timings_s.items()},
            "files": {k: str(v) for k, v in self.files.items()},
        }

    def _waypoints_wgs84(self) -> list[list[float]]:
        lat, lon = self.georef.cell_to_geodetic(np.asarray(self.path.waypoints, dtype=float))
        return [[round(float(a), 8), round(float(b), 8)] for a, b in zip(lat, lon, strict=True)]

    def summary_lines(self) -> list[str]:
        """A short human report."""
        s, p = self.scenario, self.path
        k_low, k_high = self.coefficient_range
        lines = [
            f"scenario {s.name}: {self.grid.width} x {self.grid.height} cells of "
            f"{self.grid.resolution_m:g} m, mode {s.mode}, edge {s.edge}",
            f"drone r = {self.drone.radius_m:g} m, D = {self.drone.inflation_m:g} m "
            f"(k >= {self.drone.min_coefficient:.3f}); k in force {k_low:.3f}..{k_high:.3f}",
            f"route {s.start} -> {' -> '.join(str(g) for g in s.goals)}: {len(p.cells)} cells, "
            f"{len(p.waypoints)} waypoints, {p.waypoints_length_m:.2f} m, "
            f"min clearance {p.min_clearance_m:.3f} m",
            f"mission: {len(self.mission.items)} items for {self.mission.firmware}, "
            f"{len(self.mission.fence)} fence items",
        ]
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


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _georef(scenario: Scenario, grid: planner.OccupancyGrid) -> GeoReference:
    g: GeoSettings = scenario.georef
    return GeoReference(
        origin_lat_deg=g.origin_lat_deg,
        origin_lon_deg=g.origin_lon_deg,
        resolution_m=grid.resolution_m,
        map_height_cells=grid.height,
        rotation_deg=g.rotation_deg,
        home_alt_amsl_m=g.home_alt_amsl_m,
    )


def _ensure_dir(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MissionFileError(f"cannot create output directory: {exc.strerror}",
                               path=str(path)) from exc
    return path


def _plan_core(scenario: Scenario, mode: str | None = None, grid=None):
    """(grid, drone, inflated, legs, timings) for `scenario` in `mode`."""
    timings: dict[str, float] = {}
    t = time.perf_counter()
    if grid is None:
        grid = planner.load_map(scenario.map_path, resolution_m=scenario.resolution_m)
        timings["load"] = time.perf_counter() - t
    drone = planner.DroneSpec(
        radius_m=scenario.drone.radius_m, safety_margin_m=scenario.drone.safety_margin_m
    )
    t = time.perf_counter()
    inflated = planner.inflate(grid, drone, mode=mode or scenario.mode, edge=scenario.edge)
    timings["inflate"] = time.perf_counter() - t
    t = time.perf_counter()
    legs = plan_legs(inflated, scenario.start, scenario.goals)
    timings["plan"] = time.perf_counter() - t
    return grid, drone, inflated, legs, timings


def plan_scenario(scenario: Scenario, out_dir: str | os.PathLike | None, *,
                  figure: bool = True, trajectory_xy=None) -> PlanResult:
    """Plan `scenario` and write its mission files (and figure) into `out_dir`.

    Files are named after the scenario: ``NAME.plan``, ``NAME.waypoints``, ``NAME.geojson``,
    ``NAME.png``. `out_dir` is created when missing; None plans without writing anything.

    Raises
    ------
    planner.PlannerError
        Bad map, unusable start/goal (`EndpointError`), no route (`NoPathError`).
    missions.MissionError
        Bad geo-reference or settings, unwritable output.
    """
    grid, drone, inflated, legs, timings = _plan_core(scenario)
    georef = _georef(scenario, grid)
    t = time.perf_counter()
    settings = FlightSettings(
        cruise_alt_m=scenario.drone.altitude_m,
        cruise_speed_m_s=scenario.drone.cruise_speed_m_s,
        firmware=scenario.firmware,
        end_action=scenario.end_action,
        hold_s=scenario.hold_s,
    )
    mission = build_mission(legs, inflated, georef, drone, settings)
    if scenario.hold_s > 0 and len(mission.items):
        mission = _hold_at_final_goal(mission, scenario.hold_s)
    timings["build"] = time.perf_counter() - t
    path = _grid_path_of_legs(legs)
    rtl_clearance = None
    if scenario.end_action == "rtl":
        from planner.clearance import segment_clearance_m

        last = np.asarray(path.waypoints[-1], dtype=float)
        first = np.asarray(path.waypoints[0], dtype=float)
        rtl_clearance = float(segment_clearance_m(grid, last, first, edge=scenario.edge))

    files: dict[str, Path] = {}
    if out_dir is None:
        figure = False
    else:
        out = _ensure_dir(Path(out_dir))
        t = time.perf_counter()
        for kind, suffix in (
            ("plan", ".plan"), ("waypoints", ".waypoints"), ("geojson", ".geojson")
        ):
            target = out / f"{scenario.name}{suffix}"
            write_mission(mission, target)
            files[kind] = target
        timings["write"] = time.perf_counter() - t
    if figure:
        t = time.perf_counter()
        files["figure"] = _draw(inflated, path, out / f"{scenario.name}.png", scenario,
                                trajectory_xy=trajectory_xy)
        timings["figure"] = time.perf_counter() - t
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
    )


def _hold_at_final_goal(mission: Mission, hold_s: float) -> Mission:
    """The scenario's hold applies at every goal; the builder holds at intermediate ones."""
    items = list(mission.items)
    waypoints = [i for i, item in enumerate(items) if item.command == Command.NAV_WAYPOINT
                 and not (mission.firmware == "ardupilot" and i == 0)]
    if not waypoints:
        return mission
    last = waypoints[-1]
    if items[last].param1 == 0:
        items[last] = replace(items[last], param1=float(hold_s))
    return replace(mission, items=tuple(items))


def _draw(inflated, path, out_png: Path, scenario: Scenario, *, trajectory_xy=None,
          title: str | None = None) -> Path:
    from planner.plot import plot_plan

    title = title or (
        f"{scenario.name}: {scenario.mode} inflation, r = {scenario.drone.radius_m:g} m, "
        f"D = {scenario.drone.radius_m + scenario.drone.safety_margin_m:g} m"
    )
    try:
        plot_plan(inflated, path, out_png, title=title, trajectory=trajectory_xy)
    except OSError as exc:
        raise MissionFileError(f"cannot write the figure: {exc.strerror or exc}",
                               path=str(out_png)) from exc
    return out_png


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
            "min_clearance_m": _finite_or_none(self.min_clearance_m),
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


# ---------------------------------------------------------------------------------------------
# Transfers


@dataclass(frozen=True, kw_only=True)
class TransferReport:
    """What an upload / download / clear did (``missionctl ... --json`` prints `as_dict`)."""

    operation: str
    url: str
    firmware: str | None
    items: int
    retries: int
    seconds: float
    verified: bool | None = None
    file: str | None = None
    per_type: dict[str, int] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    def as_dict(self) -> dict:
        return {
            "operation": self.operation,
            "url": self.url,
            "firmware": self.firmware,
            "items": self.items,
            "per_type": dict(self.per_type),
            "retries": self.retries,
            "seconds": round(self.seconds, 6),
            "verified": self.verified,
            "file": self.file,
            "notes": list(self.notes),
        }

    def summary_lines(self) -> list[str]:
        what = {"upload": "uploaded", "download": "downloaded", "clear": "cleared"}[self.operation]
        parts = ", ".join(f"{n} {k}" for k, n in self.per_type.items() if n) or "0 items"
        line = (
            f"{what} {parts} ({self.firmware or 'unknown'} vehicle at {self.url}) in "
            f"{self.seconds:.2f} s, {self.retries} retries"
        )
        if self.operation == "clear":
            line = f"cleared all missions at {self.url} in {self.seconds:.2f} s"
        lines = [line]
        if self.verified is not None:
            lines.append(
                "verified: read back equal, item for item" if self.verified
                else "not verified (--no-verify)"
            )
        if self.file:
            lines.append(f"{'from' if self.operation == 'upload' else 'wrote'} {self.file}")
        return lines


def _signing(signing_key: str | bytes | None) -> SigningConfig | None:
    if signing_key is None:
        return None
    return SigningConfig(key=load_key(signing_key))


def _open_link(connect_url: str, *, signing_key=None, timeout_s: float = 10.0,
               target_system: int | None = None, baud: int = 57600):
    return connect(
        connect_url,
        target_system=target_system,
        baud=baud,
        heartbeat_timeout_s=timeout_s,
        signing=_signing(signing_key),
    )


def _type_name(mission_type: int) -> str:
    return {0: "mission", 1: "fence", 2: "rally"}.get(mission_type, str(mission_type))


def _is_scenario(path: Path) -> bool:
    return path.suffix.lower() in (".yaml", ".yml")


def upload_file(
    path: str | os.PathLike,
    *,
    connect: str | None = None,
    signing_key: str | bytes | None = None,
    verify: bool = True,
    firmware: str | None = None,
    progress: Callable[[int, int], None] | None = None,
    timeout_s: float | None = None,
    target_system: int | None = None,
    baud: int = 57600,
) -> TransferReport:
    """Upload a mission file, or a scenario's planned mission, verifying by readback.

    Parameters
    ----------
    path : path-like
        A ``.plan`` / ``.waypoints`` / ``.geojson`` mission, or a scenario ``.yaml``: it is
        planned in memory and its ``link`` section gives the connection, signing key and
        heartbeat timeout (the arguments here override them).
    connect : str, optional
        pymavlink connection string; required for a mission file.
    timeout_s : float, optional
        Heartbeat timeout (default: the scenario's ``link.timeout_s``, else 10 s).

    Raises
    ------
    missions.MissionError
        The file is missing or malformed; no `connect` for a mission file.
    planner.PlannerError
        A scenario that cannot be planned.
    BridgeError
        No heartbeat within `timeout_s` (`LinkError`), a rejection, a timeout, a readback
        mismatch (`VerificationError`).
    """
    path = Path(path)
    if _is_scenario(path):
        scenario = load_scenario(path)
        mission = plan_scenario(scenario, None).mission
        link = scenario.link
        connect = connect or link.connect
        signing_key = signing_key if signing_key is not None else link.signing_key
        timeout_s = timeout_s if timeout_s is not None else link.timeout_s
    else:
        if connect is None:
            raise MissionFileError(
                "--connect is required to upload a mission file (a scenario file carries "
                "its own link.connect)",
                path=str(path),
            )
        mission = read_mission(path)
    timeout_s = 10.0 if timeout_s is None else timeout_s
    with _open_link(connect, signing_key=signing_key, timeout_s=timeout_s,
                    target_system=target_system, baud=baud) as link:
        result = upload_mission(link, mission, verify=verify, progress=progress,
                                firmware=firmware)
    return TransferReport(
        operation="upload",
        url=connect,
        firmware=result.firmware,
        items=result.items,
        retries=result.retries,
        seconds=result.seconds,
        verified=result.verified,
        file=str(path),
        per_type={_type_name(t.mission_type): t.count for t in result.transfers},
        notes=tuple(mission.notes),
    )


def download_to_file(
    out: str | os.PathLike,
    *,
    connect: str,
    signing_key: str | bytes | None = None,
    progress: Callable[[int, int], None] | None = None,
    timeout_s: float | None = 10.0,
    target_system: int | None = None,
    baud: int = 57600,
) -> TransferReport:
    """Download the vehicle's mission, fence and rally and write them to `out` (by extension)."""
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        # Checked before talking to the vehicle, so a typo costs nothing.
        raise MissionFileError(
            f"unknown mission file extension {out.suffix!r}; use one of "
            f"{', '.join(sorted(FORMATS))}",
            path=str(out),
        )
    if out.parent != Path() and not out.parent.exists():
        _ensure_dir(out.parent)
    with _open_link(connect, signing_key=signing_key, timeout_s=timeout_s or 10.0,
                    target_system=target_system, baud=baud) as link:
        result = download_mission(link, _MISSION_TYPES, progress=progress)
    write_mission(result.mission, out)
    return TransferReport(
        operation="download",
        url=connect,
        firmware=result.firmware,
        items=sum(t.count for t in result.transfers),
        retries=result.retries,
        seconds=result.seconds,
        file=str(out),
        per_type={_type_name(t.mission_type): t.count for t in result.transfers},
    )


def clear_vehicle(
    *,
    connect: str,
    signing_key: str | bytes | None = None,
    timeout_s: float | None = 10.0,
    target_system: int | None = None,
    baud: int = 57600,
) -> TransferReport:
    """Clear every mission type on the vehicle (MISSION_CLEAR_ALL, mission_type 255)."""
    with _open_link(connect, signing_key=signing_key, timeout_s=timeout_s or 10.0,
                    target_system=target_system, baud=baud) as link:
        firmware = link.vehicle.firmware if link.vehicle is not None else None
        result = clear_mission(link, 255, firmware=firmware or "px4")
    return TransferReport(
        operation="clear",
        url=connect,
        firmware=firmware,
        items=0,
        retries=result.retries,
        seconds=result.seconds,
    )


# ---------------------------------------------------------------------------------------------
# The simulated vehicle


@dataclass(frozen=True, kw_only=True)
class SimulatorOptions:
    """What ``missionctl sim`` runs (see the CLI help for each field).

    The link fields (`profile`, the faults, `seed`, `signing_key`, `capacity`) left None
    come from the ``link`` section of the scenario given as `scenario_or_map`, else from the
    defaults (px4, no faults, seed 0, unsigned, the profile's capacity).
    """

    listen: str = "127.0.0.1:14550"
    profile: str | None = None
    loss: float | None = None
    dup: float | None = None
    reorder: float | None = None
    corrupt: float | None = None
    latency_ms: float | None = None
    seed: int | None = None
    signing_key: str | bytes | None = None
    capacity: int | None = None
    scenario_or_map: str | None = None
    time_scale: float = 1.0
    cruise_speed_m_s: float = 5.0
    max_accel_m_s2: float = 3.0

    def resolved(self, scenario: Scenario | None) -> SimulatorOptions:
        """These options with every None filled from `scenario` (if any) or the default."""
        from_file = scenario is not None and scenario.source is not None
        link = scenario.link if from_file else None
        values = {}
        for name, default in (("loss", 0.0), ("dup", 0.0), ("reorder", 0.0), ("corrupt", 0.0),
                              ("latency_ms", 0.0), ("seed", 0), ("signing_key", None),
                              ("capacity", None)):
            mine = getattr(self, name)
            values[name] = mine if mine is not None else (
                getattr(link, name) if link is not None else default
            )
        profile = self.profile or (scenario.profile if from_file else "px4")
        return replace(self, profile=profile, **values)

    @property
    def has_faults(self) -> bool:
        return any(v for v in (self.loss, self.dup, self.reorder, self.corrupt,
                               self.latency_ms))


def split_listen(listen: str) -> tuple[str, int]:
    """``"HOST:PORT"`` -> ``(host, port)``; port 0 means any free port.

    Raises
    ------
    BridgeValueError
        Not HOST:PORT with a port in 0..65535.
    """
    host, sep, port = listen.rpartition(":")
    if not sep or not host:
        raise BridgeValueError(f"listen address must be HOST:PORT, got {listen!r}")
    try:
        number = int(port)
    except ValueError:
        raise BridgeValueError(f"listen port must be a number, got {port!r}") from None
    if not 0 <= number <= 65535:
        raise BridgeValueError(f"listen port {number} is outside 0..65535")
    return host, number


def _sim_home(scenario_or_map: str | None) -> tuple[HomePosition, Scenario | None]:
    """Home for the simulated vehicle: a scenario's start cell, or a map's centre cell."""
    if scenario_or_map is None:
        defaults = GeoSettings()
        return HomePosition(lat_deg=defaults.origin_lat_deg, lon_deg=defaults.origin_lon_deg,
                            alt_amsl_m=defaults.home_alt_amsl_m), None
    path = Path(scenario_or_map)
    if path.suffix.lower() in (".yaml", ".yml") and not _looks_like_ros_map(path):
        scenario = load_scenario(resolve_scenario(path))
        grid = planner.load_map(scenario.map_path, resolution_m=scenario.resolution_m)
        cell = scenario.start
    elif path.is_file():
        grid = planner.load_map(path)
        scenario = Scenario(name=path.stem, map_path=path.resolve(),
                            start=(grid.width // 2, grid.height // 2),
                            goals=((grid.width // 2, grid.height // 2),))
        cell = scenario.start
    else:
        scenario = load_scenario(resolve_scenario(scenario_or_map))
        grid = planner.load_map(scenario.map_path, resolution_m=scenario.resolution_m)
        cell = scenario.start
    georef = _georef(scenario, grid)
    lat, lon = georef.cell_to_geodetic([cell])
    return HomePosition(lat_deg=float(lat[0]), lon_deg=float(lon[0]),
                        alt_amsl_m=scenario.georef.home_alt_amsl_m), scenario


def _looks_like_ros_map(path: Path) -> bool:
    try:
        head = path.read_text(encoding="utf-8", errors="replace")[:4096]
    except OSError:
        return False
    return "image:" in head and "resolution:" in head


class _Vehicle:
    """A loopback autopilot with a flight simulator, optionally behind a fault relay."""

    def __init__(self, *, profile: str, listen: str, vehicle: FlightSimulator,
                 signing_key: bytes | None, capacity: int | None, faults: dict | None,
                 heartbeat_hz: float = 1.0) -> None:
        from mavlink_bridge.loopback import LoopbackAutopilot

        host, port = split_listen(listen)
        self._relay = None
        inner = f"{host}:{port}" if not faults else "127.0.0.1:0"
        self.autopilot = LoopbackAutopilot(
            profile,
            inner,
            vehicle=vehicle,
            signing_key=signing_key,
            capacity=capacity,
            heartbeat_hz=heartbeat_hz,
        )
        self._faults = faults
        self._listen = (host, port)

    def start(self) -> None:
        host, port = self._listen
        try:
            self.autopilot.start()
            if self._faults:
                from mavlink_bridge.relay import FaultyRelay

                self._relay = FaultyRelay(
                    listen=f"{host}:{port}",
                    forward_to=f"127.0.0.1:{self.autopilot.port}",
                    **self._faults,
                )
                self._relay.start()
        except OSError as exc:
            # The one boundary where socket errors become ours: a busy port, a bad address.
            self.stop()
            raise LinkError(f"cannot listen on udp {host}:{port}: {exc.strerror or exc}",
                            url=f"udpin:{host}:{port}") from exc

    @property
    def port(self) -> int:
        return self._relay.port if self._relay is not None else self.autopilot.port

    @property
    def host(self) -> str:
        return self._listen[0]

    def stop(self) -> None:
        if self._relay is not None:
            self._relay.stop()
            self._relay = None
        self.autopilot.stop()

    def __enter__(self) -> _Vehicle:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def _fault_kwargs(loss, dup, reorder, corrupt, latency_ms, seed) -> dict | None:
    if not any(v > 0 for v in (loss, dup, reorder, corrupt, latency_ms)):
        return None
    return {
        "loss": loss,
        "dup": dup,
        "reorder": reorder,
        "corrupt": corrupt,
        "delay_ms": latency_ms,
        "seed": seed,
    }


def run_simulator(
    options: SimulatorOptions,
    *,
    stop: threading.Event,
    on_ready: Callable[[str], None] | None = None,
) -> None:
    """Run a loopback autopilot with a simulated vehicle until `stop` is set.

    `on_ready` receives one line saying where it listens (with the real port when the
    requested one was 0), once it answers.
    """
    home, scenario = _sim_home(options.scenario_or_map)
    options = options.resolved(scenario)
    drone = scenario.drone if scenario is not None and scenario.source is not None else None
    simulator = FlightSimulator(
        home=home,
        params=FlightParams(
            profile=options.profile,
            cruise_speed_m_s=drone.cruise_speed_m_s if drone else options.cruise_speed_m_s,
            max_accel_m_s2=drone.max_accel_m_s2 if drone else options.max_accel_m_s2,
            time_scale=options.time_scale,
        ),
    )
    key = load_key(options.signing_key) if options.signing_key is not None else None
    faults = _fault_kwargs(options.loss, options.dup, options.reorder, options.corrupt,
                           options.latency_ms, options.seed)
    vehicle = _Vehicle(profile=options.profile, listen=options.listen, vehicle=simulator,
                       signing_key=key, capacity=options.capacity, faults=faults)
    with vehicle:
        if on_ready is not None:
            extras = []
            if faults:
                extras.append(
                    "faults " + ", ".join(f"{k}={v:g}" for k, v in faults.items() if v)
                )
            if key is not None:
                extras.append("signing required")
            suffix = f" ({'; '.join(extras)})" if extras else ""
            on_ready(
                f"missionctl sim: {options.profile} autopilot listening on udp "
                f"{vehicle.host}:{vehicle.port}, home {home.lat_deg:.7f}, {home.lon_deg:.7f}"
                f"{suffix}; connect with udpout:{vehicle.host}:{vehicle.port}"
            )
        # Wake up regularly: signal handlers run in the main thread between waits.
        while not stop.wait(0.2):
            pass


# ---------------------------------------------------------------------------------------------
# The demo


@dataclass(frozen=True, kw_only=True)
class DemoReport:
    """What ``missionctl demo`` measured.

    Attributes
    ----------
    plan : PlanResult
    comparisons : tuple of ModeComparison
        The scenario's `compare_modes`, planned on the same map.
    upload_seconds : float
    upload_retries : int
    verified : bool
    flight_seconds : float
        Simulated time in the air (takeoff to touchdown).
    wall_seconds : float
        Real time the flight took.
    flown_length_m : float
    flown_min_clearance_m : float
        Minimum clearance of the flown trajectory to the real obstacles.
    max_deviation_m : float
        Largest distance of the flown track from the planned polyline (corner cutting
        inside the acceptance radii, overshoot).
    clearance_at_xy : tuple[float, float]
    finished : bool
        The vehicle executed the whole mission (and, when it lands, disarmed).
    reached : tuple of int
        MISSION_ITEM_REACHED seqs seen over the link.
    figure : Path
    """

    plan: PlanResult
    comparisons: tuple[ModeComparison, ...]
    upload_seconds: float
    upload_retries: int
    verified: bool
    flight_seconds: float
    wall_seconds: float
    flown_length_m: float
    flown_min_clearance_m: float
    max_deviation_m: float
    clearance_at_xy: tuple[float, float]
    finished: bool
    reached: tuple[int, ...]
    figure: Path
    profile: str
    faults: dict | None = None

    @property
    def radius_m(self) -> float:
        return float(self.plan.drone.radius_m)

    @property
    def clearance_ok(self) -> bool:
        return self.flown_min_clearance_m >= self.radius_m

    def check(self) -> None:
        """Raise `FlightCheckError` unless the flight finished with clearance >= the radius."""
        if not self.finished:
            raise FlightCheckError(
                f"the simulated flight did not finish: items reached {list(self.reached)} of "
                f"{len(self.plan.mission.items)}",
                reason="unfinished",
            )
        if not self.clearance_ok:
            x, y = self.clearance_at_xy
            raise FlightCheckError(
                f"FLOWN CLEARANCE {self.flown_min_clearance_m:.3f} m IS BELOW THE DRONE RADIUS "
                f"{self.radius_m:g} m near cell ({x:.1f}, {y:.1f}): the aircraft would hit an "
                "obstacle",
                reason="clearance",
                clearance_m=self.flown_min_clearance_m,
                radius_m=self.radius_m,
                at_xy=self.clearance_at_xy,
            )

    def as_dict(self) -> dict:
        return {
            "plan": self.plan.as_dict(),
            "comparisons": [c.as_dict() for c in self.comparisons],
            "profile": self.profile,
            "faults": self.faults,
            "upload": {
                "seconds": round(self.upload_seconds, 6),
                "retries": self.upload_retries,
                "verified": self.verified,
            },
            "flight": {
                "finished": self.finished,
                "simulated_seconds": round(self.flight_seconds, 3),
                "wall_seconds": round(self.wall_seconds, 3),
                "flown_length_m": round(self.flown_length_m, 3),
                "flown_min_clearance_m": _finite_or_none(self.flown_min_clearance_m),
                "max_deviation_from_plan_m": round(self.max_deviation_m, 4),
                "drone_radius_m": self.radius_m,
                "clearance_ok": self.clearance_ok,
                "clearance_at_xy": list(self.clearance_at_xy),
                "items_reached": list(self.reached),
            },
            "figure": str(self.figure),
        }

    def summary_lines(self) -> list[str]:
        p = self.plan
        path = p.path
        lines = [f"missionctl demo: {p.scenario.name} - {p.scenario.description}".rstrip(" -")]
        lines += [f"  {line}" for line in p.summary_lines()[:3]]
        if self.comparisons:
            lines.append("inflation modes on this route:")
            lines.append(
                f"  {p.scenario.mode:>8}: route found, {path.waypoints_length_m:.2f} m, "
                f"{len(path.waypoints)} waypoints, min clearance {path.min_clearance_m:.3f} m "
                "(flown below)"
            )
            lines += [f"  {c.summary()}" for c in self.comparisons]
        fault_text = ""
        if self.faults:
            fault_text = " through a fault relay (" + ", ".join(
                f"{k}={v:g}" for k, v in self.faults.items() if v) + ")"
        lines.append(
            f"upload to loopback {self.profile} autopilot{fault_text}: "
            f"{len(p.mission.items)} mission + {len(p.mission.fence)} fence items in "
            f"{self.upload_seconds:.2f} s, {self.upload_retries} retries, "
            f"{'verified by readback' if self.verified else 'NOT verified'}"
        )
        lines.append(
            f"flight: {'finished' if self.finished else 'DID NOT FINISH'}, "
            f"{self.flight_seconds:.1f} s simulated in {self.wall_seconds:.1f} s, "
            f"{self.flown_length_m:.1f} m flown, items reached {list(self.reached)}, "
            f"at most {self.max_deviation_m:.2f} m off the planned polyline"
        )
        verdict = "OK" if self.clearance_ok else "BELOW RADIUS - UNSAFE"
        lines.append(
            f"flown min clearance {self.flown_min_clearance_m:.3f} m vs drone radius "
            f"{self.radius_m:g} m: {verdict}"
        )
        for kind, file in p.files.items():
            if kind != "figure":
                lines.append(f"wrote {kind}: {file}")
        lines.append(f"figure (map, inflated band, waypoints, flown trajectory): {self.figure}")
        return lines


def _max_deviation_m(trajectory_xy: np.ndarray, polyline_xy: np.ndarray,
                     resolution_m: float) -> float:
    """Largest distance of a flown sample from the planned polyline, in metres."""
    points = np.asarray(trajectory_xy, dtype=float).reshape(-1, 2)
    line = np.asarray(polyline_xy, dtype=float).reshape(-1, 2)
    if len(points) == 0:
        return 0.0
    if len(line) == 1:
        return float(np.hypot(*(points - line[0]).T).max() * resolution_m)
    a, b = line[:-1], line[1:]  # (K, 2) segments
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
    rel = points[:, None, :] - a[None, :, :]  # (N, K, 2)
    t = np.clip((rel * ab[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    distance = np.hypot(*(points[:, None, :] - nearest).transpose(2, 0, 1)).min(axis=1)
    return float(distance.max() * resolution_m)


def _command(link, command: int, params: tuple[float, ...], *, timeout_s: float = 1.5,
             retries: int = 3) -> None:
    """Send ``COMMAND_LONG`` and wait for its ``COMMAND_ACK`` (retransmitting, with
    ``confirmation`` counting up as the spec asks)."""
    target = link.target
    values = list(params) + [0.0] * (7 - len(params))
    for attempt in range(retries + 1):
        link.send(mavlink.MAVLink_command_long_message(
            target.system, target.component, command, attempt, *values))
        deadline = time.monotonic() + timeout_s
        while (remaining := deadline - time.monotonic()) > 0:
            message = link.recv(remaining)
            if message is None:
                break
            if message.get_type() == "COMMAND_ACK" and message.command == command:
                if message.result in (0, 5):  # ACCEPTED, IN_PROGRESS
                    return
                raise CommandRejected(command=command, result=message.result)
    raise TransferTimeout(
        f"no COMMAND_ACK for command {command} after {retries} retries",
        operation="command",
        step=f"COMMAND_ACK for {command}",
        retries=retries,
    )


def _wait_for_flight(link, mission: Mission, *, timeout_s: float) -> tuple[bool, tuple[int, ...]]:
    """Watch the link until the last item is reached (and, if landing, the disarm)."""
    last_seq = len(mission.items) - 1
    lands = mission.items[-1].command in (Command.NAV_LAND, Command.NAV_RETURN_TO_LAUNCH)
    reached: list[int] = []
    disarmed = False
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        message = link.recv(0.2)
        if message is None:
            continue
        kind = message.get_type()
        if kind == "MISSION_ITEM_REACHED" and (not reached or reached[-1] != message.seq):
            reached.append(int(message.seq))
        elif kind == "HEARTBEAT" and message.get_srcSystem() == link.target.system:
            armed = bool(message.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            disarmed = not armed and last_seq in reached
        if last_seq in reached and (disarmed or not lands):
            return True, tuple(reached)
    return False, tuple(reached)


def _estimated_flight_s(plan: PlanResult) -> float:
    d = plan.scenario.drone
    climb = 2 * d.altitude_m / 1.0
    cruise = plan.path.waypoints_length_m / max(d.cruise_speed_m_s, 0.1)
    corners = 4.0 * len(plan.path.waypoints)
    holds = plan.scenario.hold_s * len(plan.scenario.goals)
    rtl = 0.0
    if plan.scenario.end_action == "rtl":
        start = np.asarray(plan.path.waypoints[0]) * plan.grid.resolution_m
        end = np.asarray(plan.path.waypoints[-1]) * plan.grid.resolution_m
        rtl = float(np.hypot(*(end - start))) / max(d.cruise_speed_m_s, 0.1)
    return climb + cruise + corners + holds + rtl + 10.0


def run_demo(
    scenario: Scenario,
    out_dir: str | os.PathLike,
    *,
    time_scale: float = 25.0,
    progress: Callable[[int, int], None] | None = None,
    check: bool = True,
) -> DemoReport:
    """Plan, write, upload to an in-process autopilot, verify, fly, and measure.

    Parameters
    ----------
    scenario : Scenario
    out_dir : path-like
        Mission files and the figure go here (created when missing).
    time_scale : float
        Simulated seconds per real second.
    progress : callable, optional
        Upload progress ``(done, total)``.
    check : bool
        Call `DemoReport.check` before returning.

    Raises
    ------
    planner.PlannerError, missions.MissionError, BridgeError
        As `plan_scenario` and the transfers; `FlightCheckError` when `check` fails.
    """
    plan = plan_scenario(scenario, out_dir, figure=False)
    comparisons = tuple(compare_mode(scenario, mode, grid=plan.grid)
                        for mode in scenario.compare_modes if mode != scenario.mode)
    profile = scenario.profile
    radii = [item.param2 for item in plan.mission.items
             if item.command == Command.NAV_WAYPOINT and item.param2 > 0.01]
    # An operator flying this on ArduPilot sets WPNAV_RADIUS to the safe value the builder
    # reports (the smallest corner slack); PX4 uses each waypoint's own radius.
    acceptance = min(radii) if radii else 1.0
    simulator = FlightSimulator(
        home=plan.mission.planned_home,
        params=FlightParams(
            profile=profile,
            cruise_speed_m_s=scenario.drone.cruise_speed_m_s,
            max_speed_m_s=max(scenario.drone.cruise_speed_m_s, 1.0) * 2.0,
            max_accel_m_s2=scenario.drone.max_accel_m_s2,
            acceptance_radius_m=acceptance,
            time_scale=time_scale,
        ),
    )
    link_settings = scenario.link
    key = load_key(link_settings.signing_key) if link_settings.signing_key else None
    faults = _fault_kwargs(link_settings.loss, link_settings.dup, link_settings.reorder,
                           link_settings.corrupt, link_settings.latency_ms, link_settings.seed)
    vehicle = _Vehicle(profile=profile, listen="127.0.0.1:0", vehicle=simulator,
                       signing_key=key, capacity=link_settings.capacity, faults=faults,
                       heartbeat_hz=5.0)
    with vehicle:
        url = f"udpout:127.0.0.1:{vehicle.port}"
        with _open_link(url, signing_key=key, timeout_s=link_settings.timeout_s) as link:
            # The firmware is detected from the autopilot's heartbeat, as for a real vehicle.
            upload = upload_mission(link, plan.mission, verify=True, progress=progress)
            started = time.monotonic()
            _command(link, 400, (1.0,))  # MAV_CMD_COMPONENT_ARM_DISARM: arm
            _command(link, 300, (0.0, 0.0))  # MAV_CMD_MISSION_START: from the current item
            budget = _estimated_flight_s(plan) * 3.0 / time_scale + 10.0
            # Judged from the telemetry over the link, as a ground station would.
            finished, reached = _wait_for_flight(link, plan.mission, timeout_s=budget)
            wall = time.monotonic() - started
    trajectory = simulator.trajectory()
    if len(trajectory) == 0:
        raise FlightCheckError("the simulated vehicle never flew", reason="unfinished")
    flown = trajectory_clearance(trajectory, plan.grid, plan.georef, edge=scenario.edge)
    cells = np.asarray(plan.georef.geodetic_to_cell(trajectory.lat_deg, trajectory.lon_deg))
    figure = _draw(
        plan.inflated, plan.path, Path(out_dir) / f"{scenario.name}_flight.png", scenario,
        trajectory_xy=cells.reshape(-1, 2),
        title=f"{scenario.name}: {scenario.mode} inflation - planned waypoints and flown "
        f"trajectory (min clearance {flown.min_clearance_m:.2f} m, r = "
        f"{scenario.drone.radius_m:g} m)",
    )
    report = DemoReport(
        plan=plan,
        comparisons=comparisons,
        upload_seconds=upload.seconds,
        upload_retries=upload.retries,
        verified=upload.verified,
        flight_seconds=trajectory.airborne_s,
        wall_seconds=wall,
        flown_length_m=trajectory.horizontal_length_m,
        flown_min_clearance_m=flown.min_clearance_m,
        max_deviation_m=_max_deviation_m(
            cells, plan.path.waypoints if plan.scenario.end_action != "rtl"
            else np.vstack([plan.path.waypoints, plan.path.waypoints[:1]]),
            plan.grid.resolution_m,
        ),
        clearance_at_xy=flown.at_xy,
        finished=finished,
        reached=reached,
        figure=figure,
        profile=profile,
        faults=faults,
    )
    if check:
        report.check()
    return report

