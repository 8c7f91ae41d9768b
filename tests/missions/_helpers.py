"""Hand-made grids and paths for mission tests (the planner's own search is not needed)."""

from __future__ import annotations

import numpy as np

from missions import GeoReference
from planner import DroneSpec, GridPath, InflatedGrid, OccupancyGrid
from planner.clearance import centre_clearance_m, point_clearance_m

ORIGIN = {"origin_lat_deg": 47.397742, "origin_lon_deg": 8.545594}


def inflated_grid(blocked: np.ndarray, resolution_m: float, drone: DroneSpec, edge="open"):
    """An InflatedGrid of mode "none" over `blocked` with the planner's exact clearance."""
    grid = OccupancyGrid(blocked=blocked, resolution_m=resolution_m)
    clearance = centre_clearance_m(grid, edge)
    zeros = np.zeros(blocked.shape)
    labels = np.zeros(blocked.shape, dtype=np.int32)
    return InflatedGrid(
        grid=grid,
        drone=drone,
        mode="none",
        edge=edge,
        clearance_m=clearance,
        required_m=zeros,
        traversable=~blocked,
        coefficient=zeros,
        obstacle_labels=labels,
        obstacle_coefficients=np.zeros(1),
        body_fits=(~blocked) & (clearance >= drone.radius_m),
    )


def grid_path(waypoints, resolution_m: float) -> GridPath:
    """A GridPath with the given flown polyline (cells / jump points left empty)."""
    wp = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    empty = np.zeros((0, 2), dtype=np.int64)
    length = float(np.hypot(*np.diff(wp, axis=0).T).sum()) if len(wp) > 1 else 0.0
    return GridPath(
        cells=empty,
        jump_points=empty,
        waypoints=wp,
        waypoint_clearance_m=np.zeros(len(wp)),
        length_cells=length,
        length_m=length * resolution_m,
        waypoints_length_m=length * resolution_m,
        expansions=0,
        min_clearance_m=0.0,
        resolution_m=resolution_m,
        mode="none",
    )


def block_world(resolution_m: float = 1.0, radius_m: float = 0.5):
    """20 x 20 cells, one 2 x 2 obstacle at cells x 9..10, y 9..10; an L route around it."""
    blocked = np.zeros((20, 20), dtype=bool)
    blocked[9:11, 9:11] = True
    drone = DroneSpec(radius_m=radius_m, safety_margin_m=0.2)
    inflated = inflated_grid(blocked, resolution_m, drone)
    georef = GeoReference(
        **ORIGIN, resolution_m=resolution_m, map_height_cells=20, home_alt_amsl_m=488.0
    )
    path = grid_path([[2, 12], [12, 12], [12, 2]], resolution_m)
    return inflated, georef, drone, path


# den312d (65 x 81) at 0.5 m/cell: the longest .scen query whose endpoints fit this drone.
MOVINGAI_MAP = "den312d.map"
MOVINGAI_START, MOVINGAI_GOAL = (54, 8), (64, 76)


def movingai_world(movingai_dir):
    """The shared MovingAI map, geo-referenced near Zurich, rotated 15 degrees."""
    import planner

    grid = planner.load_map(movingai_dir / MOVINGAI_MAP, resolution_m=0.5)
    drone = DroneSpec(radius_m=0.4, safety_margin_m=0.3)
    inflated = planner.inflate(grid, drone, mode="local")
    georef = GeoReference(
        **ORIGIN,
        resolution_m=0.5,
        map_height_cells=grid.height,
        rotation_deg=15.0,
        home_alt_amsl_m=488.0,
    )
    return inflated, georef, drone


def brute_force_safe_radius(inflated, prev_xy, corner_xy, next_xy, radius_m):
    """Largest R (1 cm steps) for which every switch point inside the disc, flown straight
    to the next waypoint (or reached straight from the previous one), keeps clearance >= r."""
    rng = np.random.default_rng(7)
    res = inflated.grid.resolution_m
    angles = rng.uniform(0, 2 * np.pi, 160)
    radial = np.sqrt(rng.uniform(0, 1, 160))
    unit = np.column_stack([np.cos(angles), np.sin(angles)])
    unit = np.vstack([unit * radial[:, None], unit])
    t = np.linspace(0, 1, 80)[:, None, None]

    def safe(r_cm):
        switch = np.asarray(corner_xy) + unit * (r_cm / 100.0 / res)
        outgoing = switch[None] + (np.asarray(next_xy) - switch[None]) * t
        incoming = np.asarray(prev_xy) + (switch[None] - np.asarray(prev_xy)) * t
        points = np.concatenate([switch, outgoing.reshape(-1, 2), incoming.reshape(-1, 2)])
        return point_clearance_m(inflated, points).min() >= radius_m

    # Safety is monotone in R (a bigger disc contains the smaller one's cuts): bisect.
    low, high = 0, 640
    while high - low > 1:
        middle = (low + high) // 2
        low, high = (middle, high) if safe(middle) else (low, middle)
    return low / 100.0
