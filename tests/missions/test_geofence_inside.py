"""The geofence's own point-in-polygon test (it replaced matplotlib.path, which cost a plan
without a figure 0.25 s of start-up): same answers as matplotlib on convex and concave
polygons, and a route through an exclusion polygon's interior is still caught."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from missions.geofence import _inside, _touches


def _star(rng, vertices):
    angles = np.sort(rng.uniform(0.0, 2 * np.pi, vertices))
    radii = rng.uniform(1.0, 5.0, vertices)
    return np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])


@pytest.mark.parametrize("seed", range(20))
def test_inside_agrees_with_matplotlib(seed):
    rng = np.random.default_rng(seed)
    polygon = _star(rng, int(rng.integers(3, 14)))  # concave in general
    points = rng.uniform(-6.0, 6.0, size=(400, 2))
    expected = MplPath(polygon).contains_points(points)
    np.testing.assert_array_equal(_inside(polygon, points), expected)


def test_inside_handles_horizontal_edges_and_vertices_on_the_scan_line():
    square = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])
    points = np.array([[2.0, 2.0], [5.0, 2.0], [-1.0, 2.0], [2.0, 5.0], [2.0, -1.0]])
    np.testing.assert_array_equal(_inside(square, points), [True, False, False, False, False])
    diamond = np.array([[2.0, 0.0], [4.0, 2.0], [2.0, 4.0], [0.0, 2.0]])
    # y = 2 passes through two vertices: each must count once.
    np.testing.assert_array_equal(
        _inside(diamond, np.array([[2.0, 2.0], [-1.0, 2.0], [5.0, 2.0]])), [True, False, False]
    )


def test_a_route_sample_deep_inside_an_exclusion_touches_it():
    hull = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    assert _touches(hull, np.array([[5.0, 5.0]]))  # far from every edge: the inside test
    assert _touches(hull, np.array([[10.0 + 5e-4, 5.0]]))  # just outside: the distance test
    assert not _touches(hull, np.array([[12.0, 5.0], [-3.0, -3.0]]))
