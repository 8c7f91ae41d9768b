"""The flown path of a vehicle: the loopback's simulated flight or a real one's position reports.

Its clearance against the map is measured by the application (`missionctl.pipeline.
trajectory_clearance`): the ground station and the vehicle never import the planner.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Trajectory"]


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
