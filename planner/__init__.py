"""Safety-inflated Jump Point Search on occupancy grids.

Public API: `load_map`, `DroneSpec`, `OccupancyGrid`, `inflate`, `InflatedGrid`, `plan_path`,
`GridPath` and the errors of `planner.errors`.
"""

from planner.errors import (
    DroneSpecError,
    EndpointError,
    MapFormatError,
    MapTooLargeError,
    NoPathError,
    PlannerError,
)
from planner.grid import DroneSpec, OccupancyGrid
from planner.inflation import MODES, InflatedGrid, inflate
from planner.path import GridPath

__all__ = [
    "MODES",
    "DroneSpec",
    "DroneSpecError",
    "EndpointError",
    "GridPath",
    "InflatedGrid",
    "MapFormatError",
    "MapTooLargeError",
    "NoPathError",
    "OccupancyGrid",
    "PlannerError",
    "inflate",
]
