"""The flight check: the clearance of a flown `Trajectory` against the map's real obstacles.

Part of `missionctl.pipeline`; the demo, ``missionctl fly`` and the SITL tests measure with it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mavlink_bridge._trajectory import Trajectory
from mavlink_bridge.errors import FlightCheckError

__all__ = ["TrajectoryClearance", "trajectory_clearance"]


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
        raise FlightCheckError("the trajectory is empty: the vehicle never flew",
                               reason="unfinished")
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
