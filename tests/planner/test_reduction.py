"""Waypoint reduction: continuous clearance guarantees on real JPS paths and hand-made ones."""

from __future__ import annotations

import itertools
import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner.clearance import centre_clearance_m, point_clearance_m, segment_clearance_m
from planner.grid import DroneSpec, OccupancyGrid
from planner.jps import jps_search
from planner.reduction import reduce_path, reduce_waypoints

TOL = 1e-9


def _inflated(blocked, drone, required_m, mode="local", edge="open", res=1.0):
    """An InflatedGrid stand-in: the reduction reads grid, drone, mode, edge, required_m."""
    grid = OccupancyGrid(blocked=np.asarray(blocked, dtype=bool), resolution_m=res)
    clearance = centre_clearance_m(grid, edge)
    required = np.broadcast_to(np.asarray(required_m, dtype=float), grid.shape)
    if mode == "none":
        traversable = ~grid.blocked
    else:
        traversable = ~grid.blocked & (clearance >= required - TOL) & (
            clearance >= drone.radius_m - TOL
        )
    return SimpleNamespace(
        grid=grid,
        drone=drone,
        mode=mode,
        edge=edge,
        required_m=required,
        clearance_m=clearance,
        traversable=traversable,
    )


def _targets(inf, cells):
    """Per-cell clearance target, computed here independently of the module."""
    ys, xs = cells[:, 1], cells[:, 0]
    if inf.mode == "none":
        return np.zeros(len(cells))
    req = inf.required_m[ys, xs]
    return np.maximum(np.minimum(req, inf.clearance_m[ys, xs]), inf.drone.radius_m)


def _check_guarantees(inf, cells, red):
    res = inf.grid.resolution_m
    r = inf.drone.radius_m
    assert np.array_equal(red.waypoints[0], cells[0])
    assert np.array_equal(red.waypoints[-1], cells[-1])
    q = _targets(inf, cells)
    idx = red.path_index
    assert np.all(np.diff(idx[idx >= 0]) > 0)
    for k in range(len(red.waypoints) - 1):
        a, b = red.waypoints[k], red.waypoints[k + 1]
        exact = segment_clearance_m(inf.grid, a, b, inf.edge)
        assert red.segment_clearance_m[k] == pytest.approx(exact, abs=1e-12)
        lo = idx[k] if idx[k] >= 0 else idx[k - 1]
        hi = idx[k + 1] if idx[k + 1] >= 0 else idx[k + 2]
        want = q[lo : hi + 1].min()
        assert red.segment_target_m[k] == pytest.approx(want)
        if k not in red.segments_below_target:
            assert exact >= want - TOL * res
        if inf.mode == "none":
            assert exact > 0.0
        elif k not in red.segments_below_radius:
            assert exact >= r - TOL * res
    assert red.min_clearance_m == pytest.approx(red.segment_clearance_m.min())
    # Pointwise: a chord keeps, in every cell it crosses, that cell's requirement (its own
    # clearance for the path's own band cells) up to the 1-Lipschitz slack of one
    # half-diagonal (what a grid step between safe centres keeps).
    if inf.mode != "none":
        rng = np.random.default_rng(0)
        target = np.array(inf.required_m, dtype=float)
        own = (cells[:, 1], cells[:, 0])
        target[own] = np.minimum(target[own], inf.clearance_m[own])
        target = np.maximum(target, r)
        h, w = inf.grid.shape
        for k in range(len(red.waypoints) - 1):
            if k in red.segments_below_target or idx[k] < 0 or idx[k + 1] < 0:
                continue
            if idx[k + 1] == idx[k] + 1:
                continue  # a kept grid step: audited separately
            t = rng.uniform(0, 1, 64)
            a, b = red.waypoints[k], red.waypoints[k + 1]
            p = a[None, :] + t[:, None] * (b - a)[None, :]
            cx = np.clip(np.floor(p[:, 0] + 0.5).astype(int), 0, w - 1)
            cy = np.clip(np.floor(p[:, 1] + 0.5).astype(int), 0, h - 1)
            got = point_clearance_m(inf.grid, p, inf.edge)
            need = target[cy, cx] - math.sqrt(0.5) * res
            assert np.all(got >= need - TOL * res)
    if red.repaired == 0:
        assert red.length_m <= red.grid_length_m + 1e-9


@st.composite
def scenes(draw):
    h = draw(st.integers(6, 22))
    w = draw(st.integers(6, 22))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    blocked = rng.random((h, w)) < draw(st.sampled_from([0.05, 0.12, 0.2]))
    res = draw(st.sampled_from([1.0, 0.5]))
    r_cells = draw(st.sampled_from([0.5, 0.75, 1.0, 1.5, 2.0]))
    m_cells = draw(st.sampled_from([0.0, 0.5, 1.5]))
    drone = DroneSpec(radius_m=r_cells * res, safety_margin_m=m_cells * res)
    mode = draw(st.sampled_from(["local", "uniform", "none"]))
    if mode == "uniform":
        required = np.full((h, w), drone.inflation_m)
    elif mode == "local":
        # A varying k in [r/D, 1]: the case where grid steps can dip below their target.
        k = rng.uniform(drone.min_coefficient, 1.0, (h, w))
        required = k * drone.inflation_m
    else:
        required = np.zeros((h, w))
    edge = draw(st.sampled_from(["open", "wall"]))
    inf = _inflated(blocked, drone, required, mode, edge, res)
    free = np.argwhere(inf.traversable)
    if len(free) < 2:
        return None
    i, j = rng.choice(len(free), 2, replace=False)
    start = (int(free[i][1]), int(free[i][0]))
    goal = (int(free[j][1]), int(free[j][0]))
    return inf, start, goal


SETTINGS = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(scenes())
def test_reduced_jps_paths_keep_their_clearance_continuously(scene):
    assume(scene is not None)
    inf, start, goal = scene
    found = jps_search(inf.traversable, start, goal)
    assume(found is not None)
    red = reduce_path(inf, found.cells, found.jump_points)
    _check_guarantees(inf, found.cells, red)
    # No corner cutting makes a dip below r impossible: the orthogonal neighbour on the
    # corner's side is 0.71 cell closer to it than the step's midpoint, and must be traversable.
    assert red.grid_steps_below_radius == 0
    assert len(red.segments_below_radius) == 0
    assert red.waypoint_clearance_m.shape == (len(red.waypoints),)


def test_open_map_reduces_to_the_straight_line():
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.5)
    inf = _inflated(np.zeros((40, 60), dtype=bool), drone, drone.inflation_m, "uniform")
    found = jps_search(inf.traversable, (2, 3), (57, 31))
    red = reduce_path(inf, found.cells, found.jump_points)
    assert red.waypoints.tolist() == [[2.0, 3.0], [57.0, 31.0]]
    assert red.length_m == pytest.approx(math.hypot(55, 28))
    assert red.length_m < red.grid_length_m
    assert red.min_clearance_m == math.inf


def test_shortcut_keeps_the_margin_around_a_pillar():
    blocked = np.zeros((30, 30), dtype=bool)
    blocked[12:18, 12:18] = True
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.5)
    inf = _inflated(blocked, drone, drone.inflation_m, "uniform")
    found = jps_search(inf.traversable, (2, 15), (27, 15))
    red = reduce_path(inf, found.cells, found.jump_points)
    _check_guarantees(inf, found.cells, red)
    assert red.min_clearance_m >= 2.5 - 1e-9
    assert len(red.waypoints) <= 4  # around one side of the pillar
    assert red.length_m < red.grid_length_m


def test_chord_into_a_passage_keeps_the_full_margin_in_open_space():
    # A pillar in open space (target D = 2.5) and, past it, a 3-cell corridor whose centre
    # line is opened at its bottleneck 1.5 (what mode local does). A chord from before the
    # pillar into the corridor replaces cells down to 1.5, but must not swing past the pillar
    # that close: in the open cells it crosses it keeps 2.5 minus at most half a diagonal.
    h, w = 15, 30
    blocked = np.zeros((h, w), dtype=bool)
    blocked[5:8, 10:13] = True  # pillar
    blocked[:6, 20:] = True  # corridor walls: rows 6..8 free from x = 20 on
    blocked[9:, 20:] = True
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.5)
    required = np.full((h, w), 2.5)
    required[7, 18:] = 1.5
    inf = _inflated(blocked, drone, required, "local")
    found = jps_search(inf.traversable, (3, 7), (27, 7))
    assert found is not None
    red = reduce_path(inf, found.cells, found.jump_points)
    _check_guarantees(inf, found.cells, red)
    pillar = OccupancyGrid(blocked=np.pad(blocked[5:8, 10:13], ((5, 7), (10, 17))))
    seg = [segment_clearance_m(pillar, a, b) for a, b in itertools.pairwise(red.waypoints)]
    assert min(seg) >= 2.5 - math.sqrt(0.5) - 1e-9
    assert red.length_m < red.grid_length_m


def test_single_cell_path_is_one_waypoint():
    drone = DroneSpec(radius_m=0.5)
    inf = _inflated(np.zeros((3, 3), dtype=bool), drone, 0.5, "uniform", edge="wall")
    red = reduce_path(inf, [(1, 1)])
    assert red.waypoints.tolist() == [[1.0, 1.0]]
    assert red.min_clearance_m == pytest.approx(1.5)  # the wall is 1.5 cells away
    assert red.segment_clearance_m.shape == (0,)


def test_grid_step_that_dips_below_radius_is_repaired_or_reported():
    # A hand-made path that cuts the corner region of blocked cell (2, 0): the diagonal step
    # (0, 1) -> (1, 2) has both centres sqrt(2.5) = 1.58 away but passes sqrt(2) = 1.41 away.
    blocked = np.zeros((6, 6), dtype=bool)
    blocked[0, 2] = True
    drone = DroneSpec(radius_m=1.5)
    inf = _inflated(blocked, drone, 1.5, "uniform")
    red = reduce_path(inf, [(0, 1), (1, 2)])
    assert red.grid_steps_below_radius == 1
    assert red.grid_steps_below_target == 1
    # Room on the far side of the corner: a detour point is inserted, not just a warning.
    assert red.repaired == 1
    assert len(red.waypoints) == 3 and red.path_index.tolist() == [0, -1, 1]
    assert len(red.segments_below_radius) == 0
    assert red.min_clearance_m >= 1.5 - 1e-9
    _check_guarantees(inf, np.array([(0, 1), (1, 2)]), red)


def test_jps_step_between_different_targets_dips_below_target_and_is_repaired():
    # Varying k (local / obstacle modes): both step cells need 1.5, their corner-side
    # neighbour (1, 1) only r = 0.5, so JPS may take the diagonal that passes 1.41 away.
    blocked = np.zeros((6, 6), dtype=bool)
    blocked[0, 2] = True
    drone = DroneSpec(radius_m=0.5, safety_margin_m=1.5)
    required = np.full((6, 6), 1.5)
    required[1, 1] = 0.5
    inf = _inflated(blocked, drone, required, "local")
    found = jps_search(inf.traversable, (0, 1), (1, 2))
    assert found.cells.tolist() == [[0, 1], [1, 2]]
    red = reduce_path(inf, found.cells, found.jump_points)
    assert red.grid_steps_below_target == 1
    assert red.grid_steps_below_radius == 0
    assert red.repaired == 1
    assert red.min_clearance_m >= 1.5 - 1e-9
    _check_guarantees(inf, found.cells, red)


def test_dip_with_no_room_for_a_detour_is_reported():
    # Obstacles on both sides of the dipping diagonal step leave no sideways room.
    blocked = np.zeros((5, 5), dtype=bool)
    blocked[0, 3] = True  # corner (2.5, 0.5) near the midpoint (1.5, 1.5) of (1,1)->(2,2)
    blocked[3, 0] = True  # corner (0.5, 2.5) on the other side
    drone = DroneSpec(radius_m=1.5)
    inf = _inflated(blocked, drone, 1.5, "uniform")
    red = reduce_path(inf, [(1, 1), (2, 2)])
    assert red.grid_steps_below_radius == 1
    assert red.repaired == 0
    assert red.segments_below_radius.tolist() == [0]
    assert red.min_clearance_m == pytest.approx(math.sqrt(2.0))


def test_start_inside_the_band_targets_its_own_clearance():
    blocked = np.zeros((12, 20), dtype=bool)
    blocked[:, 0] = True
    drone = DroneSpec(radius_m=1.0, safety_margin_m=2.0)
    inf = _inflated(blocked, drone, drone.inflation_m, "uniform")
    # (2, 6) has clearance 1.5: >= r, < D = 3. The first leg may keep only that much.
    cells = np.array([(2, 6), (3, 6), (4, 6), (5, 6), (6, 6), (7, 6), (8, 6)])
    red = reduce_path(inf, cells)
    assert red.waypoints.tolist() == [[2.0, 6.0], [8.0, 6.0]]
    assert red.segment_target_m.tolist() == pytest.approx([1.5])
    assert len(red.segments_below_target) == 0


def test_none_mode_never_touches_an_obstacle_but_may_come_closer_than_r():
    blocked = np.zeros((10, 10), dtype=bool)
    blocked[0:6, 5] = True
    drone = DroneSpec(radius_m=2.0)
    inf = _inflated(blocked, drone, 0.0, "none")
    found = jps_search(inf.traversable, (4, 0), (6, 0))
    red = reduce_path(inf, found.cells, found.jump_points)
    _check_guarantees(inf, found.cells, red)
    assert 0.0 < red.min_clearance_m < 2.0
    assert len(red.segments_below_radius) == 0


def test_reduce_waypoints_returns_the_polyline_in_cell_coordinates():
    drone = DroneSpec(radius_m=0.5)
    inf = _inflated(np.zeros((5, 5), dtype=bool), drone, 0.5, "uniform", res=0.5)
    way = reduce_waypoints(inf, [(0, 0), (1, 1), (2, 2), (3, 2), (4, 2)])
    assert way.dtype == np.float64 and way.tolist() == [[0.0, 0.0], [4.0, 2.0]]
    assert not way.flags.writeable


@pytest.mark.parametrize(
    "cells, match",
    [
        ([(0, 0), (2, 0)], "8-neighbour"),
        ([(0, 0), (0, 0)], "8-neighbour"),
        ([(0, 0), (-1, 0)], "outside"),
        (np.zeros((0, 2), dtype=int), "N >= 1"),
        ([(0.5, 0.0)], "integer"),
    ],
)
def test_rejects_malformed_paths(cells, match):
    drone = DroneSpec(radius_m=0.5)
    inf = _inflated(np.zeros((4, 4), dtype=bool), drone, 0.5, "uniform")
    with pytest.raises(ValueError, match=match):
        reduce_path(inf, cells)


def test_rejects_jump_points_off_the_path():
    drone = DroneSpec(radius_m=0.5)
    inf = _inflated(np.zeros((4, 4), dtype=bool), drone, 0.5, "uniform")
    with pytest.raises(ValueError, match="jump point"):
        reduce_path(inf, [(0, 0), (1, 0)], jump_points=[(3, 3)])


def test_long_maze_path_reduces_with_its_guarantees(movingai_dir):
    # How long it takes is measured by bench/timing_checks.py, not asserted here.
    from planner.movingai import read_movingai_map

    grid = read_movingai_map(movingai_dir / "maze512-8-0.map")
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.5)
    inf = _inflated(grid.blocked, drone, drone.radius_m, "obstacle")
    free = np.argwhere(inf.traversable)
    start = (int(free[0][1]), int(free[0][0]))
    goal = (int(free[-1][1]), int(free[-1][0]))
    found = jps_search(inf.traversable, start, goal)
    assert found is not None and len(found.cells) > 1000
    red = reduce_path(inf, found.cells, found.jump_points)
    _check_guarantees(inf, found.cells, red)
    assert red.length_m < red.grid_length_m


@pytest.mark.parametrize("mode", ["none", "uniform", "obstacle", "local"])
def test_reduction_on_real_inflation_keeps_every_guarantee(movingai_dir, mode):
    from planner.inflation import inflate
    from planner.jps import JumpPointSearch
    from planner.movingai import read_movingai_map, read_scenarios

    # D = 1.5 cells: small enough that uniform inflation still connects a third of the queries.
    grid = read_movingai_map(movingai_dir / "den312d.map")
    drone = DroneSpec(radius_m=0.6, safety_margin_m=0.9)
    inf = inflate(grid, drone, mode)
    engine = JumpPointSearch(inf.traversable)
    scen = read_scenarios(movingai_dir / "den312d.map.scen")
    checked = 0
    for s in scen[::3]:
        (sx, sy), (gx, gy) = s.start, s.goal
        if not (inf.traversable[sy, sx] and inf.traversable[gy, gx]):
            continue
        found = engine.search(s.start, s.goal)
        if found is None:
            continue
        red = reduce_path(inf, found.cells, found.jump_points)
        _check_guarantees(inf, found.cells, red)
        assert red.grid_steps_below_radius == 0
        checked += 1
    assert checked >= 10


def _clip_to_cell(a, b, x, y):
    """The part of segment ab inside cell (x, y)'s closed square, or None (Liang-Barsky)."""
    t0, t1 = 0.0, 1.0
    d = (b[0] - a[0], b[1] - a[1])
    for p, r in ((-d[0], a[0] - (x - 0.5)), (d[0], (x + 0.5) - a[0]),
                 (-d[1], a[1] - (y - 0.5)), (d[1], (y + 0.5) - a[1])):
        if p == 0:
            if r < 0:
                return None
            continue
        t = r / p
        if p < 0:
            t0 = max(t0, t)
        else:
            t1 = min(t1, t)
        if t0 > t1:
            return None
    return (a[0] + t0 * d[0], a[1] + t0 * d[1]), (a[0] + t1 * d[0], a[1] + t1 * d[1])


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1), st.floats(0.3, 1.2), st.integers(3, 12), st.integers(3, 12))
def test_leg_check_is_sound_and_only_rejects_for_a_reason(seed, base, h, w):
    from planner._clearance_kernels import leg_clears
    from planner.motion import motion_checker

    rng = np.random.default_rng(seed)
    blocked = rng.random((h, w)) < 0.06
    grid = OccupancyGrid(blocked=blocked)
    centre = motion_checker(grid, "open").centre_cells
    req = rng.uniform(0.5, 1.6, (h, w))
    own = np.unique(rng.integers(0, h * w, 4)).astype(np.int64)
    a = rng.integers(0, [w, h]).astype(float)
    b = rng.integers(0, [w, h]).astype(float)
    ok = leg_clears(blocked, centre, False, req, 1.0, 0.5, own, a[0], a[1], b[0], b[1], base,
                    float(req.max()))
    # Independent per-cell view: the exact clearance of the leg's stretch inside each cell
    # against that cell's target (requirement; own clearance for the path's own band cells).
    worst_strict = math.inf  # min over cells of clearance - max(base, T)
    worst_relaxed = math.inf  # same with the half-diagonal slack
    for y in range(h):
        for x in range(w):
            part = _clip_to_cell(a, b, x, y)
            if part is None:
                continue
            t = req[y, x]
            if centre[y, x] < t and (y * w + x) in own:
                t = centre[y, x]
            t = max(t, 0.5)
            c = segment_clearance_m(grid, part[0], part[1])
            worst_strict = min(worst_strict, c - max(base, t))
            worst_relaxed = min(worst_relaxed, c - max(base, t - math.sqrt(0.5)))
    if ok:
        assert worst_relaxed >= -1e-9
    else:
        assert worst_strict < 1e-9


# -- the chord test's shortcuts (probe, 3x3 neighbourhood, clear disks) ------------------------


def _blocked_union(blocked):
    import shapely
    from shapely.geometry import box

    ys, xs = np.nonzero(blocked)
    squares = [box(x - 0.5, y - 0.5, x + 0.5, y + 0.5) for x, y in zip(xs, ys, strict=True)]
    return shapely.union_all(squares)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1), st.sampled_from([1e-6, 0.3, 0.7, 1.4]),
       st.floats(0.0, 0.25))
def test_probe_refuses_only_chords_that_come_too_close(seed, base, density):
    """`_probe_fails` may refuse a chord only if some point of it really has clearance below
    `base` (shapely's distance to the blocked squares, an independent oracle); and then the
    full walk refuses it too."""
    from shapely.geometry import LineString

    from planner._clearance_kernels import leg_clears
    from planner._reduction_kernels import _probe_fails
    from planner.motion import motion_checker

    rng = np.random.default_rng(seed)
    h, w = rng.integers(4, 30, 2)
    blocked = rng.random((h, w)) < density
    assume(blocked.any())
    centre = motion_checker(OccupancyGrid(blocked=blocked), "open").centre_cells
    a = rng.integers(0, [w, h]).astype(float)
    b = rng.integers(0, [w, h]).astype(float)
    assume(not np.array_equal(a, b))
    if not _probe_fails(blocked, centre, a[0], a[1], b[0], b[1], base):
        return
    assert LineString([a, b]).distance(_blocked_union(blocked)) < base
    req = np.zeros((h, w))
    own = np.zeros(0, dtype=np.int64)
    assert not leg_clears(blocked, centre, False, req, 1.0, 1e-6, own, a[0], a[1], b[0], b[1],
                          base, 0.0)


def test_probe_refuses_a_chord_through_a_wall_without_walking_to_it():
    from planner._reduction_kernels import _probe_fails
    from planner.motion import motion_checker

    blocked = np.zeros((9, 40), dtype=bool)
    blocked[:, 20] = True
    centre = motion_checker(OccupancyGrid(blocked=blocked), "open").centre_cells
    assert _probe_fails(blocked, centre, 0.0, 4.0, 39.0, 4.0, 1e-6)
    # Clear of the wall: no verdict (the walk decides).
    assert not _probe_fails(blocked, centre, 0.0, 4.0, 18.0, 4.0, 0.5)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1), st.floats(1e-7, 1.2))
def test_near_neighbourhood_gives_the_annulus_verdict(seed, need):
    """`_near_min` (cell and 8 neighbours) against shapely's exact distance from the piece to
    every blocked square of the map: the same "closer than `need`?" verdict whenever the
    annulus it replaces would reach less than 1.5 cells."""
    from shapely.geometry import LineString

    from planner._clearance_kernels import TOL, _annulus_min, _near_min
    from planner.motion import motion_checker

    rng = np.random.default_rng(seed)
    blocked = rng.random((7, 7)) < 0.3
    blocked[3, 3] = bool(rng.random() < 0.1)
    assume(blocked.any())
    centre = motion_checker(OccupancyGrid(blocked=blocked), "open").centre_cells
    p0 = 3.0 + rng.uniform(-0.5, 0.5, 2)
    p1 = 3.0 + rng.uniform(-0.5, 0.5, 2)
    m = max(math.hypot(*(p0 - 3.0)), math.hypot(*(p1 - 3.0)))
    hi = need + m + TOL
    assume(hi < 1.5)
    near = _near_min(3, 3, hi, blocked, p0[0], p0[1], p1[0], p1[1], need - TOL)
    ring = _annulus_min(3, 3, centre[3, 3] - TOL, hi, blocked, p0[0], p0[1], p1[0], p1[1],
                        np.inf, need - TOL)
    exact = LineString([p0, p1]).distance(_blocked_union(blocked))
    assert (near < need - TOL) == (ring < need - TOL)
    if abs(exact - (need - TOL)) > 1e-9:
        assert (near < need - TOL) == (exact < need - TOL)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1), st.sampled_from([1e-6, 0.4, 0.9]), st.floats(0.0, 0.05))
def test_clear_disks_do_not_change_a_leg_verdict(seed, base, density):
    """Large sparse maps, where `leg_clears` steps over cells inside disks it proved clear:
    the verdict is the one of the walk that reads every cell (``top`` unknown), and it keeps
    the independent bounds of `test_leg_check_is_sound_and_only_rejects_for_a_reason`."""
    from planner._clearance_kernels import leg_clears
    from planner.motion import motion_checker

    rng = np.random.default_rng(seed)
    h, w = rng.integers(10, 40, 2)
    blocked = rng.random((h, w)) < density
    grid = OccupancyGrid(blocked=blocked)
    centre = motion_checker(grid, "open").centre_cells
    req = rng.uniform(0.0, 1.0, (h, w))
    own = np.zeros(0, dtype=np.int64)
    a = rng.integers(0, [w, h]).astype(float)
    b = rng.integers(0, [w, h]).astype(float)
    assume(not np.array_equal(a, b))
    floor = 1e-6
    ok = leg_clears(blocked, centre, False, req, 1.0, floor, own, a[0], a[1], b[0], b[1],
                    base, float(req.max()))
    full = leg_clears(blocked, centre, False, req, 1.0, floor, own, a[0], a[1], b[0], b[1],
                      base, math.inf)
    assert ok == full
    worst_strict = worst_relaxed = math.inf
    for y in range(h):
        for x in range(w):
            part = _clip_to_cell(a, b, x, y)
            if part is None:
                continue
            t = max(req[y, x], floor)
            c = segment_clearance_m(grid, part[0], part[1])
            worst_strict = min(worst_strict, c - max(base, t))
            worst_relaxed = min(worst_relaxed, c - max(base, t - math.sqrt(0.5)))
    if ok:
        assert worst_relaxed >= -1e-9
    else:
        assert worst_strict < 1e-9


def test_requirement_bound_is_the_inflated_grids_largest_requirement():
    from planner.inflation import inflate
    from planner.reduction import _chord_top

    grid = OccupancyGrid(blocked=np.eye(12, dtype=bool), resolution_m=0.5)
    inflated = inflate(grid, DroneSpec(radius_m=0.3, safety_margin_m=0.4), mode="local")
    assert _chord_top(inflated, None) == float(inflated.required_m.max())
    assert "required_top" in inflated.derived  # kept with the grid
    # A field given per call, or an object without the cache: no bound (disks off).
    assert _chord_top(inflated, np.zeros(grid.shape)) == math.inf
    loose = SimpleNamespace(grid=grid, required_m=np.ones(grid.shape))
    assert _chord_top(loose, None) == math.inf


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 0.3))
def test_step_audit_flags_exactly_the_steps_that_come_closer_than_their_target(seed, density):
    """`audit_steps` (with its shortcut for steps whose ends are clear by half the step)
    against shapely's exact distance from each step to the blocked squares."""
    from shapely.geometry import LineString

    from planner._reduction_kernels import audit_steps
    from planner.motion import motion_checker

    rng = np.random.default_rng(seed)
    h, w = rng.integers(4, 16, 2)
    blocked = rng.random((h, w)) < density
    assume(blocked.any())
    centre = motion_checker(OccupancyGrid(blocked=blocked), "open").centre_cells
    # A random 8-connected walk of cell centres, with a random target per point.
    pts = [rng.integers(0, [w, h])]
    for _ in range(12):
        step = pts[-1] + rng.integers(-1, 2, 2)
        if (step != pts[-1]).any() and 0 <= step[0] < w and 0 <= step[1] < h:
            pts.append(step)
    assume(len(pts) > 1)
    pts = np.array(pts, dtype=float)
    q = rng.uniform(1e-6, 2.5, len(pts))
    below_q, _ = audit_steps(blocked, centre, False, pts, q, 0.0)
    union = _blocked_union(blocked)
    for s in range(len(pts) - 1):
        exact = LineString([pts[s], pts[s + 1]]).distance(union)
        t = min(q[s], q[s + 1])
        if abs(exact - t) > 1e-6:
            assert bool(below_q[s]) == (exact < t), (s, exact, t)


def _fold_reference(verdict, pts, cand, greedy, window):
    """`window_dp`'s programme written out plainly in Python: every candidate chord in path
    order, taken when visible and shorter by more than 1e-12 (the greedy leg first)."""
    allc = sorted(set(cand.tolist()) | set(greedy.tolist()))
    pos = {c: k for k, c in enumerate(allc)}
    best = [math.inf] * len(allc)
    prev = [-1] * len(allc)
    best[0] = 0.0
    gfrom = {pos[int(b)]: pos[int(a)] for a, b in itertools.pairwise(greedy)}
    for jj in range(1, len(allc)):
        j = allc[jj]
        g = gfrom.get(jj, -1)
        if g >= 0 and best[g] < math.inf:
            best[jj] = best[g] + math.dist(pts[allc[g]], pts[j])
            prev[jj] = g
        for ii in range(max(0, jj - window), jj):
            if best[ii] == math.inf or ii == g:
                continue
            d = best[ii] + math.dist(pts[allc[ii]], pts[j])
            if d < best[jj] - 1e-12 and verdict(allc[ii], j):
                best[jj], prev[jj] = d, ii
    out, k = [], len(allc) - 1
    while k >= 0:
        out.append(allc[k])
        k = prev[k]
    return out[::-1]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 2**31 - 1), st.sampled_from([4, 12]))
def test_programme_gives_the_folds_answer_in_both_forms(seed, window):
    """`window_dp` forward (the plain fold) and reversed (`flip`: chords tried shortest
    first, some never walked) against the Python fold above, all asking one verdict per
    chord (the same walk for each)."""
    from numba import types
    from numba.typed import Dict

    from planner import _reduction_kernels as rk
    from planner._clearance_kernels import leg_clears
    from planner.motion import motion_checker

    rng = np.random.default_rng(seed)
    blocked = rng.random((40, 40)) < 0.2
    blocked[[0, -1], :] = False
    free = ~blocked
    found = jps_search(free, (0, 0), (39, 39))
    assume(found is not None and len(found.cells) > 8)
    cells = np.asarray(found.cells, dtype=np.int64)
    pts = cells.astype(np.float64)
    n = len(pts)
    centre = motion_checker(OccupancyGrid(blocked=blocked), "open").centre_cells
    req = np.full(blocked.shape, 0.0)
    own = np.zeros(0, dtype=np.int64)
    q = np.full(n, 1e-6)
    field = (req, 1.0, 1e-6, own, 0.0)
    cache: dict[tuple[int, int], bool] = {}

    def verdict(i, j):
        if (i, j) not in cache:
            cache[(i, j)] = bool(leg_clears(blocked, centre, False, req, 1.0, 1e-6, own,
                                            pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1], 1e-6,
                                            0.0))
        return cache[(i, j)]

    cand = np.unique(np.concatenate((rk.candidates(pts, np.zeros((0, 2)))[0],
                                     np.arange(0, n, 3)))).astype(np.int64)
    greedy = np.arange(n, dtype=np.int64)  # grid steps: always-valid legs
    want = _fold_reference(verdict, pts, cand, greedy, window)
    for flip in (False, True):
        memo = Dict.empty(key_type=types.int64, value_type=types.boolean)
        got = rk.window_dp(blocked, centre, False, field, pts, q, cand, greedy, window, memo,
                           n < 0 if not flip else n > 0)
        assert got.tolist() == want
