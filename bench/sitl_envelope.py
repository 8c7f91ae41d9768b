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

Each corner is measured in a window from half-way along its incoming leg to half-way along its
outgoing leg (legs are 12 m, or 4 s of flight when longer). Usage::

    python bench/sitl_envelope.py                       # PX4: the envelope, the table
    python bench/sitl_envelope.py --firmware ardupilot  # ArduCopter (no loopback comparison)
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
        after = along_out[start:] >= leg_out / 2
        if not after.any():
            raise ValueError(f"the track never got half-way along the leg after corner {i}")
        end = start + int(np.argmax(after))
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
            action = Waypoint(lat_deg=lat, lon_deg=lon, alt_m=z, hold_s=p1,
                              acceptance_radius_m=p2)  # fmt: skip
        elif command == 21:
            action = Land(lat_deg=lat, lon_deg=lon, alt_m=z)
        else:
            raise ValueError(f"{doc['kind']} track: unexpected command {command} at seq {seq}")
        items.append(to_item(action, seq=seq))
    return tuple(items)


def loopback_flight(doc: dict):
    """Fly the recorded mission through the loopback's simulated PX4 (`FlightSimulator`) with
    the recorded parameters; its `Trajectory` (20 Hz, a fake clock)."""
    from mavlink_bridge.loopback.flight import FlightParams, FlightSimulator
    from mavlink_bridge.loopback.transfer import WritableMissionStore
    from missions import HomePosition

    home = doc["home"]
    params = doc["params"]
    sim = FlightSimulator(
        home=HomePosition(lat_deg=home["lat_e7"] / 1e7, lon_deg=home["lon_e7"] / 1e7,
                          alt_amsl_m=home["alt_amsl_m"]),
        params=FlightParams(profile="px4", cruise_speed_m_s=params["MPC_XY_CRUISE"],
                            max_speed_m_s=params["MPC_XY_VEL_MAX"],
                            max_accel_m_s2=params["MPC_ACC_HOR"],
                            acceptance_radius_m=params["NAV_ACC_RAD"]),
    )  # fmt: skip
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


def _loopback_door_clearance(doc: dict) -> float:
    """Flown clearance of the recorded wall_door mission on the loopback's simulated PX4."""
    import planner
    from missionctl.pipeline import trajectory_clearance
    from missions import GeoReference

    grid = planner.load_map(REPO / doc["map"], resolution_m=doc["resolution_m"])
    georef = GeoReference(**doc["georef"], home_alt_amsl_m=doc["home"]["alt_amsl_m"])
    trajectory = loopback_flight(doc)
    return trajectory_clearance(trajectory, grid, georef, edge="open").min_clearance_m


def build(firmware: str = "px4") -> dict:
    entries = []
    params = None
    version = None
    for path in sorted(TRACKS.glob(f"{firmware}_turns_*.json")):
        doc = json.loads(path.read_text())
        params = params or doc["params"]
        version = version or doc["firmware_version"]
        _, east, north = track_enu(doc)
        points = np.asarray(doc["corners_enu_m"], dtype=np.float64)
        reached = {seq: stamp / 1000.0 for seq, stamp in doc["reached"]}
        waypoint_seqs = [row[0] for row in doc["mission"] if row[1] == 16]
        for index, corner in enumerate(corner_metrics(points, east, north), start=1):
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
            entries.append(
                {"speed_m_s": doc["speed_m_s"], "acceptance_radius_m": doc["acceptance_radius_m"],
                 **corner, "track": path.name}
            )  # fmt: skip
    entries.sort(key=lambda e: (e["speed_m_s"], e["turn_deg"], e["acceptance_radius_m"]))
    small = [
        small_radius_metrics(json.loads(p.read_text()))
        for p in sorted(TRACKS.glob(f"{firmware}_small_radius_*.json"))
    ]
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
            | {"speed_m_s": speed, **extra, "track": path.name}
        )  # fmt: skip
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
        },
        "corners": entries,
        "small_acceptance_radius": small,
        "wall_door": doors,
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


def compare_loopback(envelope: dict) -> dict:
    """The recorded missions flown again on the loopback's simulated PX4: its corner numbers and
    wall_door clearance next to the SITL's (what fitting the flight model has to close)."""
    corners = []
    cache: dict[str, list[dict]] = {}
    for entry in envelope["corners"]:
        name = entry["track"]
        if name not in cache:
            cache[name] = _loopback_corners(json.loads((TRACKS / name).read_text()))
        model = next(m for m in cache[name] if m["turn_deg"] == entry["turn_deg"])
        corners.append(
            {key: entry[key] for key in ("speed_m_s", "turn_deg", "acceptance_radius_m")}
            | {f"{key}_sitl": entry[key] for key in ("outside_m", "inside_m")}
            | {f"{key}_loopback": model[key] for key in ("outside_m", "inside_m")}
        )  # fmt: skip
    doors = []
    for door in envelope["wall_door"]:
        doc = json.loads((TRACKS / door["track"]).read_text())
        doors.append(
            {"track": door["track"], "flown_sitl_m": door["flown_min_clearance_m"],
             "flown_loopback_m": round(_loopback_door_clearance(doc), 4),
             "planned_m": door["planned_min_clearance_m"], "r_m": door["drone_radius_m"]}
        )  # fmt: skip
    return {"corners": corners, "wall_door": doors}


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
            # Twice the time of the leg at speed plus speeding up and braking at MPC_ACC_HOR
            # (ArduCopter: WPNAV_ACCEL, cm/s/s).
            held = envelope["holds_for_params"]
            accel = held["MPC_ACC_HOR"] if "MPC_ACC_HOR" in held else held["WPNAV_ACCEL"] / 100
            nominal = e["leg_at_speed_s"] + speed / accel
            slow = e["leg_s"] is None or e["leg_s"] > 2 * nominal
            extra = f" ({e['leg_s']:g} s)" if slow and e["leg_s"] is not None else ""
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
    print(markdown_table(envelope))
    for s in envelope["small_acceptance_radius"]:
        print("small radius:", s)
    for d in envelope["wall_door"]:
        print("wall_door:", d)
    if args.firmware != "px4":
        # The loopback's flight model is fitted to PX4 only (it flies MAV_CMD_MISSION_START
        # from the ground); the ArduCopter numbers are the SITL's alone.
        return 0
    comparison = compare_loopback(envelope)
    cmp_out = REPO / "bench" / "results" / "sitl_vs_loopback.json"
    tmp = cmp_out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(comparison, indent=1) + "\n")
    tmp.replace(cmp_out)
    worst = max(
        (abs(c[f"{k}_m_sitl"] - c[f"{k}_m_loopback"]) for c in comparison["corners"]
         for k in ("outside", "inside")),
        default=math.nan,
    )  # fmt: skip
    print(f"loopback vs SITL: worst corner difference {worst:.3f} m -> {cmp_out.relative_to(REPO)}")
    for d in comparison["wall_door"]:
        print("wall_door loopback:", d)
    return 0


if __name__ == "__main__":
    sys.exit(main())
