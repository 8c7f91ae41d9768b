"""The result of a planning query.

TODO(planner-core): `plan_path` lives in planner/planning.py and fills this.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GridPath"]


@dataclass(frozen=True, kw_only=True)
class GridPath:
    """A planned route on a grid. Arrays are read-only; cell coordinates are ``(x, y)``.

    Attributes
    ----------
    cells : ndarray of int64, shape (N, 2)
        Every cell from start to goal, each step to an 8-neighbour.
    jump_points : ndarray of int64, shape (M, 2)
        The jump points JPS expanded along the route (start and goal included).
    waypoints : ndarray of float64, shape (K, 2)
        The reduced, flown polyline in cell coordinates ((x, y) is the centre of cell
        (x, y)); first is the start, last the goal.
    waypoint_clearance_m : ndarray of float64, shape (K,)
        Clearance of each waypoint (distance to the nearest obstacle square).
    length_cells : float
        Octile length of `cells` in cells.
    length_m : float
        ``length_cells * resolution_m``.
    waypoints_length_m : float
        Euclidean length of the flown polyline in metres.
    expansions : int
        Node expansions of the search.
    min_clearance_m : float
        Minimum continuous clearance of the flown polyline (`waypoints`) in metres.
    resolution_m : float
    mode : str
        The inflation mode planned on.
    start_in_band, goal_in_band : bool
        The endpoint lay inside the safety band (clearance >= r but < required); the
        route leaves / enters the band by the shortest way that keeps clearance >= r.
    """

    cells: np.ndarray
    jump_points: np.ndarray
    waypoints: np.ndarray
    waypoint_clearance_m: np.ndarray
    length_cells: float
    length_m: float
    waypoints_length_m: float
    expansions: int
    min_clearance_m: float
    resolution_m: float
    mode: str
    start_in_band: bool = False
    goal_in_band: bool = False
