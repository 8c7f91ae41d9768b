"""Missions built under the PX4 tracking envelope keep clearance >= r as flown, or are refused.

The door / bend family of issue 11 (doors 3-5 cells, L-bends 4-6 cells at 0.5 m, r 0.55-1.4 m)
is planned and built with ``envelope="auto"``. Each accepted mission is checked against an
independent oracle: shapely's distance from each flown leg to the union of the obstacle squares
(our clearance code is not used), minus the deviation the recorded envelope allows there
(looked up in the envelope file's own rows, not through `TrackingEnvelope`), must be >= r, and
the builder's reported worst case must equal the smallest such value. Each refused one must be
short where it says, by what it says.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely.ops
from shapely.geometry import LineString, box
from shapely.ops import unary_union

from missions import FlightSettings, GeoReference, build_mission_flown
from missions.flown import FlownClearanceError, turn_angles_deg
from missions.model import Command
from planner import DroneSpec, NoPathError, OccupancyGrid, inflate, plan_path

REPO = Path(__file__).resolve().parents[2]
ENVELOPE = json.loads((REPO / "missions/envelopes/px4-1.15.2.json").read_text())
RES = 0.5
MARGIN = 0.5


def door(cells: int) -> OccupancyGrid:
    blocked = np.zeros((25, 61), dtype=bool)
    blocked[12, :] = True
    blocked[12, 28 : 28 + cells] = False
    return OccupancyGrid(blocked=blocked, resolution_m=RES)


def bend(cells: int) -> OccupancyGrid:
    blocked = np.ones((40, 44), dtype=bool)
    blocked[1:13, 1:17] = False
    blocked[13 : 24 + cells, 8 : 8 + cells] = False
    blocked[24 : 24 + cells, 8:31] = False
    blocked[16:39, 31:43] = False
    return OccupancyGrid(blocked=blocked, resolution_m=RES)


def open_room() -> OccupancyGrid:
    blocked = np.zeros((200, 160), dtype=bool)
    blocked[100, :] = True
    blocked[100, 78:84] = False  # a 3 m door in a long wall
    return OccupancyGrid(blocked=blocked, resolution_m=RES)


FAMILIES = {"door": (door, (8, 4), (52, 20)), "bend": (bend, (8, 6), (37, 27))}
CASES = [(f, c) for f, widths in (("door", (3, 4, 5)), ("bend", (4, 5, 6))) for c in widths]
RADII = (0.55, 0.7, 0.85, 1.0, 1.2, 1.4)


def obstacles(grid: OccupancyGrid):
    """The obstacle squares and the outside of the map rectangle (the inclusion fence keeps
    the centre inside it: distance 0 there), cell units."""
    squares = unary_union(
        [box(x - 0.5, y - 0.5, x + 0.5, y + 0.5) for y, x in np.argwhere(grid.blocked)]
    )
    h, w = grid.shape
    outside = box(-50, -50, w + 50, h + 50).difference(box(-0.5, -0.5, w - 0.5, h - 0.5))
    return squares, outside


# -- the envelope file's rows, read directly: the oracle does not use TrackingEnvelope -------


def _rows(key: str):
    return ENVELOPE.get(key, [])


def _floor() -> float:
    return ENVELOPE["acceptance_radius_floor"]["min_acceptance_radius_m"]


def straight_dev(speed: float) -> float:
    at = min(e["speed_m_s"] for e in ENVELOPE["straight_cross_track_m"] if e["speed_m_s"] >= speed)
    return next(e["cross_track_m"] for e in ENVELOPE["straight_cross_track_m"]
                if e["speed_m_s"] == at)  # fmt: skip


def corner_dev(speed: float, turn: float, radius: float, hold: bool) -> float:
    # The file's bounds on the next flight per measured combination (bench/sitl_envelope.py).
    rows = _rows("hold_corner_bounds" if hold else "corner_bounds")
    s = min(e["speed_m_s"] for e in rows if e["speed_m_s"] >= speed - 1e-9)
    t = min(round(e["turn_deg"]) for e in rows if round(e["turn_deg"]) >= turn - 1e-9)
    cell = [
        e for e in rows
        if e["speed_m_s"] == s and round(e["turn_deg"]) == t
        and abs(e["acceptance_radius_m"] - radius) < 1e-9
    ]  # fmt: skip
    assert cell, (speed, turn, radius, hold)
    assert not any(e["missed"] for e in cell), ("a missed combination was chosen", cell)
    return max(max(e["outside_m"], e["inside_m"], e["max_offset_next_leg_m"]) for e in cell)


def stop_dev(speed: float, radius: float) -> float:
    """A stop at the goal: the worst stop measured at that speed and radius, any turn."""
    turns = {round(e["turn_deg"]) for e in _rows("hold_corner_bounds")}
    return max(corner_dev(speed, t, radius, True) for t in turns)


def settings(**kw) -> FlightSettings:
    return FlightSettings(cruise_alt_m=10, cruise_speed_m_s=kw.pop("speed", 5.0),
                          envelope="auto", **kw)  # fmt: skip


def build(grid, start, goal, radius, **kw):
    drone = DroneSpec(radius_m=radius, safety_margin_m=MARGIN)
    inflated = inflate(grid, drone, "local", "open")
    path = plan_path(inflated, start, goal)
    georef = GeoReference.for_grid(grid, origin_lat_deg=47.39, origin_lon_deg=8.54)
    return path, build_mission_flown(path, inflated, georef, drone, settings(**kw))


def oracle_worst(flown, squares, outside, radius: float) -> float:
    """min over legs (shapely clearance - cross-track at the leg's speed) and corners (min
    shapely clearance of the legs within reach - the corner deviation) (metres)."""
    p = flown.points_xy
    legs = [LineString([a, b]) for a, b in itertools.pairwise(p)]
    clear = np.array([leg.distance(squares) * RES for leg in legs])
    fence = np.array([leg.distance(outside) * RES for leg in legs])
    slack = np.minimum(clear - radius, fence)
    lengths = np.hypot(*np.diff(p, axis=0).T) * RES
    cum = np.concatenate([[0.0], np.cumsum(lengths)])
    speed = flown.segment_speed_m_s
    turns = turn_angles_deg(p)
    worst = math.inf
    for j in range(len(legs)):
        dev = straight_dev(speed[j])
        assert slack[j] >= dev - 1e-6, f"leg {j}: slack {slack[j]:.3f} < {dev:.3f}"
        worst = min(worst, clear[j] - dev)
    for i in range(1, len(p) - 1):
        if turns[i] < 1.0:
            continue
        window = max(6.0, 2.0 * 5.0)
        near = [j for j in range(len(legs))
                if max(cum[j] - cum[i], cum[i] - cum[j + 1], 0.0) <= window]  # fmt: skip
        v = max(speed[i - 1], speed[i])
        dev = corner_dev(v, turns[i], flown.acceptance_radius_m[i], bool(flown.hold[i]))
        assert slack[near].min() >= dev - 1e-6, f"corner {i}: {slack[near].min():.3f} < {dev}"
        worst = min(worst, slack[near].min() + radius - dev)
    # The goal: the vehicle brakes to a stop there and lands.
    # Over the route's last 10 m (the window at 5 m/s), cut out with shapely.
    route = LineString(p)
    tail = shapely.ops.substring(route, max(route.length - 10.0 / RES, 0.0), route.length)
    tail_slack = min(tail.distance(squares) * RES - radius, tail.distance(outside) * RES)
    dev = stop_dev(speed[-1], flown.acceptance_radius_m[len(p) - 1])
    assert tail_slack >= dev - 1e-6, f"goal: {tail_slack:.3f} < {dev}"
    return min(worst, tail_slack + radius - dev)


@pytest.mark.parametrize("family, cells", CASES)
def test_door_and_bend_family_keeps_r_under_the_envelope_or_is_refused(family, cells):
    make, start, goal = FAMILIES[family]
    grid = make(cells)
    squares, outside = obstacles(grid)
    outcomes = []
    for radius in RADII:
        try:
            _, (mission, flown) = build(grid, start, goal, radius)
        except NoPathError:
            outcomes.append("no route")
            continue
        except FlownClearanceError as err:
            assert err.shortfall_m > 0
            assert "short by" in str(err) and f"{err.shortfall_m:.3f}" in str(err)
            outcomes.append("refused")
            continue
        assert flown is not None
        worst = oracle_worst(flown, squares, outside, radius)
        assert worst >= radius - 1e-6
        assert flown.worst_clearance_m == pytest.approx(worst, abs=1e-6)
        # Acceptance radii PX4 met in the recordings: never below the measured floor.
        assert flown.acceptance_radius_m[1:].min() >= _floor() - 1e-9
        # The mission flies what the plan says: speeds before each leg, stops at the corners.
        waypoints = [i for i in mission.items if i.command == Command.NAV_WAYPOINT]
        assert len(waypoints) == len(flown.points_xy) - 1
        held = [w.param1 > 0 for w in waypoints[:-1]]
        assert held == [bool(h) for h in flown.hold[1:-1]]
        commanded, leg, current = [], -1, None
        for item in mission.items:
            if item.command == Command.DO_CHANGE_SPEED:
                current = item.param2
            elif item.command == Command.NAV_WAYPOINT:
                leg += 1
                commanded.append(current)
        np.testing.assert_allclose(commanded, flown.segment_speed_m_s)
        outcomes.append("flown")
    assert len(outcomes) == len(RADII)


def test_a_long_straight_through_a_door_slows_for_the_door_only(monkeypatch):
    # The builder's policy on an envelope where slower is more precise on a straight leg
    # (ArduCopter-like; PX4 SIH's measured straight-leg bound is not monotonic in speed: 0.76 m
    # at 1 m/s, 0.56 m at 2 m/s): the committed PX4 corners, straight legs 0.25 m at 1 m/s and
    # 0.5 m at 2 m/s. The drone's radius leaves just the 1 m/s precision in the door (the route
    # at x = 81 passes 2.5 cells, 1.25 m, from the door post).
    import missions.builder
    from missions.envelope import TrackingEnvelope

    rows = {1.0: 0.25, 2.0: 0.5}
    envelope = TrackingEnvelope.from_dict({
        **ENVELOPE,
        "straight_cross_track_m": [{"speed_m_s": v, "cross_track_m": d} for v, d in rows.items()],
    })  # fmt: skip
    monkeypatch.setattr(missions.builder, "load_envelope", lambda firmware: envelope)

    def straight_dev(speed):
        return rows[min(v for v in rows if v >= speed - 1e-9)]

    precise, cruise = 1.0, 2.0
    # (0.03 m below that: from about 1.02 m the planner's route jogs one cell at the door.)
    radius = round(1.25 - rows[precise] - 0.03, 3)
    grid = open_room()
    _, (mission, flown) = build(grid, (81, 2), (81, 170), radius, speed=cruise)
    speeds = flown.segment_speed_m_s
    # Approach and exit waypoints on the straight line, slow between them, fast outside.
    assert len(flown.points_xy) == 4
    assert np.allclose(flown.points_xy[:, 0], 81)
    assert straight_dev(speeds[1]) <= 1.25 - radius
    assert speeds[0] > speeds[1] < speeds[2]
    assert flown.points_xy[1][1] < 99.5 and flown.points_xy[2][1] > 100.5
    # The approach waypoint leaves room to brake from the first leg's speed at half
    # MPC_ACC_HOR before the door's tight part begins.
    accel = 0.5 * ENVELOPE["holds_for_params"]["MPC_ACC_HOR"]
    brake_m = (speeds[0] ** 2 - speeds[1] ** 2) / (2 * accel)
    assert (99.5 - flown.points_xy[1][1]) * RES >= brake_m - 0.5
    changes = [i.param2 for i in mission.items if i.command == Command.DO_CHANGE_SPEED]
    assert changes == [speeds[0], speeds[1], speeds[2]]


def test_wall_door_r074_is_refused_with_exit_3_naming_the_leg(capsys, tmp_path):
    from missionctl.cli import main

    code = main(["plan", "--map", str(REPO / "tests/data/maps/wall_door.map"), "--start", "5,5",
                 "--goal", "55,20", "--drone-radius", "0.74", "--safety-margin", "0.5",
                 "--resolution", "0.5", "--origin", "47.39,8.54", "--no-figure", "--out",
                 str(tmp_path)])  # fmt: skip
    errors = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert code == 3
    assert len(errors) == 1 and errors[0].startswith("error: leg ")
    assert "leaves 0.010 m over the drone radius 0.74 m" in errors[0]
    assert "short by" in errors[0]
    assert not list(tmp_path.iterdir())  # nothing written for a refused plan


def test_ardupilot_is_built_under_the_arducopter_envelope_with_one_wpnav_radius():
    grid = door(5)
    drone = DroneSpec(radius_m=0.55, safety_margin_m=MARGIN)
    inflated = inflate(grid, drone, "local", "open")
    path = plan_path(inflated, (8, 4), (52, 20))
    georef = GeoReference.for_grid(grid, origin_lat_deg=47.39, origin_lon_deg=8.54)
    settings = FlightSettings(cruise_alt_m=10, cruise_speed_m_s=3, firmware="ardupilot",
                              envelope="auto")  # fmt: skip
    mission, flown = build_mission_flown(path, inflated, georef, drone, settings)
    assert flown is not None and flown.envelope_version.startswith("ArduCopter")
    # ArduCopter has one acceptance radius for every waypoint (WPNAV_RADIUS).
    assert len({float(r) for r in flown.acceptance_radius_m[1:]}) == 1
    cm = round(float(flown.acceptance_radius_m[-1]) * 100)
    assert any(f"WPNAV_RADIUS {cm} cm, WPNAV_SPEED 300 cm/s" in n for n in mission.notes)
    assert flown.worst_clearance_m >= drone.radius_m


def _envelope_with(corner_turns, hold_turns):
    """A small envelope of the committed file's form: 1 m/s, 0.3 m; every corner strays 0.2 m
    flying through and 0.3 m with a stop (a unit of the builder's policy, not PX4's numbers)."""
    from missions.envelope import TrackingEnvelope

    def rows(turns, dev, hold):
        return [{"speed_m_s": 1.0, "acceptance_radius_m": 0.3, "turn_deg": t, "outside_m": dev,
                 "inside_m": dev, "max_offset_next_leg_m": dev, "missed": False,
                 **({"hold_s": 1.0} if hold else {})} for t in turns]  # fmt: skip

    return TrackingEnvelope.from_dict({
        "firmware": "px4", "firmware_version": "test", "holds_for_params": {"MPC_ACC_HOR": 3.0},
        "corners": rows(corner_turns, 0.2, False), "hold_corners": rows(hold_turns, 0.3, True),
        "straight_cross_track_m": [{"speed_m_s": 1.0, "cross_track_m": 0.1}],
        "acceptance_radius_floor": {"min_acceptance_radius_m": 0.3},
    })  # fmt: skip


def test_a_turn_sharper_than_any_flown_through_is_a_stop_not_a_refusal():
    # Flown through up to 135 degrees, stops measured up to 180: a 170-degree turn (a reversal
    # in an aisle) is flown as a stop (the vehicle decelerates to the waypoint, then leaves
    # along the next leg), answered by the stop at 180 degrees.
    from missions.flown import plan_flown

    points = np.array([[0.0, 0.0], [60.0, 0.0], [0.0, 10.6]])  # 170 degrees at (60, 0)
    assert turn_angles_deg(points)[1] == pytest.approx(170.0, abs=0.1)
    envelope = _envelope_with((30.0, 60.0, 90.0, 135.0), (30.0, 90.0, 180.0))
    flown = plan_flown(points, np.array([3.0, 3.0]), resolution_m=RES, radius_m=0.5,
                       cruise_speed_m_s=1.0, envelope=envelope)  # fmt: skip
    assert flown.hold.tolist() == [False, True, False]
    assert flown.deviation_m[1] == pytest.approx(0.3)
    # Without a stop measured that sharp there is no answer: refused, not guessed.
    with pytest.raises(FlownClearanceError, match="170 degrees"):
        plan_flown(points, np.array([3.0, 3.0]), resolution_m=RES, radius_m=0.5,
                   cruise_speed_m_s=1.0, envelope=_envelope_with((30.0, 135.0), (30.0, 135.0)))


def test_the_three_goal_warehouse_is_refused_with_exit_3_and_one_line(capsys, tmp_path):
    # README: PX4's measured deviations do not fit its aisles; the default demo scenario (the
    # same map at 1 m cells, a 1 m margin) is what passes.
    from missionctl.cli import main

    code = main(["plan", "warehouse", "--no-figure", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 3
    # Refused before its reversals: its 2 m aisles leave 0.495 m where PX4 strays 0.557 m
    # from a straight leg (the 99.5 % bound at 2 m/s).
    assert err.startswith("error: leg 1 from cell (4, 20)") and "short by" in err
    assert len(err.strip().splitlines()) == 1


def test_a_corner_keeps_one_speed_over_its_window():
    # The envelope measures corners flown at one speed on both legs: where the next leg is
    # slower, it is split a window after the corner (speed changes on the straight).
    from missions.flown import steady_corner_splits

    points = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 30.0], [40.0, 30.0]])
    split, origin = steady_corner_splits(points, np.array([2.0, 1.0, 1.0]), window_cells=12.0)
    # Leg 2 (slower than leg 1) is split 12 cells after corner 1; leg 3 keeps leg 2's speed.
    assert split.tolist() == [[0, 0], [20, 0], [20, 12], [20, 30], [40, 30]]
    assert origin.tolist() == [0, 1, -1, 2, 3]
    # A slower leg before a faster one is split a window before the corner; equal speeds and
    # legs shorter than the window are left alone.
    split, _ = steady_corner_splits(points, np.array([1.0, 2.0, 2.0]), window_cells=12.0)
    assert split.tolist() == [[0, 0], [8, 0], [20, 0], [20, 30], [40, 30]]
    assert len(steady_corner_splits(points, np.array([1.0, 1.0, 1.0]), 12.0)[0]) == 4
    assert len(steady_corner_splits(points, np.array([2.0, 1.0, 1.0]), 40.0)[0]) == 4


def test_the_default_demo_changes_speed_on_a_straight_after_its_corner():
    from missionctl.pipeline import plan_scenario
    from missions import load_scenario

    flown = plan_scenario(load_scenario(REPO / "sim_configs/warehouse_wide.yaml"), None,
                          figure=False).flown  # fmt: skip
    turns = turn_angles_deg(flown.points_xy)
    speeds = flown.segment_speed_m_s
    for i in range(1, len(turns) - 1):
        if turns[i] >= 1.0:  # a real corner: the same speed on both sides
            assert speeds[i - 1] == speeds[i], (i, speeds)
    assert len(set(speeds.tolist())) > 1  # it does slow down (for the goal), on a straight
