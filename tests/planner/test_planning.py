"""plan_path: endpoints, the safety band, snapping, the three NoPathError causes, real maps."""

from __future__ import annotations

import math
from pathlib import Path

import networkx as nx
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import ndimage
from shapely.geometry import box
from shapely.ops import unary_union

from planner import (
    MODES,
    DroneSpec,
    EndpointError,
    GridPath,
    NoPathError,
    OccupancyGrid,
    inflate,
    load_map,
    plan_path,
)
from planner.movingai import read_scenarios
from planner.planning import _engine, _passages

MAPS = Path(__file__).parent.parent / "data" / "maps"
FOUR = ndimage.generate_binary_structure(2, 1)
DRONE = DroneSpec(radius_m=1.0, safety_margin_m=1.5)  # D = 2.5


def octile_graph(usable: np.ndarray) -> nx.Graph:
    """8-moves between usable cells, diagonals only with both straight cells usable."""
    graph = nx.Graph()
    h, w = usable.shape
    for y, x in np.argwhere(usable):
        graph.add_node((x, y))
        for dx, dy in ((1, 0), (0, 1), (1, 1), (-1, 1)):
            nx_, ny_ = x + dx, y + dy
            if not (0 <= nx_ < w and 0 <= ny_ < h) or not usable[ny_, nx_]:
                continue
            if dx and dy and not (usable[y, nx_] and usable[ny_, x]):
                continue
            graph.add_edge((x, y), (nx_, ny_), weight=math.sqrt(2) if dx and dy else 1.0)
    return graph


def lattice_connected(blocked: np.ndarray, radius: float, start, goal) -> bool:
    """Start and goal joined by half-cell-lattice points with clearance >= radius (shapely
    distance to the obstacle squares; 4-neighbour half steps, which keep the clearance of
    their ends)."""
    h, w = blocked.shape
    squares = [box(x - 0.5, y - 0.5, x + 0.5, y + 0.5) for y, x in np.argwhere(blocked)]
    if not squares:
        return True
    obstacles = unary_union(squares)
    jj, ii = np.mgrid[0 : 2 * h - 1, 0 : 2 * w - 1]
    pts = shapely.points(ii.ravel() / 2.0, jj.ravel() / 2.0)
    clear = shapely.distance(pts, obstacles).reshape(jj.shape)
    lab, _ = ndimage.label(clear >= radius, structure=FOUR)
    a = lab[2 * start[1], 2 * start[0]]
    return bool(a > 0 and a == lab[2 * goal[1], 2 * goal[0]])


def assert_legal(path: GridPath, inflated, start, goal) -> None:
    """Every step an 8-move without corner cutting; every cell usable; ends where asked."""
    cells = np.asarray(path.cells)
    assert tuple(cells[0]) == tuple(start) and tuple(cells[-1]) == tuple(goal)
    steps = np.diff(cells, axis=0)
    assert (np.abs(steps).max(axis=1) == 1).all()
    usable = ~inflated.grid.blocked if inflated.mode == "none" else inflated.body_fits
    passages = _passages(inflated)
    if passages is not None:
        # Cells of a sub-cell passage: too tight at the centre, flown on the true centre line
        # (the flown clearance is checked by the callers).
        usable = usable | passages.open_cells
    xs, ys = cells[:, 0], cells[:, 1]
    assert usable[ys, xs].all()
    diag = (steps[:, 0] != 0) & (steps[:, 1] != 0)
    a = cells[:-1][diag]
    s = steps[diag]
    assert usable[a[:, 1], a[:, 0] + s[:, 0]].all() and usable[a[:, 1] + s[:, 1], a[:, 0]].all()
    # Off the traversable set only inside the band lead-in / lead-out at the ends (uniform
    # may cross a traversable island on its way to the piece that reaches the other end).
    off = ~inflated.traversable[ys, xs]
    if passages is not None:
        off &= ~passages.open_cells[ys, xs]
    if off.any() and inflated.mode != "uniform":
        idx = np.flatnonzero(off)
        inner = np.flatnonzero(~off)
        if inner.size:
            assert ((idx < inner.min()) | (idx > inner.max())).all()
    wp = np.asarray(path.waypoints)
    np.testing.assert_array_equal(wp[0], np.asarray(start, dtype=float))
    np.testing.assert_array_equal(wp[-1], np.asarray(goal, dtype=float))
    assert path.waypoint_clearance_m.shape == (len(wp),)
    assert path.length_m == pytest.approx(path.length_cells * inflated.resolution_m)
    octile = np.where(diag, math.sqrt(2), 1.0).sum()
    assert path.length_cells == pytest.approx(octile)
    assert path.mode == inflated.mode


# -- endpoints --------------------------------------------------------------------------------


def wall_door():
    return load_map(MAPS / "wall_door.map")  # 61 x 25, wall on row 12, door x 29..31


@pytest.mark.parametrize(
    "start, goal, which, reason",
    [
        ((-1, 3), (5, 5), "start", "outside"),
        ((5, 5), (61, 3), "goal", "outside"),
        ((3, 12), (5, 5), "start", "blocked"),
        ((5, 5), (3, 11), "goal", "too_tight"),
        ((5.0, 5), (7, 7), "start", "invalid"),
        ((5, 5), (True, 7), "goal", "invalid"),
        ((5, 5), (7,), "goal", "invalid"),
    ],
)
def test_endpoint_errors_say_which_point_and_why(start, goal, which, reason):
    inflated = inflate(wall_door(), DRONE)
    with pytest.raises(EndpointError) as info:
        plan_path(inflated, start, goal)
    err = info.value
    assert (err.which, err.reason) == (which, reason)
    if reason == "too_tight":
        assert err.clearance_m == pytest.approx(0.5) and err.required_m == pytest.approx(1.0)
        assert "0.500 m" in str(err) and "1.000 m" in str(err)


def test_endpoint_error_uses_resolution():
    grid = load_map(MAPS / "wall_door.map", resolution_m=0.5)
    drone = DroneSpec(radius_m=0.5, safety_margin_m=0.75)
    with pytest.raises(EndpointError) as info:
        plan_path(inflate(grid, drone), (5, 5), (3, 11))
    assert info.value.clearance_m == pytest.approx(0.25)
    assert info.value.required_m == pytest.approx(0.5)


def test_band_start_next_to_wall_leaves_band_by_shortest_way():
    inflated = inflate(wall_door(), DRONE, mode="local")
    start, goal = (5, 10), (50, 14)  # both 1.5 m from the wall: inside the band
    path = plan_path(inflated, start, goal)
    assert path.start_in_band and path.goal_in_band
    assert_legal(path, inflated, start, goal)
    # One step north reaches clearance 2.5 = D; the lead-in is exactly that step.
    assert path.cells[1].tolist() == [5, 9]
    assert inflated.traversable[9, 5] and not inflated.traversable[10, 5]
    assert path.cells[-2].tolist() == [50, 15]
    assert path.min_clearance_m >= DRONE.radius_m - 1e-9


def test_core_endpoints_are_not_flagged_in_band():
    inflated = inflate(wall_door(), DRONE, mode="local")
    path = plan_path(inflated, (5, 3), (50, 20))
    assert not path.start_in_band and not path.goal_in_band
    assert_legal(path, inflated, (5, 3), (50, 20))
    # Through the door on its centre line.
    assert [30, 12] in path.cells.tolist()
    assert path.min_clearance_m == pytest.approx(1.5)


def test_snapping_moves_an_unusable_endpoint_and_records_it():
    inflated = inflate(wall_door(), DRONE, mode="local")
    path = plan_path(inflated, (5, 12), (50, 20), snap_within_m=2.0)  # start on the wall
    assert path.start_snapped_from == (5, 12) and path.goal_snapped_from is None
    assert path.start in ((5, 10), (5, 14))  # nearest cells with clearance >= r
    assert tuple(path.cells[0]) == path.start
    assert path.goal == (50, 20)
    with pytest.raises(EndpointError) as info:
        plan_path(inflated, (5, 12), (50, 20), snap_within_m=1.0)
    assert info.value.reason == "blocked" and "snap" in str(info.value)
    # A usable endpoint is never moved.
    assert plan_path(inflated, (5, 10), (50, 20), snap_within_m=5.0).start_snapped_from is None
    with pytest.raises(ValueError):
        plan_path(inflated, (5, 10), (50, 20), snap_within_m=-1.0)


def test_snapping_from_outside_the_map():
    inflated = inflate(wall_door(), DRONE, mode="local")
    path = plan_path(inflated, (-1, 3), (50, 20), snap_within_m=1.5)
    assert path.start == (0, 3) and path.start_snapped_from == (-1, 3)


# -- no path ----------------------------------------------------------------------------------


def test_disconnected_cause():
    blocked = np.zeros((7, 9), dtype=bool)
    blocked[:, 4] = True
    with pytest.raises(NoPathError) as info:
        plan_path(OccupancyGrid(blocked=blocked), (0, 0), (8, 6))
    assert info.value.cause == "disconnected"
    assert info.value.start == (0, 0) and info.value.goal == (8, 6)


def test_drone_too_wide_names_the_narrowest_passage():
    drone = DroneSpec(radius_m=2.0, safety_margin_m=0.5)  # 4 m wide; the door is 3 m
    with pytest.raises(NoPathError) as info:
        plan_path(inflate(wall_door(), drone, mode="local"), (5, 5), (50, 20))
    err = info.value
    assert err.cause == "drone_too_wide"
    assert err.narrowest_passage_m == pytest.approx(3.0)
    assert err.drone_diameter_m == pytest.approx(4.0)
    assert "3.000 m" in str(err) and "4.000 m" in str(err)


def test_safety_margin_cause_for_uniform_and_obstacle_local_find_the_door():
    grid = wall_door()
    with pytest.raises(NoPathError) as info:
        plan_path(inflate(grid, DRONE, mode="uniform"), (5, 5), (50, 20))
    err = info.value
    assert err.cause == "safety_margin"
    assert err.narrowest_passage_m == pytest.approx(3.0)
    assert "5.000 m" in str(err)  # 2 D
    for mode in ("obstacle", "local", "none"):
        inflated = inflate(grid, DRONE, mode=mode)
        assert_legal(plan_path(inflated, (5, 5), (50, 20)), inflated, (5, 5), (50, 20))


def test_pocket_without_traversable_cells_is_still_plannable():
    # A closed 3-cell-wide room: clearance 1.5 at most, D = 2.5, so uniform has no
    # traversable cell in it; the drone (r = 1) fits along its middle row.
    blocked = np.ones((5, 12), dtype=bool)
    blocked[1:4, 1:11] = False
    grid = OccupancyGrid(blocked=blocked)
    uniform = inflate(grid, DRONE, mode="uniform")
    assert not uniform.traversable.any()
    path = plan_path(uniform, (2, 2), (9, 2))
    assert path.start_in_band and path.goal_in_band
    assert_legal(path, uniform, (2, 2), (9, 2))
    assert path.length_cells == pytest.approx(7.0)


def test_bare_grid_plans_a_point_robot():
    grid = wall_door()
    path = plan_path(grid, (5, 11), (5, 13))  # hugging the wall, through the door
    assert path.mode == "none"
    assert [29, 12] in path.cells.tolist() or [30, 12] in path.cells.tolist()
    same = plan_path(grid, (4, 4), (4, 4))
    assert same.cells.tolist() == [[4, 4]] and same.length_cells == 0.0
    assert same.waypoints.tolist() == [[4.0, 4.0]]


def test_engine_is_cached_per_inflated_grid():
    inflated = inflate(wall_door(), DRONE)
    plan_path(inflated, (5, 3), (50, 20))
    first = _engine(inflated)[0]
    plan_path(inflated, (50, 20), (5, 3))
    assert _engine(inflated)[0] is first
    assert _engine(inflate(wall_door(), DRONE))[0] is not first


def test_what_queries_reuse_lives_and_dies_with_the_grid_it_comes_from():
    import gc
    import weakref

    grid = wall_door()
    inflated = inflate(grid, DRONE)
    plan_path(inflated, (5, 3), (50, 20))
    # The inflation's own field is the checker's: no second transform, one per grid + edge.
    assert inflated.motion is inflate(grid, DRONE, mode="obstacle").motion
    assert np.array_equal(inflated.motion.centre_cells, inflated.clearance_m / grid.resolution_m)
    assert inflate(grid, DRONE, edge="wall").motion is not inflated.motion
    engine = weakref.ref(_engine(inflated)[0])
    checker = weakref.ref(inflated.motion)
    del inflated, grid
    gc.collect()
    assert engine() is None and checker() is None  # nothing kept in a module-level table


def test_planner_modules_keep_no_id_keyed_tables_and_import_no_private_names():
    """The planner's layering rule (#13 item 4): state lives on the objects it is computed
    from (`DerivedCache`), never in ``id()``-keyed module tables, and no module imports
    another's private (``_name``) functions (its private modules, ``planner._graph``, are
    the package's own compiled kernels and may be imported)."""
    import ast

    package = Path(__file__).resolve().parents[2] / "planner"
    problems = []
    for source in sorted(package.glob("*.py")):
        tree = ast.parse(source.read_text())
        for node in ast.walk(tree):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                    and node.func.id == "id"):
                problems.append(f"{source.name}:{node.lineno}: id()")
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("planner"):
                private = [a.name for a in node.names if a.name.startswith("_")
                           and not (package / f"{a.name}.py").exists()]
                if private:
                    problems.append(f"{source.name}:{node.lineno}: imports {private}")
    assert problems == []


def test_plan_rejects_other_types():
    with pytest.raises(TypeError):
        plan_path(np.zeros((3, 3), dtype=bool), (0, 0), (1, 1))


# -- properties on random grids ---------------------------------------------------------------


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    blocked=arrays(
        dtype=bool, shape=st.tuples(st.integers(2, 14), st.integers(2, 14)),
        elements=st.sampled_from([False, False, False, True]),
    ),
    mode=st.sampled_from(MODES),
    radius=st.sampled_from([0.0, 0.5, 1.0]),
    margin=st.sampled_from([0.0, 0.5, 1.5]),
    data=st.data(),
)
def test_random_queries_give_legal_paths_or_the_right_cause(blocked, mode, radius, margin, data):
    grid = OccupancyGrid(blocked=blocked)
    inflated = inflate(grid, DroneSpec(radius_m=radius, safety_margin_m=margin), mode=mode)
    usable = ~blocked if mode == "none" else inflated.body_fits
    cells = np.argwhere(usable)
    if len(cells) == 0:
        return
    i = data.draw(st.integers(0, len(cells) - 1))
    j = data.draw(st.integers(0, len(cells) - 1))
    start = (int(cells[i][1]), int(cells[i][0]))
    goal = (int(cells[j][1]), int(cells[j][0]))
    free_lab, _ = ndimage.label(~blocked, structure=FOUR)
    if mode == "none" or radius == 0:
        fit_lab, _ = ndimage.label(usable, structure=FOUR)
        connected = fit_lab[start[1], start[0]] == fit_lab[goal[1], goal[0]]
    else:
        # The body fits anywhere in the plane, not only at cell centres (shapely oracle on
        # the half-cell lattice, where every axis-aligned gap has its centre line).
        connected = lattice_connected(blocked, radius, start, goal)
    try:
        path = plan_path(inflated, start, goal)
    except NoPathError as err:
        assert not connected or mode == "uniform"
        if free_lab[start[1], start[0]] != free_lab[goal[1], goal[0]]:
            assert err.cause == "disconnected"
        elif not connected:
            assert err.cause == "drone_too_wide"
            assert err.narrowest_passage_m < 2 * radius
        else:
            assert err.cause == "safety_margin"
        return
    assert connected
    assert_legal(path, inflated, start, goal)
    if path.start_in_band and mode != "uniform" and start != goal:
        # The lead-in is a shortest way out of the band (brute force: networkx Dijkstra).
        dist = nx.single_source_dijkstra_path_length(octile_graph(usable), start)
        exits = [v for (x, y), v in dist.items() if inflated.traversable[y, x]]
        cells = np.asarray(path.cells)
        if not exits:
            # A pocket with no traversable cell (obstacle mode lowers nothing for a pocket
            # that leads nowhere): the whole route stays in the band.
            assert not inflated.traversable[cells[:, 1], cells[:, 0]].any()
            return
        best = min(exits)
        first = int(np.flatnonzero(inflated.traversable[cells[:, 1], cells[:, 0]])[0])
        steps = np.abs(np.diff(cells[: first + 1], axis=0)).sum(axis=1)
        assert np.where(steps == 2, math.sqrt(2), 1.0).sum() == pytest.approx(best)


# -- real maps --------------------------------------------------------------------------------


@pytest.mark.parametrize("mode", MODES)
def test_movingai_map_in_each_mode(movingai_dir, mode):
    grid = load_map(movingai_dir / "den312d.map")
    inflated = inflate(grid, DRONE, mode=mode)
    scen = read_scenarios(movingai_dir / "den312d.map.scen")
    planned = 0
    for q in scen[::40]:
        # Benchmark endpoints often hug walls (0.5 m < r): snap them off.
        try:
            path = plan_path(inflated, q.start, q.goal, snap_within_m=2.0)
        except (EndpointError, NoPathError) as err:
            assert mode != "none"
            if isinstance(err, NoPathError):
                assert err.cause in ("drone_too_wide", "safety_margin")
                assert mode == "uniform" or err.cause == "drone_too_wide"
            continue
        planned += 1
        assert_legal(path, inflated, path.start, path.goal)
        if mode == "none":
            assert path.length_cells == pytest.approx(q.optimal_length, abs=1e-3)
        else:
            assert path.legs_below_radius > 0 or path.min_clearance_m >= DRONE.radius_m - 1e-9
    assert planned >= 3


@pytest.mark.parametrize("name, every", [("den312d", 25), ("BigGameHunters", 60), ("lak303d", 25)])
def test_local_median_route_clearance_not_below_obstacle(movingai_dir, name, every):
    grid = load_map(movingai_dir / f"{name}.map")
    local = inflate(grid, DRONE, mode="local")
    obstacle = inflate(grid, DRONE, mode="obstacle")
    scen = read_scenarios(movingai_dir / f"{name}.map.scen")
    got = {"local": [], "obstacle": []}
    flown = {"local": [], "obstacle": []}
    for q in scen[::every]:
        try:
            a = plan_path(local, q.start, q.goal, snap_within_m=2.0)
            b = plan_path(obstacle, q.start, q.goal, snap_within_m=2.0)
        except (EndpointError, NoPathError):
            continue
        for path in (a, b):
            assert path.legs_below_radius == 0 and path.min_clearance_m >= DRONE.radius_m
        # Route clearance on the grid path (what the mode controls) and on the flown legs.
        got["local"].append(local.clearance_m[a.cells[:, 1], a.cells[:, 0]].mean())
        got["obstacle"].append(obstacle.clearance_m[b.cells[:, 1], b.cells[:, 0]].mean())
        flown["local"].append(a.min_clearance_m)
        flown["obstacle"].append(b.min_clearance_m)
    assert len(got["local"]) >= 10
    assert np.median(got["local"]) >= np.median(got["obstacle"])
    assert np.median(flown["local"]) >= np.median(flown["obstacle"])


def test_figure5_uniform_has_no_route_obstacle_and_local_do():
    grid = load_map(MAPS / "figure5.map")
    drone = DroneSpec(radius_m=0.4, safety_margin_m=0.6)
    start, goal = (0, 9), (3, 0)  # the paper's bottom-left to top channel
    with pytest.raises(NoPathError) as info:
        plan_path(inflate(grid, drone, mode="uniform"), start, goal)
    assert info.value.cause == "safety_margin"
    assert info.value.narrowest_passage_m < 2 * drone.inflation_m
    assert info.value.narrowest_passage_m >= drone.diameter_m
    for mode in ("obstacle", "local"):
        inflated = inflate(grid, drone, mode=mode)
        path = plan_path(inflated, start, goal)
        assert_legal(path, inflated, start, goal)
        assert path.min_clearance_m >= drone.radius_m - 1e-9


def test_goal_inside_a_dead_end_is_reached_by_a_lead_in_not_a_lowered_wall():
    # The audit's dead-end corridor (walls rows 10 and 14, cols 5-25; col 27 closes it with a
    # one-cell slit): obstacle mode keeps k = 1 on both walls, so the corridor is band, and a
    # goal deep inside is reached by the shortest lead-in from the margin-keeping space.
    blocked = np.zeros((25, 40), dtype=bool)
    blocked[10, 5:26] = True
    blocked[14, 5:26] = True
    blocked[8:17, 27] = True
    blocked[12, 27] = False
    inflated = inflate(OccupancyGrid(blocked=blocked), DRONE, mode="obstacle")
    assert (inflated.obstacle_coefficients[1:] == 1.0).all()
    path = plan_path(inflated, (2, 2), (20, 12))
    assert_legal(path, inflated, (2, 2), (20, 12))
    assert path.goal_in_band and not path.start_in_band
    assert path.min_clearance_m >= DRONE.radius_m - 1e-9
    # Into the corridor from its open west mouth, along its centre row.
    cells = path.cells.tolist()
    assert [5, 12] in cells and [25, 12] not in cells
