"""Readback comparison: float32 / degE7 tolerances and each firmware quirk, both ways."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from builder_world import all_builder_missions
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.compare import compare_items, verify_items
from mavlink_bridge.errors import VerificationError
from mavlink_bridge.loopback.storage import ardupilot_firmware_readback, px4_firmware_readback
from missions.items import MissionItem

NAN = float("nan")


def wp(seq=1, **kw) -> MissionItem:
    base = dict(
        seq=seq, frame=6, command=16, param1=2.0, param2=0.5, param3=0.0, param4=NAN,
        x=473977420, y=85455940, z=12.5,
    )  # fmt: skip
    base.update(kw)
    return MissionItem(**base)


def fields_of(comparison, tolerated=None):
    return [
        d.field
        for d in comparison.differences
        if tolerated is None or d.tolerated == tolerated
    ]


def test_identical_items_have_no_differences():
    items = [wp(0), wp(1), wp(2, command=21)]
    for firmware in (None, "px4", "ardupilot"):
        result = compare_items(items, list(items), firmware=firmware, mission_type=2)
        assert result.ok and result.differences == ()


def test_float32_rounding_of_params_and_z_is_not_a_difference():
    sent = wp(param2=0.1, z=10.123456789)
    read = replace(sent, param2=float(np.float32(0.1)), z=float(np.float32(10.123456789)))
    assert compare_items([sent], [read]).differences == ()


def test_a_real_param_change_is_a_mismatch_with_seq_and_field():
    sent, read = wp(param2=0.5), wp(param2=0.75)
    with pytest.raises(VerificationError) as info:
        verify_items([sent], [read], firmware="px4")
    err = info.value
    assert (err.seq, err.field, err.sent, err.read) == (1, "param2", 0.5, 0.75)
    assert "param2" in str(err) and "0.75" in str(err)


def test_degE7_coordinates_must_match_exactly_over_item_int():
    with pytest.raises(VerificationError) as info:
        verify_items([wp()], [wp(x=473977421)])
    assert info.value.field == "x"


def test_float_mission_item_coordinates_get_float32_slack_only():
    sent = wp(x=473977420, y=-1223977420)
    as_float = round(float(np.float32(sent.y / 1e7)) * 1e7)
    read = replace(sent, y=as_float)
    assert as_float != sent.y
    assert compare_items([sent], [read], float_items=frozenset({1})).ok
    assert not compare_items([sent], [read]).ok  # came as ITEM_INT: exact
    far = replace(sent, y=sent.y + 5000)  # 0.5 mm * 1e4: beyond float32 rounding
    assert not compare_items([sent], [far], float_items=frozenset({1})).ok


@settings(max_examples=200, deadline=None)
@given(
    lat=st.integers(min_value=-900_000_000, max_value=900_000_000),
    lon=st.integers(min_value=-1_800_000_000, max_value=1_800_000_000),
)
def test_any_coordinate_survives_a_float32_round_trip_within_slack(lat, lon):
    sent = wp(x=lat, y=lon)
    read = replace(
        sent,
        x=round(float(np.float32(lat / 1e7)) * 1e7),
        y=round(float(np.float32(lon / 1e7)) * 1e7),
    )
    assert compare_items([sent], [read], float_items=frozenset({1})).ok


def test_count_difference_is_a_mismatch():
    with pytest.raises(VerificationError) as info:
        verify_items([wp(0), wp(1)], [wp(0)])
    assert (info.value.field, info.value.seq, info.value.sent, info.value.read) == (
        "count",
        None,
        2,
        1,
    )


def test_command_change_is_a_mismatch_even_for_ardupilot():
    with pytest.raises(VerificationError):
        verify_items([wp(0), wp(1)], [wp(0), wp(1, command=17)], firmware="ardupilot")


def test_current_flag_is_not_compared():
    assert compare_items([wp(current=0)], [wp(current=1)], firmware="px4").differences == ()


@pytest.mark.parametrize(("sent", "read"), [(6, 3), (3, 6), (0, 5), (5, 0), (10, 11)])
def test_frame_int_and_float_variants_are_the_same_frame(sent, read):
    result = compare_items([wp(frame=sent)], [wp(frame=read)], firmware="ardupilot")
    assert result.ok and fields_of(result, tolerated=True) == ["frame"]


def test_different_frames_are_a_mismatch():
    assert not compare_items([wp(frame=6)], [wp(frame=5)]).ok  # relative vs absolute


def test_ardupilot_nan_params_read_back_as_zero():
    sent, read = wp(param4=NAN), wp(param4=0.0)
    assert compare_items([wp(0), sent], [wp(0), read], firmware="ardupilot").ok
    assert not compare_items([sent], [read], firmware="px4").ok
    assert not compare_items([sent], [read], firmware=None).ok


def test_ardupilot_forces_autocontinue_one_and_reports_it():
    sent, read = wp(autocontinue=0), wp(autocontinue=1)
    result = compare_items([wp(0), sent], [wp(0), read], firmware="ardupilot")
    assert result.ok
    (diff,) = result.tolerated
    assert diff.field == "autocontinue" and "ArduPilot" in diff.reason and "0" in str(diff)
    assert not compare_items([sent], [read], firmware="px4").ok
    # The other way round is never a quirk.
    assert not compare_items([wp(0), read], [wp(0), sent], firmware="ardupilot").ok


def test_ardupilot_seq0_home_is_ignored_for_missions_only():
    placeholder = wp(0, frame=0, command=16, x=0, y=0, z=0.0, param1=0.0, param2=0.0,
                     param4=0.0)  # fmt: skip
    vehicle_home = replace(placeholder, x=473977000, y=85455000, z=488.2)
    result = compare_items([placeholder, wp(1)], [vehicle_home, wp(1)], firmware="ardupilot")
    assert result.ok and fields_of(result, tolerated=True) == ["home"]
    # PX4 has no home item: seq 0 is a real item.
    assert not compare_items([placeholder], [vehicle_home], firmware="px4").ok
    # Fences have no home either.
    fence = replace(placeholder, command=5001, mission_type=1, frame=5, param1=3.0)
    moved = replace(fence, x=fence.x + 10)
    assert not compare_items([fence], [moved], firmware="ardupilot", mission_type=1).ok


def test_ardupilot_altitude_in_centimetres():
    sent = wp(z=12.3456)
    ok = replace(sent, z=12.34)
    far = replace(sent, z=12.32)
    assert compare_items([wp(0), sent], [wp(0), ok], firmware="ardupilot").ok
    assert not compare_items([wp(0), sent], [wp(0), far], firmware="ardupilot").ok
    assert not compare_items([sent], [ok], firmware="px4").ok


def test_ardupilot_waypoint_hold_time_whole_seconds_and_ignored_params():
    sent = wp(param1=2.7, param2=0.4, param3=1.0, param4=90.0)
    read = replace(sent, param1=2.0, param2=0.0, param3=0.0, param4=0.0)
    result = compare_items([wp(0), sent], [wp(0), read], firmware="ardupilot")
    assert result.ok and sorted(fields_of(result)) == ["param1", "param2", "param3", "param4"]
    rounded_up = replace(read, param1=3.0)  # truncation, never rounding up
    assert not compare_items([wp(0), sent], [wp(0), rounded_up], firmware="ardupilot").ok


def test_px4_unstored_params_read_back_as_zero():
    # NAV_WAYPOINT p3 and TAKEOFF p1 are not kept by PX4.
    sent = [wp(0, command=22, param1=15.0, param4=NAN), wp(1, param3=3.0)]
    read = [replace(sent[0], param1=0.0), replace(sent[1], param3=0.0)]
    result = compare_items(sent, read, firmware="px4")
    assert result.ok and fields_of(result, tolerated=True) == ["param1", "param3"]
    # A stored param that reads back 0 is a real mismatch.
    assert not compare_items([wp(param2=0.5)], [wp(param2=0.0)], firmware="px4").ok
    # Non-positional items keep every param.
    speed = MissionItem(seq=0, frame=2, command=178, param1=1.0, param2=5.0, param3=-1.0)
    assert not compare_items([speed], [replace(speed, param3=0.0)], firmware="px4").ok


@pytest.mark.parametrize(("sent", "read"), [(-90.0, 270.0), (450.0, 90.0), (-0.0, 0.0)])
def test_px4_yaw_wrapped_to_0_360(sent, read):
    stored = float(np.float32(math.degrees(np.float32(math.radians(read)))))
    result = compare_items([wp(param4=sent)], [wp(param4=stored)], firmware="px4")
    assert result.ok


def test_px4_yaw_off_by_a_degree_is_a_mismatch():
    assert not compare_items([wp(param4=-90.0)], [wp(param4=271.0)], firmware="px4").ok


def test_mismatch_lists_every_real_difference():
    sent = [wp(0), wp(1), wp(2)]
    read = [wp(0, x=1), wp(1), wp(2, z=99.0)]
    with pytest.raises(VerificationError) as info:
        verify_items(sent, read)
    assert [(d.seq, d.field) for d in info.value.mismatches] == [(0, "x"), (2, "z")]
    assert "and 1 more" in str(info.value)


# --- per-command storage, as read off PX4 mavlink_mission.cpp and ArduPilot AP_Mission.cpp ---

TAKEOFF = MissionItem(seq=1, frame=6, command=22, param4=NAN, x=473977420, y=85455940, z=6.0)
SPEED = MissionItem(seq=2, frame=2, command=178, param1=1.0, param2=4.0, param3=-1.0)
LAND = MissionItem(seq=3, frame=6, command=21, param4=NAN, x=473977420, y=85455940)
RTL = MissionItem(seq=3, frame=2, command=20)
LOITER = MissionItem(seq=3, frame=6, command=17, param3=2.5, param4=NAN, x=473977420, y=1, z=9.0)
HOME0 = wp(0)


def ardupilot(sent, read, mission_type=0):
    if mission_type == 0:
        sent, read = [HOME0, *sent], [HOME0, *read]
    return compare_items(sent, read, firmware="ardupilot", mission_type=mission_type)


def test_ardupilot_non_location_commands_come_back_in_frame_0_with_no_coordinates():
    for sent in (SPEED, RTL):
        read = replace(sent, frame=0)
        result = ardupilot([sent], [read])
        assert result.ok and fields_of(result, tolerated=True) == ["frame"]
        assert "not a location" in result.tolerated[0].reason
    # x / y / z of a non-location command are not stored: they read back 0 ...
    odd = replace(SPEED, x=5, z=3.0)
    assert ardupilot([odd], [replace(odd, frame=0, x=0, z=0.0)]).ok
    # ... but any other value is a corruption, and so is a changed speed.
    assert not ardupilot([odd], [replace(odd, frame=0, x=6)]).ok
    assert not ardupilot([SPEED], [replace(SPEED, frame=0, param2=5.0)]).ok
    # A location command in frame 0 is a different altitude reference, not a quirk.
    assert not ardupilot([TAKEOFF], [replace(TAKEOFF, frame=0)]).ok


def test_ardupilot_land_param4_is_a_direction_flag():
    result = ardupilot([LAND], [replace(LAND, param4=1.0)])  # NaN -> +1 (is_negative false)
    assert result.ok and "direction" in result.tolerated[0].reason
    assert ardupilot([replace(LAND, param4=-30.0)], [replace(LAND, param4=-1.0)]).ok
    assert not ardupilot([LAND], [replace(LAND, param4=-1.0)]).ok
    # The reference's real ArduCopter SITL read NaN params back as 0.0: allowed as well.
    zero = ardupilot([LAND], [replace(LAND, param4=0.0)])
    assert zero.ok and "NaN params as 0.0" in zero.tolerated[0].reason
    assert not ardupilot([replace(LAND, param4=-30.0)], [replace(LAND, param4=0.0)]).ok


def test_ardupilot_takeoff_keeps_pitch_as_an_integer_and_no_yaw():
    sent = replace(TAKEOFF, param1=15.9, param4=90.0)
    result = ardupilot([sent], [replace(sent, param1=15.0, param4=0.0)])
    assert result.ok and sorted(fields_of(result, tolerated=True)) == ["param1", "param4"]
    assert not ardupilot([sent], [replace(sent, param1=16.0, param4=0.0)]).ok


def test_ardupilot_loiter_radius_in_whole_metres_with_its_sign():
    assert ardupilot([LOITER], [replace(LOITER, param3=2.0, param4=0.0)]).ok
    ccw = replace(LOITER, param3=-2.5)
    assert ardupilot([ccw], [replace(ccw, param3=-2.0, param4=0.0)]).ok
    assert not ardupilot([ccw], [replace(ccw, param3=2.0, param4=0.0)]).ok


def test_ardupilot_fence_items_come_back_in_frame_0_without_altitude_or_autocontinue():
    sent = MissionItem(seq=0, frame=6, command=5001, param1=4.0, x=473970000, y=85450000,
                       z=5.0, mission_type=1)  # fmt: skip
    read = replace(sent, frame=0, z=0.0, autocontinue=0)
    result = ardupilot([sent], [read], mission_type=1)
    assert result.ok and sorted(fields_of(result)) == ["autocontinue", "frame", "z"]
    assert not ardupilot([sent], [replace(read, param1=3.0)], mission_type=1).ok
    assert not ardupilot([sent], [replace(read, y=sent.y + 1)], mission_type=1).ok
    # autocontinue 0 is ArduPilot's fence readback; 1 -> 0 in a mission is not.
    assert not ardupilot([wp(1)], [wp(1, autocontinue=0)]).ok


def test_ardupilot_rally_altitude_in_whole_metres():
    sent = MissionItem(seq=0, frame=6, command=5100, x=473975000, y=85452000, z=15.7,
                       mission_type=2)  # fmt: skip
    read = replace(sent, frame=3, z=15.0, autocontinue=0)
    assert ardupilot([sent], [read], mission_type=2).ok
    assert not ardupilot([sent], [replace(read, z=14.0)], mission_type=2).ok
    assert not ardupilot([sent], [replace(read, z=15.7 + 1)], mission_type=2).ok


def test_px4_fence_points_come_back_in_global_int_and_round_the_vertex_count():
    sent = MissionItem(seq=0, frame=6, command=5002, param1=3.0, x=473970000, y=85450000,
                       mission_type=1)  # fmt: skip
    result = compare_items([sent], [replace(sent, frame=5)], firmware="px4", mission_type=1)
    assert result.ok and "altitude reference" in result.tolerated[0].reason
    assert not compare_items([sent], [replace(sent, frame=5)], firmware="px4").ok  # mission
    odd = replace(sent, param1=3.4)
    assert compare_items([odd], [sent], firmware="px4", mission_type=1).ok  # uint16(p + 0.5)
    assert not compare_items([odd], [replace(sent, param1=4.0)], firmware="px4",
                             mission_type=1).ok  # fmt: skip


def test_px4_frame_mission_coordinates_pass_through_float32_params():
    sent = replace(SPEED, x=123456789)
    read = replace(sent, x=round(float(np.float32(123456789))))
    assert read.x != sent.x
    assert compare_items([sent], [read], firmware="px4").ok
    assert not compare_items([sent], [replace(sent, x=123456700)], firmware="px4").ok


def _builder_missions():
    return [mission for _, _, mission in all_builder_missions()]


@pytest.mark.parametrize("vehicle", ["px4", "ardupilot"])
def test_builder_missions_pass_against_the_firmware_storage_model(vehicle):
    # The loopback's storage model and compare's tolerances read the same FirmwareProfile
    # table (missions.firmware), so this only checks that the two readings of it agree over
    # every item the builder emits; the table itself is checked against real PX4 1.15.2
    # readbacks in test_firmware_transcripts.py.
    model = px4_firmware_readback if vehicle == "px4" else ardupilot_firmware_readback
    for mission in _builder_missions():
        plan = mission.for_firmware(vehicle)
        for kind, items in ((0, plan.items), (1, plan.fence)):
            assert items
            read = [model(i) for i in items]
            result = verify_items(items, read, firmware=vehicle, mission_type=kind)
            assert result.ok
            if vehicle == "ardupilot" and kind == 0:
                assert "frame" in {d.field for d in result.tolerated if d.seq == 2}  # SPEED


@pytest.mark.parametrize("vehicle", ["px4", "ardupilot"])
@pytest.mark.parametrize(
    ("field", "change"),
    [("x", lambda i: replace(i, x=i.x + 1)), ("y", lambda i: replace(i, y=-i.y)),
     ("z", lambda i: replace(i, z=i.z + 1.0)), ("param1", lambda i: replace(i, param1=9.0)),
     ("command", lambda i: replace(i, command=17))],
)  # fmt: skip
def test_a_corrupted_builder_item_is_still_caught(vehicle, field, change):
    model = px4_firmware_readback if vehicle == "px4" else ardupilot_firmware_readback
    plan = _builder_missions()[0].for_firmware(vehicle)
    read = [model(i) for i in plan.items]
    target = next(i.seq for i in plan.items if i.command == 16 and i.seq > 0)  # not home
    read[target] = change(read[target])
    with pytest.raises(VerificationError) as info:
        verify_items(plan.items, read, firmware=vehicle)
    assert (info.value.seq, info.value.field) == (target, field)
    with pytest.raises(VerificationError) as info:
        verify_items(plan.items, read[:-1], firmware=vehicle)  # a dropped item
    assert info.value.field == "count"


_finite = st.floats(min_value=-1000.0, max_value=1000.0, allow_nan=False, width=32)


@st.composite
def _items(draw, vehicle):
    """Items the builder's commands can carry, as each firmware would accept them."""
    command = draw(st.sampled_from([16, 17, 20, 21, 22, 178]))
    located = command not in (20, 178)
    # ArduPilot's sanity_check_params: NaN only in param4 of NAV_WAYPOINT / LAND / TAKEOFF.
    nan_p4 = vehicle == "px4" or command in (16, 21, 22)
    p4 = draw(st.one_of(_finite, st.just(NAN)) if nan_p4 else _finite)
    return MissionItem(
        seq=1, frame=draw(st.sampled_from([3, 6])) if located else 2, command=command,
        param1=draw(st.floats(min_value=0.0, max_value=600.0, width=32)),
        param2=draw(_finite), param3=draw(_finite), param4=p4,
        x=draw(st.integers(-900_000_000, 900_000_000)) if located else 0,
        y=draw(st.integers(-1_800_000_000, 1_800_000_000)) if located else 0,
        z=draw(st.floats(min_value=-100.0, max_value=5000.0, width=32)) if located else 0.0,
    )  # fmt: skip


@pytest.mark.parametrize("vehicle", ["px4", "ardupilot"])
@settings(max_examples=150, deadline=None)
@given(data=st.data())
def test_any_item_through_the_firmware_model_verifies_and_a_moved_one_does_not(vehicle, data):
    item = data.draw(_items(vehicle))
    model = px4_firmware_readback if vehicle == "px4" else ardupilot_firmware_readback
    home = [HOME0] if vehicle == "ardupilot" else []
    read = model(item)
    assert compare_items([*home, item], [*home, read], firmware=vehicle).ok
    if item.frame != 2:
        delta = data.draw(st.integers(1, 10_000) | st.integers(-10_000, -1))
        moved = replace(read, x=read.x + delta)
        assert not compare_items([*home, item], [*home, moved], firmware=vehicle).ok
        higher = replace(read, z=read.z + 0.5)
        assert not compare_items([*home, item], [*home, higher], firmware=vehicle).ok
