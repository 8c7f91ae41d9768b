"""Our files in code we did not write: pymavlink's mavwp and MAVSDK's QGC / Mission Planner
importers must read them as the same items."""

from __future__ import annotations

import math
import threading
from dataclasses import replace

import numpy as np
import pytest
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.mission_raw.mission_raw import MissionRaw
from pymavlink import mavwp

from mavlink_bridge._mavlink import mavlink, mavutil
from missions import (
    FlightSettings,
    Mission,
    build_geofence,
    build_mission,
    read_mission,
    write_mission,
)

from ._helpers import MOVINGAI_GOAL, MOVINGAI_START, block_world, movingai_world


def _mission(firmware: str) -> Mission:
    inflated, georef, drone, path = block_world()
    mission = build_mission(
        path,
        inflated,
        georef,
        drone,
        FlightSettings(cruise_alt_m=15, cruise_speed_m_s=4, firmware=firmware),
    )
    # The block world's obstacle is small: lower the threshold to get an exclusion polygon.
    fence = build_geofence(
        inflated.grid.blocked,
        georef,
        radius_m=drone.radius_m,
        exclusions=True,
        min_obstacle_cells=4,
        route_xy=[path.waypoints],
    )
    return replace(mission, fence=fence.items)


def _f32(value: float) -> float:
    return float(np.float32(value))


def _same_float(a: float, b: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or a == b


def _rows(mission: Mission):
    """What a .waypoints file holds: home row 0, then the items (ArduPilot numbering)."""
    return mission.for_firmware("ardupilot").items


# -- pymavlink mavwp ---------------------------------------------------------------------------


@pytest.mark.parametrize("firmware", ["px4", "ardupilot"])
def test_mavwp_loads_our_waypoints_with_the_same_items(tmp_path, firmware):
    mission = _mission(firmware)
    path = tmp_path / "route.waypoints"
    write_mission(mission, path)
    loader = mavwp.MAVWPLoader()
    rows = _rows(mission)
    assert loader.load(str(path)) == len(rows)
    for row, wp in zip(rows, (loader.wp(i) for i in range(loader.count())), strict=True):
        assert (wp.seq, wp.frame, wp.command, wp.current, wp.autocontinue) == (
            row.seq,
            row.frame,
            row.command,
            row.current,
            row.autocontinue,
        )
        for ours, theirs in zip(
            (*row.params, row.z), (wp.param1, wp.param2, wp.param3, wp.param4, wp.z), strict=True
        ):
            assert _same_float(ours, theirs)
        if row.frame in (0, 3):
            assert wp.x == pytest.approx(row.x / 1e7, abs=1e-9)
            assert wp.y == pytest.approx(row.y / 1e7, abs=1e-9)


def test_mavwp_files_keep_6_decimals_ours_keep_degE7_exactly(tmp_path):
    mission = _mission("px4")
    ours = tmp_path / "ours.waypoints"
    write_mission(mission, ours)
    loader = mavwp.MAVWPLoader()
    loader.load(str(ours))
    theirs = tmp_path / "mavwp.waypoints"
    loader.save(str(theirs))
    # Our reader reads mavwp's file (the other direction works too) ...
    via_mavwp = read_mission(theirs, firmware="px4")
    assert len(via_mavwp.items) == len(mission.items)
    errors = [
        abs(a.x - b.x) for a, b in zip(via_mavwp.items, mission.items, strict=True) if a.frame == 3
    ]
    # ... but 6 decimals are 0.11 m: degE7 digits are lost, by up to 5 units of 1e-7 deg.
    assert max(errors) > 0 and max(errors) <= 5
    # Our own file keeps every degE7 digit.
    assert read_mission(ours, firmware="px4").items == mission.items


# -- MAVSDK ------------------------------------------------------------------------------------


class _Autopilot:
    """A pymavlink endpoint on 127.0.0.1 (free port) that answers MAVSDK with heartbeats of
    the given MAV_AUTOPILOT, so MAVSDK creates a System for it."""

    def __init__(self, autopilot: int) -> None:
        self.conn = mavutil.mavlink_connection(
            "udpin:127.0.0.1:0", source_system=1, source_component=1
        )
        self.port = self.conn.port.getsockname()[1]
        self.autopilot = autopilot
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self.stop.is_set():
            self.conn.recv_match(blocking=True, timeout=0.05)
            # A udpin link sends to every peer it has heard from: nothing until MAVSDK's
            # first packet arrives.
            self.conn.mav.heartbeat_send(
                mavlink.MAV_TYPE_QUADROTOR, self.autopilot, 0, 0, mavlink.MAV_STATE_STANDBY
            )
            self.stop.wait(0.1)  # 10 Hz heartbeat pacing, not a wait for a condition

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)
        self.conn.close()


@pytest.fixture(scope="module", params=["px4", "ardupilot"])
def mavsdk_importer(request):
    autopilot = {
        "px4": mavlink.MAV_AUTOPILOT_PX4,
        "ardupilot": mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
    }[request.param]
    vehicle = _Autopilot(autopilot)
    sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        sdk.add_any_connection(f"udpout://127.0.0.1:{vehicle.port}")
        system = sdk.first_autopilot(10.0)
        assert system is not None, "MAVSDK saw no autopilot heartbeat within 10 s"
        yield request.param, MissionRaw(system)
    finally:
        sdk.destroy()
        vehicle.close()


def _assert_same_items(theirs, ours, *, skip_frame_of_first: bool = False):
    assert len(theirs) == len(ours)
    for index, (a, b) in enumerate(zip(theirs, ours, strict=True)):
        assert (a.seq, a.command, a.x, a.y, a.mission_type) == (
            b.seq,
            b.command,
            b.x,
            b.y,
            b.mission_type,
        )
        if not (skip_frame_of_first and index == 0):
            assert a.frame == b.frame
        for x, y in zip(
            (a.param1, a.param2, a.param3, a.param4, a.z), (*b.params, b.z), strict=True
        ):
            assert _same_float(x, _f32(y))


def test_mavsdk_imports_our_plan_as_the_same_items(tmp_path, mavsdk_importer):
    firmware, importer = mavsdk_importer
    mission = _mission(firmware)
    path = tmp_path / "route.plan"
    write_mission(mission, path)
    data = importer.import_qgroundcontrol_mission(str(path))
    # For ArduPilot MAVSDK inserts plannedHomePosition as item 0, as our placeholder is; it
    # gives it frame GLOBAL_INT (5) where ours is GLOBAL (0): both mean AMSL degrees.
    _assert_same_items(
        data.mission_items, mission.items, skip_frame_of_first=firmware == "ardupilot"
    )
    if firmware == "ardupilot":
        assert data.mission_items[0].frame == 5
    assert [i.current for i in data.mission_items] == [i.current for i in mission.items]
    fence = data.geofence_items
    assert len(fence) == len(mission.fence) > 4
    for a, b in zip(fence, mission.fence, strict=True):
        assert (a.command, a.frame, a.param1, a.x, a.y, a.mission_type) == (
            b.command,
            b.frame,
            b.param1,
            b.x,
            b.y,
            b.mission_type,
        )


def test_mavsdk_imports_our_waypoints_as_the_same_rows(tmp_path, mavsdk_importer):
    firmware, importer = mavsdk_importer
    mission = _mission("px4")
    path = tmp_path / "route.waypoints"
    write_mission(mission, path)
    data = importer.import_mission_planner_mission(str(path))
    rows = list(_rows(mission))
    imported = list(data.mission_items)
    if firmware == "ardupilot":
        # MAVSDK's Mission Planner importer puts a copy of the first row in front as a new
        # home for ArduPilot systems (the file's row 0 already is one): drop it, renumber.
        assert (imported[0].x, imported[0].y, imported[0].command) == (rows[0].x, rows[0].y, 16)
        imported = imported[1:]
        for number, item in enumerate(imported):
            item.seq = number
    _assert_same_items(imported, rows)
    # MAVSDK marks its own first item current, whatever the file says.
    assert data.mission_items[0].current == 1


def test_mavsdk_imports_a_movingai_route_with_obstacle_fences(
    tmp_path, mavsdk_importer, movingai_dir
):
    import planner

    firmware, importer = mavsdk_importer
    inflated, georef, drone = movingai_world(movingai_dir)
    path = planner.plan_path(inflated, MOVINGAI_START, MOVINGAI_GOAL)
    mission = build_mission(
        path,
        inflated,
        georef,
        drone,
        FlightSettings(cruise_alt_m=20, cruise_speed_m_s=5, firmware=firmware, fence="obstacles"),
    )
    target = tmp_path / "den312d.plan"
    write_mission(mission, target)
    data = importer.import_qgroundcontrol_mission(str(target))
    _assert_same_items(
        data.mission_items, mission.items, skip_frame_of_first=firmware == "ardupilot"
    )
    assert [(i.command, i.x, i.y, i.param1) for i in data.geofence_items] == [
        (i.command, i.x, i.y, i.param1) for i in mission.fence
    ]
