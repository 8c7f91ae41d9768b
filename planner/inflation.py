"""Obstacle inflation: one Euclidean distance transform, then a per-cell clearance threshold.

Modes (D = r + m, k = inflation coefficient, a cell is traversable iff its centre's clearance
is >= required_m[y, x] = k * D, and never below r):

- ``none``     : plain grid, every free cell traversable (the JPS baseline).
- ``uniform``  : k = 1 everywhere (costmap-style); may close passages the drone fits through.
- ``obstacle`` : the paper: one k_i per obstacle (8-connected blocked component), the largest
                 in [r/D, 1] that closes no passage open at k = r/D.
- ``local``    : ours: k varies along free space; full D away from narrow passages, the
                 passage's centre line kept open inside them.

TODO(planner-core): implement `inflate`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.grid import DroneSpec, OccupancyGrid

__all__ = ["MODES", "InflatedGrid", "inflate"]

MODES = ("none", "uniform", "obstacle", "local")


@dataclass(frozen=True, kw_only=True)
class InflatedGrid:
    """An occupancy grid with the drone's safety inflation applied.

    All arrays are indexed ``[y, x]`` and read-only.

    Attributes
    ----------
    grid : OccupancyGrid
    drone : DroneSpec
    mode : str
        One of `MODES`.
    edge : str
        ``"open"`` (map edge is not an obstacle) or ``"wall"``.
    clearance_m : ndarray of float64
        Clearance of each cell centre: distance to the nearest point of a blocked cell's
        square (0 on blocked cells).
    required_m : ndarray of float64
        Clearance required at each cell centre (k * D for that cell; 0 for mode ``none``).
    traversable : ndarray of bool
        ``clearance_m >= required_m`` and not blocked (and, except for ``none``, clearance >= r).
    coefficient : ndarray of float64
        The coefficient k in force at each free cell (``required_m / D``; 1 where D is 0).
    obstacle_labels : ndarray of int32
        0 on free cells, 1..n for the n obstacles (8-connected blocked components).
    obstacle_coefficients : ndarray of float64, shape (n + 1,)
        k_i per obstacle label (index 0 unused); for modes other than ``obstacle`` it holds
        the mode's effective value (1 for ``uniform``, the smallest k used near that
        obstacle for ``local``).
    """

    grid: OccupancyGrid
    drone: DroneSpec
    mode: str
    edge: str
    clearance_m: np.ndarray
    required_m: np.ndarray
    traversable: np.ndarray
    coefficient: np.ndarray
    obstacle_labels: np.ndarray
    obstacle_coefficients: np.ndarray


def inflate(
    grid: OccupancyGrid, drone: DroneSpec, mode: str = "local", edge: str = "open"
) -> InflatedGrid:
    """Inflate the obstacles of `grid` by the drone's size."""
    raise NotImplementedError("planner-core: inflate")
