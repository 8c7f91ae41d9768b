"""Occupancy grids and drone dimensions: the values every other module works on.

Cells are addressed ``(x, y)`` = (column, row) with row 0 at the top (north) edge, as
MovingAI files do; arrays are indexed ``[y, x]``.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import numpy as np

from planner.errors import DroneSpecError, PlannerArgumentError

__all__ = ["DerivedCache", "DroneSpec", "OccupancyGrid"]

_T = TypeVar("_T")


def _readonly(array: np.ndarray) -> np.ndarray:
    array = np.ascontiguousarray(array)
    array.setflags(write=False)
    return array


class DerivedCache:
    """Values computed from one read-only object, built on first use and kept with it.

    A grid (or an inflated grid) holds one: its exact clearance field and motion checker
    (`planner.motion`), its search engines and sub-cell passages (`planner.planning`) live
    there and go when the object goes - no module-level table keyed by ``id()``. Builds run
    under the object's lock (re-entrant: a build may ask for another value), so concurrent
    first queries build once. Not copied by pickling or `copy` (rebuilt on use).

    Examples
    --------
    >>> cache = DerivedCache()
    >>> cache.get("answer", lambda: 42), cache.get("answer", lambda: 0)
    (42, 42)
    """

    __slots__ = ("_lock", "_values")

    def __init__(self) -> None:
        self._lock = threading.RLock()
        self._values: dict[Hashable, Any] = {}

    def get(self, key: Hashable, build: Callable[[], _T]) -> _T:
        """The value for `key`, built by ``build()`` the first time."""
        try:
            return self._values[key]
        except KeyError:
            pass
        with self._lock:
            if key not in self._values:
                self._values[key] = build()
            return self._values[key]

    def __contains__(self, key: Hashable) -> bool:
        return key in self._values

    def __getstate__(self) -> dict:
        return {"values": "not kept"}  # non-empty: pickle then calls __setstate__

    def __setstate__(self, state: dict) -> None:
        self.__init__()  # type: ignore[misc]

    def __deepcopy__(self, memo: dict) -> DerivedCache:
        return DerivedCache()

    def __copy__(self) -> DerivedCache:
        return DerivedCache()


@dataclass(frozen=True, kw_only=True)
class OccupancyGrid:
    """A 2-D occupancy grid.

    Parameters
    ----------
    blocked : ndarray of bool, shape (height, width)
        ``blocked[y, x]`` is True where cell ``(x, y)`` is an obstacle. Stored read-only.
    resolution_m : float
        Side of one square cell in metres.
    source : str or None
        The file it was loaded from, for error messages.
    origin_m : tuple[float, float]
        Position of the outer corner of the bottom-left cell in the map's own frame
        (ROS ``origin``), informational.

    Attributes
    ----------
    derived : DerivedCache
        What is computed from the grid and reused (the clearance field per edge rule, the
        point-robot inflation `planner.plan_path` uses for a bare grid).
    """

    blocked: np.ndarray
    resolution_m: float = 1.0
    source: str | None = None
    origin_m: tuple[float, float] = (0.0, 0.0)
    derived: DerivedCache = field(
        default_factory=DerivedCache, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        blocked = np.asarray(self.blocked)
        if blocked.ndim != 2 or blocked.shape[0] < 1 or blocked.shape[1] < 1:
            raise PlannerArgumentError(
                f"blocked must be a non-empty 2-D array, got shape {blocked.shape}"
            )
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise PlannerArgumentError(
                f"resolution_m must be a positive number, got {self.resolution_m!r}"
            )
        object.__setattr__(self, "blocked", _readonly(blocked.astype(bool, copy=False)))

    @property
    def height(self) -> int:
        """Number of rows."""
        return int(self.blocked.shape[0])

    @property
    def width(self) -> int:
        """Number of columns."""
        return int(self.blocked.shape[1])

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)``, the array shape."""
        return (self.height, self.width)

    def contains(self, cell: tuple[int, int]) -> bool:
        """Whether cell ``(x, y)`` lies on the map."""
        x, y = cell
        return 0 <= x < self.width and 0 <= y < self.height


@dataclass(frozen=True, kw_only=True)
class DroneSpec:
    """The drone's size as the planner sees it.

    Parameters
    ----------
    radius_m : float
        Physical radius r, propellers included (>= 0).
    safety_margin_m : float
        Extra clearance m wanted beyond the body (>= 0).
    """

    radius_m: float
    safety_margin_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("radius_m", "safety_margin_m"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise DroneSpecError(f"{name} must be a finite number >= 0, got {value!r}")

    @property
    def inflation_m(self) -> float:
        """Full inflation distance D = r + m."""
        return float(self.radius_m + self.safety_margin_m)

    @property
    def min_coefficient(self) -> float:
        """Smallest allowed inflation coefficient, r / D (1 when D is 0)."""
        d = self.inflation_m
        return 1.0 if d == 0 else float(self.radius_m / d)

    @property
    def diameter_m(self) -> float:
        """Body diameter 2r."""
        return 2.0 * float(self.radius_m)
