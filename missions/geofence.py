"""Geofences derived from the map: an inclusion polygon at the map boundary and, optionally,
exclusion polygons around large obstacles.

Exclusion polygon of an obstacle (8-connected blocked component of at least
`min_obstacle_cells` cells): the convex hull of its cell squares grown by the drone radius r
with mitred corners (each edge pushed out by r). The mitred polygon contains the true
Minkowski sum (cells + disc of radius r), so a vehicle whose centre stays outside it has its
body clear of the obstacle, and it has no more vertices than the hull. Convex hulls of
concave obstacles (an L-shaped wall, a ring of buildings) cover free space, possibly the
route itself: a polygon that the planned route enters or touches is dropped and the drop is
reported, never uploaded. Autopilots store few fence vertices, so the polygons are also
capped in number and in total vertices, largest obstacles first.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from missions._clearance import sample_segments
from missions.georef import GeoReference
from missions.items import Command, Frame, MissionItem, MissionType
from missions.model import deg_to_e7

__all__ = ["Geofence", "build_geofence", "polygon_items"]

# A route sample closer than this (cells) to an exclusion polygon counts as touching it.
_TOUCH_CELLS = 1e-3
_SQUARE_CORNERS = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])


@dataclass(frozen=True, kw_only=True)
class Geofence:
    """Fence items plus what the builder should tell the user.

    Attributes
    ----------
    items : tuple of MissionItem
        ``mission_type`` FENCE, numbered from 0: the inclusion polygon first.
    polygons_xy : tuple of ndarray
        The same polygons in fractional cell coordinates (inclusion first), for plots.
    notes : tuple of str
    """

    items: tuple[MissionItem, ...]
    polygons_xy: tuple[np.ndarray, ...]
    notes: tuple[str, ...] = ()


def polygon_items(
    lat_deg: np.ndarray, lon_deg: np.ndarray, *, inclusion: bool, first_seq: int = 0
) -> list[MissionItem]:
    """Fence vertex items (5001 inclusion / 5002 exclusion) of one polygon, p1 = vertex count
    on every vertex, frame GLOBAL, in order."""
    count = len(lat_deg)
    if count < 3:
        raise ValueError(f"a fence polygon needs >= 3 vertices, got {count}")
    command = (
        Command.NAV_FENCE_POLYGON_VERTEX_INCLUSION
        if inclusion
        else Command.NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    )
    return [
        MissionItem(
            seq=first_seq + i,
            frame=Frame.GLOBAL,
            command=command,
            param1=float(count),
            x=deg_to_e7(lat),
            y=deg_to_e7(lon),
            z=0.0,
            mission_type=MissionType.FENCE,
        )
        for i, (lat, lon) in enumerate(zip(lat_deg.tolist(), lon_deg.tolist(), strict=True))
    ]


# scipy.ndimage and scipy.spatial are imported where used: every mission build imports this
# module, and only exclusion polygons need them (scipy.spatial alone is ~0.1 s of start-up).


def _components(blocked: np.ndarray, labels: np.ndarray | None) -> tuple[np.ndarray, int]:
    if labels is not None and labels.shape == blocked.shape and labels.max() > 0:
        return labels, int(labels.max())
    from scipy import ndimage

    labelled, count = ndimage.label(blocked, structure=np.ones((3, 3), dtype=bool))
    return labelled, int(count)


def _hull(points: np.ndarray) -> np.ndarray | None:
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(points)
    except QhullError:
        return None
    return points[hull.vertices]  # counter-clockwise for 2-D input


def build_geofence(
    blocked: np.ndarray,
    georef: GeoReference,
    *,
    radius_m: float,
    exclusions: bool = False,
    obstacle_labels: np.ndarray | None = None,
    min_obstacle_cells: int = 16,
    max_exclusions: int = 8,
    max_fence_vertices: int = 64,
    route_xy: Sequence[np.ndarray] = (),
) -> Geofence:
    """Inclusion polygon at the map boundary, plus exclusion polygons if asked.

    Parameters
    ----------
    blocked : ndarray of bool, shape (height, width)
        The occupancy grid, indexed ``[y, x]``.
    georef : GeoReference
    radius_m : float
        Drone radius r: exclusion polygons are grown by it.
    exclusions : bool
        Add exclusion polygons around large obstacles.
    obstacle_labels : ndarray of int, optional
        Obstacle components (``InflatedGrid.obstacle_labels``); computed when absent.
    min_obstacle_cells : int
        Smallest obstacle (in cells) that gets an exclusion polygon.
    max_exclusions : int
        At most this many exclusion polygons, largest obstacles first.
    max_fence_vertices : int
        At most this many fence vertices in all (the inclusion polygon's 4 included):
        autopilots store few (ArduPilot's fence storage, PX4's dataman slots).
    route_xy : sequence of ndarray (K, 2)
        The planned polylines in fractional cell coordinates: polygons they enter are dropped.
    """
    blocked = np.asarray(blocked, dtype=bool)
    height, width = blocked.shape
    if georef.map_height_cells != height:
        raise ValueError(
            f"georef.map_height_cells={georef.map_height_cells} but the map has {height} rows"
        )
    corners = georef.map_corners_xy(width)
    polygons: list[tuple[np.ndarray, bool]] = [(corners, True)]
    notes: list[str] = []
    if exclusions:
        polygons += _exclusions(
            blocked,
            georef,
            radius_m,
            obstacle_labels,
            min_obstacle_cells,
            max_exclusions,
            max_fence_vertices - len(corners),
            route_xy,
            notes,
        )
    items: list[MissionItem] = []
    for polygon, inclusion in polygons:
        lat, lon = georef.cell_to_geodetic(polygon)
        items += polygon_items(lat, lon, inclusion=inclusion, first_seq=len(items))
    return Geofence(
        items=tuple(items),
        polygons_xy=tuple(p for p, _ in polygons),
        notes=tuple(notes),
    )


def _exclusions(
    blocked, georef, radius_m, labels, min_cells, max_count, max_vertices, route_xy, notes
) -> list[tuple[np.ndarray, bool]]:
    labelled, count = _components(blocked, labels)
    if count == 0:
        return []
    sizes = np.bincount(labelled.ravel(), minlength=count + 1)
    sizes[0] = 0
    candidates = np.flatnonzero(sizes >= min_cells)
    candidates = candidates[np.argsort(-sizes[candidates], kind="stable")]
    route = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in route_xy if len(r)]
    route_samples = _route_samples(route)
    grow_cells = radius_m / georef.resolution_m
    ys, xs = np.nonzero(np.isin(labelled, candidates))
    owner = labelled[ys, xs]
    kept: list[tuple[np.ndarray, bool]] = []
    vertices = 0
    over_budget = []
    for label in candidates.tolist():
        if len(kept) >= max_count:
            over_budget.append(label)
            continue
        mask = owner == label
        cells = np.column_stack([xs[mask], ys[mask]]).astype(np.float64)
        # Only each row's leftmost and rightmost cell can be on the hull: cuts the points
        # qhull sees from the area of the obstacle to its perimeter.
        cells = _row_extremes(cells)
        corners = (cells[:, None, :] + _SQUARE_CORNERS[None, :, :]).reshape(-1, 2)
        hull = _hull(corners)
        if hull is None:
            continue
        hull = _mitred_offset(hull, grow_cells)
        if _touches(hull, route_samples):
            notes.append(
                f"geofence: exclusion around obstacle {label} ({int(sizes[label])} cells) "
                "dropped: its convex hull covers or touches the planned route"
            )
            continue
        if vertices + len(hull) > max_vertices:
            over_budget.append(label)
            continue
        kept.append((hull, False))
        vertices += len(hull)
    if over_budget:
        notes.append(
            f"geofence: {len(over_budget)} more obstacles of >= {min_cells} cells got no "
            f"exclusion polygon (limits: {max_count} polygons, {max_vertices} exclusion "
            "vertices)"
        )
    return kept


def _mitred_offset(hull: np.ndarray, distance: float) -> np.ndarray:
    """A counter-clockwise convex polygon with every edge pushed out by `distance`."""
    if distance <= 0:
        return hull
    edges = np.roll(hull, -1, axis=0) - hull
    normals = np.column_stack([edges[:, 1], -edges[:, 0]]) / np.hypot(*edges.T)[:, None]
    before = np.roll(normals, 1, axis=0)  # normal of the edge ending at each vertex
    # Intersection of the two pushed-out edge lines through each vertex.
    return hull + distance * (before + normals) / (1.0 + np.sum(before * normals, axis=1))[:, None]


def _touches(polygon: np.ndarray, points: np.ndarray) -> bool:
    if len(points) == 0:
        return False
    if _inside(polygon, points).any():
        return True
    a = polygon
    b = np.roll(polygon, -1, axis=0)
    ab = b - a
    t = np.clip(
        np.einsum("pkd,kd->pk", points[:, None, :] - a[None], ab) / np.sum(ab * ab, axis=1),
        0.0,
        1.0,
    )
    nearest = a[None] + t[..., None] * ab[None]
    return bool((np.hypot(*(points[:, None, :] - nearest).transpose(2, 0, 1)) < _TOUCH_CELLS).any())


def _inside(polygon: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Even-odd rule: which `points` (P, 2) lie inside the closed `polygon` (K, 2).

    A point exactly on an edge may fall either way, as with any crossing test; `_touches`
    catches those with its distance check.
    """
    a = polygon[None, :, :]
    b = np.roll(polygon, -1, axis=0)[None, :, :]
    px = points[:, 0:1]
    py = points[:, 1:2]
    # Edges straddling the horizontal line through each point (half-open in y, so a vertex
    # on that line is counted once), and whether they cross it right of the point.
    straddles = (a[..., 1] > py) != (b[..., 1] > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[..., 0] + (py - a[..., 1]) * (b[..., 0] - a[..., 0]) / (b[..., 1] - a[..., 1])
    crossings = np.count_nonzero(straddles & (px < x_cross), axis=1)
    return crossings % 2 == 1


def _row_extremes(cells: np.ndarray) -> np.ndarray:
    order = np.lexsort((cells[:, 0], cells[:, 1]))
    cells = cells[order]
    rows = cells[:, 1]
    first = np.concatenate([[True], rows[1:] != rows[:-1]])
    last = np.concatenate([rows[1:] != rows[:-1], [True]])
    return cells[first | last]


def _route_samples(route: list[np.ndarray]) -> np.ndarray:
    pieces = [polyline for polyline in route if len(polyline) == 1]
    for polyline in (p for p in route if len(p) > 1):
        pieces.append(sample_segments(polyline[:-1], polyline[1:])[0])
    return np.concatenate(pieces) if pieces else np.empty((0, 2))
