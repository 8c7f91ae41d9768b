"""The motion checker: exact continuous clearance queries on one grid and one edge rule.

A `MotionChecker` holds what the compiled clearance kernels (`planner._clearance_kernels`)
need for a grid - the blocked mask, the edge rule and the exact cell-centre clearance field
(in cells), by which they prune - and answers in cell units. `planner.clearance` wraps it in
metres for users; the planner's reduction and audit call it directly.

One checker per (grid, edge rule), kept by the grid (`OccupancyGrid.derived`): `motion_checker`
finds or builds it. An inflated grid hands over the field its inflation already computed
(`InflatedGrid.motion`), so no query on it pays another transform.
"""

from __future__ import annotations

import numpy as np

from planner import _aot, _clearance_kernels
from planner.distance import EDGES
from planner.errors import PlannerArgumentError
from planner.grid import OccupancyGrid

_k = _aot.namespace(_clearance_kernels)  # compiled at install when built (`planner._aot`)

__all__ = ["MotionChecker", "motion_checker"]


class MotionChecker:
    """Exact clearance of points, segments and polylines on `grid` under `edge`, in cells.

    Parameters
    ----------
    grid : OccupancyGrid
    edge : {"open", "wall"}
    centre_cells : ndarray of float64, optional
        The exact cell-centre clearance field in cells, if already known (it must be the
        one `planner.distance.clearance_field` gives, divided by the resolution); computed
        otherwise.

    Examples
    --------
    >>> import numpy as np
    >>> g = OccupancyGrid(blocked=np.array([[0, 0, 1]], dtype=bool))
    >>> m = MotionChecker(g)
    >>> m.segment_clearance_cells(0.0, 0.0, 1.25, 0.0), m.segment_clears(0, 0, 1, 0, 0.5)
    (0.25, True)
    """

    __slots__ = ("__weakref__", "blocked", "centre_cells", "edge", "resolution_m", "wall")

    def __init__(self, grid: OccupancyGrid, edge: str = "open",
                 centre_cells: np.ndarray | None = None) -> None:
        if edge not in EDGES:
            raise PlannerArgumentError(f"edge must be one of {EDGES}, got {edge!r}")
        self.blocked = grid.blocked
        self.edge = edge
        self.wall = edge == "wall"
        self.resolution_m = float(grid.resolution_m)
        if centre_cells is None:
            centre = _k.centre_clearance_cells(self.blocked, self.wall)
        else:
            centre = np.ascontiguousarray(centre_cells, dtype=np.float64)
            if centre.shape != self.blocked.shape:
                raise PlannerArgumentError(
                    f"centre_cells has shape {centre.shape}, the grid {self.blocked.shape}"
                )
            if centre.flags.writeable:
                centre = centre.copy()  # the caller's array may change; ours may not
        centre.setflags(write=False)
        self.centre_cells = centre

    def point_clearance_cells(self, pts: np.ndarray) -> np.ndarray:
        """Clearance of each point of `pts` (float64, shape (N, 2), cell coordinates)."""
        return _k.points_clearance(self.blocked, self.centre_cells, self.wall, pts)

    def segment_clearance_cells(self, ax: float, ay: float, bx: float, by: float) -> float:
        """Minimum clearance over the segment (a, b)."""
        return float(_k.segment_clearance(self.blocked, self.centre_cells, self.wall,
                                          ax, ay, bx, by))

    def segment_clears(self, ax: float, ay: float, bx: float, by: float,
                       required_cells: float) -> bool:
        """Whether every point of the segment (a, b) keeps `required_cells` (1e-9 slack)."""
        return bool(_k.segment_clears(self.blocked, self.centre_cells, self.wall,
                                      ax, ay, bx, by, required_cells))

    def polyline_clearance_cells(self, pts: np.ndarray) -> float:
        """Minimum clearance over the polyline `pts` (float64, shape (N, 2), N >= 1)."""
        return float(_k.polyline_clearance(self.blocked, self.centre_cells, self.wall, pts))


def motion_checker(grid: OccupancyGrid, edge: str = "open") -> MotionChecker:
    """The checker of `grid` under `edge`, kept by the grid (built on first use)."""
    if edge not in EDGES:
        raise PlannerArgumentError(f"edge must be one of {EDGES}, got {edge!r}")
    return grid.derived.get(("motion", edge), lambda: MotionChecker(grid, edge))
