"""Fly test missions on a real PX4 or ArduCopter SITL binary and record the vehicle's own track.

This RUNS a SITL someone built (``--px4`` / ``PX4_SITL``: PX4 v1.15.2 ``px4_sitl_default``, SIH
quadrotor; ``--ardupilot`` / ``ARDUPILOT_SITL``: ArduCopter ``build/sitl/bin/arducopter``); it
builds nothing. The SITL is started with the `sitl` test tier's launcher
(tests/sitl/sitl_process.py: a temporary directory, free loopback ports, stopped by its PID;
PX4 instance 200..249 so a tier PX4, 20..199, or one on the stock ports is left alone). Then
for each mission: upload it with our client (`mavlink_bridge.MissionClient`, verified by
read-back), set the parameters (`mavlink_bridge.external_flight`'s PARAM_SET / PARAM_VALUE
code), fly it, log GLOBAL_POSITION_INT at 20 Hz until the vehicle has landed and disarmed,
and write the track to ``tests/data/tracks/`` (format: tests/data/tracks/README.md).

- PX4: arm, ``MAV_CMD_MISSION_START`` (the mission's NAV_TAKEOFF climbs); one PX4 for all
  missions, rebooted after a flight that never climbed.
- ArduCopter: `mavlink_bridge.external_flight.fly_uploaded_mission` (GUIDED, arm,
  NAV_TAKEOFF, AUTO), a fresh SITL for each mission (each takes off from home). ArduCopter
  ignores a waypoint's acceptance radius: ``WPNAV_RADIUS`` governs every corner, and the speed
  is ``WPNAV_SPEED`` (and the mission's DO_CHANGE_SPEED); both are set before each flight.

Missions
--------
- ``turns``: from home, climb to 10 m, then five straight legs with turns of 30, 60, 90 and
  135 degrees (alternating left / right), at one speed (``DO_CHANGE_SPEED`` after the takeoff
  and ``MPC_XY_CRUISE`` / ``WPNAV_SPEED``) and one acceptance radius (param2 of every
  waypoint; ArduCopter: ``WPNAV_RADIUS``); then land. PX4: speeds 2 / 3 / 5 / 10 m/s, radii
  0.3 / 1 / 2 m; ArduCopter: 3 / 5 / 10 m/s, WPNAV_RADIUS 0.5 / 1 / 2 m.
- ``hold`` (ArduCopter: ``--only hold``): the turns mission and a 180-degree reversal, with a
  1 s hold time (waypoint delay) at every corner, speeds 1 / 2 m/s, WPNAV_RADIUS 0.5 m (the
  ``hold_corners`` of the envelope).
- ``small_radius`` (PX4): one 90-degree corner with a 0.1 m acceptance radius (PX4 may circle it).
- ``hold`` (PX4): the ``turns`` legs and a last 180-degree reversal, with a 1 s hold at every
  corner (PX4 decelerates to the waypoint and stops: the "stop at a tight corner" case).
- ``door`` / ``bend`` (PX4): the issue's family (doors 3-5 cells, L-bends 4-6 cells, 0.5 m
  cells, margin 0.5 m), planned and built as ``missionctl plan`` does (under the tracking
  envelope); the flown clearance is measured like ``wall_door``. A fresh PX4 at home for each.
- ``wall_door``: the issue's door map (tests/data/maps/wall_door.map, 0.5 m cells, start 5,5,
  goal 55,20), r 0.74 and 0.5, planned with our planner (`plan_scenario`) with the start cell on
  the SITL's home; the flown clearance is measured with `trajectory_clearance`. ArduCopter
  flies it with WPNAV_RADIUS from the plan's notes (`ardupilot_params`, the smallest corner
  slack, at least 5 cm).

Each track records the machine's load average (``os.getloadavg``) before the flight and its
highest 1-minute load average during the flight (``load_avg_1m_max``; SIH flies in real time,
a starved one flies worse: bench/sitl_envelope.py excludes such flights, README "Tracking
envelope on PX4 SITL").

Usage::

    python bench/sitl_tracks.py --px4 $PX4_SITL                 # everything (about 20 min)
    python bench/sitl_tracks.py --only turns --speeds 5 --radii 1
    python bench/sitl_tracks.py --ardupilot $ARDUPILOT_SITL     # ArduCopter (about 25 min)
    python bench/sitl_tracks.py --job turns:3:0.5 --job hold:2:1 --job bend:6:0.55   # in order

The envelope is computed from the recorded tracks by ``bench/sitl_envelope.py``.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import math
import os
import random
import re
import signal
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
for _path in (REPO, REPO / "tests" / "sitl"):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

from sitl_process import (  # noqa: E402  (the sitl tier's launcher: one for both)
    SitlProcess,
    autopilot_version,
    start_ardupilot,
    start_px4,
    wait_port,
)

from mavlink_bridge import MissionClient, connect  # noqa: E402
from mavlink_bridge._mavlink import mavlink  # noqa: E402
from mavlink_bridge.errors import CommandRejected, TransferTimeout  # noqa: E402
from mavlink_bridge.external_flight import FlightWatch, fly_uploaded_mission  # noqa: E402
from missionctl._fly import ardupilot_params  # noqa: E402
from missions import (  # noqa: E402
    ChangeSpeed,
    GeoReference,
    HomePosition,
    Land,
    Mission,
    Takeoff,
    Waypoint,
    to_item,
)

TRACKS = REPO / "tests" / "data" / "tracks"
HOME = (47.397742, 8.545594, 488.0)  # SITL home (PX4_HOME_LAT/LON/ALT, ArduCopter --home)
ALT_M = 10.0
TURNS_DEG = (30.0, 60.0, 90.0, 135.0)
HOLD_TURNS_DEG = (*TURNS_DEG, 180.0)  # `hold` missions: the turns, then a reversal
HOLD_S = 1.0  # `hold` missions: hold time at every corner (PX4 decelerates to the waypoint)
# Read back after each mission and stored with the track: what the envelope holds for.
RECORDED_PARAMS = {
    "px4": (
        "MPC_XY_CRUISE", "MPC_XY_VEL_MAX", "MPC_ACC_HOR", "MPC_ACC_HOR_MAX", "MPC_JERK_AUTO",
        "MPC_XY_TRAJ_P", "MPC_XY_ERR_MAX", "NAV_ACC_RAD", "NAV_MC_ALT_RAD", "MPC_YAWRAUTO_MAX",
        "MIS_YAW_TMT", "MPC_XY_P", "MPC_XY_VEL_P_ACC",
    ),
    "ardupilot": (
        "WPNAV_SPEED", "WPNAV_RADIUS", "WPNAV_ACCEL", "WPNAV_ACCEL_C", "WPNAV_JERK",
        "WPNAV_SPEED_UP", "WPNAV_SPEED_DN", "WPNAV_ACCEL_Z", "PSC_POSXY_P", "PSC_VELXY_P",
        "ANGLE_MAX", "ATC_ACCEL_R_MAX", "ATC_ACCEL_P_MAX",
    ),
}  # fmt: skip
SIMULATOR = {"px4": "SIH sihsim_quadx", "ardupilot": "ArduCopter SITL --model + (no wind)"}
# PX4: no flight log (SDLOG_MODE -1); ArduCopter: no onboard log (it writes 8 MB a minute at
# -O0 into the temporary directory) and no data-link failsafe while we are quiet between steps.
LAUNCH_PARAMS = {
    "px4": {"SDLOG_MODE": -1},
    "ardupilot": {"LOG_BACKEND_TYPE": 0, "FS_GCS_ENABLE": 0},
}


PX4_SPEED_FACTOR: float | None = None


def _boot_sitl(firmware: str, binary: Path, workdir: Path, instance: int | None) -> SitlProcess:
    if firmware == "px4":
        # SIH simulates in real time: starved of CPU on a loaded machine (a compiler on every
        # core) its estimator fails and the vehicle never leaves the ground. It needs little
        # CPU, but on time: raised a little where we may (root).
        return start_px4(binary, workdir, home=HOME, instance=instance,
                         params=LAUNCH_PARAMS["px4"], nice=-5,
                         speed_factor=PX4_SPEED_FACTOR)  # fmt: skip
    process = start_ardupilot(binary, workdir, home=HOME, instance=instance,
                              params=LAUNCH_PARAMS["ardupilot"])  # fmt: skip
    wait_port(process)
    return process


# -- the ground station's part of a flight ---------------------------------------------------


class Flight(FlightWatch):
    """Commands, parameters (`external_flight`'s) and a GLOBAL_POSITION_INT log in the vehicle's
    own time (``time_boot_ms``) over one link to the vehicle."""

    def __init__(self, link) -> None:
        super().__init__(link, time.monotonic)
        self.track: list[tuple[int, int, int, int]] = []  # time_boot_ms, lat, lon, rel alt mm
        self.reached_at: list[tuple[int, int]] = []  # (seq, time_boot_ms of the last sample)
        self.recording = False
        self.load_max = 0.0  # the highest 1-minute load average seen while recording

    def pump(self, seconds: float) -> None:
        if self.recording:
            self.load_max = max(self.load_max, os.getloadavg()[0])
        super().pump(seconds)

    def observe(self, message) -> None:
        super().observe(message)
        if message.get_srcSystem() != self.target.system:
            return
        kind = message.get_type()
        if kind == "GLOBAL_POSITION_INT":
            if self.recording and self.armed:
                self.track.append(
                    (int(message.time_boot_ms), int(message.lat), int(message.lon),
                     int(message.relative_alt))
                )  # fmt: skip
        elif kind == "MISSION_ITEM_REACHED" and self.recording:
            stamp = self.track[-1][0] if self.track else -1
            if not self.reached_at or self.reached_at[-1][0] != message.seq:
                self.reached_at.append((int(message.seq), stamp))

    def _start_recording(self) -> None:
        self.track.clear()
        self.reached_at.clear()
        self.texts.clear()
        self.was_armed = False
        self.recording = True
        self.load_max = os.getloadavg()[0]

    def fly_px4(self, last_seq: int, limit_s: float) -> bool:
        """Arm, start the mission, record until landed and disarmed; True if it finished."""
        self._start_recording()
        accepted = self.command_until_accepted
        accepted(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0, limit_s=120.0)
        accepted(mavlink.MAV_CMD_MISSION_START, 0.0, float(last_seq), limit_s=10.0)
        started = time.monotonic()
        # Limits are simulated seconds: SIH slowed down (PX4_SIM_SPEED_FACTOR < 1) takes longer.
        wall_per_sim_s = 1.0 / (PX4_SPEED_FACTOR or 1.0)
        deadline = started + limit_s * wall_per_sim_s
        while time.monotonic() < deadline:
            self.pump(0.5)
            if self.was_armed and not self.armed:
                break
            climbed = max((s[3] for s in self.track), default=0)
            if time.monotonic() - started > 40.0 * wall_per_sim_s and climbed < 2000:
                break  # never left the ground (a starved SIH, see _boot_sitl): give up
        self.recording = False
        finished = self.was_armed and not self.armed
        if not finished:  # time is up (e.g. circling a waypoint): land where it is
            with contextlib.suppress(TransferTimeout, CommandRejected):
                accepted(mavlink.MAV_CMD_NAV_LAND, limit_s=5.0)
            end = time.monotonic() + 90.0
            while self.armed and time.monotonic() < end:
                self.pump(0.5)
        return finished

    def fly_ardupilot(self, mission: Mission, params: dict, limit_s: float) -> bool:
        """`fly_uploaded_mission` (GUIDED, arm, takeoff, AUTO) with `params` set first, every
        message seen by this log too; True if it landed and disarmed within `limit_s`."""
        self._start_recording()
        flight = fly_uploaded_mission(
            self.link, mission, firmware="ardupilot", params=params,
            flight_timeout_s=limit_s, on_message=self.observe,
        )  # fmt: skip
        self.recording = False
        self.texts[:] = list(flight.statustext)
        return flight.finished


# -- missions -------------------------------------------------------------------------------


def _home_georef() -> GeoReference:
    return GeoReference(
        origin_lat_deg=HOME[0], origin_lon_deg=HOME[1], resolution_m=1.0, map_height_cells=1,
        home_alt_amsl_m=HOME[2],
    )  # fmt: skip


def turn_polyline(speed_m_s: float, turns_deg=TURNS_DEG) -> list[tuple[float, float]]:
    """East / north corners of the test legs: start at home heading east, then alternate left
    and right turns. Legs are long enough to reach `speed_m_s` and settle after each corner."""
    leg = max(12.0, 4.0 * speed_m_s)
    points = [(0.0, 0.0)]
    heading = 90.0  # compass bearing, degrees (east)
    for index, turn in enumerate((0.0, *turns_deg)):
        heading += turn if index % 2 else -turn  # right (clockwise) first
        rad = math.radians(heading)
        e, n = points[-1]
        points.append((e + leg * math.sin(rad), n + leg * math.cos(rad)))
    return [(round(e, 3), round(n, 3)) for e, n in points]


def enu_mission(points, *, speed_m_s: float, radius_m: float, hold_s: float = 0.0) -> Mission:
    """Takeoff at home, DO_CHANGE_SPEED, waypoints at `points` (east, north), land at the last.
    `hold_s` > 0: every interior waypoint (each corner) holds that long (PX4 stops there)."""
    east = [p[0] for p in points]
    north = [p[1] for p in points]
    lat, lon = _home_georef().enu_to_geodetic(east, north)
    actions: list = [
        Takeoff(lat_deg=HOME[0], lon_deg=HOME[1], alt_m=ALT_M),
        ChangeSpeed(speed_m_s=speed_m_s),
    ]
    for index, (la, lo) in enumerate(zip(lat, lon, strict=True)):
        hold = hold_s if 0 < index < len(points) - 1 else 0.0
        actions.append(
            Waypoint(lat_deg=float(la), lon_deg=float(lo), alt_m=ALT_M, hold_s=hold,
                     acceptance_radius_m=radius_m)
        )  # fmt: skip
    actions.append(Land(lat_deg=float(lat[-1]), lon_deg=float(lon[-1])))
    items = tuple(to_item(a, seq=i) for i, a in enumerate(actions))
    return Mission(
        items=items,
        firmware="px4",
        planned_home=HomePosition(lat_deg=HOME[0], lon_deg=HOME[1], alt_amsl_m=HOME[2]),
        cruise_speed_m_s=speed_m_s,
    )


# The door / bend family of issue 11 (as tests/planner/test_subcell.py builds it): 0.5 m cells.
FAMILY_MARGIN_M = 0.5
FAMILY = {"door": ((8, 4), (52, 20)), "bend": ((8, 6), (37, 27))}


def family_map(kind: str, cells: int) -> str:
    """The MovingAI text of a door (one-cell wall, door `cells` wide) or L-bend map."""
    import numpy as np

    if kind == "door":
        blocked = np.zeros((25, 61), dtype=bool)
        blocked[12, :] = True
        blocked[12, 28 : 28 + cells] = False
    else:
        blocked = np.ones((40, 44), dtype=bool)
        blocked[1:13, 1:17] = False
        blocked[13 : 24 + cells, 8 : 8 + cells] = False
        blocked[24 : 24 + cells, 8:31] = False
        blocked[16:39, 31:43] = False
    rows = ["".join("@" if b else "." for b in row) for row in blocked]
    h, w = blocked.shape
    return f"type octile\nheight {h}\nwidth {w}\nmap\n" + "\n".join(rows) + "\n"


def wall_door_plan(radius_m: float, margin_m: float, *, map_path=None, start=(5, 5),
                   goal=(55, 20), name=None):  # fmt: skip
    """The issue's wall_door plan (start 5,5, goal 55,20, 0.5 m cells), or another map's,
    geo-referenced so that the start cell is the SITL's home; `PlanResult` of our own planner
    and mission builder (under the PX4 tracking envelope, as `missionctl plan`)."""
    import planner
    from missionctl.pipeline import plan_scenario
    from missions import parse_scenario

    map_path = map_path or REPO / "tests/data/maps/wall_door.map"
    grid = planner.load_map(map_path, resolution_m=0.5)
    probe = GeoReference.for_grid(grid, origin_lat_deg=HOME[0], origin_lon_deg=HOME[1])
    east, north = probe.cell_to_enu([list(start)])
    origin_lat, origin_lon = _home_georef().enu_to_geodetic(-east, -north)
    text = f"""
name: {name or f"wall_door_r{radius_m:g}"}
map: {map_path}
resolution_m: 0.5
georef: {{origin_lat_deg: {float(origin_lat[0]):.9f}, origin_lon_deg: {float(origin_lon[0]):.9f},
          home_alt_amsl_m: {HOME[2]:g}}}
drone: {{radius_m: {radius_m:g}, safety_margin_m: {margin_m:g}, altitude_m: {ALT_M:g}}}
start: [{start[0]}, {start[1]}]
goals: [[{goal[0]}, {goal[1]}]]
firmware: px4
end_action: land
"""
    scenario = parse_scenario(text, base_dir=REPO)
    return plan_scenario(scenario, None, figure=False)


# -- recording ------------------------------------------------------------------------------


def _trim(samples, first_ms: int, last_ms: int, step: int):
    kept = [s for s in samples if first_ms <= s[0] <= last_ms]
    return kept[::step]


def track_record(
    flight: Flight,
    mission: Mission,
    *,
    firmware: str,
    version: str,
    params: dict,
    kind: str,
    meta: dict,
    window: tuple[int, int] | None,
    step: int = 1,
) -> dict:
    """The JSON document of one flight (format: tests/data/tracks/README.md)."""
    lat0, lon0 = round(HOME[0] * 1e7), round(HOME[1] * 1e7)
    samples = flight.track
    if window is not None:
        samples = _trim(samples, window[0], window[1], step)
    t0 = samples[0][0] if samples else 0
    return {
        "format": "jps-mission-planner track 1",
        "firmware": firmware,
        "firmware_version": version,
        "simulator": SIMULATOR[firmware],
        "kind": kind,
        **meta,
        "home": {"lat_e7": lat0, "lon_e7": lon0, "alt_amsl_m": HOME[2]},
        "params": params,
        "mission": [
            [i.seq, int(i.command), i.param1, i.param2, i.x - lat0, i.y - lon0, i.z]
            for i in mission.items
        ],
        "reached": [[seq, stamp - t0] for seq, stamp in flight.reached_at if stamp >= t0],
        "rate_hz": 20.0 / step,
        "t0_boot_ms": t0,
        "track": {
            "t_ms": [s[0] - t0 for s in samples],
            "dlat_e7": [s[1] - lat0 for s in samples],
            "dlon_e7": [s[2] - lon0 for s in samples],
            "alt_mm": [s[3] for s in samples],
        },
    }


def _write(doc: dict, name: str) -> Path:
    """Write the track as `name`.json, or `name`_runN.json when that exists: a re-flight keeps
    the earlier flights (bench/sitl_envelope.py decides which measure the firmware)."""
    TRACKS.mkdir(parents=True, exist_ok=True)
    path = TRACKS / f"{name}.json"
    run = 1
    while path.exists():
        path = TRACKS / f"{name}_run{run}.json"
        run += 1
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, separators=(",", ":")) + "\n")
    tmp.replace(path)
    return path


def _reached_window(flight: Flight, first_seq: int, last_seq: int) -> tuple[int, int] | None:
    stamps = dict(flight.reached_at)
    if first_seq in stamps and last_seq in stamps:
        return stamps[first_seq], stamps[last_seq] + 2000
    return None


def _jobs(args, firmware: str) -> list[tuple[str, float, float]]:
    jobs = []
    if args.only in (None, "wall_door"):
        jobs.append(("wall_door", 0.74, 0.5))
        jobs.append(("wall_door", 0.5, 0.3))
    if args.only in (None, "turns"):
        speeds = args.speeds or ([2.0, 3.0, 5.0, 10.0] if firmware == "px4" else [3.0, 5.0, 10.0])
        radii = args.radii or ([0.3, 1.0, 2.0] if firmware == "px4" else [0.5, 1.0, 2.0])
        for speed in speeds:
            for radius in radii:
                jobs.append(("turns", speed, radius))
    if args.only == "hold" and firmware == "ardupilot":  # a stop at every corner
        for speed in args.speeds or [1.0, 2.0]:
            for radius in args.radii or [0.5]:
                jobs.append(("hold", speed, radius))
    # ArduCopter ignores the item's acceptance radius (WPNAV_RADIUS governs): nothing to learn.
    if args.only in (None, "small_radius") and firmware == "px4":
        jobs.append(("small_radius", 3.0, 0.1))
    if args.only in (None, "hold") and firmware == "px4":
        for speed in args.speeds or [2.0, 3.0, 5.0]:
            jobs.append(("hold", speed, args.hold_radius))
    if args.job:  # KIND:A:B, flown in the order given, instead of the sets above
        jobs = []
        for spec in args.job:
            kind, a, b = spec.split(":")
            if kind not in ("turns", "hold", "small_radius", "wall_door", *FAMILY):
                raise SystemExit(f"--job {spec}: unknown kind {kind!r}")
            jobs.append((kind, float(a), float(b)))
    return jobs


def run(args) -> int:
    firmware = "ardupilot" if args.ardupilot else "px4"
    if args.ardupilot:
        binary = Path(args.ardupilot)
    else:
        binary = Path(args.px4 or os.environ.get("PX4_SITL", ""))
    if not binary.is_file():
        if firmware == "px4":
            print("no PX4 SITL binary: pass --px4 or set PX4_SITL", file=sys.stderr)
        else:
            print(f"no ArduCopter SITL binary at --ardupilot {binary}", file=sys.stderr)
        return 2
    instance = args.instance
    if instance is None and firmware == "px4":
        instance = random.Random().randrange(200, 250)
    # A SIGTERM (a stopped batch job) unwinds like Ctrl-C, so the SITL we started is stopped.
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(130))
    jobs = _jobs(args, firmware)
    if args.skip_existing:
        jobs = [job for job in jobs if not (TRACKS / f"{_job_name(firmware, *job)}.json").exists()]
    sitl = None
    try:
        for kind, a, b in jobs:
            _wait_for_load(args.max_load, args.max_wait_s)
            for attempt in range(3):
                if sitl is None:
                    sitl, flight, client, version = _boot(firmware, binary, instance)
                flown = _fly_job(firmware, flight, client, version, kind, a, b, sitl.pid)
                if firmware == "ardupilot" or not flown or args.fresh or kind in FAMILY:
                    # ArduCopter: a fresh SITL for every flight, so each takes off from home.
                    # A door / bend plan's home is its start cell: a fresh PX4 at home, not
                    # where the last mission landed. --fresh: every flight from a fresh boot
                    # (none inherits a previous flight's estimator state).
                    flight.link.close()
                    sitl.stop()
                    sitl = None
                if flown:
                    break
                # Seen on 1.15.2 SIH: after a flight that never left the ground, the next
                # MISSION_START does not climb either; a fresh PX4 does.
                print(
                    f"  {kind} {a:g} {b:g}: did not climb to {ALT_M:g} m "
                    f"(attempt {attempt + 1}), rebooting the SITL and flying it again",
                    flush=True,
                )
    finally:
        if sitl is not None:
            sitl.stop()
    return 0


def _wait_for_load(limit: float | None, max_wait_s: float) -> None:
    """Wait (up to `max_wait_s`) until the 1-minute load average is below `limit`: a PX4 SIH
    flight measures the firmware only below bench/sitl_envelope.py's LOAD_LIMIT."""
    if limit is None:
        return
    deadline = time.monotonic() + max_wait_s
    while (load := os.getloadavg()[0]) >= limit and time.monotonic() < deadline:
        print(f"  load {load:.2f} >= {limit:g}: waiting", flush=True)
        time.sleep(15.0)


def _job_name(firmware: str, kind: str, a: float, b: float) -> str:
    if kind == "wall_door":
        return f"{firmware}_wall_door_r{a:g}_m{b:g}"
    if kind in FAMILY:
        return f"{firmware}_{kind}{a:g}_r{b:g}"
    if kind == "hold":
        return f"{firmware}_hold_v{a:g}_a{b:g}_h{HOLD_S:g}"
    return f"{firmware}_{kind}_v{a:g}_a{b:g}"


def _boot(firmware: str, binary: Path, instance: int | None):
    """A fresh SITL in a new temporary directory (removed when it is stopped)."""
    tmp = tempfile.TemporaryDirectory(prefix="sitl_tracks_")
    sitl = _boot_sitl(firmware, binary, Path(tmp.name), instance)
    stop = sitl.stop

    def stop_and_clean() -> None:
        try:
            stop()
        finally:
            tmp.cleanup()

    sitl.stop = stop_and_clean  # type: ignore[method-assign]
    try:
        link = connect(sitl.connect_url, heartbeat_timeout_s=60.0)
    except BaseException:
        sitl.stop()
        raise
    flight = Flight(link)
    reported = autopilot_version(link)  # "1.15.2 dev (4817c061)"
    if firmware == "px4":
        # As the PX4 tracks and envelope name it: "PX4 1.15.2 (4817c061)" (SITL builds report
        # the "dev" type even at a release tag).
        version = "PX4 " + re.sub(r" (dev|alpha|beta|rc|official) \(", " (", reported)
    else:
        version = f"ArduCopter {reported}"
    print(f"{version}, pid {sitl.pid}, {sitl.connect_url}", flush=True)
    return sitl, flight, MissionClient(link), version


def _run_delay_ns(pid: int) -> int:
    """Time the SITL's threads have spent runnable but waiting for a CPU (the kernel's
    /proc/PID/task/*/schedstat, second field, ns): how starved the simulator was."""
    total = 0
    for stat in Path(f"/proc/{pid}/task").glob("*/schedstat"):
        with contextlib.suppress(OSError, ValueError, IndexError):
            total += int(stat.read_text().split()[1])
    return total


def _fly_job(
    firmware: str, flight: Flight, client, version: str, kind: str, a: float, b: float,
    pid: int,
) -> bool:
    """Fly one job and write its track; False (nothing written) if it never reached altitude."""
    meta: dict
    name = _job_name(firmware, kind, a, b)
    if kind in FAMILY:
        start, goal = FAMILY[kind]
        map_file = Path(tempfile.mkdtemp(prefix="family_")) / f"{kind}{a:g}.map"
        map_file.write_text(family_map(kind, int(a)))
        result = wall_door_plan(b, FAMILY_MARGIN_M, map_path=map_file, start=start, goal=goal,
                                name=f"{kind}{a:g}_r{b:g}")  # fmt: skip
        mission = dataclasses.replace(result.mission, fence=(), rally=())
        speed = mission.cruise_speed_m_s
        meta = {"family": kind, "cells": int(a), "drone_radius_m": b,
                "safety_margin_m": FAMILY_MARGIN_M, "resolution_m": 0.5,
                "start": list(start), "goal": list(goal),
                "worst_case_flown_clearance_m": round(result.flown.worst_clearance_m, 4),
                "planned_min_clearance_m": None}  # fmt: skip
        set_params = {}
    elif kind == "wall_door":
        result = wall_door_plan(a, b)
        # The route only: the fence is not flown (and a fence breach would end the flight).
        mission = dataclasses.replace(result.mission, fence=(), rally=())
        speed = mission.cruise_speed_m_s
        meta = {"drone_radius_m": a, "safety_margin_m": b, "resolution_m": 0.5,
                "map": "tests/data/maps/wall_door.map", "start": [5, 5], "goal": [55, 20],
                "planned_min_clearance_m": None}  # fmt: skip
        set_params = ardupilot_params(result) if firmware == "ardupilot" else {}
    else:
        speed, radius = a, b
        turns = {"turns": TURNS_DEG, "hold": HOLD_TURNS_DEG}.get(kind, (90.0,))
        points = turn_polyline(speed, turns)
        hold = HOLD_S if kind == "hold" else 0.0
        mission = enu_mission(points, speed_m_s=speed, radius_m=radius, hold_s=hold)
        meta = {"speed_m_s": speed, "acceptance_radius_m": radius, "corners_enu_m": points,
                "turns_deg": list(turns), "hold_s": hold}  # fmt: skip
        set_params = {"WPNAV_RADIUS": round(radius * 100)} if firmware == "ardupilot" else {}
    if firmware == "px4":
        set_params["MPC_XY_CRUISE"] = speed
    else:
        set_params["WPNAV_SPEED"] = round(speed * 100)
    sent = mission.for_upload(firmware)
    upload = client.upload(sent)
    if not upload.verified:
        raise RuntimeError(f"{name}: upload not verified")
    last = len(sent.items) - 1
    limit = 90.0 if kind == "small_radius" else 300.0
    load = os.getloadavg()
    t = time.monotonic()
    if firmware == "px4":
        for param, value in set_params.items():
            flight.set_param(param, value)
        waited, started = _run_delay_ns(pid), time.monotonic()
        finished = flight.fly_px4(last, limit)
        meta["run_delay_ms_per_s"] = round(
            (_run_delay_ns(pid) - waited) / 1e6 / max(time.monotonic() - started, 1e-3), 2
        )
    else:
        finished = flight.fly_ardupilot(sent, set_params, limit)
    if max((s[3] for s in flight.track), default=0) < 800 * ALT_M:
        return False
    params = {p: flight.read_param(p) for p in RECORDED_PARAMS[firmware]}
    waypoints = [i.seq for i in sent.items if i.command == 16 and i.seq > 0]
    if kind == "wall_door" or kind in FAMILY:
        takeoff = next((i.seq for i in sent.items if i.command == 22), 0)
        # from the takeoff at the start cell (PX4 reports it reached; ArduCopter, already in
        # the air when AUTO starts, too)
        window = _reached_window(flight, takeoff, waypoints[-1])
        step = 1
    else:
        window = _reached_window(flight, waypoints[0], waypoints[-1])
        step = 1 if speed >= 5 else 2
    if window is None and flight.track:
        window = (flight.track[0][0], flight.track[-1][0])
    meta["finished"] = finished
    meta["load_average_before"] = [round(v, 2) for v in load]
    # The machine's load while it flew: SIH runs in real time, a starved one flies badly.
    meta["load_avg_1m_max"] = round(max(flight.load_max, load[0]), 2)
    meta["host_cpus"] = os.cpu_count()
    if firmware == "px4":
        meta["px4_sim_speed_factor"] = PX4_SPEED_FACTOR or 1.0
    if firmware == "ardupilot":
        meta["note"] = (
            "ArduCopter ignores a waypoint's acceptance radius (param2): WPNAV_RADIUS governs "
            "every corner; acceptance_radius_m is WPNAV_RADIUS in metres"
        )
    doc = track_record(flight, sent, firmware=firmware, version=version, params=params,
                       kind=kind, meta=meta, window=window, step=step)  # fmt: skip
    if kind == "wall_door" or kind in FAMILY:
        doc.update(_wall_door_clearance(result, sent, flight))
    path = _write(doc, name)
    print(
        f"{name}: finished {finished}, {time.monotonic() - t:.0f} s, load {load[0]:.2f}"
        f"-{meta['load_avg_1m_max']:.2f}, "
        f"{len(doc['track']['t_ms'])} samples kept, reached {len(flight.reached_at)} -> "
        f"{path.relative_to(REPO) if path.is_relative_to(REPO) else path}"
        + (f", flown {doc['flown_min_clearance_m']:.3f} m planned "
           f"{doc['planned_min_clearance_m']:.3f} m"
           if kind == "wall_door" or kind in FAMILY else ""),
        flush=True,
    )  # fmt: skip
    return True


def _wall_door_clearance(result, sent: Mission, flight: Flight) -> dict:
    """Planned and flown (from the first waypoint at altitude to the last) clearances."""
    import numpy as np

    from mavlink_bridge._trajectory import Trajectory
    from missionctl.pipeline import trajectory_clearance
    from planner.clearance import polyline_clearance_m

    stamps = dict(flight.reached_at)
    waypoints = [i.seq for i in sent.items if i.command == 16 and i.seq > 0]
    first, last = stamps.get(waypoints[0], 0), stamps.get(waypoints[-1], 1 << 62)
    rows = np.array([s for s in flight.track if first <= s[0] <= last], dtype=np.float64)
    zeros = np.zeros(len(rows))
    track = Trajectory(time_s=rows[:, 0] / 1000.0, lat_deg=rows[:, 1] / 1e7,
                       lon_deg=rows[:, 2] / 1e7, alt_m=rows[:, 3] / 1000.0,
                       east_m=zeros, north_m=zeros)  # fmt: skip
    flown = trajectory_clearance(track, result.grid, result.georef, edge=result.scenario.edge)
    cells = np.ascontiguousarray(np.asarray(result.path.waypoints, dtype=np.float64))
    planned = float(polyline_clearance_m(result.grid, cells, edge=result.scenario.edge))
    return {
        "planned_min_clearance_m": round(planned, 4),
        "flown_min_clearance_m": round(flown.min_clearance_m, 4),
        "flown_min_at_cell": [round(v, 2) for v in flown.at_xy],
        "georef": {"origin_lat_deg": result.georef.origin_lat_deg,
                   "origin_lon_deg": result.georef.origin_lon_deg,
                   "resolution_m": result.georef.resolution_m,
                   "map_height_cells": result.georef.map_height_cells},
        "mission_notes": list(result.mission.notes),
    }  # fmt: skip


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--px4", help="PX4 SITL binary (default: $PX4_SITL)")
    parser.add_argument("--ardupilot", help="ArduCopter SITL binary (flies ArduCopter)")
    parser.add_argument("--only", choices=("turns", "small_radius", "wall_door", "hold"))
    parser.add_argument(
        "--job", action="append", metavar="KIND:A:B",
        help="fly only these, in order: turns|hold|small_radius:SPEED:RADIUS, "
        "wall_door:R:MARGIN, door|bend:CELLS:R (repeatable)",
    )  # fmt: skip
    parser.add_argument("--max-load", type=float,
                        help="before each flight wait until the 1-minute load is below this")
    parser.add_argument("--max-wait-s", type=float, default=300.0,
                        help="longest wait for --max-load (then fly anyway; the load is recorded)")
    parser.add_argument("--hold-radius", type=float, default=0.3,
                        help="acceptance radius of the hold missions (m)")  # fmt: skip
    parser.add_argument("--fresh", action="store_true",
                        help="a fresh SITL for every flight (PX4: one for all)")  # fmt: skip
    parser.add_argument("--speeds", type=float, nargs="+",
                        help="m/s (PX4: 2 3 5 10, ArduCopter: 3 5 10)")
    parser.add_argument("--radii", type=float, nargs="+",
                        help="acceptance radii m (ArduCopter: WPNAV_RADIUS; PX4: 0.3 1 2, "
                        "ArduCopter: 0.5 1 2)")  # fmt: skip
    parser.add_argument(
        "--skip-existing", action="store_true", help="skip missions whose track file exists"
    )
    parser.add_argument("--instance", type=int, help="SITL instance (PX4 default: 200..249)")
    parser.add_argument("--px4-speed-factor", type=float,
                        help="PX4_SIM_SPEED_FACTOR: SIH's simulated seconds per wall second")
    parser.add_argument("--out", type=Path, help="tracks go here (default tests/data/tracks)")
    args = parser.parse_args(argv)
    global PX4_SPEED_FACTOR, TRACKS
    PX4_SPEED_FACTOR = args.px4_speed_factor
    if args.out is not None:
        TRACKS = args.out
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
