"""Continuous clearance against brute force over every blocked square (and the wall)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.clearance import (
    centre_clearance_m,
    point_clearance_m,
    polyline_clearance_m,
    segment_clearance_m,
    segment_clears,
)
from planner.grid import OccupancyGrid

FAR = 1e6


def _boxes(blocked: np.ndarray, wall: bool) -> np.ndarray:
    """Every obstacle as an axis-aligned box (x0, x1, y0, y1); the wall as four huge ones."""
    ys, xs = np.nonzero(blocked)
    boxes = [np.stack([xs - 0.5, xs + 0.5, ys - 0.5, ys + 0.5], axis=1).astype(float)]
    if wall:
        h, w = blocked.shape
        boxes.append(
            np.array(
                [
                    [-FAR, -0.5, -FAR, FAR],
                    [w - 0.5, FAR, -FAR, FAR],
                    [-FAR, FAR, -FAR, -0.5],
                    [-FAR, FAR, h - 0.5, FAR],
                ]
            )
        )
    return np.concatenate(boxes, axis=0)


def _box_distance(px, py, boxes):
    ex = np.maximum(np.maximum(boxes[:, 0] - px, px - boxes[:, 1]), 0.0)
    ey = np.maximum(np.maximum(boxes[:, 2] - py, py - boxes[:, 3]), 0.0)
    return np.hypot(ex, ey)


def _ref_segment(blocked, a, b, wall) -> float:
    """Independent reference: the distance to a convex box is convex along a segment, so a
    golden-section search per box finds its minimum to float precision."""
    boxes = _boxes(blocked, wall)
    if len(boxes) == 0:
        return math.inf
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    n = len(boxes)
    lo = np.zeros(n)
    hi = np.ones(n)
    g = (math.sqrt(5) - 1) / 2

    def dist(t):
        p = a[None, :] + t[:, None] * (b - a)[None, :]
        ex = np.maximum(np.maximum(boxes[:, 0] - p[:, 0], p[:, 0] - boxes[:, 1]), 0.0)
        ey = np.maximum(np.maximum(boxes[:, 2] - p[:, 1], p[:, 1] - boxes[:, 3]), 0.0)
        return np.hypot(ex, ey)

    for _ in range(90):
        t1 = hi - g * (hi - lo)
        t2 = lo + g * (hi - lo)
        left = dist(t1) <= dist(t2)
        hi = np.where(left, t2, hi)
        lo = np.where(left, lo, t1)
    ends = np.minimum(dist(np.zeros(n)), dist(np.ones(n)))
    best = np.minimum(np.minimum(dist(lo), dist(hi)), ends)
    return float(best.min())


@st.composite
def grids(draw, max_side=9):
    h = draw(st.integers(1, max_side))
    w = draw(st.integers(1, max_side))
    density = draw(st.sampled_from([0.0, 0.05, 0.2, 0.5, 0.9]))
    seed = draw(st.integers(0, 2**31 - 1))
    blocked = np.random.default_rng(seed).random((h, w)) < density
    edge = draw(st.sampled_from(["open", "wall"]))
    res = draw(st.sampled_from([1.0, 0.25, 2.0]))
    return OccupancyGrid(blocked=blocked, resolution_m=res), edge


coords = st.floats(-2.0, 11.0, allow_nan=False, allow_infinity=False)
# Lattice-aligned coordinates hit the degenerate cases (corners, edges, cell centres).
lattice = st.integers(-4, 22).map(lambda v: v / 2.0)
coord = st.one_of(coords, lattice)

SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _close(got, want, res):
    if math.isinf(want):
        return math.isinf(got)
    return abs(got - want * res) <= 1e-9 * max(1.0, res)


@SETTINGS
@given(grids())
def test_centre_clearance_is_exact_square_distance(case):
    grid, edge = case
    field = centre_clearance_m(grid, edge)
    boxes = _boxes(grid.blocked, edge == "wall")
    h, w = grid.shape
    for y in range(h):
        for x in range(w):
            want = _box_distance(x, y, boxes).min() if len(boxes) else math.inf
            assert _close(field[y, x], want, grid.resolution_m), (x, y)


@SETTINGS
@given(grids(), st.lists(st.tuples(coord, coord), min_size=1, max_size=12))
def test_point_clearance_matches_brute_force(case, points):
    grid, edge = case
    got = point_clearance_m(grid, points, edge)
    boxes = _boxes(grid.blocked, edge == "wall")
    for (px, py), value in zip(points, got, strict=False):
        want = _box_distance(px, py, boxes).min() if len(boxes) else math.inf
        assert _close(value, want, grid.resolution_m), (px, py)


@SETTINGS
@given(grids(), coord, coord, coord, coord)
def test_segment_clearance_matches_brute_force(case, ax, ay, bx, by):
    grid, edge = case
    want = _ref_segment(grid.blocked, (ax, ay), (bx, by), edge == "wall")
    got = segment_clearance_m(grid, (ax, ay), (bx, by), edge)
    assert _close(got, want, grid.resolution_m)


@SETTINGS
@given(grids(), coord, coord, coord, coord, st.floats(0.0, 4.0))
def test_segment_clears_agrees_with_exact_clearance(case, ax, ay, bx, by, required_cells):
    grid, edge = case
    exact = _ref_segment(grid.blocked, (ax, ay), (bx, by), edge == "wall")
    required_m = required_cells * grid.resolution_m
    got = segment_clears(grid, (ax, ay), (bx, by), required_m, edge)
    # Away from the 1e-9 tolerance band the answer must be the exact comparison.
    if abs(exact - required_cells) > 1e-7:
        assert got == (exact >= required_cells), (exact, required_cells)


@SETTINGS
@given(grids(), st.lists(st.tuples(coord, coord), min_size=1, max_size=6))
def test_polyline_clearance_is_min_over_segments(case, points):
    grid, edge = case
    wall = edge == "wall"
    if len(points) == 1:
        want = _ref_segment(grid.blocked, points[0], points[0], wall)
    else:
        want = min(_ref_segment(grid.blocked, p, q, wall) for p, q in itertools.pairwise(points))
    assert _close(polyline_clearance_m(grid, points, edge), want, grid.resolution_m)


def test_diagonal_step_between_safe_centres_dips_closer_to_a_corner():
    # Blocked cell (2, 0) has its corner at (1.5, 0.5). The diagonal step (0, 1) -> (1, 2)
    # has both centres sqrt(2.5) away, but its midpoint (0.5, 1.5) is only sqrt(2) away:
    # exactly the dip that checking cell centres misses.
    blocked = np.zeros((4, 4), dtype=bool)
    blocked[0, 2] = True
    grid = OccupancyGrid(blocked=blocked)
    a, b = (0.0, 1.0), (1.0, 2.0)
    assert point_clearance_m(grid, [a, b]).tolist() == pytest.approx([math.sqrt(2.5)] * 2)
    assert segment_clearance_m(grid, a, b) == pytest.approx(math.sqrt(2.0))
    assert segment_clears(grid, a, b, math.sqrt(2.0))
    assert not segment_clears(grid, a, b, 1.5)
    # Orthogonal steps never dip: the nearer end lies square-on to any corner's box.
    assert segment_clearance_m(grid, (0.0, 2.0), (1.0, 2.0)) == pytest.approx(
        point_clearance_m(grid, [[1.0, 2.0]])[0]
    )


def test_wall_edge_counts_outside_as_blocked_and_open_does_not():
    grid = OccupancyGrid(blocked=np.zeros((5, 7), dtype=bool), resolution_m=0.5)
    assert point_clearance_m(grid, [[1.0, 2.0]], "open")[0] == math.inf
    assert point_clearance_m(grid, [[1.0, 2.0]], "wall")[0] == pytest.approx(1.5 * 0.5)
    assert segment_clearance_m(grid, (1.0, 2.0), (8.0, 2.0), "wall") == 0.0
    assert segment_clears(grid, (0.0, 0.0), (6.0, 4.0), 0.25, "wall")
    assert not segment_clears(grid, (0.0, 0.0), (6.0, 4.0), 0.26, "wall")


def test_clearance_inside_a_blocked_square_is_zero():
    blocked = np.zeros((3, 3), dtype=bool)
    blocked[1, 1] = True
    grid = OccupancyGrid(blocked=blocked)
    assert point_clearance_m(grid, [[1.2, 0.6]])[0] == 0.0
    assert segment_clearance_m(grid, (0.0, 0.0), (2.0, 2.0)) == 0.0
    assert segment_clearance_m(grid, (0.0, 0.0), (2.0, 0.0)) == pytest.approx(0.5)


def test_accepts_an_inflated_grid_like_and_uses_its_edge():
    class Inflated:
        grid = OccupancyGrid(blocked=np.zeros((4, 4), dtype=bool))
        edge = "wall"

    assert point_clearance_m(Inflated(), [[0.0, 0.0]])[0] == pytest.approx(0.5)
    assert point_clearance_m(Inflated(), [[0.0, 0.0]], "open")[0] == math.inf


@pytest.mark.parametrize(
    "bad", [[[0.0, float("nan")]], [[1.0, 2.0, 3.0]], np.zeros((2, 2, 2))]
)
def test_rejects_malformed_points(bad):
    grid = OccupancyGrid(blocked=np.zeros((2, 2), dtype=bool))
    with pytest.raises(ValueError):
        point_clearance_m(grid, bad)


def test_rejects_unknown_edge_and_negative_requirement():
    grid = OccupancyGrid(blocked=np.zeros((2, 2), dtype=bool))
    with pytest.raises(ValueError, match="edge"):
        point_clearance_m(grid, [[0, 0]], "torus")
    with pytest.raises(ValueError, match="required_m"):
        segment_clears(grid, (0, 0), (1, 1), -1.0)


@pytest.mark.parametrize("name", ["den312d", "maze512-8-0"])
@pytest.mark.parametrize("edge", ["open", "wall"])
def test_centre_field_agrees_with_the_inflation_distance_transform(movingai_dir, name, edge):
    # Two independent exact algorithms (half-lattice EDT here, split-parabola envelope in
    # planner.distance) must give the same field on a real map.
    from planner.distance import clearance_field
    from planner.movingai import read_movingai_map

    grid = read_movingai_map(movingai_dir / f"{name}.map", resolution_m=0.5)
    ours = centre_clearance_m(grid, edge)
    theirs = clearance_field(grid.blocked, grid.resolution_m, edge).clearance_m
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-12)
