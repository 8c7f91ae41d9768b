"""Planned grid paths -> a geo-referenced waypoint mission for PX4 or ArduPilot.

Mission layout (PX4 numbering; ArduPilot gets the home placeholder at seq 0 and the rest
shifted by one, see `missions.mission`)::

    0  NAV_TAKEOFF        at the start, takeoff altitude          current = 1
    1  DO_CHANGE_SPEED    p1 = 1 (ground), p2 = m/s, p3 = -1      frame MISSION
    2+ NAV_WAYPOINT       one per reduced waypoint after the start, p2 = acceptance radius
    n  end action         NAV_LAND at the goal | NAV_RETURN_TO_LAUNCH | NAV_LOITER_UNLIM

Acceptance radius rule: a vehicle switches to the next waypoint as soon as it is inside the
acceptance radius R, so it cuts the corner. R is never larger than the slack at that corner,
``clearance - r`` over the waypoint and the adjacent segments (see
`missions._clearance.corner_slack_m`), so a vehicle that turns anywhere inside R still keeps
its body clear; then it is clamped to ``[min_acceptance_radius_m, max_acceptance_radius_m]``
and every clamp that could matter is reported in `Mission.notes`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

import planner
from missions._clearance import corner_slack_m
from missions.envelope import envelope_path, load_envelope
from missions.errors import MissionValueError
from missions.firmware import profile_of
from missions.flown import (
    FlownPlan,
    goal_window_m,
    plan_flown,
    route_tail,
    split_tight_segments,
    steady_corner_splits,
)
from missions.geofence import build_geofence
from missions.georef import GeoReference
from missions.mission import FIRMWARES, HomePosition, Mission
from missions.model import (
    Action,
    ChangeSpeed,
    Land,
    LoiterUnlimited,
    ReturnToLaunch,
    Takeoff,
    Waypoint,
    deg_to_e7,
    e7_to_deg,
    to_item,
)
from planner.clearance import point_clearance_m, segment_clearance_m

__all__ = [
    "END_ACTIONS",
    "FENCE_MODES",
    "FlightSettings",
    "build_mission",
    "build_mission_flown",
    "plan_legs",
]

END_ACTIONS = ("land", "rtl", "loiter")
FENCE_MODES = ("none", "boundary", "obstacles")
# PX4 ignores param2 <= 0.01 m and uses NAV_ACC_RAD instead (navigator mission_block.cpp).
_PX4_IGNORED_RADIUS_M = 0.01
# ArduCopter's WPNAV_RADIUS range is 5..1000 cm (AC_WPNav parameter table).
_ARDUCOPTER_MIN_WPNAV_RADIUS_CM = 5


def _number(name: str, value: object, *, positive: bool = False, allow_none: bool = False):
    if value is None and allow_none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise MissionValueError(f"FlightSettings.{name} must be a finite number, got {value!r}")
    if value < 0 or (positive and value == 0):
        raise MissionValueError(
            f"FlightSettings.{name} must be {'> 0' if positive else '>= 0'}, got {value}"
        )
    return float(value)


@dataclass(frozen=True, kw_only=True)
class FlightSettings:
    """How to fly a planned route.

    Parameters
    ----------
    cruise_alt_m : float
        Waypoint altitude relative to home (MAV_FRAME_GLOBAL_RELATIVE_ALT).
    cruise_speed_m_s : float
        Ground speed sent with DO_CHANGE_SPEED.
    firmware : {"px4", "ardupilot"}
    end_action : {"land", "rtl", "loiter"}
        What to do at the final goal. ``rtl`` flies straight home at the vehicle's RTL
        altitude, not along the route.
    hold_s : float
        Hold time at each intermediate goal of a multi-leg route (0: fly through).
    takeoff_alt_m : float or None
        Takeoff altitude relative to home; `cruise_alt_m` when None.
    min_acceptance_radius_m, max_acceptance_radius_m : float
        Range the per-waypoint acceptance radius is clamped to; the minimum must exceed
        0.01 m (PX4 treats smaller values as "use NAV_ACC_RAD").
    fence : {"none", "boundary", "obstacles"}
        Geofence to attach: none, the map boundary, or the boundary plus exclusion
        polygons around large obstacles.
    envelope : {"auto", "none"}
        ``auto`` (what `missionctl plan` / `demo` / `fly` use): fly the route under the
        firmware's measured tracking envelope (`missions.flown`): approach and exit waypoints
        around tight places, per-leg speeds, acceptance radii and stops that keep the flown
        clearance >= r, or refuse (`FlownClearanceError`). Without a measured envelope for
        the firmware the mission is built for the drawn route and says so in a WARNING note.
        ``none`` (the library default): the drawn route only (acceptance radius = corner
        slack), with no claim about the flown track.
    """

    cruise_alt_m: float
    cruise_speed_m_s: float
    firmware: str = "px4"
    end_action: str = "land"
    hold_s: float = 0.0
    takeoff_alt_m: float | None = None
    min_acceptance_radius_m: float = 0.1
    max_acceptance_radius_m: float = 5.0
    fence: str = "boundary"
    envelope: str = "none"

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "cruise_alt_m", _number("cruise_alt_m", self.cruise_alt_m, positive=True)
        )
        object.__setattr__(
            self,
            "cruise_speed_m_s",
            _number("cruise_speed_m_s", self.cruise_speed_m_s, positive=True),
        )
        object.__setattr__(self, "hold_s", _number("hold_s", self.hold_s))
        object.__setattr__(
            self,
            "takeoff_alt_m",
            _number("takeoff_alt_m", self.takeoff_alt_m, positive=True, allow_none=True),
        )
        low = _number("min_acceptance_radius_m", self.min_acceptance_radius_m, positive=True)
        high = _number("max_acceptance_radius_m", self.max_acceptance_radius_m, positive=True)
        if low <= _PX4_IGNORED_RADIUS_M:
            raise MissionValueError(
                f"min_acceptance_radius_m must be > {_PX4_IGNORED_RADIUS_M} m: PX4 replaces "
                "smaller acceptance radii with NAV_ACC_RAD"
            )
        if high < low:
            raise MissionValueError(
                f"max_acceptance_radius_m {high} is below min_acceptance_radius_m {low}"
            )
        object.__setattr__(self, "min_acceptance_radius_m", low)
        object.__setattr__(self, "max_acceptance_radius_m", high)
        if self.firmware not in FIRMWARES:
            raise MissionValueError(f"firmware must be one of {FIRMWARES}, got {self.firmware!r}")
        if self.end_action not in END_ACTIONS:
            raise MissionValueError(
                f"end_action must be one of {END_ACTIONS}, got {self.end_action!r}"
            )
        if self.fence not in FENCE_MODES:
            raise MissionValueError(f"fence must be one of {FENCE_MODES}, got {self.fence!r}")
        if self.envelope not in ("auto", "none"):
            raise MissionValueError(f"envelope must be 'auto' or 'none', got {self.envelope!r}")

    @property
    def effective_takeoff_alt_m(self) -> float:
        """Takeoff altitude actually used."""
        return self.cruise_alt_m if self.takeoff_alt_m is None else self.takeoff_alt_m


def plan_legs(
    inflated: planner.InflatedGrid,
    start: tuple[int, int],
    goals: Sequence[tuple[int, int]],
    *,
    progress: Callable[[float], None] | None = None,
) -> tuple[planner.GridPath, ...]:
    """Plan start -> g1 -> g2 ... leg by leg on the same inflated grid.

    `progress`, if given, is called with the fraction of the legs planned after each one.

    Raises the planner's errors (`planner.NoPathError`, `planner.EndpointError`) for the
    first leg that fails; they name that leg's start and goal.
    """
    targets = [(int(g[0]), int(g[1])) for g in goals]
    if not targets:
        raise MissionValueError("plan_legs needs at least one goal")
    legs = []
    here = (int(start[0]), int(start[1]))
    for goal in targets:
        legs.append(planner.plan_path(inflated, here, goal))
        here = goal
        if progress is not None:
            progress(len(legs) / len(targets))
    return tuple(legs)


def _join(paths: Sequence[planner.GridPath]) -> tuple[np.ndarray, list[int]]:
    """The flown polyline of all legs (no duplicate at the joins) and the indices of the
    intermediate goals in it."""
    points = [np.asarray(paths[0].waypoints, dtype=np.float64).reshape(-1, 2)]
    joins = []
    for number, path in enumerate(paths[1:], start=2):
        wp = np.asarray(path.waypoints, dtype=np.float64).reshape(-1, 2)
        if not np.allclose(wp[0], points[-1][-1], rtol=0, atol=1e-9):
            raise MissionValueError(
                f"leg {number} starts at {tuple(wp[0])} but leg {number - 1} ends at "
                f"{tuple(points[-1][-1])}"
            )
        joins.append(sum(len(p) for p in points) - 1)
        points.append(wp[1:])
    return np.concatenate(points), joins


def build_mission(
    path_or_paths: planner.GridPath | Sequence[planner.GridPath],
    inflated: planner.InflatedGrid,
    georef: GeoReference,
    drone: planner.DroneSpec,
    settings: FlightSettings,
) -> Mission:
    """Turn one planned path, or consecutive legs, into a `Mission` (see
    `build_mission_flown`, which also returns the choices made under the envelope)."""
    return build_mission_flown(path_or_paths, inflated, georef, drone, settings)[0]


def build_mission_flown(
    path_or_paths: planner.GridPath | Sequence[planner.GridPath],
    inflated: planner.InflatedGrid,
    georef: GeoReference,
    drone: planner.DroneSpec,
    settings: FlightSettings,
) -> tuple[Mission, FlownPlan | None]:
    """Turn one planned path, or consecutive legs, into a `Mission`.

    Parameters
    ----------
    path_or_paths : GridPath or sequence of GridPath
        Legs must chain: each starts where the previous ends.
    inflated : InflatedGrid
        The grid the paths were planned on (its clearance sets the acceptance radii).
    georef : GeoReference
        Must describe the same grid (same resolution and height).
    drone : DroneSpec
    settings : FlightSettings

    Returns
    -------
    Mission
        Numbered for ``settings.firmware``; `Mission.notes` says which acceptance radii
        were clamped and, for ArduPilot, the largest safe WPNAV_RADIUS.
    FlownPlan or None
        The speeds, radii and stops chosen under the firmware's tracking envelope and the
        worst-case flown clearance; None when the mission is for the drawn route only.

    Raises
    ------
    FlownClearanceError
        Under the envelope no speed, radius or stop keeps clearance >= r somewhere.
    """
    paths = [path_or_paths] if isinstance(path_or_paths, planner.GridPath) else list(path_or_paths)
    if not paths:
        raise MissionValueError("build_mission needs at least one path")
    grid = inflated.grid
    for number, path in enumerate(paths, start=1):
        if not math.isclose(path.resolution_m, georef.resolution_m, rel_tol=1e-9):
            raise MissionValueError(
                f"leg {number} was planned at {path.resolution_m} m/cell, georef says "
                f"{georef.resolution_m}"
            )
        if len(path.waypoints) == 0:
            raise MissionValueError(f"leg {number} has no waypoints")
    if not math.isclose(grid.resolution_m, georef.resolution_m, rel_tol=1e-9):
        raise MissionValueError(
            f"the grid is {grid.resolution_m} m/cell, georef says {georef.resolution_m}"
        )
    if georef.map_height_cells != grid.height:
        raise MissionValueError(
            f"georef.map_height_cells={georef.map_height_cells} but the grid has {grid.height} rows"
        )

    polyline, joins = _join(paths)
    if settings.envelope == "auto" and envelope_path(settings.firmware) is not None:
        polyline, joins = _split_tight(polyline, joins, inflated, drone, settings)
    # A boundary fence is an obstacle for the vehicle's centre: corners near the map edge
    # must not be cut across it.
    fence_box = (grid.width, grid.height) if settings.fence != "none" else None
    notes: list[str] = []

    flown = _flown_plan(polyline, joins, inflated, drone, settings, fence_box)
    for _ in range(3):
        # Each corner at one speed over its window, as the envelope measured it.
        if flown is None:
            break
        window = goal_window_m(settings.cruise_speed_m_s) / grid.resolution_m
        split, origin = steady_corner_splits(polyline, flown.segment_speed_m_s, window)
        if len(split) == len(polyline):
            break
        where = {int(o): i for i, o in enumerate(origin) if o >= 0}
        polyline, joins = split, [where[j] for j in joins]
        flown = _flown_plan(polyline, joins, inflated, drone, settings, fence_box)
    lat, lon = georef.cell_to_geodetic(polyline)
    slack = corner_slack_m(inflated, polyline, drone.radius_m, fence_box)
    if flown is None and settings.envelope == "auto":
        notes.append(
            f"WARNING no tracking envelope is measured for {settings.firmware} "
            "(missions/envelopes): the clearance shown is for the drawn route only; the "
            "flown track may come closer (ArduCopter was seen cutting corners by 0.1-0.3 m at "
            "3 m/s and 1.2-1.8 m at 10 m/s): fly slowly and keep a wider margin"
        )
    actions: list[Action] = [
        Takeoff(
            lat_deg=float(lat[0]), lon_deg=float(lon[0]), alt_m=settings.effective_takeoff_alt_m
        ),
        ChangeSpeed(
            speed_m_s=settings.cruise_speed_m_s if flown is None
            else float(flown.segment_speed_m_s[0])
        ),
    ]
    first_waypoint_seq = len(actions)
    # Whole centimetres, rounded down: readable in a GCS and never above the slack.
    radii = np.clip(
        np.floor(slack * 100.0) / 100.0,
        settings.min_acceptance_radius_m,
        settings.max_acceptance_radius_m,
    )
    if flown is not None:
        radii = flown.acceptance_radius_m
    for index in range(1, len(polyline)):
        hold = settings.hold_s if index in joins else 0.0
        if flown is not None and flown.hold[index] and index < len(polyline) - 1:
            hold = max(hold, flown.hold_s)
        actions.append(
            Waypoint(
                lat_deg=float(lat[index]),
                lon_deg=float(lon[index]),
                alt_m=settings.cruise_alt_m,
                acceptance_radius_m=float(radii[index]),
                hold_s=hold,
            )
        )
        if flown is not None and index < len(polyline) - 1:
            speed = float(flown.segment_speed_m_s[index])
            if speed != float(flown.segment_speed_m_s[index - 1]):
                # Slow down before a tight place, speed up again after it.
                actions.append(ChangeSpeed(speed_m_s=speed))
    goal_lat, goal_lon = float(lat[-1]), float(lon[-1])
    if settings.end_action == "land":
        actions.append(Land(lat_deg=goal_lat, lon_deg=goal_lon))
    elif settings.end_action == "loiter":
        # ArduPilot's AP_Mission::sanity_check_params refuses a NaN param4 on LOITER_UNLIM
        # (MAV_MISSION_INVALID_PARAM4) and does not store the yaw anyway: write 0 there.
        # PX4 keeps NaN, which means "keep the current heading".
        loiter_yaw = 0.0 if profile_of(settings.firmware).nan_params_refused else None
        actions.append(
            LoiterUnlimited(
                lat_deg=goal_lat,
                lon_deg=goal_lon,
                alt_m=settings.cruise_alt_m,
                yaw_deg=loiter_yaw,
            )
        )
    else:
        actions.append(ReturnToLaunch())
        notes.append(
            "end action RTL: the vehicle returns in a straight line at its RTL altitude "
            "(PX4 RTL_RETURN_ALT, ArduPilot RTL_ALT), NOT along the planned route: make sure "
            "that altitude clears every obstacle"
        )
    items = tuple(to_item(a, seq=i, current=int(i == 0)) for i, a in enumerate(actions))
    notes.append(
        "start the mission with the vehicle on the ground at the planned home (the start "
        "cell): the route is only checked from there"
    )

    # Notes name items as the vehicle will number them (ArduPilot: home at seq 0).
    seq_shift = profile_of(settings.firmware).first_real_seq
    if flown is None:
        notes += _radius_notes(slack, radii, settings, first_waypoint_seq + seq_shift)
    else:
        notes += _flown_notes(flown, polyline, drone)
    if profile_of(settings.firmware).home_row:  # ArduPilot
        notes += _ardupilot_notes(slack, settings, flown)
    fence: tuple = ()
    if settings.fence != "none":
        geofence = build_geofence(
            grid.blocked,
            georef,
            radius_m=drone.radius_m,
            exclusions=settings.fence == "obstacles",
            obstacle_labels=inflated.obstacle_labels,
            # What is flown: the route, and for RTL the straight line home.
            route_xy=[polyline, polyline[[-1, 0]]] if settings.end_action == "rtl" else [polyline],
            clearance_m=drone.inflation_m,
        )
        fence = geofence.items
        notes += geofence.notes
    home = HomePosition(
        # Quantised like every item, so the home placeholder, the .plan home and the
        # takeoff item agree to the last digit in every format.
        lat_deg=e7_to_deg(deg_to_e7(float(lat[0]))),
        lon_deg=e7_to_deg(deg_to_e7(float(lon[0]))),
        alt_amsl_m=georef.home_alt_amsl_m,
    )
    mission = Mission(
        items=items,
        fence=fence,
        firmware="px4",
        planned_home=home,
        cruise_speed_m_s=settings.cruise_speed_m_s,
        hover_speed_m_s=settings.cruise_speed_m_s,
        notes=tuple(notes),
    )
    return mission.for_firmware(settings.firmware), flown


def _fence_distance_m(points, box: tuple[int, int], resolution_m: float) -> np.ndarray:
    """Distance of each point (cells) from the edge of the map rectangle ``box`` (width,
    height), metres: how far the centre is inside the inclusion fence."""
    width, height = box
    x, y = points[:, 0], points[:, 1]
    edge = np.minimum(np.minimum(x + 0.5, width - 0.5 - x), np.minimum(y + 0.5, height - 0.5 - y))
    return edge * resolution_m


def _split_tight(polyline, joins, inflated, drone, settings):
    """Approach / exit waypoints around tight places on straight segments (`missions.flown`)."""
    envelope = load_envelope(settings.firmware)
    grid = inflated.grid
    fence = settings.fence != "none"

    def slack(points):
        value = point_clearance_m(inflated, points) - drone.radius_m
        if fence:
            box = (grid.width, grid.height)
            value = np.minimum(value, _fence_distance_m(points, box, grid.resolution_m))
        return value

    new, origin = split_tight_segments(
        polyline, slack, resolution_m=grid.resolution_m,
        cruise_speed_m_s=settings.cruise_speed_m_s, envelope=envelope,
    )  # fmt: skip
    where = {int(o): i for i, o in enumerate(origin) if o >= 0}
    return new, [where[j] for j in joins]


def _flown_plan(polyline, joins, inflated, drone, settings, fence_box) -> FlownPlan | None:
    """Speeds, radii and stops under the firmware's envelope; None without one."""
    if settings.envelope == "none" or envelope_path(settings.firmware) is None:
        return None
    envelope = load_envelope(settings.firmware)
    res = inflated.grid.resolution_m
    clear = np.array(
        [segment_clearance_m(inflated, polyline[j], polyline[j + 1])
         for j in range(len(polyline) - 1)],
        dtype=np.float64,
    )  # fmt: skip
    fence_m = None
    if fence_box is not None:
        # The centre stays inside the map rectangle (the inclusion fence): linear along a
        # segment, so its ends bound it.
        edge = _fence_distance_m(polyline, fence_box, res)
        fence_m = np.minimum(edge[:-1], edge[1:])
    stops = np.zeros(len(polyline), dtype=bool)
    if settings.hold_s > 0:
        stops[list(joins)] = True
    # Where the vehicle brakes to the goal: the route's last window only (a segment's own
    # minimum may lie far from the goal, at a door it left long before).
    tail = route_tail(polyline, goal_window_m(settings.cruise_speed_m_s) / res)
    goal_slack = min(segment_clearance_m(inflated, a, b) for a, b in tail) - drone.radius_m
    if fence_box is not None:
        ends = np.array([p for seg in tail for p in seg])
        goal_slack = min(goal_slack, float(_fence_distance_m(ends, fence_box, res).min()))
    return plan_flown(
        polyline, clear, resolution_m=res, radius_m=drone.radius_m,
        cruise_speed_m_s=settings.cruise_speed_m_s, envelope=envelope,
        single_radius=not profile_of(settings.firmware).item_acceptance_radius, stops=stops,
        segment_fence_m=fence_m, goal_window_slack_m=goal_slack,
    )  # fmt: skip


def _flown_notes(flown: FlownPlan, polyline, drone) -> list[str]:
    speeds = sorted({float(s) for s in flown.segment_speed_m_s})
    stops = int(np.count_nonzero(flown.hold[1:-1]))
    x, y = flown.worst_at_xy
    return [
        f"flown under the tracking envelope of {flown.envelope_version}: leg speeds "
        + "/".join(f"{s:g}" for s in speeds) + " m/s (DO_CHANGE_SPEED before a tight place, "
        f"back up after it), {stops} stop(s) of {flown.hold_s:g} s at tight corners, "
        "acceptance radii "
        + "/".join(f"{r:g}" for r in sorted({float(r) for r in flown.acceptance_radius_m[1:]}))
        + " m",
        f"worst-case flown clearance under the envelope {flown.worst_clearance_m:.3f} m at "
        f"cell ({x:g}, {y:g}) (drone radius {drone.radius_m:g} m)",
    ]


def _radius_notes(slack, radii, settings, first_seq) -> list[str]:
    """Per-waypoint clamps; `first_seq` is the seq of the first NAV_WAYPOINT."""
    notes: list[str] = []
    corners = slack[1:]
    if len(corners) == 0:
        return notes
    notes.append(
        "acceptance radius per waypoint = corner slack (clearance - drone radius over the "
        "waypoint and its adjacent segments), clamped to "
        f"[{settings.min_acceptance_radius_m:g}, {settings.max_acceptance_radius_m:g}] m; "
        f"smallest slack {corners.min():.3f} m"
    )
    capped = int(np.count_nonzero(corners > settings.max_acceptance_radius_m))
    if capped:
        notes.append(
            f"{capped} acceptance radii capped at {settings.max_acceptance_radius_m:g} m "
            "(more slack than the cap)"
        )
    tight = np.flatnonzero(corners < settings.min_acceptance_radius_m)
    for index in tight.tolist():
        notes.append(
            f"WARNING waypoint seq {first_seq + index}: slack "
            f"{corners[index]:.3f} m is below the minimum acceptance radius "
            f"{radii[index + 1]:.3f} m; a vehicle switching at the edge of that radius may "
            f"come {radii[index + 1] - corners[index]:.3f} m closer to an obstacle than "
            "its radius allows"
        )
    return notes


def _ardupilot_notes(slack, settings, flown=None) -> list[str]:
    notes = []
    corners = slack[1:]
    speed_cm = round(settings.cruise_speed_m_s * 100)
    if flown is not None:
        notes.append(
            f"ArduCopter parameters this mission assumes: WPNAV_RADIUS "
            f"{round(float(flown.acceptance_radius_m[-1]) * 100)} cm, WPNAV_SPEED {speed_cm} "
            "cm/s (the envelope was measured with them)"
        )
    if len(corners) and flown is None:
        # ArduCopter ignores NAV_WAYPOINT p2: one radius, WPNAV_RADIUS (cm), for all corners.
        safe_cm = max(math.floor(float(corners.min()) * 100.0), 0)
        notes.append(
            "ArduPilot ignores per-waypoint acceptance radii and uses WPNAV_RADIUS for every "
            f"waypoint: set WPNAV_RADIUS <= {safe_cm} cm for this route (smallest corner "
            f"slack {corners.min():.3f} m)"
        )
        if safe_cm < _ARDUCOPTER_MIN_WPNAV_RADIUS_CM:
            notes.append(
                f"WARNING ArduCopter's smallest WPNAV_RADIUS is "
                f"{_ARDUCOPTER_MIN_WPNAV_RADIUS_CM} cm, more than this route's safe "
                f"{safe_cm} cm: widen the safety margin or fly it with PX4"
            )
    if flown is None:
        notes.append(
            f"ArduCopter parameters this mission assumes: WPNAV_SPEED {speed_cm} cm/s (the "
            "DO_CHANGE_SPEED value) and the WPNAV_RADIUS above"
        )
    if settings.hold_s and not float(settings.hold_s).is_integer():
        notes.append(
            f"ArduCopter holds whole seconds only: hold {settings.hold_s:g} s is flown as "
            f"{int(settings.hold_s)} s"
        )
    notes.append(
        "ArduPilot uses only the speed value of DO_CHANGE_SPEED (p2); the speed type and "
        "throttle are ignored"
    )
    return notes
