"""The friendly model converts to the wire in one place, exactly, and back."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from missions import (
    ChangeSpeed,
    FenceVertex,
    Land,
    LoiterUnlimited,
    MissionItem,
    MissionValueError,
    RawItem,
    ReturnToLaunch,
    Takeoff,
    Waypoint,
    from_item,
    to_item,
)
from missions.model import deg_to_e7, e7_to_deg

from .strategies import mission_items


def test_degrees_to_degE7_rounds_instead_of_truncating():
    assert deg_to_e7(47.12345678) == 471234568  # truncation would give ...567
    assert deg_to_e7(-8.00000009) == -80000001  # and ...000 towards zero for negatives
    assert deg_to_e7(1e-7 * 0.5000001) == 1
    assert e7_to_deg(deg_to_e7(-179.9999999)) == -179.9999999


@pytest.mark.parametrize(
    "action",
    [
        Waypoint(lat_deg=47.1, lon_deg=8.5, alt_m=20.0, acceptance_radius_m=1.5, hold_s=2.0),
        Waypoint(lat_deg=-33.9, lon_deg=151.2, alt_m=5.0, acceptance_radius_m=0.25, yaw_deg=90.0),
        Takeoff(lat_deg=47.1, lon_deg=8.5, alt_m=10.0),
        Land(lat_deg=47.1, lon_deg=8.5),
        LoiterUnlimited(lat_deg=47.1, lon_deg=8.5, alt_m=30.0, radius_m=5.0),
        ReturnToLaunch(),
        ChangeSpeed(speed_m_s=7.5),
        FenceVertex(lat_deg=47.1, lon_deg=8.5, vertex_count=4, inclusion=False),
    ],
)
def test_friendly_actions_round_trip_through_the_wire_model(action):
    item = to_item(action, seq=5)
    assert item.seq == 5
    assert from_item(item) == action


def test_yaw_none_is_nan_on_the_wire():
    item = to_item(Takeoff(lat_deg=1.0, lon_deg=2.0, alt_m=3.0), seq=0, current=1)
    assert math.isnan(item.param4) and item.current == 1
    assert from_item(item).yaw_deg is None


def test_params_are_float32_as_on_the_wire():
    item = to_item(Waypoint(lat_deg=1, lon_deg=2, alt_m=12.3, acceptance_radius_m=0.37), seq=0)
    assert item.z == pytest.approx(12.3, abs=1e-6) and item.z != 12.3
    assert item.param2 == float(__import__("numpy").float32(0.37))


@settings(max_examples=200, deadline=None)
@given(items=mission_items(max_size=6))
def test_every_item_survives_from_item_then_to_item(items):
    for item in items:
        assert to_item(from_item(item), seq=item.seq, current=item.current) == item


def test_unknown_commands_become_raw_items():
    item = MissionItem(seq=3, frame=3, command=31005, param1=1.5, x=1, y=2, z=3.0)
    action = from_item(item)
    assert isinstance(action, RawItem)
    assert to_item(action, seq=3) == item


@pytest.mark.parametrize(
    "make",
    [
        lambda: Waypoint(lat_deg=91, lon_deg=0, alt_m=1, acceptance_radius_m=1),
        lambda: Waypoint(lat_deg=0, lon_deg=-181, alt_m=1, acceptance_radius_m=1),
        lambda: Waypoint(lat_deg=0, lon_deg=0, alt_m=float("nan"), acceptance_radius_m=1),
        lambda: Waypoint(lat_deg=0, lon_deg=0, alt_m=1, acceptance_radius_m=0.01),
        lambda: Waypoint(lat_deg=0, lon_deg=0, alt_m=1, acceptance_radius_m=1, hold_s=-1),
        lambda: Waypoint(lat_deg=0, lon_deg=0, alt_m=1, acceptance_radius_m=1, yaw_deg=math.inf),
        lambda: Takeoff(lat_deg=0, lon_deg=0, alt_m=0),
        lambda: ChangeSpeed(speed_m_s=0),
        lambda: FenceVertex(lat_deg=0, lon_deg=0, vertex_count=2),
        lambda: LoiterUnlimited(lat_deg=0, lon_deg=0, alt_m=5, radius_m=-1),
    ],
)
def test_friendly_values_are_validated(make):
    with pytest.raises(MissionValueError):
        make()


def test_waypoint_with_tiny_acceptance_radius_is_not_mistaken_for_a_friendly_one():
    # p2 = 0 means "NAV_ACC_RAD" on PX4: keep the item as it is, never "fix" it.
    item = MissionItem(seq=0, frame=3, command=16, param2=0.0, x=1, y=1, z=5.0)
    assert isinstance(from_item(item), RawItem)


@given(st.floats(-90, 90), st.floats(-180, 180))
def test_deg_e7_round_trip_is_within_half_a_unit(lat, lon):
    assert abs(e7_to_deg(deg_to_e7(lat)) - lat) <= 0.5e-7 + 1e-15
    assert abs(e7_to_deg(deg_to_e7(lon)) - lon) <= 0.5e-7 + 1e-15
