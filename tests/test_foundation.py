"""The value types every package builds on."""

import math
from dataclasses import replace

import numpy as np
import pytest

from missions import Command, Frame, HomePosition, Mission, MissionItem, MissionValueError
from planner import DroneSpec, DroneSpecError, OccupancyGrid


def test_occupancy_grid_is_read_only_and_indexed_y_x():
    blocked = np.zeros((3, 5), dtype=bool)
    blocked[1, 4] = True
    grid = OccupancyGrid(blocked=blocked, resolution_m=0.5)
    assert (grid.width, grid.height) == (5, 3)
    assert grid.blocked[1, 4]
    assert grid.contains((4, 2)) and not grid.contains((5, 0))
    with pytest.raises(ValueError):
        grid.blocked[0, 0] = True


@pytest.mark.parametrize("radius, margin", [(-1.0, 0.0), (1.0, float("nan")), (float("inf"), 0)])
def test_drone_spec_rejects_bad_sizes(radius, margin):
    with pytest.raises(DroneSpecError):
        DroneSpec(radius_m=radius, safety_margin_m=margin)


def test_drone_spec_coefficient_floor_is_radius_over_inflation():
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.5)
    assert drone.inflation_m == 2.5
    assert drone.min_coefficient == pytest.approx(0.4)


def test_mission_item_rejects_out_of_range_fields():
    with pytest.raises(ValueError):
        MissionItem(seq=70000, frame=3, command=16)
    with pytest.raises(ValueError):
        MissionItem(seq=0, frame=3, command=16, x=2**31)
    with pytest.raises(ValueError):
        MissionItem(seq=0, frame=3, command=16, z=float("nan"))


def test_for_firmware_adds_and_drops_ardupilot_home_placeholder():
    takeoff = MissionItem(seq=0, frame=Frame.GLOBAL_RELATIVE_ALT, command=Command.NAV_TAKEOFF, z=10)
    px4 = Mission(
        items=(takeoff,),
        planned_home=HomePosition(lat_deg=47.1, lon_deg=8.5, alt_amsl_m=400.0),
    )
    ardupilot = px4.for_firmware("ardupilot")
    assert [i.seq for i in ardupilot.items] == [0, 1]
    assert ardupilot.items[0].x == 471000000 and ardupilot.items[0].frame == Frame.GLOBAL
    assert ardupilot.items[1].command == Command.NAV_TAKEOFF
    assert ardupilot.for_firmware("px4") == px4
    with pytest.raises(MissionValueError):
        Mission(items=(MissionItem(seq=1, frame=3, command=16),))


def test_mission_items_with_nan_params_compare_equal():
    a = MissionItem(seq=0, frame=3, command=16, param4=float("nan"))
    b = MissionItem(seq=0, frame=3, command=16, param4=float("nan"))
    assert a == b and hash(a) == hash(b)
    assert a != MissionItem(seq=0, frame=3, command=16, param4=0.0)


def test_upload_to_ardupilot_zeroes_only_the_nan_params_it_refuses():
    # PX4/QGC write NaN for "unchanged" (the loiter yaw); ArduPilot refuses NaN outside the yaw
    # of WAYPOINT/LAND/TAKEOFF/VTOL_* (INVALID_PARAMn), so those become 0 and the rest stay.
    nan = float("nan")
    items = (
        MissionItem(seq=0, frame=6, command=Command.NAV_TAKEOFF, param4=nan, z=10),
        MissionItem(seq=1, frame=6, command=Command.NAV_WAYPOINT, param4=nan, x=1, y=1, z=10),
        MissionItem(seq=2, frame=6, command=Command.NAV_LOITER_UNLIM, param4=nan, x=1, y=1, z=10),
        MissionItem(seq=3, frame=2, command=Command.DO_CHANGE_SPEED, param2=3.0, param3=nan),
    )
    px4 = Mission(items=items, planned_home=HomePosition(lat_deg=47.1, lon_deg=8.5))
    takeoff, waypoint, loiter, speed = px4.for_upload("ardupilot").items[1:]
    assert math.isnan(takeoff.param4) and math.isnan(waypoint.param4)
    assert loiter.param4 == 0.0 and speed.param3 == 0.0 and speed.param2 == 3.0
    # Numbering alone is lossless (files keep what was planned), and PX4 takes NaN as it is.
    assert math.isnan(px4.for_firmware("ardupilot").items[3].param4)
    assert px4.for_upload("px4") is px4
    # An ArduPilot plan read from a file keeps its own home row and is cleaned the same way.
    ardupilot = px4.for_firmware("ardupilot")
    home_row = replace(ardupilot.items[0], z=123.0)
    from_file = replace(ardupilot, items=(home_row, *ardupilot.items[1:]))
    cleaned = from_file.for_upload("ardupilot")
    assert cleaned.items[0].z == 123.0 and cleaned.items[3].param4 == 0.0
    assert cleaned.for_upload("ardupilot") is cleaned
