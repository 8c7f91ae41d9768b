"""Distance field and the four inflation modes, against brute force and the figure maps."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import ndimage

from planner import MODES, DroneSpec, OccupancyGrid, inflate, plan_path
from planner.distance import clearance_field
from planner.movingai import read_movingai_map

MAPS = Path(__file__).parent.parent / "data" / "maps"
FOUR = ndimage.generate_binary_structure(2, 1)


def brute_clearance(blocked: np.ndarray, edge: str) -> np.ndarray:
    """Distance from every cell centre to every blocked square, the slow obvious way."""
    height, width = blocked.shape
    ys, xs = np.nonzero(blocked)
    yy, xx = np.mgrid[0:height, 0:width]
    out = np.full((height, width), np.inf)
    for by, bx in zip(ys, xs, strict=True):
        dx = np.maximum(np.abs(xx - bx) - 0.5, 0.0)
        dy = np.maximum(np.abs(yy - by) - 0.5, 0.0)
        out = np.minimum(out, np.hypot(dx, dy))
    if edge == "wall":
        to_edge = np.minimum.reduce([xx + 0.5, width - 0.5 - xx, yy + 0.5, height - 0.5 - yy])
        out = np.minimum(out, to_edge)
    out[blocked] = 0.0
    return out


def _nearest_labels(inflated) -> np.ndarray:
    """Label of each cell's nearest obstacle, by brute force (ties: smallest label)."""
    blocked = inflated.grid.blocked
    labels = inflated.obstacle_labels
    best = np.full(blocked.shape, np.inf)
    out = np.zeros(blocked.shape, dtype=int)
    for label in range(1, labels.max() + 1):
        d = brute_clearance(labels == label, "open")
        better = d < best
        out[better] = label
        best[better] = d[better]
    return out


def assert_connectivity_kept(inflated, allow_empty: bool = False) -> None:
    """Guarantee (a): the traversable cells of each body-fits component are one piece
    (``local``: and never none; ``obstacle``: none is allowed, a band lead-in reaches it)."""
    fits, n = ndimage.label(inflated.body_fits, structure=FOUR)
    trav, _ = ndimage.label(inflated.traversable, structure=FOUR)
    assert not (inflated.traversable & ~inflated.body_fits).any()
    for c in range(1, n + 1):
        pieces = np.unique(trav[(fits == c) & inflated.traversable])
        assert pieces.size == 1 or (allow_empty and pieces.size == 0), (
            f"component {c} holds {pieces.size} traversable pieces"
        )


def split_components(traversable: np.ndarray, body_fits: np.ndarray) -> np.ndarray:
    """Mask of the body-fits components whose traversable cells form two or more pieces."""
    fits, n = ndimage.label(body_fits, structure=FOUR)
    trav, _ = ndimage.label(traversable, structure=FOUR)
    out = np.zeros(body_fits.shape, dtype=bool)
    for c in range(1, n + 1):
        inside = fits == c
        if np.unique(trav[inside & traversable]).size > 1:
            out |= inside
    return out


def assert_obstacle_lowers_only_for_passages(obstacle, uniform) -> None:
    """The paper's rule: k = 1 unless k = 1 makes passing impossible.

    Oracle (brute force, ndimage): with every k = 1 (mode uniform), find the components of
    the drone's free space (clearance >= r) that fall apart into several traversable pieces.
    If none does (every passage that fits the drone but not the margin is a dead end or a
    pocket), obstacle mode is uniform exactly, all k = 1. Otherwise a coefficient may be
    below 1 only for an obstacle that is the nearest obstacle (ties allowed) of a band cell
    (clearance < D) in a component that holds traversable cells: the split components, or
    one where an earlier lowering opened cells (one k per obstacle lowers it all around,
    and what opens that way must be joined too). Obstacle mode only adds to uniform's cells.
    """
    assert (obstacle.traversable | ~uniform.traversable).all()
    split = split_components(uniform.traversable, uniform.body_fits)
    k = obstacle.obstacle_coefficients
    d = obstacle.drone.inflation_m
    if not split.any():
        np.testing.assert_array_equal(k, np.ones_like(k))
        np.testing.assert_array_equal(obstacle.traversable, uniform.traversable)
        if obstacle.edge == "wall":
            assert obstacle.edge_coefficient == 1.0
        return
    fits, n = ndimage.label(obstacle.body_fits, structure=FOUR)
    live = np.zeros(n + 1, dtype=bool)
    live[fits[obstacle.traversable]] = True
    live[0] = False
    band = live[fits] & (obstacle.clearance_m < d)
    labels = obstacle.obstacle_labels
    res = obstacle.resolution_m
    for i in np.flatnonzero(k[1:] < 1) + 1:
        dist = brute_clearance(labels == i, "open") * res
        nearest = np.isclose(dist, obstacle.clearance_m, rtol=0, atol=1e-9)
        assert (band & nearest).any(), f"obstacle {i} lowered to {k[i]} with no passage"
    if obstacle.edge == "wall" and obstacle.edge_coefficient < 1:
        h, w = labels.shape
        yy, xx = np.mgrid[0:h, 0:w]
        to_edge = np.minimum.reduce([xx + 0.5, w - 0.5 - xx, yy + 0.5, h - 0.5 - yy]) * res
        assert (band & np.isclose(to_edge, obstacle.clearance_m, rtol=0, atol=1e-9)).any()


def assert_threshold_semantics(inflated) -> None:
    """traversable == free & clearance >= required (& >= r unless mode none)."""
    g = inflated
    expect = ~g.grid.blocked & (g.clearance_m >= g.required_m)
    if g.mode != "none":
        expect &= g.clearance_m >= g.drone.radius_m
    np.testing.assert_array_equal(g.traversable, expect)
    d = g.drone.inflation_m
    if d > 0:
        np.testing.assert_allclose(g.coefficient, g.required_m / d)


grids = arrays(
    dtype=bool,
    shape=st.tuples(st.integers(1, 14), st.integers(1, 14)),
    elements=st.booleans(),
)


@settings(max_examples=150, deadline=None)
@given(blocked=grids, edge=st.sampled_from(["open", "wall"]))
def test_clearance_is_exact_distance_to_nearest_blocked_square(blocked, edge):
    field = clearance_field(blocked, 1.0, edge, nearest=True)
    expect = brute_clearance(blocked, edge)
    np.testing.assert_allclose(field.clearance_m, expect, rtol=0, atol=1e-12)
    # The reported nearest cell really is at that distance.
    h, w = blocked.shape
    yy, xx = np.mgrid[0:h, 0:w]
    has = field.nearest_x != -2
    nx = field.nearest_x[has]
    ny = field.nearest_y[has]
    inside = (nx >= 0) & (nx < w) & (ny >= 0) & (ny < h)
    assert blocked[ny[inside], nx[inside]].all()
    dx = np.maximum(np.abs(xx[has] - nx) - 0.5, 0)
    dy = np.maximum(np.abs(yy[has] - ny) - 0.5, 0)
    np.testing.assert_allclose(np.hypot(dx, dy)[inside], field.clearance_m[has][inside], atol=1e-12)


def test_nearest_square_is_not_always_nearest_centre():
    # Offsets (7, 0) and (5, 5): the centre at (7, 0) is nearer (7 < 7.07), the square at
    # (5, 5) is nearer (6.36 < 6.5). A centre-distance EDT gets this cell wrong.
    blocked = np.zeros((12, 12), dtype=bool)
    blocked[0, 7] = True
    blocked[5, 5] = True
    field = clearance_field(blocked)
    assert field.clearance_m[0, 0] == pytest.approx(math.hypot(4.5, 4.5))
    centre_edt = ndimage.distance_transform_edt(~blocked)[0, 0] - 0.5
    assert centre_edt > field.clearance_m[0, 0] + 0.1


def test_clearance_scales_with_resolution_and_handles_empty_maps():
    blocked = np.zeros((4, 6), dtype=bool)
    assert np.isinf(clearance_field(blocked, 0.25).clearance_m).all()
    wall = clearance_field(blocked, 0.25, "wall").clearance_m
    assert wall[0, 0] == pytest.approx(0.125) and wall[1, 2] == pytest.approx(0.375)
    blocked[2, 3] = True
    assert clearance_field(blocked, 0.25).clearance_m[2, 0] == pytest.approx(0.625)


def test_clearance_rejects_bad_arguments():
    with pytest.raises(ValueError):
        clearance_field(np.zeros((2, 2), bool), edge="closed")
    with pytest.raises(ValueError):
        clearance_field(np.zeros((2, 2), bool), resolution_m=float("nan"))


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    blocked=arrays(
        dtype=bool, shape=st.tuples(st.integers(1, 16), st.integers(1, 16)),
        elements=st.sampled_from([False, False, False, True]),
    ),
    radius=st.sampled_from([0.0, 0.3, 0.5, 0.8, 1.0, 1.6]),
    margin=st.sampled_from([0.0, 0.4, 1.0, 1.5, 3.0]),
    edge=st.sampled_from(["open", "wall"]),
    resolution=st.sampled_from([1.0, 0.5]),
)
def test_modes_keep_guarantees_on_random_grids(blocked, radius, margin, edge, resolution):
    grid = OccupancyGrid(blocked=blocked, resolution_m=resolution)
    drone = DroneSpec(radius_m=radius, safety_margin_m=margin)
    exact = brute_clearance(blocked, edge) * resolution
    for mode in MODES:
        g = inflate(grid, drone, mode=mode, edge=edge)
        np.testing.assert_allclose(g.clearance_m, exact, rtol=0, atol=1e-12)
        assert_threshold_semantics(g)
        np.testing.assert_array_equal(g.body_fits, ~blocked & (exact >= radius))
        if mode == "none":
            np.testing.assert_array_equal(g.traversable, ~blocked)
            continue
        # (b) no traversable centre closer than r to an obstacle square.
        assert (exact[g.traversable] >= radius).all()
        if mode == "uniform":
            # Differential: brute-force disk dilation by D.
            np.testing.assert_array_equal(g.traversable, ~blocked & (exact >= drone.inflation_m))
            uniform = g
        else:
            assert_connectivity_kept(g, allow_empty=mode == "obstacle")
            k = g.obstacle_coefficients[1:]
            assert ((k >= drone.min_coefficient - 1e-12) & (k <= 1 + 1e-12)).all()
        if mode == "obstacle":
            assert_obstacle_lowers_only_for_passages(g, uniform)
        if mode == "local":
            core = ~blocked & (exact >= drone.inflation_m) & (exact >= radius)
            assert g.traversable[core].all()
            np.testing.assert_allclose(g.required_m[core], drone.inflation_m)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    blocked=arrays(
        dtype=bool, shape=st.tuples(st.integers(1, 18), st.integers(1, 18)),
        elements=st.sampled_from([False, False, False, False, True]),
    ),
    radius=st.sampled_from([0.0, 0.5, 1.0]),
    margin=st.sampled_from([0.5, 1.0, 1.5, 3.0]),
    edge=st.sampled_from(["open", "wall"]),
)
def test_obstacle_mode_lowers_a_coefficient_only_where_passing_needs_it(
    blocked, radius, margin, edge
):
    grid = OccupancyGrid(blocked=blocked)
    drone = DroneSpec(radius_m=radius, safety_margin_m=margin)
    uniform = inflate(grid, drone, mode="uniform", edge=edge)
    obstacle = inflate(grid, drone, mode="obstacle", edge=edge)
    assert_threshold_semantics(obstacle)
    assert_connectivity_kept(obstacle, allow_empty=True)
    assert_obstacle_lowers_only_for_passages(obstacle, uniform)


def test_figure5_uniform_disconnects_obstacle_and_local_do_not():
    grid = read_movingai_map(MAPS / "figure5.map")
    drone = DroneSpec(radius_m=0.4, safety_margin_m=0.6)
    uniform = inflate(grid, drone, mode="uniform")
    _, fits = ndimage.label(uniform.body_fits, structure=FOUR)
    _, pieces = ndimage.label(uniform.traversable, structure=FOUR)
    assert fits == 1 and pieces > 1
    for mode in ("obstacle", "local"):
        g = inflate(grid, drone, mode=mode)
        assert_connectivity_kept(g)
        _, pieces = ndimage.label(g.traversable, structure=FOUR)
        assert pieces == 1
    # Only what the channels need is lowered: the obstacle beside the top-left channel to its
    # bottleneck sqrt(2)/2 and the irregular obstacle, beside whose corner the channel is
    # 0.5 cells; the other two keep k = 1.
    obstacle = inflate(grid, drone, mode="obstacle")
    k = obstacle.obstacle_coefficients[1:]
    np.testing.assert_allclose(k, [0.5**0.5, 1.0, 0.5, 1.0])
    # The semantics: each cell needs k of its nearest obstacle times D (never below r).
    required = np.maximum(
        obstacle.obstacle_coefficients[_nearest_labels(obstacle)] * drone.inflation_m,
        drone.radius_m,
    )
    free = ~grid.blocked
    # Ties between equidistant obstacles may pick either label; compare where unambiguous.
    np.testing.assert_allclose(obstacle.required_m[free], required[free])


def test_local_keeps_full_margin_along_a_wall_away_from_its_doorway():
    grid = read_movingai_map(MAPS / "wall_door.map")  # wall on row 12, door at x 29..31
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.5)  # D = 2.5, door centre clearance 1.5
    local = inflate(grid, drone, mode="local")
    obstacle = inflate(grid, drone, mode="obstacle")
    far = (5, 10)  # 2 cells' clearance from the wall, 24 cells from the door
    assert local.clearance_m[far[1], far[0]] == pytest.approx(1.5)
    assert obstacle.traversable[far[1], far[0]]
    assert not local.traversable[far[1], far[0]]
    assert local.required_m[far[1], far[0]] == pytest.approx(2.5)
    # One wall half lost its margin along its whole length in the paper's mode (one k per
    # obstacle: the door's centre cell is nearest to it) ...
    np.testing.assert_allclose(sorted(obstacle.obstacle_coefficients[1:]), [0.6, 1.0])
    # ... while local still lets the drone through the door, on its centre cell only.
    assert local.traversable[12, 30] and not local.traversable[12, 29]
    assert local.required_m[12, 30] == pytest.approx(1.5)
    assert_connectivity_kept(local)
    assert_connectivity_kept(obstacle)
    # Along the whole wall, except within D + a cell of the door, local needs D.
    band = local.body_fits & ~local.traversable
    xs = np.nonzero(band.any(axis=0))[0]
    assert xs.min() == 0 and xs.max() == 60
    opened = local.traversable & (local.clearance_m < 2.5)
    ox = np.nonzero(opened.any(axis=0))[0]
    assert ox.min() >= 26 and ox.max() <= 34


def dead_end_corridor() -> OccupancyGrid:
    """The audit's dead end: a corridor between walls on rows 10 and 14 (cols 5-25), closed
    at its east end by a wall on col 27 (rows 8-16) with a one-cell slit on row 12."""
    blocked = np.zeros((25, 40), dtype=bool)
    blocked[10, 5:26] = True
    blocked[14, 5:26] = True
    blocked[8:17, 27] = True
    blocked[12, 27] = False
    return OccupancyGrid(blocked=blocked)


def test_obstacle_mode_does_not_lower_walls_of_a_dead_end():
    grid = dead_end_corridor()
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.5)  # D = 2.5, corridor centre 1.5
    obstacle = inflate(grid, drone, mode="obstacle")
    labels = obstacle.obstacle_labels
    # The corridor fits the drone (clearance 1.5 >= r) but leads nowhere: the slit's
    # clearance is 0.5 < r. Both walls keep k = 1, so does everything else.
    assert obstacle.clearance_m[12, 15] == pytest.approx(1.5) and obstacle.body_fits[12, 15]
    assert not obstacle.body_fits[12, 26]
    assert obstacle.obstacle_coefficients[labels[10, 15]] == 1.0
    assert obstacle.obstacle_coefficients[labels[14, 15]] == 1.0
    np.testing.assert_array_equal(obstacle.obstacle_coefficients[1:], 1.0)
    # The cell outside the corridor at 1.5 m from a wall stays closed, the corridor too.
    assert obstacle.clearance_m[8, 15] == pytest.approx(1.5)
    assert not obstacle.traversable[8, 15] and not obstacle.traversable[12, 15]
    uniform = inflate(grid, drone, mode="uniform")
    np.testing.assert_array_equal(obstacle.traversable, uniform.traversable)
    assert_connectivity_kept(obstacle)


def test_obstacle_mode_lowers_a_wall_once_the_corridor_leads_somewhere():
    # Same corridor, but col 27 is now a wall from edge to edge with a three-cell door on
    # rows 11-13 (centre clearance 1.5 >= r): the corridor is the only way east.
    blocked = dead_end_corridor().blocked.copy()
    blocked[:, 27] = True
    blocked[11:14, 27] = False
    grid = OccupancyGrid(blocked=blocked)
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.5)
    obstacle = inflate(grid, drone, mode="obstacle")
    uniform = inflate(grid, drone, mode="uniform")
    assert obstacle.traversable[12, 15] and obstacle.traversable[12, 27]
    assert obstacle.required_m[12, 15] == pytest.approx(1.5)
    labels = obstacle.obstacle_labels
    walls = obstacle.obstacle_coefficients[[labels[10, 15], labels[14, 15]]]
    assert walls.min() == pytest.approx(0.6)
    assert_connectivity_kept(obstacle)
    assert_obstacle_lowers_only_for_passages(obstacle, uniform)


def test_local_opens_gap_beside_pillar_so_routes_do_not_detour():
    grid = read_movingai_map(MAPS / "pillar_gap.map")  # gap rows 1..3 between wall and pillar
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.5)
    local = inflate(grid, drone, mode="local")
    uniform = inflate(grid, drone, mode="uniform")
    assert local.traversable[2, 15] and not uniform.traversable[2, 15]
    assert local.required_m[2, 15] == pytest.approx(1.5)
    assert not local.traversable[1, 15] and not local.traversable[3, 15]


def test_local_does_not_take_a_gap_to_the_open_map_edge_for_a_passage():
    # A pillar two cells below the top edge. Under edge="open" the edge is no obstacle, so
    # the strip above the pillar (clearance 1.5 < D, to the pillar only) is not a passage
    # between obstacles: local keeps it closed and the route goes round with the full margin.
    blocked = np.zeros((20, 30), dtype=bool)
    blocked[2:5, 12:16] = True
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.5)
    local = inflate(OccupancyGrid(blocked=blocked.copy()), drone, mode="local")
    assert local.clearance_m[0, 14] == pytest.approx(1.5) and local.body_fits[0, 14]
    assert not local.traversable[0:2, 12:16].any()
    path = plan_path(local, (5, 0), (25, 0))
    assert path.min_clearance_m == pytest.approx(2.5)
    # When that strip is the only way (the pillar now reaches the bottom edge) it opens.
    blocked[2:, 12:16] = True
    only_way = inflate(OccupancyGrid(blocked=blocked), drone, mode="local")
    assert only_way.traversable[0, 12:16].all()
    assert_connectivity_kept(only_way)
    # Under edge="wall" the outside is an obstacle: a 3-cell gap between it and the pillar is
    # a passage like any other, opened on its centre line so routes need not go round.
    blocked = np.zeros((20, 30), dtype=bool)
    blocked[3:6, 12:16] = True
    walled = inflate(OccupancyGrid(blocked=blocked), drone, mode="local", edge="wall")
    assert walled.clearance_m[1, 14] == pytest.approx(1.5)
    assert walled.traversable[1, 12:16].all() and not walled.traversable[0, 12:16].any()


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("edge", ["open", "wall"])
def test_zero_inflation_and_empty_maps(mode, edge):
    blocked = np.zeros((6, 7), dtype=bool)
    blocked[2, 3] = True
    g = inflate(OccupancyGrid(blocked=blocked), DroneSpec(radius_m=0.0), mode=mode, edge=edge)
    np.testing.assert_array_equal(g.traversable, ~blocked)
    empty = inflate(
        OccupancyGrid(blocked=np.zeros((5, 5), dtype=bool)),
        DroneSpec(radius_m=0.5, safety_margin_m=0.5), mode=mode, edge=edge,
    )
    if edge == "open" or mode == "none":
        assert empty.traversable.all()
    else:
        # Outside is an obstacle: the rim (clearance 0.5) keeps r but not D.
        assert empty.traversable[2, 2] and empty.traversable.any()
        if mode == "uniform":
            assert not empty.traversable[0, 2]
    assert empty.obstacle_coefficients.shape == (1,)


def test_wall_edge_reports_its_own_coefficient():
    # A 3-cell passage between the top edge and a block, the only way from the west room to
    # the east room: under edge="wall" the outside is one more obstacle.
    blocked = np.zeros((11, 30), dtype=bool)
    blocked[3:, 10:20] = True
    grid = OccupancyGrid(blocked=blocked)
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.0)  # passage centre clearance 1.5 < D
    g = inflate(grid, drone, mode="obstacle", edge="wall")
    block = g.obstacle_coefficients[g.obstacle_labels[5, 15]]
    assert not math.isnan(g.edge_coefficient)
    assert min(g.edge_coefficient, block) == pytest.approx(0.75)
    assert g.traversable[1, 10:20].all() and not g.traversable[0, 10:20].any()
    assert math.isnan(inflate(grid, drone, mode="obstacle").edge_coefficient)
    # A closed corridor (no cell has the full margin) is a pocket: nothing to connect, no
    # coefficient lowered; plan_path reaches it by its band lead-in.
    corridor = OccupancyGrid(blocked=np.zeros((3, 20), dtype=bool))
    pocket = inflate(corridor, drone, mode="obstacle", edge="wall")
    assert pocket.edge_coefficient == 1.0 and not pocket.traversable.any()


def test_inflate_rejects_unknown_mode_and_edge():
    grid = OccupancyGrid(blocked=np.zeros((2, 2), dtype=bool))
    with pytest.raises(ValueError, match="mode"):
        inflate(grid, DroneSpec(radius_m=0.1), mode="fancy")
    with pytest.raises(ValueError, match="edge"):
        inflate(grid, DroneSpec(radius_m=0.1), edge="closed")


def test_inflated_arrays_are_read_only():
    g = inflate(OccupancyGrid(blocked=np.eye(4, dtype=bool)), DroneSpec(radius_m=0.2))
    for name in ("clearance_m", "required_m", "traversable", "coefficient", "obstacle_labels",
                 "obstacle_coefficients", "body_fits"):
        with pytest.raises(ValueError):
            getattr(g, name)[0] = 0


@pytest.mark.parametrize("name", ["den312d", "maze512-8-0"])
def test_movingai_maps_keep_connectivity(movingai_dir, name):
    grid = read_movingai_map(movingai_dir / f"{name}.map")
    drone = DroneSpec(radius_m=1.0, safety_margin_m=1.5)
    for mode in ("obstacle", "local"):
        g = inflate(grid, drone, mode=mode)
        assert_connectivity_kept(g)
        assert_threshold_semantics(g)


def test_inflate_rejects_wrong_types():
    grid = OccupancyGrid(blocked=np.zeros((2, 2), dtype=bool))
    with pytest.raises(TypeError):
        inflate(np.zeros((2, 2), dtype=bool), DroneSpec(radius_m=0.1))
    with pytest.raises(TypeError):
        inflate(grid, 0.5)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(arrays(np.bool_, st.tuples(st.integers(2, 24), st.integers(2, 24)),
              elements=st.sampled_from([False, False, False, True])),
       st.sampled_from(["local", "obstacle"]), st.sampled_from(["open", "wall"]),
       st.integers(1, 7))
def test_inflation_in_slices_reports_its_progress_and_gives_the_one_call_result(
        monkeypatch, blocked, mode, edge, first):
    """The progress path runs every long pass in slices (here from `first` rows / cells
    on, growing): the result is bit for bit the one-call result, and the fractions rise to 1."""
    import planner._progress as sliced

    grid = OccupancyGrid(blocked=blocked, resolution_m=0.5)
    drone = DroneSpec(radius_m=0.3, safety_margin_m=0.7)
    whole = inflate(grid, drone, mode=mode, edge=edge)
    monkeypatch.setattr(sliced, "_FIRST", first)
    monkeypatch.setattr(sliced, "TARGET_S", 0.0)  # never grow past one index a slice
    fractions: list[float] = []
    parts = inflate(grid, drone, mode=mode, edge=edge, progress=fractions.append)
    for name in ("clearance_m", "required_m", "traversable", "coefficient", "body_fits",
                 "obstacle_coefficients"):
        assert np.array_equal(getattr(whole, name), getattr(parts, name)), name
    assert math.isnan(whole.edge_coefficient) == math.isnan(parts.edge_coefficient)
    assert fractions == sorted(fractions) and fractions[-1] == 1.0 and fractions[0] >= 0.0
    # One report per slice: at least one per row of the distance transform.
    assert len(fractions) >= blocked.shape[0]
