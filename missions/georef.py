"""Geo-referencing: grid cells <-> local east/north metres <-> WGS84.

Conventions
-----------
- Cells are ``(x, y)`` = (column, row), row 0 at the TOP of the map; fractional coordinates
  use the planner's convention that ``(x, y)`` is the centre of cell ``(x, y)``, so the outer
  corners of the map are at ``(-0.5, -0.5)`` and ``(width - 0.5, height - 0.5)``.
- The origin is the SOUTH-WEST corner of the map = the outer corner of the bottom-left cell
  ``(0, height - 1)``, as a ROS map yaml ``origin`` is.
- ``rotation_deg`` is measured clockwise from true north to the grid's "up" (row-decreasing)
  axis; at 90 the top of the map faces east.
- The grid is laid on the local tangent plane (ENU) at the origin and mapped to WGS84 with
  pymap3d on the WGS84 ellipsoid, not with a flat-earth degrees-per-metre formula: at 10 km
  the flat-earth error is decimetres, the tangent-plane one below a millimetre per metre of
  height. The tangent plane touches the ellipsoid at ``home_alt_amsl_m`` (geoid undulation
  is ignored: it scales distances by < 2e-5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymap3d

from missions.errors import GeoReferenceError

__all__ = ["GeoReference"]

_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
# geodetic -> tangent plane is solved by fixed-point iteration on the height above the
# ellipsoid (the tangent plane rises (d^2 / 2R) above it: 7.8 m at 10 km). Each step
# shrinks the horizontal error by about d / R (1.6e-3 at 10 km), so three steps reach
# well below a micrometre for any map a drone flies.
_INVERSE_ITERATIONS = 3


def _finite(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise GeoReferenceError(f"{name} must be a finite number, got {value!r}")
    return float(value)


@dataclass(frozen=True, kw_only=True)
class GeoReference:
    """Where a grid lies on Earth.

    Parameters
    ----------
    origin_lat_deg, origin_lon_deg : float
        WGS84 position of the map's south-west outer corner.
    resolution_m : float
        Side of one cell in metres.
    map_height_cells : int
        Number of rows (needed because row 0 is at the top).
    rotation_deg : float
        Clockwise angle from true north to the grid's up axis.
    home_alt_amsl_m : float
        Ground altitude at the origin above mean sea level; the planned home altitude.

    Examples
    --------
    >>> g = GeoReference(origin_lat_deg=47.0, origin_lon_deg=8.0, resolution_m=1.0,
    ...                  map_height_cells=10)
    >>> east, north = g.cell_to_enu([[0, 9]])
    >>> float(east[0]), float(north[0])
    (0.5, 0.5)
    """

    origin_lat_deg: float
    origin_lon_deg: float
    resolution_m: float
    map_height_cells: int
    rotation_deg: float = 0.0
    home_alt_amsl_m: float = 0.0

    def __post_init__(self) -> None:
        lat = _finite("origin_lat_deg", self.origin_lat_deg)
        lon = _finite("origin_lon_deg", self.origin_lon_deg)
        # At a pole east and north are undefined, so a rotation means nothing there.
        if not -90.0 < lat < 90.0:
            raise GeoReferenceError(f"origin_lat_deg {lat} must be inside (-90, 90)")
        if not -180.0 <= lon <= 180.0:
            raise GeoReferenceError(f"origin_lon_deg {lon} must be inside [-180, 180]")
        resolution = _finite("resolution_m", self.resolution_m)
        if resolution <= 0:
            raise GeoReferenceError(f"resolution_m must be > 0, got {resolution}")
        height = self.map_height_cells
        if isinstance(height, bool) or not isinstance(height, (int, np.integer)) or height < 1:
            raise GeoReferenceError(f"map_height_cells must be an int >= 1, got {height!r}")
        for name, value in (
            ("origin_lat_deg", lat),
            ("origin_lon_deg", lon),
            ("resolution_m", resolution),
            ("rotation_deg", _finite("rotation_deg", self.rotation_deg)),
            ("home_alt_amsl_m", _finite("home_alt_amsl_m", self.home_alt_amsl_m)),
        ):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "map_height_cells", int(height))

    @classmethod
    def for_grid(
        cls,
        grid,
        *,
        origin_lat_deg: float,
        origin_lon_deg: float,
        rotation_deg: float = 0.0,
        home_alt_amsl_m: float = 0.0,
    ) -> GeoReference:
        """The geo-reference of an `OccupancyGrid` (or `InflatedGrid`): its resolution and
        height, placed at the given south-west corner."""
        occupancy = getattr(grid, "grid", grid)
        return cls(
            origin_lat_deg=origin_lat_deg,
            origin_lon_deg=origin_lon_deg,
            resolution_m=occupancy.resolution_m,
            map_height_cells=occupancy.height,
            rotation_deg=rotation_deg,
            home_alt_amsl_m=home_alt_amsl_m,
        )

    # -- grid <-> tangent plane ----------------------------------------------------------

    def _axes(self) -> tuple[float, float]:
        theta = math.radians(self.rotation_deg)
        return math.cos(theta), math.sin(theta)

    def cell_to_enu(self, points_xy) -> tuple[np.ndarray, np.ndarray]:
        """East / north metres from the origin of fractional cell coordinates.

        Parameters
        ----------
        points_xy : array_like, shape (N, 2) or (2,)
            ``(x, y)`` in cell units, ``(x, y)`` = centre of cell ``(x, y)``.

        Returns
        -------
        east_m, north_m : ndarray, shape (N,)
        """
        xy = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        # Grid-frame metres: u to the right along a row, v up (row numbers decreasing).
        u = (xy[:, 0] + 0.5) * self.resolution_m
        v = (self.map_height_cells - 0.5 - xy[:, 1]) * self.resolution_m
        c, s = self._axes()
        # The up axis points at bearing theta: (sin, cos) in (east, north); right is
        # bearing theta + 90: (cos, -sin).
        return u * c + v * s, -u * s + v * c

    def enu_to_cell(self, east_m, north_m) -> np.ndarray:
        """Fractional cell coordinates ``(N, 2)`` of east / north metres from the origin."""
        e = np.asarray(east_m, dtype=np.float64).reshape(-1)
        n = np.asarray(north_m, dtype=np.float64).reshape(-1)
        c, s = self._axes()
        u = e * c - n * s
        v = e * s + n * c
        x = u / self.resolution_m - 0.5
        y = self.map_height_cells - 0.5 - v / self.resolution_m
        return np.column_stack([x, y])

    # -- tangent plane <-> WGS84 ---------------------------------------------------------

    def enu_to_geodetic(self, east_m, north_m) -> tuple[np.ndarray, np.ndarray]:
        """WGS84 latitude / longitude (degrees) of tangent-plane points."""
        e = np.asarray(east_m, dtype=np.float64).reshape(-1)
        n = np.asarray(north_m, dtype=np.float64).reshape(-1)
        lat, lon, _ = pymap3d.enu2geodetic(
            e,
            n,
            np.zeros_like(e),
            self.origin_lat_deg,
            self.origin_lon_deg,
            self.home_alt_amsl_m,
            ell=_WGS84,
            deg=True,
        )
        lat = np.asarray(lat, dtype=np.float64).reshape(-1)
        lon = np.asarray(lon, dtype=np.float64).reshape(-1)
        # Keep longitudes in [-180, 180] for maps that straddle the antimeridian.
        lon = (lon + 180.0) % 360.0 - 180.0
        return lat, lon

    def geodetic_to_enu(self, lat_deg, lon_deg) -> tuple[np.ndarray, np.ndarray]:
        """Tangent-plane east / north metres of WGS84 positions (the inverse of
        `enu_to_geodetic`: the point of the plane vertically above / below them)."""
        lat = np.asarray(lat_deg, dtype=np.float64).reshape(-1)
        lon = np.asarray(lon_deg, dtype=np.float64).reshape(-1)
        if lat.shape != lon.shape:
            raise GeoReferenceError(f"lat and lon shapes differ: {lat.shape} vs {lon.shape}")
        if not (np.all(np.isfinite(lat)) and np.all(np.abs(lat) <= 90.0)):
            raise GeoReferenceError("latitudes must be finite and inside [-90, 90]")
        if not np.all(np.isfinite(lon)):
            raise GeoReferenceError("longitudes must be finite")
        height = np.full_like(lat, self.home_alt_amsl_m)
        for _ in range(_INVERSE_ITERATIONS):
            e, n, u = pymap3d.geodetic2enu(
                lat,
                lon,
                height,
                self.origin_lat_deg,
                self.origin_lon_deg,
                self.home_alt_amsl_m,
                ell=_WGS84,
                deg=True,
            )
            # The plane point is u metres below this one: climb by -u and look again.
            height = height - np.asarray(u, dtype=np.float64)
        return np.asarray(e, dtype=np.float64), np.asarray(n, dtype=np.float64)

    # -- grid <-> WGS84 ------------------------------------------------------------------

    def cell_to_geodetic(self, points_xy) -> tuple[np.ndarray, np.ndarray]:
        """WGS84 latitude / longitude (degrees) of fractional cell coordinates ``(N, 2)``."""
        return self.enu_to_geodetic(*self.cell_to_enu(points_xy))

    def geodetic_to_cell(self, lat_deg, lon_deg) -> np.ndarray:
        """Fractional cell coordinates ``(N, 2)`` of WGS84 positions."""
        return self.enu_to_cell(*self.geodetic_to_enu(lat_deg, lon_deg))

    def map_corners_xy(self, width_cells: int) -> np.ndarray:
        """The four outer corners of a ``width_cells`` wide map, counter-clockwise from the
        south-west (origin) corner, in fractional cell coordinates."""
        w, h = float(width_cells), float(self.map_height_cells)
        return np.array([[-0.5, h - 0.5], [w - 0.5, h - 0.5], [w - 0.5, -0.5], [-0.5, -0.5]])
