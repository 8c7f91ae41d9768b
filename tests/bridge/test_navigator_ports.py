"""The loopback's ports of the firmwares' navigators against the firmwares' own unit tests
(the expected values and properties their maintainers wrote):

- ArduPilot ``libraries/AP_Math/tests/test_scurve.cpp`` (``SCurve::calculate_path``);
- PX4 ``src/lib/motion_planning/VelocitySmoothingTest.cpp`` and
  ``TrajectoryConstraintsTest.cpp`` (v1.15.2).

Plus what an S-curve leg must do whatever the numbers: start and end at rest on the leg, and
never exceed the leg's speed and acceleration limits.
"""

from __future__ import annotations

import math

import pytest

from mavlink_bridge.loopback._px4_nav import _Axis, xy_speed_from_waypoints
from mavlink_bridge.loopback._scurve import SCurve, _calculate_path


def test_scurve_calculate_path_matches_ardupilots_test_vector():
    # TEST(LinesScurve, test_calculate_path): Sm 62.8319, Jm 10, V0 0, Am 5, Vm 10, L 100.
    jm, _tj, t2, t4, t6 = _calculate_path(62.8319, 10, 0, 5, 10, 100)
    assert jm == pytest.approx(10, rel=1e-6)
    assert t2 == pytest.approx(0.25000018, rel=1e-5)
    assert t4 == pytest.approx(1.2500002, rel=1e-5)
    assert t6 == pytest.approx(0.25000018, rel=1e-5)


@pytest.mark.parametrize("length", [0.5, 2.0, 12.0, 100.0])
@pytest.mark.parametrize("speed", [1.0, 3.0, 10.0])
def test_scurve_leg_goes_from_rest_to_rest_within_its_limits(length, speed):
    accel, jerk = 2.5, 1.0
    snap = jerk * math.pi / (2 * 0.15) * 0.5  # AC_WPNav with ATC_INPUT_TC 0.15
    leg = SCurve()
    leg.calculate_track((0.0, 0.0), (length, 0.0), speed, accel, snap, jerk)
    end = leg.time_end()
    assert end > 0
    samples = [leg.at_time(end * k / 400) for k in range(401)]
    assert samples[0] == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    a_end, v_end, p_end = samples[-1]
    assert p_end == pytest.approx(length, abs=1e-4) and abs(v_end) < 1e-4 and abs(a_end) < 1e-4
    assert all(-1e-6 <= v <= speed + 1e-6 for _, v, _ in samples)
    assert all(abs(a) <= accel + 1e-6 for a, _, _ in samples)
    positions = [p for _, _, p in samples]
    assert positions == sorted(positions)


def _axes(j_max, a_max, v_max, a0, v0):
    axes = []
    for a, v in zip(a0, v0, strict=True):
        axis = _Axis()
        axis.max_jerk, axis.max_accel, axis.max_vel = j_max, a_max, v_max
        axis.reset(a, v, 0.0)
        axes.append(axis)
    return axes


def _synchronise(axes, setpoints):
    for axis, sp in zip(axes, setpoints, strict=True):
        axis.update_durations(sp)
    longest = max(range(len(axes)), key=lambda i: axes[i].total_time())
    total = axes[longest].total_time()
    for i, axis in enumerate(axes):
        if i != longest and axis.total_time() < total:
            axis.durations_given_total(total)


def test_velocity_smoothing_time_synchronization_as_px4_tests_it():
    # TEST_F(VelocitySmoothingTest, testTimeSynchronization)
    axes = _axes(55.2, 6.0, 6.0, (0.22, 0.0), (2.47, -5.59e-6))
    _synchronise(axes, (-3.0, 1.0))
    assert abs(axes[0].total_time() - axes[1].total_time()) <= 1e-4


def test_velocity_smoothing_reaches_a_constant_setpoint_as_px4_tests_it():
    # TEST_F(VelocitySmoothingTest, testConstantSetpoint): jerk 55.2, accel 6, speed 6.
    axes = _axes(55.2, 6.0, 6.0, (0.0, 0.0), (0.0, 0.0))
    setpoints = (-3.0, -1.0)
    dt = 0.01
    _synchronise(axes, setpoints)
    steps = math.ceil(axes[0].total_time() / dt)
    for _ in range(steps):
        for axis in axes:
            axis.update_traj(dt, 1.0)
            assert abs(axis.a) <= axis.max_accel + 1e-6
            assert abs(axis.v) <= axis.max_vel + 1e-6
        _synchronise(axes, setpoints)
    for axis, sp in zip(axes, setpoints, strict=True):
        assert abs(axis.v - sp) <= 0.01
        assert abs(axis.a) <= 1e-4


# TrajectoryConstraintsTest's configuration: acceptance radius 0.99 m, accel 3, jerk 10,
# speed 10, MPC_XY_TRAJ_P 0.8; vehicle (10, 10), target (20, 10).
CONFIG = {"accept_radius": 0.99, "accel": 3.0, "jerk": 10.0, "max_speed": 10.0,
          "radius_scale": 0.8}  # fmt: skip
VEHICLE, TARGET = (10.0, 10.0), (20.0, 10.0)


def test_straight_through_a_waypoint_is_as_fast_as_straight_to_the_end():
    # testStraight: next = target + 2 (target - vehicle), target half-way between.
    nxt = (40.0, 10.0)
    through = xy_speed_from_waypoints((VEHICLE, (25.0, 10.0), nxt), **CONFIG)
    assert through == pytest.approx(xy_speed_from_waypoints((VEHICLE, nxt), **CONFIG))


@pytest.mark.parametrize(
    ("nxt", "low", "high"),
    [((20.0, 20.0), 1.0, 1.03),   # test90Angle: slightly faster than stopping
     ((25.0, 15.0), 1.03, 1.06),  # test45Angle
     ((30.0, 11.7), 1.25, 1.30)],  # test10Angle
)  # fmt: skip
def test_turn_speed_against_stopping_as_px4_tests_it(nxt, low, high):
    through = xy_speed_from_waypoints((VEHICLE, TARGET, nxt), **CONFIG)
    stop = xy_speed_from_waypoints((VEHICLE, TARGET), **CONFIG)
    assert stop * low < through < stop * high
