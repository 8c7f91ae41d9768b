"""Plan, upload, verify, fly and check in one process (the ``demo`` subcommand).

Part of `missionctl.pipeline`; see there.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mavlink_bridge.client import upload_mission
from mavlink_bridge.errors import (
    FlightCheckError,
)
from mavlink_bridge.external_flight import FlightWatch
from mavlink_bridge.loopback.flight import (
    ArduCopterParams,
    FlightParams,
    FlightSimulator,
    PX4Params,
)
from mavlink_bridge.signing import load_key
from mavlink_bridge.transfer import TransferConfig
from mavlink_bridge.transfers import CommandTransfer, MessageRouter, run_on_link
from missionctl._flight_check import trajectory_clearance
from missionctl._plan_files import (
    ModeComparison,
    PlanResult,
    compare_mode,
    draw_plan,
    finite_or_none,
    plan_scenario,
)
from missionctl._sim_vehicle import SimulatedVehicle, fault_kwargs
from missionctl._transfers import open_link
from missions import (
    Mission,
)
from missions.envelope import load_envelope
from missions.errors import MissionError
from missions.items import Command
from missions.scenario import (
    Scenario,
)

# ---------------------------------------------------------------------------------------------
# The demo


# How far above the builder's worst case (``worst_case_flown_clearance_m``) the simulated
# flight may come and still agree with it, per firmware profile: the loopback's flight model
# against the recorded SITL tracks (bench/results/sitl_vs_loopback.json). ArduCopter's lockstep
# SITL repeats itself to 0.007 m: its model's worst corner error (0.155 m) plus the envelope's
# look-up rounding to the next measured (speed, turn, radius) cell. PX4 SIH flies the same corner
# up to 1.08 m differently from one flight to the next: its worst case has to cover that spread.
AGREEMENT_BAND_M = {"ardupilot": 0.2, "px4": 1.08}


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
    site_clearance_m : float or None
        On a site map: the flown trajectory's smallest distance to the blocking source
        polygons themselves (shapely), not to the grid's cells.
    flown_cells : ndarray or None
        The flown trajectory as fractional cells ``(x, y)``, shape (N, 2).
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
    site_clearance_m: float | None = None
    flown_cells: np.ndarray | None = None

    @property
    def radius_m(self) -> float:
        return float(self.plan.drone.radius_m)

    @property
    def clearance_ok(self) -> bool:
        return self.flown_min_clearance_m >= self.radius_m

    @property
    def worst_case_m(self) -> float | None:
        """The builder's worst-case flown clearance under the envelope (None without one)."""
        return None if self.plan.flown is None else float(self.plan.flown.worst_clearance_m)

    @property
    def agrees_with_worst_case(self) -> bool | None:
        """The simulated flight agrees with the builder's worst case: its flown clearance is
        >= the worst case (1 mm of rounding) and at most `AGREEMENT_BAND_M` above it. None
        without an envelope."""
        worst = self.worst_case_m
        if worst is None:
            return None
        gap = self.flown_min_clearance_m - worst
        return -1e-3 <= gap <= AGREEMENT_BAND_M.get(self.profile, math.inf)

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
        worst = self.worst_case_m
        if worst is not None and self.flown_min_clearance_m < worst - 1e-3:
            x, y = self.clearance_at_xy
            raise FlightCheckError(
                f"the simulated flight came {self.flown_min_clearance_m:.3f} m from an obstacle "
                f"near cell ({x:.1f}, {y:.1f}), below the reported worst case {worst:.3f} m: "
                "the mission's guarantee does not hold for the simulated vehicle",
                reason="worst_case",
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
                "flown_min_clearance_m": finite_or_none(self.flown_min_clearance_m),
                "max_deviation_from_plan_m": round(self.max_deviation_m, 4),
                "drone_radius_m": self.radius_m,
                "clearance_ok": self.clearance_ok,
                "clearance_at_xy": list(self.clearance_at_xy),
                "items_reached": list(self.reached),
                "site_polygon_clearance_m": finite_or_none(self.site_clearance_m),
                "agrees_with_worst_case": self.agrees_with_worst_case,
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
        if self.site_clearance_m is not None:
            lines.append(
                f"flown distance to the site's blocking polygons (not the grid): "
                f"{self.site_clearance_m:.3f} m"
            )
        verdict = "OK" if self.clearance_ok else "BELOW RADIUS - UNSAFE"
        lines.append(
            f"flown min clearance {self.flown_min_clearance_m:.3f} m vs drone radius "
            f"{self.radius_m:g} m: {verdict}"
        )
        if p.flown is not None:
            # The loopback flies the firmware's navigator (README "Simulated flight"); the
            # guarantee is the worst case under the envelope, which it must not undercut.
            gap = self.flown_min_clearance_m - p.flown.worst_clearance_m
            band = AGREEMENT_BAND_M.get(self.profile, math.inf)
            if self.agrees_with_worst_case:
                verdict = f"agrees: {gap:.3f} m above it, within {band:g} m"
            elif gap < 0:
                verdict = f"DOES NOT AGREE: the simulated flight is {-gap:.3f} m below it"
            else:
                verdict = (f"the simulated flight is {gap:.3f} m above it, more than {band:g} m: "
                           "the worst case is cautious here")  # fmt: skip
            lines.append(
                f"worst-case flown clearance under the tracking envelope of "
                f"{p.flown.envelope_version}: {p.flown.worst_clearance_m:.3f} m; simulated "
                f"flight ({self.profile} navigator model) {verdict}"
            )
        else:
            lines.append(
                "WARNING flown clearance on a real autopilot not guaranteed: no tracking "
                "envelope applied (--flight-envelope none, or none measured for the firmware)"
            )
        for kind, file in p.files.items():
            if kind != "figure":
                lines.append(f"wrote {kind}: {file}")
        lines.append(f"figure (map, inflated band, waypoints, flown trajectory): {self.figure}")
        return lines


def max_deviation_m(trajectory_xy: np.ndarray, polyline_xy: np.ndarray,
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


def _command(link, command: int, params: tuple[float, ...], *, router: MessageRouter,
             timeout_s: float = 1.5, retries: int = 3) -> None:
    """``COMMAND_LONG`` until its ``COMMAND_ACK`` (retransmitted, ``confirmation`` counting
    up as the spec asks): the ground station's sans-I/O `CommandTransfer`, which checks the
    ACK's source and command. Every message received meanwhile also goes to `router`'s
    listeners (the flight watch)."""
    transfer = CommandTransfer(target=link.target, command=command, params=params,
                               config=TransferConfig(timeout_s=timeout_s, max_retries=retries),
                               in_progress_is_done=True)
    run_on_link(transfer, link, router=router)


def _wait_for_flight(watch: FlightWatch, mission: Mission, *, timeout_s: float) -> bool:
    """Watch the link until the vehicle has flown the mission to its end (and, if landing,
    disarmed): `FlightWatch.mission_finished`, as `missionctl fly` judges a real vehicle.

    The watch has seen every message since before the arm command: at the demo's time
    scale the whole flight can pass while an unacknowledged MISSION_START is retried, and
    over a lossy link any one MISSION_ITEM_REACHED may be lost (a real vehicle sends each
    once), so the end is not judged from those alone."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if watch.mission_finished(mission):
            return True
        watch.pump(0.2)
    return watch.mission_finished(mission)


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


def _navigator_params(plan, profile: str, cruise_m_s: float, acceptance_m: float) -> dict:
    """The simulated autopilot's navigator parameters: those the tracking envelope holds for
    (the mission was built for a vehicle set up so), with the cruise speed and, on
    ArduCopter, the one WPNAV_RADIUS the builder asks for. Without an envelope: the firmware
    defaults (`FlightParams`)."""
    if plan.flown is None:
        return {}
    try:
        envelope = load_envelope(profile)
    except MissionError:
        return {}
    return _NAVIGATOR_PARAMS[profile](dict(envelope.params), cruise_m_s, acceptance_m)


def _arducopter_params(params: dict, cruise_m_s: float, acceptance_m: float) -> dict:
    params.update(WPNAV_SPEED=cruise_m_s * 100.0, WPNAV_RADIUS=acceptance_m * 100.0)
    return {"arducopter": ArduCopterParams.from_params(params)}


def _px4_params(params: dict, cruise_m_s: float, acceptance_m: float) -> dict:
    params.update(MPC_XY_CRUISE=cruise_m_s)
    return {"px4": PX4Params.from_params(params)}


_NAVIGATOR_PARAMS = {"ardupilot": _arducopter_params, "px4": _px4_params}


def run_demo(
    scenario: Scenario,
    out_dir: str | os.PathLike,
    *,
    time_scale: float = 25.0,
    progress: Callable[[int, int], None] | None = None,
    check: bool = True,
    flight_envelope: str = "measured",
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
    flight_envelope : {"measured", "none"}
        As `plan_scenario`.

    Raises
    ------
    planner.PlannerError, missions.MissionError, BridgeError
        As `plan_scenario` and the transfers; `FlightCheckError` when `check` fails.
    """
    plan = plan_scenario(scenario, out_dir, figure=False, flight_envelope=flight_envelope)
    comparisons = tuple(compare_mode(plan.scenario, mode, grid=plan.grid)
                        for mode in scenario.compare_modes if mode != scenario.mode)
    profile = scenario.profile
    radii = [item.param2 for item in plan.mission.items
             if item.command == Command.NAV_WAYPOINT and item.param2 > 0.01]
    # An operator flying this on ArduPilot sets WPNAV_RADIUS to the safe value the builder
    # reports (the smallest corner slack); PX4 uses each waypoint's own radius.
    acceptance = min(radii) if radii else 1.0
    home = plan.mission.planned_home
    assert home is not None  # the builder always plans from a home
    simulator = FlightSimulator(
        home=home,
        params=FlightParams(
            profile=profile,
            cruise_speed_m_s=scenario.drone.cruise_speed_m_s,
            max_speed_m_s=max(scenario.drone.cruise_speed_m_s, 1.0) * 2.0,
            max_accel_m_s2=scenario.drone.max_accel_m_s2,
            acceptance_radius_m=acceptance,
            time_scale=time_scale,
            **_navigator_params(plan, profile, scenario.drone.cruise_speed_m_s, acceptance),
        ),
    )
    link_settings = scenario.link
    key = load_key(link_settings.signing_key) if link_settings.signing_key else None
    faults = fault_kwargs(link_settings.loss, link_settings.dup, link_settings.reorder,
                           link_settings.corrupt, link_settings.latency_ms, link_settings.seed)
    vehicle = SimulatedVehicle(profile=profile, listen="127.0.0.1:0", vehicle=simulator,
                       signing_key=key, capacity=link_settings.capacity, faults=faults,
                       heartbeat_hz=5.0)
    with vehicle:
        url = f"udpout:127.0.0.1:{vehicle.port}"
        with open_link(url, signing_key=key, timeout_s=link_settings.timeout_s) as link:
            # The firmware is detected from the autopilot's heartbeat, as for a real vehicle.
            upload = upload_mission(link, plan.mission, verify=True, progress=progress)
            started = time.monotonic()
            # Judged from the telemetry over the link, as a ground station would: watched from
            # before the arm command on.
            watch = FlightWatch(link, time.monotonic)
            router = MessageRouter(target=link.target,
                                   listeners=[lambda message, _now: watch.observe(message)])
            _command(link, 400, (1.0,), router=router)  # MAV_CMD_COMPONENT_ARM_DISARM: arm
            # Accepted: armed now, even if no HEARTBEAT says so before the end (at --speedup
            # 200 the whole flight can pass between two of the vehicle's heartbeats).
            watch.armed = watch.was_armed = True
            # MAV_CMD_MISSION_START: from the current item
            _command(link, 300, (0.0, 0.0), router=router)
            budget = _estimated_flight_s(plan) * 3.0 / time_scale + 10.0
            finished = _wait_for_flight(watch, plan.mission, timeout_s=budget)
            reached = tuple(watch.reached)
            wall = time.monotonic() - started
    trajectory = simulator.trajectory()
    if len(trajectory) == 0:
        raise FlightCheckError("the simulated vehicle never flew", reason="unfinished")
    flown = trajectory_clearance(trajectory, plan.grid, plan.georef, edge=scenario.edge)
    cells = np.asarray(plan.georef.geodetic_to_cell(trajectory.lat_deg, trajectory.lon_deg))
    figure = draw_plan(
        plan.inflated, plan.path, Path(out_dir) / f"{scenario.name}_flight.png", scenario,
        trajectory_xy=cells.reshape(-1, 2), legs=plan.legs,
        lowest=(*flown.at_xy, flown.min_clearance_m) if math.isfinite(flown.min_clearance_m)
        else None, site=plan.site,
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
        max_deviation_m=max_deviation_m(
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
        site_clearance_m=None if plan.site is None else plan.site.polygon_clearance_m(
            trajectory.lat_deg, trajectory.lon_deg),
        flown_cells=cells.reshape(-1, 2),
    )
    if check:
        report.check()
    return report
