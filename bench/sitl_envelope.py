"""The tracking envelope of a firmware, measured from the tracks `bench/sitl_tracks.py` recorded.

Reads ``tests/data/tracks/<firmware>_turns_*.json`` (and ``_small_radius_*``, ``_wall_door_*``)
and writes ``missions/envelopes/px4-1.15.2.json`` (``--firmware px4``, the default) or
``missions/envelopes/arducopter-<version>.json`` (``--firmware ardupilot``, e.g.
``arducopter-4.7.0-dev.json``): per (speed, turn angle, acceptance radius; for ArduCopter the
radius is ``WPNAV_RADIUS``, which governs every corner whatever the item's param2)

- ``outside_m``: the furthest the vehicle went outside the planned corner (overshoot: on the
  side away from the turn's centre), measured as the distance from the planned two-leg polyline;
- ``inside_m``: the furthest it cut inside the corner (towards the turn's centre);
- ``closest_to_corner_m``: how close it passed to the corner waypoint;
- ``offset_next_leg_m``: the signed lateral offset from the next leg a quarter of the leg
  after the corner (+ = outside), and ``max_offset_next_leg_m`` the largest |offset| between a
  quarter and a half of the next leg (what is carried into it).

Which flights measure the firmware (README "Tracking envelope on PX4 SITL"): PX4's SIH steps
its physics in lockstep with PX4's work queues, but the navigator, commander and MAVLink run as
their own threads on the wall clock; on a loaded machine at full speed they run late against
the simulated time (a 90-degree corner at 2 m/s stalled half a second: the track shows a step).
A track flown at full speed measures the firmware only when the machine's highest 1-minute load
average during the flight (``load_avg_1m_max``) is known and below `LOAD_LIMIT` (2.5 on this
2-core machine). A track flown slowed down (``PX4_SIM_SPEED_FACTOR`` <= `SLOWED_FACTOR`, 0.5:
two wall seconds per simulated second, the headroom those threads need) measures it at any
load. The others are kept in tests/data/tracks, listed in the envelope's ``excluded_tracks``
with the reason, and used for nothing. ArduCopter's SITL steps its physics with the firmware's
scheduler on simulated time: load slows it down but does not change what it flies, so every
ArduCopter track is used.

PX4 SIH flies differently every time (its GPS and IMU noise are drawn from rand() shared by
threads: flight-to-flight spread ~0.3 m at a corner), so a corner's value is a bound on the
next flight, not the worst flight so far: per (speed, turn, radius) cell over its flights,
``mean + t(0.995, df) * s * sqrt(1 + 1/n)`` (the one-sided 99.5 % prediction bound for one
more flight under a normal spread; held out, about 1 % of corners came above it), ``s`` pooled
over the cells flown at that speed (df = flights - cells), and never below the worst flight
(``corner_bounds``, ``hold_corner_bounds``; the straight-leg cross-track error the same way
per speed). ArduCopter's repeat flights differ by millimetres, so its bounds are its flights.

Each corner is measured in a window from half-way along its incoming leg to half-way along its
outgoing leg (legs are 12 m, or 4 s of flight when longer). Usage::

    python bench/sitl_envelope.py                       # PX4: the envelope, the table
    python bench/sitl_envelope.py --firmware ardupilot  # ArduCopter

Both also fly every recorded mission again on the loopback's simulated vehicle and write the
differences to ``bench/results/sitl_vs_loopback.json`` (one section per firmware).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
TRACKS = REPO / "tests" / "data" / "tracks"
ENVELOPES = REPO / "missions" / "envelopes"
VEHICLE = {
    "px4": "SIH quadrotor (sihsim_quadx), PX4 SITL, no wind",
    "ardupilot": "ArduCopter SITL (--model +, built-in multicopter physics), no wind",
}


def envelope_path(firmware: str, version: str) -> Path:
    """``px4-1.15.2.json`` / ``arducopter-4.7.0-dev.json`` from the recorded firmware version
    (``"PX4 1.15.2 (4817c061)"``, ``"ArduCopter 4.7.0 dev (90700977)"``)."""
    match = re.search(r"(\d+\.\d+\.\d+)(?: (dev|alpha|beta|rc))?", version)
    if match is None:
        raise ValueError(f"no version number in {version!r}")
    number = match.group(1) + (f"-{match.group(2)}" if match.group(2) else "")
    name = {"px4": "px4", "ardupilot": "arducopter"}[firmware]
    return ENVELOPES / f"{name}-{number}.json"


# A PX4 (SIH) flight at full speed measures the firmware below this 1-minute load average;
# one flown slowed down (PX4_SIM_SPEED_FACTOR <= SLOWED_FACTOR) at any load (module doc).
LOAD_LIMIT = 2.5
SLOWED_FACTOR = 0.5


def exclusion(doc: dict) -> str | None:
    """Why a track does not measure the firmware (module doc), or None when it does."""
    if doc["firmware"] != "px4":
        return None
    if doc.get("px4_sim_speed_factor", 1.0) <= SLOWED_FACTOR + 1e-9:
        return None
    load = doc.get("load_avg_1m_max")
    if load is None:
        return "load not recorded (flown before sitl_tracks.py recorded it)"
    if load >= LOAD_LIMIT:
        return f"load {load:g} >= {LOAD_LIMIT:g} during the flight (SIH starved)"
    return None


# The envelope's value for a corner is a bound on the next flight, not the worst flight so
# far (module doc): mean + t * s * sqrt(1 + 1/n), the one-sided prediction bound at this
# quantile, s pooled over the cells flown at one speed; never below the worst flight. 0.995,
# not 0.99: held out (`held_out_check`), 4 of 120 PX4 corners came above their 0.99 bound
# (the spread has heavier tails than a normal one), 1 of 120 above the 0.995 one.
BOUND_QUANTILE = 0.995
BOUND_METRICS = ("outside_m", "inside_m", "max_offset_next_leg_m")


def _prediction_bound(values: list[float], mean: float, sd: float | None, df: int) -> float:
    if sd is None or df < 1:
        return max(values)  # no repeated flight anywhere at this speed: the one flight
    from scipy import stats

    t = float(stats.t.ppf(BOUND_QUANTILE, df))
    return max(max(values), mean + t * sd * math.sqrt(1.0 + 1.0 / len(values)))


def corner_bounds(entries: list[dict]) -> list[dict]:
    """Per (speed, turn, radius) cell: flights, mean, pooled sd and bound of each metric.

    A cell whose (speed, radius) pair missed a corner on any flight is marked ``missed``
    (the envelope does not use it)."""
    cells: dict[tuple[float, float, float], list[dict]] = {}
    for e in entries:
        key = (e["speed_m_s"], float(round(e["turn_deg"])), e["acceptance_radius_m"])
        cells.setdefault(key, []).append(e)
    missed = {(e["speed_m_s"], e["acceptance_radius_m"]) for e in entries if e.get("missed")}
    pooled: dict[tuple[float, str], tuple[float | None, int]] = {}
    for speed in sorted({k[0] for k in cells}):
        for metric in BOUND_METRICS:
            squares, df = 0.0, 0
            for key, flights in cells.items():
                if key[0] != speed or len(flights) < 2:
                    continue
                values = np.array([f[metric] for f in flights])
                squares += float(((values - values.mean()) ** 2).sum())
                df += len(values) - 1
            pooled[(speed, metric)] = (math.sqrt(squares / df) if df else None, df)
    out = []
    for (speed, turn, radius), flights in sorted(cells.items()):
        row: dict = {"speed_m_s": speed, "turn_deg": turn, "acceptance_radius_m": radius,
                     "flights": len(flights), "missed": (speed, radius) in missed}  # fmt: skip
        for metric in BOUND_METRICS:
            values = [float(f[metric]) for f in flights]
            mean = float(np.mean(values))
            sd, df = pooled[(speed, metric)]
            row[metric] = round(_prediction_bound(values, mean, sd, df), 3)
            row[f"{metric[:-2]}_mean_m"] = round(mean, 3)
            row[f"{metric[:-2]}_max_m"] = round(max(values), 3)
            row[f"{metric[:-2]}_pooled_sd_m"] = None if sd is None else round(sd, 3)
            row[f"{metric[:-2]}_df"] = df
        out.append(row)
    return out


def held_out_check(entries: list[dict]) -> dict:
    """Each flight's corners against the bounds built from the other flights: how often the
    worst of the three metrics (what the mission builder uses) came above its bound. A check
    of the normal model on data it did not see (the quantile's promise is 1 - BOUND_QUANTILE)."""
    checks = exceeded = 0
    worst = []
    for track in sorted({e["track"] for e in entries}):
        others = {
            (c["speed_m_s"], c["turn_deg"], c["acceptance_radius_m"]): c
            for c in corner_bounds([e for e in entries if e["track"] != track])
        }
        for e in (e for e in entries if e["track"] == track):
            key = (e["speed_m_s"], float(round(e["turn_deg"])), e["acceptance_radius_m"])
            cell = others.get(key)
            if cell is None:
                continue
            flown = max(float(e[m]) for m in BOUND_METRICS)
            bound = max(float(cell[m]) for m in BOUND_METRICS)
            checks += 1
            if flown > bound + 1e-9:
                exceeded += 1
                worst.append(round(flown - bound, 3))
    return {"quantile": BOUND_QUANTILE, "corners_checked": checks, "above_bound": exceeded,
            "largest_excess_m": max(worst, default=0.0)}  # fmt: skip


def straight_bounds(straight: list[dict]) -> list[dict]:
    """Per speed: the cross-track error's bound over the first legs flown at that speed."""
    out = []
    for speed in sorted({e["speed_m_s"] for e in straight}):
        values = [float(e["cross_track_m"]) for e in straight if e["speed_m_s"] == speed]
        mean = float(np.mean(values))
        sd = float(np.std(values, ddof=1)) if len(values) > 1 else None
        out.append({"speed_m_s": speed,
                    "cross_track_m": round(_prediction_bound(values, mean, sd, len(values) - 1), 3),
                    "flights": len(values), "mean_m": round(mean, 3),
                    "max_m": round(max(values), 3),
                    "sd_m": None if sd is None else round(sd, 3)})  # fmt: skip
    return out


_EARTH_M_PER_DEG = 6378137.0 * math.pi / 180.0


def track_enu(doc: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time (s), east, north (m from home) of a recorded track (equirectangular about home:
    errors below a millimetre over the few hundred metres flown)."""
    home = doc["home"]
    lat0 = home["lat_e7"] / 1e7
    t = np.asarray(doc["track"]["t_ms"], dtype=np.float64) / 1000.0
    north = np.asarray(doc["track"]["dlat_e7"], dtype=np.float64) / 1e7 * _EARTH_M_PER_DEG
    east = (
        np.asarray(doc["track"]["dlon_e7"], dtype=np.float64) / 1e7 * _EARTH_M_PER_DEG
        * math.cos(math.radians(lat0))
    )  # fmt: skip
    return t, east, north


def _cross(a, b) -> np.ndarray:
    return a[0] * b[1] - a[1] * b[0]


def _segment_distance(p, a, b) -> np.ndarray:
    ab = b - a
    u = np.clip(((p - a) @ ab) / (ab @ ab), 0.0, 1.0)
    nearest = a + u[:, None] * ab
    return np.hypot(*(p - nearest).T)


def corner_metrics(points: np.ndarray, east: np.ndarray, north: np.ndarray) -> list[dict]:
    """One dict per interior corner of the polyline `points` (N, 2 east/north)."""
    pos = np.column_stack([east, north])
    result = []
    cursor = 0
    for i in range(1, len(points) - 1):
        a, c, b = points[i - 1], points[i], points[i + 1]
        d_in = (c - a) / np.linalg.norm(c - a)
        d_out = (b - c) / np.linalg.norm(b - c)
        leg_in, leg_out = np.linalg.norm(c - a), np.linalg.norm(b - c)
        turn = math.degrees(math.acos(float(np.clip(d_in @ d_out, -1.0, 1.0))))
        side = 1.0 if _cross(d_in, d_out) > 0 else -1.0  # + = left turn
        along_in = (pos - a) @ d_in
        along_out = (pos - c) @ d_out
        start = cursor + int(np.argmax(along_in[cursor:] >= leg_in / 2))
        # Half-way along the next leg, counted once the vehicle has come near the corner: at a
        # reversal (180 degrees) the incoming leg is half-way along the outgoing one too.
        near = np.hypot(*(pos[start:] - c).T) <= min(leg_in, leg_out) / 4
        turned = start + (int(np.argmax(near)) if near.any() else 0)
        after = along_out[turned:] >= leg_out / 2
        if not after.any():
            raise ValueError(f"the track never got half-way along the leg after corner {i}")
        end = turned + int(np.argmax(after))
        cursor = end
        window = pos[start : end + 1]
        rel = window - c
        inside = (side * _cross(d_in, rel.T) > 0) & (side * _cross(d_out, rel.T) > 0)
        dist = np.minimum(_segment_distance(window, a, c), _segment_distance(window, c, b))
        # Lateral offset from the next leg, + = outside (away from the turn's centre), on the
        # samples after the closest approach to the corner (the vehicle is on the next leg).
        lateral = (-side * _cross(d_out, rel.T))[int(np.argmin(np.hypot(*rel.T))) :]
        ahead = (rel @ d_out)[-len(lateral) :]
        quarter = float(lateral[int(np.argmax(ahead >= leg_out / 4))])
        span = (ahead >= leg_out / 4) & (ahead <= leg_out / 2)
        result.append(
            {
                "turn_deg": round(turn, 1),
                "samples": [start, end],
                "outside_m": round(float(dist[~inside].max(initial=0.0)), 3),
                "inside_m": round(float(dist[inside].max(initial=0.0)), 3),
                "closest_to_corner_m": round(float(np.hypot(*rel.T).min()), 3),
                "offset_next_leg_m": round(quarter, 3),
                "max_offset_next_leg_m": round(float(np.abs(lateral[span]).max(initial=0.0)), 3),
            }
        )
    return result


def straight_metrics(points: np.ndarray, east: np.ndarray, north: np.ndarray, first: int) -> dict:
    """Cross-track error on straight flight with no corner behind: the first leg up to sample
    `first`, where the first corner's window starts (half-way along it). The vehicle starts it
    from a hover over the first waypoint, just after the takeoff. (The last leg is not used:
    it follows a 135-degree corner whose carried offset is still there half-way along it.)"""
    pos = np.column_stack([east, north])[: first + 1]
    d = (points[1] - points[0]) / np.linalg.norm(points[1] - points[0])
    lateral = np.abs(_cross(d, (pos - points[0]).T))
    return {"cross_track_m": round(float(lateral.max(initial=0.0)), 3)}


def small_radius_metrics(doc: dict) -> dict:
    """How long the vehicle took to accept a 0.1 m-radius corner and how far it drifted."""
    t, east, north = track_enu(doc)
    corner = np.asarray(doc["corners_enu_m"][1], dtype=np.float64)
    dist = np.hypot(east - corner[0], north - corner[1])
    near = np.flatnonzero(dist <= 1.0)
    corner_seq = 3  # takeoff, speed, first waypoint, corner
    reached = [stamp for seq, stamp in doc["reached"] if seq == corner_seq]
    entry = float(t[near[0]]) if near.size else math.nan
    done = reached[0] / 1000.0 if reached else float(t[-1])
    during = (t >= entry) & (t <= done)
    return {
        "speed_m_s": doc["speed_m_s"],
        "acceptance_radius_m": doc["acceptance_radius_m"],
        "accepted": bool(reached),
        "seconds_within_1m_to_accept": round(done - entry, 1),
        "max_distance_while_trying_m": round(float(dist[during].max(initial=0.0)), 3),
    }


def recorded_mission(doc: dict):
    """The mission a track was flown with, rebuilt from its rows (friendly model -> items)."""
    from missions import ChangeSpeed, Land, Takeoff, Waypoint, to_item
    from missions.items import Frame, MissionItem

    lat0, lon0 = doc["home"]["lat_e7"], doc["home"]["lon_e7"]
    items = []
    for seq, command, p1, p2, dlat, dlon, z in doc["mission"]:
        lat, lon = (lat0 + dlat) / 1e7, (lon0 + dlon) / 1e7
        action: Takeoff | ChangeSpeed | Waypoint | Land
        if command == 22:
            action = Takeoff(lat_deg=lat, lon_deg=lon, alt_m=z)
        elif command == 178:
            action = ChangeSpeed(speed_m_s=p2)
        elif command == 16:
            if p2 <= 0.01:  # ArduCopter's row 0: home, no acceptance radius of its own
                items.append(MissionItem(seq=seq, frame=Frame.GLOBAL_INT, command=16,
                                         x=lat0 + dlat, y=lon0 + dlon, z=z))  # fmt: skip
                continue
            action = Waypoint(lat_deg=lat, lon_deg=lon, alt_m=z, hold_s=p1,
                              acceptance_radius_m=p2)  # fmt: skip
        elif command == 21:
            action = Land(lat_deg=lat, lon_deg=lon, alt_m=z)
        else:
            raise ValueError(f"{doc['kind']} track: unexpected command {command} at seq {seq}")
        items.append(to_item(action, seq=seq))
    return tuple(items)


def loopback_params(doc: dict):
    """The loopback's `FlightParams` for a recorded track: its firmware's profile and the
    parameters the track was flown with (PX4 ``MPC_*`` / ``NAV_ACC_RAD``, ArduCopter
    ``WPNAV_*`` / ``PSC_*``)."""
    from mavlink_bridge.loopback.flight import ArduCopterParams, FlightParams, PX4Params

    params = doc["params"]
    if doc["firmware"] == "ardupilot":
        nav = ArduCopterParams.from_params(params)
        return FlightParams(profile="ardupilot", cruise_speed_m_s=nav.wpnav_speed_m_s,
                            acceptance_radius_m=nav.radius_m, arducopter=nav)  # fmt: skip
    px4 = PX4Params.from_params(params)
    return FlightParams(profile="px4", cruise_speed_m_s=px4.mpc_xy_cruise_m_s,
                        max_speed_m_s=px4.mpc_xy_vel_max_m_s,
                        max_accel_m_s2=px4.mpc_acc_hor_m_s2,
                        acceptance_radius_m=px4.nav_acc_rad_m, px4=px4)  # fmt: skip


def loopback_flight(doc: dict, params=None, vehicle_params: dict | None = None):
    """Fly the recorded mission through the loopback's simulated vehicle (`FlightSimulator`,
    the track's firmware profile) with the recorded parameters (`loopback_params`, or
    `params`; then `vehicle_params` set as a ground station would, by name); its
    `Trajectory` (20 Hz, a fake clock)."""
    from mavlink_bridge.loopback.flight import FlightSimulator
    from mavlink_bridge.loopback.transfer import WritableMissionStore
    from missions import HomePosition

    home = doc["home"]
    sim = FlightSimulator(
        home=HomePosition(lat_deg=home["lat_e7"] / 1e7, lon_deg=home["lon_e7"] / 1e7,
                          alt_amsl_m=home["alt_amsl_m"]),
        params=params or loopback_params(doc),
    )  # fmt: skip
    if vehicle_params:
        sim.set_vehicle_params(vehicle_params)
    store = WritableMissionStore()
    store.replace_items(0, recorded_mission(doc))
    now = 0.0
    sim.tick(now, store)
    sim.on_command(400, (1, 0, 0, 0, 0, 0, 0), store)
    sim.on_command(300, (0, 0, 0, 0, 0, 0, 0), store)
    while not sim.flight_finished and now < 900.0:
        now += 0.05
        sim.tick(now, store)
    return sim.trajectory()


def _loopback_corners(doc: dict) -> list[dict]:
    trajectory = loopback_flight(doc)
    points = np.asarray(doc["corners_enu_m"], dtype=np.float64)
    return corner_metrics(points, trajectory.east_m, trajectory.north_m)


def track_grid(doc: dict):
    """The occupancy grid a map track was planned on: its ``map`` file, or the door / bend
    family map (`bench/sitl_tracks.py` ``family_map``) rebuilt from ``family`` and ``cells``."""
    import tempfile

    import planner

    if doc.get("map"):
        return planner.load_map(REPO / doc["map"], resolution_m=doc["resolution_m"])
    sys.path.insert(0, str(REPO / "bench"))
    from sitl_tracks import family_map

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{doc['family']}{doc['cells']}.map"
        path.write_text(family_map(doc["family"], doc["cells"]))
        return planner.load_map(path, resolution_m=doc["resolution_m"])


def flown_clearance(doc: dict, trajectory=None) -> float:
    """Exact flown clearance of a map track (wall_door / door / bend) against its map: the
    loopback's flight of the recorded mission, or `trajectory`."""
    from missionctl.pipeline import trajectory_clearance
    from missions import GeoReference

    grid = track_grid(doc)
    georef = GeoReference(**doc["georef"], home_alt_amsl_m=doc["home"]["alt_amsl_m"])
    trajectory = trajectory if trajectory is not None else loopback_flight(doc)
    return trajectory_clearance(trajectory, grid, georef, edge="open").min_clearance_m


def _loopback_door_clearance(doc: dict) -> float:
    """Flown clearance of the recorded wall_door mission on the loopback's simulated vehicle."""
    return flown_clearance(doc)


def repeat_spread(firmware: str) -> dict:
    """Run-to-run spread of the SITL itself: for every case flown more than once (``_run1``,
    ``...``), the largest difference between two flights of it, per corner (outside, inside)
    and in flown clearance. What a deterministic model can be asked to match."""
    groups: dict[str, list[Path]] = {}
    for path in sorted(TRACKS.glob(f"{firmware}_*.json")):
        groups.setdefault(re.sub(r"_run\d+$", "", path.stem), []).append(path)
    corners, clearances = [], []
    for name, paths in sorted(groups.items()):
        if len(paths) < 2:
            continue
        docs = [json.loads(p.read_text()) for p in paths]
        if docs[0].get("corners_enu_m"):
            points = np.asarray(docs[0]["corners_enu_m"], dtype=np.float64)
            metrics = [corner_metrics(points, *track_enu(d)[1:]) for d in docs]
            for i, first in enumerate(metrics[0]):
                spread = max(
                    abs(m[i][k] - n[i][k]) for m in metrics for n in metrics
                    for k in ("outside_m", "inside_m")
                )  # fmt: skip
                corners.append({"case": name, "turn_deg": first["turn_deg"],
                                "spread_m": round(spread, 3), "flights": len(docs)})  # fmt: skip
        else:
            flown = [d["flown_min_clearance_m"] for d in docs]
            clearances.append({"case": name, "flown_m": flown,
                               "spread_m": round(max(flown) - min(flown), 4)})  # fmt: skip
    return {
        "corners": corners,
        "clearance": clearances,
        "max_corner_spread_m": max((c["spread_m"] for c in corners), default=0.0),
    }


def _turn_entries(pattern: str, straight: list[dict], excluded: list[dict]):
    entries = []
    params: dict | None = None
    version: str | None = None
    for path in sorted(TRACKS.glob(pattern)):
        doc = json.loads(path.read_text())
        reason = exclusion(doc)
        if reason is not None:
            excluded.append({"track": path.name, "reason": reason})
            continue
        params = params or doc["params"]
        version = version or doc["firmware_version"]
        _, east, north = track_enu(doc)
        points = np.asarray(doc["corners_enu_m"], dtype=np.float64)
        reached = {seq: stamp / 1000.0 for seq, stamp in doc["reached"]}
        waypoint_seqs = [row[0] for row in doc["mission"] if row[1] == 16]
        corners = corner_metrics(points, east, north)
        for index, corner in enumerate(corners, start=1):
            # Time from reaching the previous waypoint to reaching this corner, against the
            # leg at the commanded speed: a vehicle that misses the acceptance radius and
            # circles (or wanders) shows here.
            before, this = waypoint_seqs[index - 1], waypoint_seqs[index]
            leg = float(np.linalg.norm(points[index] - points[index - 1]))
            if before in reached and this in reached:
                corner["leg_s"] = round(reached[this] - reached[before], 1)
            else:
                corner["leg_s"] = None
            corner["leg_at_speed_s"] = round(leg / doc["speed_m_s"], 1)
            # Missed: over twice the leg's time at speed plus braking (MPC_ACC_HOR) to reach
            # the corner: the vehicle did not meet the acceptance radius and came back.
            held = doc["params"]  # ArduCopter: WPNAV_ACCEL, cm/s/s
            accel = held["MPC_ACC_HOR"] if "MPC_ACC_HOR" in held else held["WPNAV_ACCEL"] / 100
            nominal = corner["leg_at_speed_s"] + doc["speed_m_s"] / accel
            if doc.get("hold_s"):  # it stops at the previous corner, holds, speeds up again
                nominal += doc["hold_s"] + doc["speed_m_s"] / accel
            if corner["leg_s"] is None:
                # PX4 reports every waypoint reached: none means it never got there.
                # ArduCopter does not report them all (README of tests/data/tracks).
                corner["missed"] = doc["firmware"] == "px4"
            else:
                corner["missed"] = corner["leg_s"] > 2 * nominal
            entries.append(
                {"speed_m_s": doc["speed_m_s"], "acceptance_radius_m": doc["acceptance_radius_m"],
                 **corner, **({"hold_s": doc["hold_s"]} if doc.get("hold_s") else {}),
                 "load_avg_1m_max": doc.get("load_avg_1m_max"), "track": path.name}
            )  # fmt: skip
        straight.append(
            {"speed_m_s": doc["speed_m_s"], "acceptance_radius_m": doc["acceptance_radius_m"],
             "hold_s": doc.get("hold_s", 0.0),
             **straight_metrics(points, east, north, corners[0]["samples"][0]),
             "track": path.name}
        )  # fmt: skip
    entries.sort(key=lambda e: (e["speed_m_s"], e["turn_deg"], e["acceptance_radius_m"]))
    return entries, params, version


def acceptance_floor(entries: list[dict], small: list[dict]) -> dict:
    """The smallest acceptance radius PX4 met at every measured corner without circling or
    wandering (reaching the corner took at most twice the leg's time at speed plus braking),
    and the radii where it did not."""
    # A waypoint the vehicle takes over 5 s to accept once within 1 m of it is circled.
    failed = {
        s["acceptance_radius_m"]
        for s in small
        if not s["accepted"] or s["seconds_within_1m_to_accept"] > 5.0
    }
    slow: dict[float, list] = {}
    for e in entries:
        if e["missed"]:
            slow.setdefault(e["acceptance_radius_m"], []).append(
                [e["speed_m_s"], e["turn_deg"], e["leg_s"], e["track"]]
            )
    measured = {e["acceptance_radius_m"] for e in entries} | {
        s["acceptance_radius_m"] for s in small if s.get("measures_firmware", True)
    }
    # A radius is usable at a speed where none of its corners there was missed; the floor is
    # the smallest radius usable at some speed.
    usable = {}
    for e in entries:
        usable.setdefault((e["speed_m_s"], e["acceptance_radius_m"]), True)
        if e["missed"]:
            usable[(e["speed_m_s"], e["acceptance_radius_m"])] = False
    met = sorted({r for (_, r), ok in usable.items() if ok} & (measured - failed))
    return {
        "min_acceptance_radius_m": met[0] if met else None,
        "usable": sorted([v, r] for (v, r), ok in usable.items() if ok),
        "circled_radii_m": sorted(failed),
        "slow_corners": {f"{k:g}": v for k, v in sorted(slow.items())},
    }


def build(firmware: str = "px4") -> dict:
    straight: list[dict] = []
    excluded: list[dict] = []
    entries, params, version = _turn_entries(f"{firmware}_turns_*.json", straight, excluded)
    holds, _, _ = _turn_entries(f"{firmware}_hold_*.json", straight, excluded)
    # A radius the vehicle circled is refused whatever the load (refusing it is the safe side);
    # one it met counts only from a flight that measures the firmware.
    small = []
    for p in sorted(TRACKS.glob(f"{firmware}_small_radius_*.json")):
        doc = json.loads(p.read_text())
        small.append(small_radius_metrics(doc) | {"measures_firmware": exclusion(doc) is None})
    doors = []
    for path in sorted(TRACKS.glob(f"{firmware}_wall_door_*.json")):
        doc = json.loads(path.read_text())
        speed = (
            doc["params"]["MPC_XY_CRUISE"] if firmware == "px4"
            else doc["params"]["WPNAV_SPEED"] / 100.0
        )  # fmt: skip
        extra = {}
        if firmware != "px4":
            extra["wpnav_radius_m"] = doc["params"]["WPNAV_RADIUS"] / 100.0
        doors.append(
            {key: doc[key] for key in ("drone_radius_m", "safety_margin_m", "resolution_m",
                                       "planned_min_clearance_m", "flown_min_clearance_m",
                                       "flown_min_at_cell", "finished")}
            | {"speed_m_s": speed, **extra, "measures_firmware": exclusion(doc) is None,
               "track": path.name}
        )  # fmt: skip
    family = []
    for path in (sorted(TRACKS.glob(f"{firmware}_door*.json"))
                 + sorted(TRACKS.glob(f"{firmware}_bend*.json"))):  # fmt: skip
        doc = json.loads(path.read_text())
        family.append(
            {key: doc.get(key) for key in ("family", "cells", "drone_radius_m", "safety_margin_m",
                                           "planned_min_clearance_m",
                                           "worst_case_flown_clearance_m",
                                           "flown_min_clearance_m", "flown_min_at_cell",
                                           "finished", "load_avg_1m_max")}
            | {"measures_firmware": exclusion(doc) is None, "track": path.name}
        )  # fmt: skip
    straight.sort(key=lambda e: (e["hold_s"], e["speed_m_s"], e["acceptance_radius_m"]))
    loads = sorted(
        {tuple(json.loads(p.read_text()).get("load_average_before") or ())
         for p in TRACKS.glob(f"{firmware}_*.json")} - {()}
    )  # fmt: skip
    document = {
        "format": "jps-mission-planner tracking envelope 1",
        "firmware": firmware,
        "firmware_version": version,
        "vehicle": VEHICLE[firmware],
        "source": "bench/sitl_tracks.py -> tests/data/tracks, bench/sitl_envelope.py",
        "holds_for_params": params,
        "definitions": {
            "outside_m": "max distance outside the planned corner (overshoot, away from the "
            "turn centre) from the planned legs",
            "inside_m": "max distance inside the planned corner (corner cut)",
            "closest_to_corner_m": "closest approach to the corner waypoint",
            "offset_next_leg_m": "signed lateral offset from the next leg a quarter of the leg "
            "after the corner (+ outside)",
            "max_offset_next_leg_m": "max |lateral offset| from 1/4 to 1/2 of the next leg",
            "leg_s": "seconds from reaching the previous waypoint to reaching this corner "
            "(MISSION_ITEM_REACHED; null: not reached)",
            "leg_at_speed_s": "the incoming leg's length over the commanded speed",
            "missed": "leg_s over twice leg_at_speed_s plus braking: the vehicle missed the "
            "acceptance radius and came back; such (speed, radius) pairs are not used",
            "hold_corners": "the same measurements where every corner waypoint has a hold "
            "time (param1 > 0): PX4 decelerates to the waypoint and stops",
            "cross_track_m": "max distance from the leg on straight flight with no corner "
            "behind (the first leg, from a hover after the takeoff, to half-way)",
            "load_avg_1m_max": "the recording machine's highest 1-minute load average during "
            "the flight (SIH runs in real time; null: not recorded)",
            "excluded_tracks": f"PX4 tracks that do not measure the firmware (flown at full "
            f"speed with the load not recorded, or >= {LOAD_LIMIT:g}): kept in "
            "tests/data/tracks, used for nothing",
            "corner_bounds": "per (speed, turn, radius) over its flights: outside_m, inside_m, "
            "max_offset_next_leg_m are bounds on the next flight, mean + t(q, df) * s * "
            "sqrt(1 + 1/n) with s pooled over the cells of that speed (never below the worst "
            "flight); *_mean_m, *_max_m, *_pooled_sd_m, *_df the statistics; the envelope "
            "look-up uses the bounds",
            "held_out_check": "each flight's corners against the bounds of the other flights: "
            "how many came above (the worst of the three metrics)",
            "px4_sim_speed_factor": f"PX4 flights slowed to <= {SLOWED_FACTOR:g} simulated "
            "seconds per wall second measure the firmware at any load",
            "measures_firmware": "wall_door / family flights: flown at a load that measures "
            "the firmware (the same rule)",
        },
        "load_limit_1m": LOAD_LIMIT if firmware == "px4" else None,
        "excluded_tracks": excluded,
        "corners": entries,
        "hold_corners": holds,
        "straight_legs": straight,
        "straight_cross_track_m": straight_bounds(straight),
        "corner_bounds": corner_bounds(entries),
        "hold_corner_bounds": corner_bounds(holds),
        "bound_quantile": BOUND_QUANTILE,
        "held_out_check": {
            "corners": held_out_check(entries), "hold_corners": held_out_check(holds)
        },
        "acceptance_radius_floor": acceptance_floor(entries, small),
        "small_acceptance_radius": small,
        "wall_door": doors,
        "door_bend_family": family,
    }
    if firmware == "ardupilot":
        # The grid's axes, set per flight: not one value the whole envelope holds for.
        varied = ("WPNAV_SPEED", "WPNAV_RADIUS")
        others = [json.loads(p.read_text())["params"] for p in TRACKS.glob("ardupilot_*.json")]
        for name in {k for o in others for k in o} - set(varied):
            if len({o.get(name) for o in others}) > 1:
                raise ValueError(f"{name} differs between the recorded ArduCopter tracks")
        document["holds_for_params"] = {
            k: v for k, v in (params or {}).items() if k not in varied
        }
        document["varied_params"] = {
            "WPNAV_SPEED": "speed_m_s * 100 (cm/s), set before each flight",
            "WPNAV_RADIUS": "acceptance_radius_m * 100 (cm), set before each flight",
        }
        document["definitions"]["acceptance_radius_m"] = (
            "WPNAV_RADIUS in metres: ArduCopter ignores a waypoint's acceptance radius (param2); "
            "its S-curve navigator starts the turn WPNAV_RADIUS before the corner and rounds it "
            "on the inside"
        )
    if loads:
        document["load_average_before_flights"] = {
            "min_1min": min(v[0] for v in loads), "max_1min": max(v[0] for v in loads),
            "cores": 2,
        }  # fmt: skip
    return document


def compare_loopback(firmware: str) -> dict:
    """Every recorded mission of `firmware` flown again on the loopback's simulated vehicle
    (`loopback_flight`: the firmware's profile and recorded parameters): its corner numbers
    next to the SITL's, and for map missions the exact flown clearance next to the SITL's.
    Every track is used, whatever its load (the model is compared with what was flown)."""
    corners: list[dict] = []
    unfinished: list[dict] = []
    for path in sorted(TRACKS.glob(f"{firmware}_turns_*.json")) + sorted(
        TRACKS.glob(f"{firmware}_hold_*.json")
    ):
        doc = json.loads(path.read_text())
        points = np.asarray(doc["corners_enu_m"], dtype=np.float64)
        sitl = corner_metrics(points, *track_enu(doc)[1:])
        try:
            model = _loopback_corners(doc)
        except ValueError as error:  # the model circled a corner it could not accept
            unfinished.append({"track": path.name, "loopback": str(error)})
            continue
        for a, b in zip(sitl, model, strict=True):
            corners.append(
                {"track": path.name, "speed_m_s": doc["speed_m_s"], "turn_deg": a["turn_deg"],
                 "acceptance_radius_m": doc["acceptance_radius_m"],
                 "hold_s": doc.get("hold_s", 0.0), "load_avg_1m_max": doc.get("load_avg_1m_max")}
                | {f"{k}_sitl": a[k] for k in ("outside_m", "inside_m")}
                | {f"{k}_loopback": b[k] for k in ("outside_m", "inside_m")}
            )  # fmt: skip
    maps = []
    for path in (sorted(TRACKS.glob(f"{firmware}_wall_door_*.json"))
                 + sorted(TRACKS.glob(f"{firmware}_door*.json"))
                 + sorted(TRACKS.glob(f"{firmware}_bend*.json"))):  # fmt: skip
        doc = json.loads(path.read_text())
        sitl = doc["flown_min_clearance_m"]
        model = round(flown_clearance(doc), 4)
        maps.append(
            {"track": path.name, "flown_sitl_m": sitl, "flown_loopback_m": model,
             "difference_m": round(model - sitl, 4), "planned_m": doc["planned_min_clearance_m"],
             "r_m": doc["drone_radius_m"], "load_avg_1m_max": doc.get("load_avg_1m_max")}
        )  # fmt: skip
    diffs = [abs(c[f"{k}_m_sitl"] - c[f"{k}_m_loopback"]) for c in corners
             for k in ("outside", "inside")]  # fmt: skip
    inside = [abs(c["inside_m_sitl"] - c["inside_m_loopback"]) for c in corners]
    return {
        "firmware": firmware,
        "worst_corner_difference_m": round(max(diffs, default=math.nan), 3),
        "worst_inside_difference_m": round(max(inside, default=math.nan), 3),
        "worst_clearance_difference_m": round(
            max((abs(m["difference_m"]) for m in maps), default=math.nan), 3
        ),
        "sitl_repeat_spread": repeat_spread(firmware),
        "loopback_unfinished": unfinished,
        "corners": corners,
        "map_missions": maps,
    }


def markdown_tables(envelope: dict) -> str:
    """The README tables: corners flown through, corners with a stop, straight legs, and the
    door / bend family flights."""
    parts = [markdown_table(envelope), "", "With a 1 s stop at every corner (hold time):", ""]
    parts.append(markdown_table({**envelope, "corners": envelope["hold_corners"]}))
    parts += ["", "| speed m/s | straight-leg cross-track m | load (1-min average, max) |",
              "|---:|---:|---|"]
    for row in envelope["straight_cross_track_m"]:
        loads = sorted({str(e.get("load_avg_1m_max")) for e in envelope["corners"]
                        + envelope["hold_corners"] if e["speed_m_s"] == row["speed_m_s"]})
        parts.append(f"| {row['speed_m_s']:g} | {row['cross_track_m']:.3f} | "
                     f"{', '.join(loads)} |")
    return "\n".join(parts)


def markdown_table(envelope: dict) -> str:
    """Rows (speed, turn), one column per acceptance radius: ``outside / inside`` metres, and
    ``(N s)`` where the vehicle took over twice the leg's time (at speed, plus speeding up and
    braking) to reach the corner."""
    radii = sorted({e["acceptance_radius_m"] for e in envelope["corners"]})
    head = "| speed m/s | turn deg | " + " | ".join(f"radius {r:g} m" for r in radii) + " |"
    lines = [head, "|---:|---:|" + "---|" * len(radii)]
    keys = sorted({(e["speed_m_s"], e["turn_deg"]) for e in envelope["corners"]})
    for speed, turn in keys:
        cells = []
        for radius in radii:
            found = [
                e
                for e in envelope["corners"]
                if (e["speed_m_s"], e["turn_deg"], e["acceptance_radius_m"])
                == (speed, turn, radius)
            ]
            if not found:
                cells.append("not measured")
                continue
            e = found[0]
            # Missed: the vehicle took over twice the leg's time (at speed, plus speeding up
            # and braking) to reach the corner (`missed` in the envelope).
            slow = e.get("missed", False)
            extra = f" (missed, {e['leg_s']:g} s)" if slow and e["leg_s"] is not None else ""
            cells.append(f"{e['outside_m']:.2f} / {e['inside_m']:.2f}{extra}")
        lines.append(f"| {speed:g} | {turn:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--firmware", choices=("px4", "ardupilot"), default="px4")
    args = parser.parse_args(argv)
    envelope = build(args.firmware)
    if envelope["firmware_version"] is None:
        print(f"no {args.firmware}_turns_*.json tracks in {TRACKS}", file=sys.stderr)
        return 2
    out = envelope_path(args.firmware, envelope["firmware_version"])
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(envelope, indent=1) + "\n")
    tmp.replace(out)
    print(f"{envelope['firmware_version']}  -> {out.relative_to(REPO)}")
    print(" v m/s  turn  acc m  outside  inside  closest  next-leg  max-next")
    for e in envelope["corners"]:
        print(
            f"{e['speed_m_s']:5.1f} {e['turn_deg']:5.0f} {e['acceptance_radius_m']:6.1f} "
            f"{e['outside_m']:8.3f} {e['inside_m']:7.3f} {e['closest_to_corner_m']:8.3f} "
            f"{e['offset_next_leg_m']:9.3f} {e['max_offset_next_leg_m']:9.3f}"
        )
    print(markdown_tables(envelope))
    for s in envelope["small_acceptance_radius"]:
        print("small radius:", s)
    for d in envelope["wall_door"]:
        print("wall_door:", d)
    # The loopback's flight model against the SITL, both firmwares in one file.
    cmp_out = REPO / "bench" / "results" / "sitl_vs_loopback.json"
    try:
        results = json.loads(cmp_out.read_text())
    except (OSError, ValueError):
        results = {}
    if "firmware" in results or "corners" in results:
        results = {}  # the old one-firmware layout
    comparison = compare_loopback(args.firmware)
    results[args.firmware] = comparison
    tmp = cmp_out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(results, indent=1) + "\n")
    tmp.replace(cmp_out)
    print(f"loopback vs SITL ({args.firmware}): worst corner difference "
          f"{comparison['worst_corner_difference_m']:.3f} m (inside "
          f"{comparison['worst_inside_difference_m']:.3f} m), worst flown-clearance difference "
          f"{comparison['worst_clearance_difference_m']:.3f} m; SITL repeat spread "
          f"{comparison['sitl_repeat_spread']['max_corner_spread_m']:.3f} m "
          f"-> {cmp_out.relative_to(REPO)}")  # fmt: skip
    for d in comparison["map_missions"]:
        print("map mission loopback:", d)
    return 0


if __name__ == "__main__":
    sys.exit(main())
