"""Plan a scenario and fly it on an external vehicle (``missionctl fly``).

Part of `missionctl.pipeline`. The vehicle is whatever answers at the connection string: a
real PX4 / ArduPilot SITL or an aircraft. The plan is uploaded (verified by readback), flown
with `mavlink_bridge.external_flight.fly_uploaded_mission`, and the vehicle's own
GLOBAL_POSITION_INT track is measured against the map's real obstacles.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

from mavlink_bridge.client import MissionClient
from mavlink_bridge.errors import FlightCheckError
from mavlink_bridge.external_flight import ExternalFlight, fly_uploaded_mission
from missionctl._flight_check import trajectory_clearance
from missionctl._plan_files import PlanResult, plan_scenario
from missionctl._transfers import open_link
from missions.firmware import ARDUPILOT, profile_of
from missions.items import Command
from missions.scenario import Scenario


@dataclass(frozen=True, kw_only=True)
class FlyReport:
    """A planned mission flown on an external vehicle, and its flown clearance."""

    plan: PlanResult
    url: str
    firmware: str
    verified: bool
    flight: ExternalFlight
    flown_min_clearance_m: float
    clearance_at_xy: tuple[float, float]
    params: dict[str, float] = field(default_factory=dict)

    @property
    def radius_m(self) -> float:
        return float(self.plan.scenario.drone.radius_m)

    def check(self) -> None:
        """`FlightCheckError` unless the flight finished with clearance >= the drone radius."""
        if not self.flight.finished:
            raise FlightCheckError(
                f"the flight did not finish: items reached {list(self.flight.reached)}",
                reason="unfinished",
            )
        if self.flown_min_clearance_m < self.radius_m:
            x, y = self.clearance_at_xy
            raise FlightCheckError(
                f"FLOWN CLEARANCE {self.flown_min_clearance_m:.3f} m IS BELOW THE DRONE RADIUS "
                f"{self.radius_m:g} m near cell ({x:.1f}, {y:.1f})",
                reason="clearance",
                clearance_m=self.flown_min_clearance_m,
                radius_m=self.radius_m,
                at_xy=self.clearance_at_xy,
            )

    def as_dict(self) -> dict:
        return {
            "scenario": self.plan.scenario.name,
            "url": self.url,
            "firmware": self.firmware,
            "verified": self.verified,
            "params": dict(self.params),
            "finished": self.flight.finished,
            "reached": list(self.flight.reached),
            "flight_seconds": round(self.flight.seconds, 3),
            "samples": len(self.flight.trajectory),
            "flown_length_m": round(self.flight.trajectory.horizontal_length_m, 3),
            "planned_min_clearance_m": round(self.plan.path.min_clearance_m, 4),
            "flown_min_clearance_m": round(self.flown_min_clearance_m, 4),
            "clearance_at_xy": list(self.clearance_at_xy),
            "drone_radius_m": self.radius_m,
        }

    def summary_lines(self) -> list[str]:
        d = self.as_dict()
        return [
            f"flew {d['scenario']} on {self.firmware} at {self.url}: "
            f"{'finished' if self.flight.finished else 'NOT finished'}, "
            f"{d['flown_length_m']:.1f} m in {d['flight_seconds']:.0f} s, {d['samples']} samples",
            f"planned min clearance {d['planned_min_clearance_m']:.3f} m, "
            f"FLOWN min clearance {d['flown_min_clearance_m']:.3f} m at cell "
            f"({self.clearance_at_xy[0]:.1f}, {self.clearance_at_xy[1]:.1f}), "
            f"drone radius {self.radius_m:g} m",
        ] + ([f"parameters set: {self.params}"] if self.params else [])


def ardupilot_params(plan: PlanResult) -> dict[str, float]:
    """WPNAV_RADIUS (cm) = the smallest per-waypoint acceptance radius the plan asks for:
    ArduCopter ignores per-waypoint radii, so the mission notes tell an operator to set it."""
    radii = [
        item.param2
        for item in plan.mission.items
        if item.command == Command.NAV_WAYPOINT and item.param2 > 0.01
    ]
    return {"WPNAV_RADIUS": max(5.0, round(min(radii) * 100))} if radii else {}


def fly_scenario(
    scenario: Scenario,
    out_dir: str | os.PathLike | None,
    *,
    connect: str,
    signing_key: str | bytes | None = None,
    timeout_s: float = 10.0,
    params: Mapping[str, float] | None = None,
    flight_timeout_s: float = 900.0,
    progress: Callable[[int, int], None] | None = None,
    flight_envelope: str = "measured",
) -> FlyReport:
    """Plan `scenario`, upload it to the vehicle at `connect`, fly it, measure it.

    The vehicle must stand at the plan's home (the start cell): the route is checked from
    there. For ArduPilot, `ardupilot_params` are set unless `params` gives others.
    """
    with open_link(connect, signing_key=signing_key, timeout_s=timeout_s) as link:
        client = MissionClient(link)
        firmware = client.firmware
        # The mission is built for the vehicle that flies it, whatever the scenario names:
        # each firmware has its own tracking envelope, acceptance radius rules and storage.
        if profile_of(firmware) is not profile_of(scenario.firmware):
            scenario = replace(scenario, firmware=profile_of(firmware).name)
        plan = plan_scenario(scenario, out_dir, figure=False, flight_envelope=flight_envelope)
        upload = client.upload(plan.mission, progress=progress)
        sent = plan.mission.for_upload(firmware)
        chosen = dict(params) if params is not None else (
            ardupilot_params(plan) if profile_of(firmware) is ARDUPILOT else {}
        )
        flight = fly_uploaded_mission(
            link, sent, firmware=firmware, params=chosen, flight_timeout_s=flight_timeout_s
        )
    if len(flight.trajectory) == 0:
        raise FlightCheckError("the vehicle reported no position while armed", reason="unfinished")
    flown = trajectory_clearance(flight.trajectory, plan.grid, plan.georef, edge=scenario.edge)
    return FlyReport(
        plan=plan,
        url=connect,
        firmware=firmware,
        verified=upload.verified,
        flight=flight,
        flown_min_clearance_m=flown.min_clearance_m,
        clearance_at_xy=flown.at_xy,
        params=chosen,
    )
