"""``readback="firmware"``: the loopback stores items the way PX4 / ArduCopter really do."""

from __future__ import annotations

import math

import numpy as np

from mavlink_bridge import connect, upload_mission
from mavlink_bridge.loopback import LoopbackAutopilot
from mavlink_bridge.loopback.storage import ardupilot_firmware_readback, px4_firmware_readback
from missions.items import MissionItem
from missions.mission import HomePosition, Mission

HOME = HomePosition(lat_deg=47.3977, lon_deg=8.5456, alt_amsl_m=488.0)
TAKEOFF = MissionItem(seq=0, frame=3, command=22, param4=90.0, x=473977000, y=85456000, z=10.0)
SPEED = MissionItem(seq=1, frame=2, command=178, param1=1, param2=5.0, param3=-1)
WAYPOINT = MissionItem(
    seq=2, frame=3, command=16, param1=2.7, param2=0.8, param3=3.0, param4=-90.0,
    x=473978000, y=85457000, z=10.374,
)  # fmt: skip
LAND = MissionItem(seq=3, frame=3, command=21, param4=math.nan, x=473978000, y=85457000)


def test_px4_keeps_only_used_params_wraps_yaw_and_answers_in_int_frames():
    wp = px4_firmware_readback(WAYPOINT)
    assert wp.frame == 6  # MISSION_REQUEST_INT answers use GLOBAL_RELATIVE_ALT_INT
    assert wp.param3 == 0.0  # pass radius is not stored
    assert math.isclose(wp.param4, 270.0, abs_tol=1e-3)  # wrap_2pi(radians(-90))
    assert wp.param1 == float(np.float32(2.7)) and wp.x == WAYPOINT.x
    assert px4_firmware_readback(SPEED) == SPEED  # frame MISSION: all params kept
    assert math.isnan(px4_firmware_readback(LAND).param4)


def test_ardupilot_keeps_what_its_15_byte_commands_hold():
    wp = ardupilot_firmware_readback(WAYPOINT)
    assert (wp.frame, wp.param1, wp.param2, wp.param3, wp.param4) == (3, 2.0, 0.0, 0.0, 0.0)
    assert math.isclose(wp.z, 10.37, abs_tol=1e-6)  # integer centimetres
    assert ardupilot_firmware_readback(TAKEOFF).param4 == 0.0  # no yaw on copter takeoff
    speed = ardupilot_firmware_readback(SPEED)
    assert (speed.frame, speed.param1, speed.param2, speed.param3) == (0, 1.0, 5.0, -1.0)
    assert ardupilot_firmware_readback(LAND).param4 == 1.0  # yaw direction flag, NaN -> +1


def test_firmware_readback_through_the_wire_and_our_verify_on_px4():
    mission = Mission(items=(TAKEOFF, SPEED, WAYPOINT, LAND), firmware="px4", planned_home=HOME)
    with LoopbackAutopilot("px4", readback="firmware") as vehicle, connect(vehicle.address) as link:
        result = upload_mission(link, mission)
        assert result.verified
        assert vehicle.stored(0)[2].param3 == 0.0
        assert {d.field for c in result.comparisons for d in c.tolerated} >= {"frame", "param3"}


def test_firmware_readback_ardupilot_download_matches_model(raw_gcs):
    with LoopbackAutopilot("ardupilot", readback="firmware") as vehicle:
        gcs = raw_gcs(vehicle.port)
        home = MissionItem(seq=0, frame=0, command=16)
        items = [home, *(MissionItem(**{**i.as_dict(), "seq": i.seq + 1}) for i in
                         (TAKEOFF, SPEED, WAYPOINT, LAND))]  # fmt: skip
        assert gcs.upload(items).type == 0
        back = gcs.download()
        assert back[1:] == [ardupilot_firmware_readback(i) for i in items[1:]]


def test_px4_fence_points_come_back_in_global_int_and_frame_mission_xy_as_float32():
    vertex = MissionItem(seq=0, frame=6, command=5001, param1=3.0, x=473970000, y=85450000,
                         mission_type=1)  # fmt: skip
    assert px4_firmware_readback(vertex).frame == 5  # zeroed altitude_is_relative
    odd = MissionItem(seq=1, frame=2, command=178, param1=1, param2=5.0, x=123456789)
    assert px4_firmware_readback(odd).x == round(float(np.float32(123456789)))


def test_ardupilot_fence_and_rally_items_as_their_protocols_return_them():
    vertex = MissionItem(seq=0, frame=6, command=5002, param1=4.0, param2=7.0, x=473970000,
                         y=85450000, z=5.0, mission_type=1)  # fmt: skip
    back = ardupilot_firmware_readback(vertex)
    assert (back.frame, back.autocontinue, back.param1, back.param2, back.z) == (0, 0, 4.0, 0, 0)
    assert (back.x, back.y) == (vertex.x, vertex.y)
    rally = MissionItem(seq=0, frame=6, command=5100, x=473975000, y=85452000, z=15.7,
                        mission_type=2)  # fmt: skip
    back = ardupilot_firmware_readback(rally)
    assert (back.frame, back.autocontinue, back.z) == (3, 0, 15.0)  # int16 metres


def test_ardupilot_land_direction_uses_is_negative_and_do_land_start_keeps_its_location():
    tiny = MissionItem(seq=1, frame=3, command=21, param4=-1e-9, x=473978000, y=85457000)
    assert ardupilot_firmware_readback(tiny).param4 == 1.0  # -1e-9 > -FLT_EPSILON
    land_start = MissionItem(seq=1, frame=3, command=189, x=473978000, y=85457000, z=30.0)
    back = ardupilot_firmware_readback(land_start)
    assert (back.frame, back.x, back.z) == (3, land_start.x, 30.0)  # stored_in_location
