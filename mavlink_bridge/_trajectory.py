"""The flown path of a simulated vehicle and its clearance against the real obstacles.

Re-exported by `mavlink_bridge.loopback.flight`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Trajectory", "TrajectoryClearance", "trajectory_clearance"]


@dataclass(frozen=True, kw_only=True)
class Trajectory:
    """The flown path, one sample per `FlightParams.record_period_s` while armed.

    Attributes
    ----------
    time_s : ndarray (N,)
        Simulated seconds since the simulator started.
    lat_deg, lon_deg : ndarray (N,)
        WGS84 position.
    alt_m : ndarray (N,)
        Altitude above home.
    east_m, north_m : ndarray (N,)
        Position in the simulator's local frame (metres from home).
    """

    time_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    alt_m: np.ndarray
    east_m: np.ndarray
    north_m: np.ndarray

    def __post_init__(self) -> None:
        for name in ("time_s", "lat_deg", "lon_deg", "alt_m", "east_m", "north_m"):
            array = np.array(getattr(self, name), dtype=np.float64).reshape(-1)
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    def __len__(self) -> int:
        return int(self.time_s.size)

    @property
    def duration_s(self) -> float:
        """Simulated time between the first and the last sample."""
        return float(self.time_s[-1] - self.time_s[0]) if len(self) else 0.0

    @property
    def airborne_s(self) -> float:
        """Simulated time from the first to the last sample above the ground (5 cm)."""
        up = np.flatnonzero(self.alt_m > 0.05)
        return float(self.time_s[up[-1]] - self.time_s[up[0]]) if up.size else 0.0

    @property
    def horizontal_length_m(self) -> float:
        """Horizontal distance flown."""
        if len(self) < 2:
            return 0.0
        return float(np.hypot(np.diff(self.east_m), np.diff(self.north_m)).sum())


@dataclass(frozen=True, kw_only=True)
class TrajectoryClearance:
    """Result of `trajectory_clearance`.

    Attributes
    ----------
    min_clearance_m : float
        Minimum continuous clearance of the flown polyline to the real (uninflated)
        obstacle squares (``inf`` on a map with no obstacles and an open edge).
    at_xy : tuple[float, float]
        Fractional cell coordinates where the minimum occurs (the nearest trajectory sample).
    at_time_s : float
        Simulated time of that sample.
    samples : int
        Number of trajectory samples measured.
    outside_map : bool
        Some sample lies outside the map.
    """

    min_clearance_m: float
    at_xy: tuple[float, float]
    at_time_s: float
    samples: int
    outside_map: bool


def trajectory_clearance(trajectory: Trajectory, grid, georef, *, edge: str = "open"):
    """Minimum clearance of the flown trajectory against the map's real obstacles.

    The trajectory's WGS84 samples are converted back to fractional cells with `georef`
    (``missions.georef.GeoReference``), and the continuous clearance of the polyline through
    them is measured with `planner.clearance.polyline_clearance_m` on the UNinflated grid: the
    distance from the drone's centre to the nearest point of any blocked cell square. Compare
    it with the drone radius.

    Parameters
    ----------
    trajectory : Trajectory
    grid : planner.OccupancyGrid
    georef : missions.georef.GeoReference
    edge : str
        ``"open"`` or ``"wall"`` (outside the map counts as an obstacle).

    Returns
    -------
    TrajectoryClearance
    """
    from planner.clearance import point_clearance_m, polyline_clearance_m

    if len(trajectory) == 0:
        raise ValueError("the trajectory is empty: the vehicle never flew")
    cells = np.asarray(georef.geodetic_to_cell(trajectory.lat_deg, trajectory.lon_deg))
    cells = cells.reshape(-1, 2)
    # Consecutive samples closer than a millimetre add nothing but segments to measure.
    keep = np.ones(len(cells), dtype=bool)
    keep[1:] = np.hypot(*(np.diff(cells, axis=0).T)) * grid.resolution_m > 1e-3
    keep[-1] = True
    points = np.ascontiguousarray(cells[keep])
    minimum = float(polyline_clearance_m(grid, points, edge=edge))
    per_point = np.asarray(point_clearance_m(grid, points, edge=edge), dtype=np.float64)
    index = int(np.argmin(per_point))
    times = trajectory.time_s[keep]
    outside = bool(
        np.any(points[:, 0] < -0.5)
        or np.any(points[:, 1] < -0.5)
        or np.any(points[:, 0] > grid.width - 0.5)
        or np.any(points[:, 1] > grid.height - 0.5)
    )
    return TrajectoryClearance(
        min_clearance_m=minimum,
        at_xy=(float(points[index, 0]), float(points[index, 1])),
        at_time_s=float(times[index]),
        samples=len(trajectory),
        outside_map=outside,
    )
