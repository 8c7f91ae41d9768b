"""Geo-referencing: cell centres pinned by hand, WGS84 round trips at 10 km, rotation."""

import math

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from missions import GeoReference, GeoReferenceError

ZURICH = {"origin_lat_deg": 47.3769, "origin_lon_deg": 8.5417}


def test_north_up_bottom_left_cell_centre_is_half_a_cell_east_and_north_of_origin():
    g = GeoReference(**ZURICH, resolution_m=2.0, map_height_cells=50)
    east, north = g.cell_to_enu([[0, 49]])
    assert east[0] == pytest.approx(1.0, abs=1e-12)
    assert north[0] == pytest.approx(1.0, abs=1e-12)


def test_row_zero_is_the_north_edge():
    g = GeoReference(**ZURICH, resolution_m=1.0, map_height_cells=10)
    east, north = g.cell_to_enu([[3, 0], [3, 9]])
    # Row 0 is 9 rows north of row 9, column 3 is 3.5 m east of the west edge.
    assert north[0] - north[1] == pytest.approx(9.0)
    assert north[0] == pytest.approx(9.5)
    assert east.tolist() == pytest.approx([3.5, 3.5])


def test_rotation_90_turns_the_map_top_to_face_east():
    g = GeoReference(**ZURICH, resolution_m=1.0, map_height_cells=10, rotation_deg=90.0)
    # Bottom-left cell centre: u = 0.5 right, v = 0.5 up; up is east, right is south.
    east, north = g.cell_to_enu([[0, 9]])
    assert east[0] == pytest.approx(0.5) and north[0] == pytest.approx(-0.5)
    # Going up the map (row numbers falling) goes east.
    east2, north2 = g.cell_to_enu([[0, 0]])
    assert east2[0] - east[0] == pytest.approx(9.0) and north2[0] == pytest.approx(north[0])


def test_cell_centre_matches_independent_geodetic_offset():
    g = GeoReference(**ZURICH, resolution_m=1.0, map_height_cells=1, home_alt_amsl_m=0.0)
    lat, lon = g.cell_to_geodetic([[999.5, -0.0]])  # 1000 m east, 0.5 m north of the origin
    # Independent reasoning: on the WGS84 ellipsoid one metre east is 1 / (N cos(lat)) rad
    # with N the prime-vertical radius; one metre north is 1 / M rad.
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    phi = math.radians(ZURICH["origin_lat_deg"])
    n_radius = a / math.sqrt(1 - e2 * math.sin(phi) ** 2)
    m_radius = a * (1 - e2) / (1 - e2 * math.sin(phi) ** 2) ** 1.5
    expected_lon = ZURICH["origin_lon_deg"] + math.degrees(1000.0 / (n_radius * math.cos(phi)))
    # Flying straight east on the tangent plane leaves the parallel towards the equator by
    # d^2 tan(lat) / 2N (8.5 cm here): the plane is not a flat-earth lat/lon grid.
    drop_m = 1000.0**2 * math.tan(phi) / (2 * n_radius)
    expected_lat = ZURICH["origin_lat_deg"] + math.degrees((0.5 - drop_m) / m_radius)
    assert (lon[0] - expected_lon) * n_radius * math.cos(phi) * math.pi / 180 == pytest.approx(
        0.0, abs=1e-3
    )
    assert (lat[0] - expected_lat) * m_radius * math.pi / 180 == pytest.approx(0.0, abs=1e-3)


def test_vectorised_over_arrays():
    g = GeoReference(**ZURICH, resolution_m=0.5, map_height_cells=100, rotation_deg=12.0)
    xy = np.random.default_rng(1).uniform(-10, 110, size=(1000, 2))
    lat, lon = g.cell_to_geodetic(xy)
    assert lat.shape == lon.shape == (1000,)
    np.testing.assert_allclose(g.geodetic_to_cell(lat, lon), xy, atol=1e-6)


def _metres_between(lat1, lon1, lat2, lon2):
    e, n, _ = pymap3d.geodetic2enu(lat2, lon2, 0.0, lat1, lon1, 0.0)
    return np.hypot(e, n)


@settings(max_examples=60, deadline=None)
@given(
    lat0=st.floats(-80, 80),
    lon0=st.floats(-179.9, 179.9),
    rotation=st.floats(-360, 360),
    bearing=st.floats(0, 360),
    distance=st.floats(0, 10_000),
    alt=st.floats(-400, 5000),
)
def test_wgs84_to_cell_to_wgs84_within_a_millimetre_at_10_km(
    lat0, lon0, rotation, bearing, distance, alt
):
    g = GeoReference(
        origin_lat_deg=lat0,
        origin_lon_deg=lon0,
        resolution_m=0.25,
        map_height_cells=4000,
        rotation_deg=rotation,
        home_alt_amsl_m=alt,
    )
    b = math.radians(bearing)
    lat, lon, _ = pymap3d.enu2geodetic(
        distance * math.sin(b), distance * math.cos(b), 0.0, lat0, lon0, alt
    )
    cell = g.geodetic_to_cell(lat, lon)
    lat2, lon2 = g.cell_to_geodetic(cell)
    assert _metres_between(lat, lon, lat2[0], lon2[0]) < 1e-3


def test_antimeridian_longitudes_stay_in_range():
    g = GeoReference(
        origin_lat_deg=-17.0, origin_lon_deg=179.99, resolution_m=1.0, map_height_cells=10
    )
    _, lon = g.cell_to_geodetic([[5000.0, 9.0]])
    assert -180.0 <= lon[0] <= -179.9


def test_map_corners_are_outer_corners_in_cell_coordinates():
    g = GeoReference(**ZURICH, resolution_m=1.0, map_height_cells=4)
    corners = g.map_corners_xy(6)
    east, north = g.cell_to_enu(corners)
    np.testing.assert_allclose(east, [0, 6, 6, 0], atol=1e-12)
    np.testing.assert_allclose(north, [0, 0, 4, 4], atol=1e-12)


@pytest.mark.parametrize(
    "overrides",
    [
        {"origin_lat_deg": 91.0},
        {"origin_lat_deg": 90.0},
        {"origin_lon_deg": 181.0},
        {"origin_lat_deg": float("nan")},
        {"resolution_m": 0.0},
        {"resolution_m": -1.0},
        {"map_height_cells": 0},
        {"map_height_cells": 2.5},
        {"rotation_deg": float("inf")},
        {"home_alt_amsl_m": float("nan")},
    ],
)
def test_bad_georeference_is_rejected(overrides):
    values = {**ZURICH, "resolution_m": 1.0, "map_height_cells": 10, **overrides}
    with pytest.raises(GeoReferenceError):
        GeoReference(**values)


def test_inverse_rejects_out_of_range_latitudes():
    g = GeoReference(**ZURICH, resolution_m=1.0, map_height_cells=10)
    with pytest.raises(GeoReferenceError):
        g.geodetic_to_cell([95.0], [8.0])


def test_for_grid_takes_resolution_and_height_from_the_grid():
    from planner import OccupancyGrid

    grid = OccupancyGrid(blocked=np.zeros((7, 3), dtype=bool), resolution_m=0.2)
    g = GeoReference.for_grid(grid, **ZURICH, rotation_deg=5.0)
    assert (g.resolution_m, g.map_height_cells, g.rotation_deg) == (0.2, 7, 5.0)
