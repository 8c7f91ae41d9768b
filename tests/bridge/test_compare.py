"""Readback comparison: float32 / degE7 tolerances and each firmware quirk, both ways."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_bridge.compare import compare_items, verify_items
from mavlink_bridge.errors import VerificationError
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
