"""Reference A*: optimal on benchmark queries, same move rules as JPS, checked against brute
force (Dijkstra over an explicit graph) so the differential tests rest on solid ground."""

from __future__ import annotations

import heapq
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.astar import astar_search
from planner.errors import EndpointError
from planner.movingai import read_movingai_map, read_scenarios

MOVINGAI = Path(__file__).resolve().parents[1] / "data" / "movingai"


def dijkstra_length(traversable: np.ndarray, start, goal) -> float | None:
    """Textbook Dijkstra in pure Python, no heuristic, no shared code with planner."""
    height, width = traversable.shape
    dist = {start: 0.0}
    queue = [(0.0, start)]
    done = set()
    while queue:
        d, (x, y) = heapq.heappop(queue)
        if (x, y) in done:
            continue
        done.add((x, y))
        if (x, y) == goal:
            return d
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                nx, ny = x + dx, y + dy
                if (dx, dy) == (0, 0) or not (0 <= nx < width and 0 <= ny < height):
                    continue
                if not traversable[ny, nx]:
                    continue
                if dx and dy and not (traversable[y, nx] and traversable[ny, x]):
                    continue
                nd = d + (math.sqrt(2) if dx and dy else 1.0)
                if nd < dist.get((nx, ny), math.inf):
                    dist[(nx, ny)] = nd
                    heapq.heappush(queue, (nd, (nx, ny)))
    return None


@settings(max_examples=150, deadline=None)
@given(
    h=st.integers(1, 14),
    w=st.integers(1, 14),
    density=st.sampled_from([0.0, 0.2, 0.35, 0.5]),
    seed=st.integers(0, 2**32 - 1),
    data=st.data(),
)
def test_astar_length_equals_brute_force_dijkstra(h, w, density, seed, data):
    traversable = np.random.default_rng(seed).random((h, w)) >= density
    free = np.argwhere(traversable)
    if len(free) == 0:
        return
    a = free[data.draw(st.integers(0, len(free) - 1))]
    b = free[data.draw(st.integers(0, len(free) - 1))]
    start, goal = (int(a[1]), int(a[0])), (int(b[1]), int(b[0]))
    expected = dijkstra_length(traversable, start, goal)
    result = astar_search(traversable, start, goal)
    if expected is None:
        assert result is None
    else:
        assert result.length_cells == pytest.approx(expected, abs=1e-9)
        steps = np.diff(result.cells, axis=0)
        assert (np.abs(steps).max(axis=1, initial=1) == 1).all()
        assert traversable[result.cells[:, 1], result.cells[:, 0]].all()


def test_astar_matches_the_scenario_optimum_on_a_sample_of_each_map():
    for name in sorted(p.name for p in MOVINGAI.glob("*.map")):
        traversable = ~read_movingai_map(MOVINGAI / name).blocked
        scenarios = read_scenarios(MOVINGAI / f"{name}.scen")
        for i in np.linspace(0, len(scenarios) - 1, 6).round().astype(int):
            s = scenarios[i]
            result = astar_search(traversable, s.start, s.goal)
            assert abs(result.length_cells - s.optimal_length) <= s.optimal_length_tolerance


def test_astar_does_not_cut_corners():
    traversable = np.array([[True, True], [False, True]])
    assert astar_search(traversable, (0, 0), (1, 1)).length_cells == 2.0
    assert astar_search(np.array([[True, False], [False, True]]), (0, 0), (1, 1)) is None


def test_astar_jump_points_are_the_turns():
    traversable = np.ones((4, 6), dtype=bool)
    traversable[0:3, 2] = False
    result = astar_search(traversable, (0, 0), (5, 0))
    cells = result.cells.tolist()
    jump_points = result.jump_points.tolist()
    assert jump_points[0] == [0, 0] and jump_points[-1] == [5, 0]
    assert all(p in cells for p in jump_points)
    # Down the left column, under the wall (row 3 is its only gap), and up: 5 + 3 sqrt 2.
    assert result.length_cells == pytest.approx(5 + 3 * math.sqrt(2))


def test_astar_start_equal_goal_and_bad_endpoints():
    traversable = np.ones((3, 3), dtype=bool)
    traversable[2, 2] = False
    result = astar_search(traversable, (1, 1), (1, 1))
    assert result.cells.tolist() == [[1, 1]] and result.length_cells == 0.0
    with pytest.raises(EndpointError):
        astar_search(traversable, (1, 1), (2, 2))
    with pytest.raises(EndpointError):
        astar_search(traversable, (3, 0), (1, 1))
