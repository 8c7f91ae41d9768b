"""Geofences derived from the map: an inclusion polygon at the map boundary and, optionally,
exclusion polygons around large obstacles.

Margin from the route: a fence is a limit the autopilot enforces on the vehicle's *centre*
(and breaching it triggers the fence action mid-mission), so every flown leg keeps at least
``clearance_m`` (the builder passes D = r + safety margin) from every fence edge. The inclusion
polygon is the map rectangle with each side moved out by what that needs (nothing when the
route keeps D from that edge of the map; a route along the map edge with ``edge="open"`` moves
it out by up to D); an exclusion polygon the route passes closer than D to is grown by less
than r (down to the obstacle's bare hull), and dropped if even the bare hull is closer than D.
Each change is a note.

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

from missions.errors import MissionValueError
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
        raise MissionValueError(f"a fence polygon needs >= 3 vertices, got {count}")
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
    clearance_m: float | None = None,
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
        The flown polylines in fractional cell coordinates (a single point is a place the
        vehicle stands): every fence edge keeps `clearance_m` from them.
    clearance_m : float, optional
        Distance each flown leg keeps from every fence edge (default `radius_m`; the builder
        gives D = r + safety margin).
    """
    blocked = np.asarray(blocked, dtype=bool)
    height, width = blocked.shape
    if georef.map_height_cells != height:
        raise MissionValueError(
            f"georef.map_height_cells={georef.map_height_cells} but the map has {height} rows"
        )
    keep_m = radius_m if clearance_m is None else float(clearance_m)
    route = [np.asarray(r, dtype=np.float64).reshape(-1, 2) for r in route_xy if len(r)]
    notes: list[str] = []
    corners = _inclusion_corners(georef, width, route, keep_m, notes)
    polygons: list[tuple[np.ndarray, bool]] = [(corners, True)]
    if exclusions:
        polygons += _exclusions(
            blocked,
            georef,
            radius_m,
            obstacle_labels,
            min_obstacle_cells,
            max_exclusions,
            max_fence_vertices - len(corners),
            route,
            keep_m,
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


def _inclusion_corners(
    georef: GeoReference, width: int, route: list[np.ndarray], keep_m: float, notes: list[str]
) -> np.ndarray:
    """The map rectangle, each side moved out until the route keeps `keep_m` from it.

    The route lies inside the (convex) rectangle, where a point's distance to the boundary is
    its least distance to the four side lines, and along a straight leg that distance is
    linear: the route's vertices give each side's exact minimum.
    """
    corners = georef.map_corners_xy(width)
    if not route or keep_m <= 0:
        return corners
    points = np.concatenate(route)
    res = georef.resolution_m
    (x0, y1), (x1, _), (_, y0) = corners[0], corners[1], corners[2]
    # Cells: x grows east, y grows south (row 0 is north). Distances in metres per side.
    sides = {
        "west": float(points[:, 0].min() - x0),
        "east": float(x1 - points[:, 0].max()),
        "north": float(points[:, 1].min() - y0),
        "south": float(y1 - points[:, 1].max()),
    }
    push = {side: max(0.0, keep_m / res - d) for side, d in sides.items()}
    if not any(p > 0 for p in push.values()):
        return corners
    moved = ", ".join(f"{side} {p * res:.2f} m" for side, p in push.items() if p > 0)
    notes.append(
        f"geofence: inclusion polygon moved out beyond the map edge ({moved}) so that every "
        f"flown leg keeps {keep_m:g} m (r + safety margin) from it; the vehicle may leave the "
        "mapped area by that much before the fence acts"
    )
    x0, x1 = x0 - push["west"], x1 + push["east"]
    y0, y1 = y0 - push["north"], y1 + push["south"]
    return np.array([[x0, y1], [x1, y1], [x1, y0], [x0, y0]])


def _exclusions(
    blocked, georef, radius_m, labels, min_cells, max_count, max_vertices, route, keep_m, notes
) -> list[tuple[np.ndarray, bool]]:
    labelled, count = _components(blocked, labels)
    if count == 0:
        return []
    sizes = np.bincount(labelled.ravel(), minlength=count + 1)
    sizes[0] = 0
    candidates = np.flatnonzero(sizes >= min_cells)
    candidates = candidates[np.argsort(-sizes[candidates], kind="stable")]
    starts, ends = _route_segments(route)
    keep_cells = keep_m / georef.resolution_m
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
        grow = _growth_keeping(hull, grow_cells, starts, ends, keep_cells)
        if grow is None:
            notes.append(
                f"geofence: exclusion around obstacle {label} ({int(sizes[label])} cells) "
                f"dropped: its convex hull comes closer than {keep_m:g} m to the flown route"
            )
            continue
        if grow < grow_cells:
            notes.append(
                f"geofence: exclusion around obstacle {label} grown by "
                f"{grow * georef.resolution_m:.2f} m instead of r = {radius_m:g} m, so the "
                f"flown route keeps {keep_m:g} m from it"
            )
        hull = _mitred_offset(hull, grow)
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


def _growth_keeping(
    hull: np.ndarray, grow: float, starts: np.ndarray, ends: np.ndarray, keep: float
) -> float | None:
    """The largest growth <= `grow` (cells) of `hull` that stays `keep` from the route, or
    None when the bare hull is already closer. Mitred offsets of a convex polygon nest, so
    the distance falls as the growth rises: bisect."""
    if len(starts) == 0 or _route_distance(_mitred_offset(hull, grow), starts, ends) >= keep:
        return grow
    if _route_distance(hull, starts, ends) < keep:
        return None
    low, high = 0.0, grow
    for _ in range(40):  # to ~1e-12 of r: far below degE7 (1 cm)
        mid = 0.5 * (low + high)
        if _route_distance(_mitred_offset(hull, mid), starts, ends) >= keep:
            low = mid
        else:
            high = mid
    return low


def _route_segments(route: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points (N, 2) of every flown leg; a lone point is a zero-length leg."""
    starts = [r[:-1] if len(r) > 1 else r for r in route]
    ends = [r[1:] if len(r) > 1 else r for r in route]
    if not starts:
        return np.empty((0, 2)), np.empty((0, 2))
    return np.concatenate(starts), np.concatenate(ends)


def _point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (P, S) from points `p` (P, 2) to segments a-b (S, 2)."""
    ab = b - a
    length2 = np.sum(ab * ab, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.einsum("psd,sd->ps", p[:, None, :] - a[None], ab) / length2
    t = np.clip(np.nan_to_num(t, nan=0.0), 0.0, 1.0)
    nearest = a[None] + t[..., None] * ab[None]
    return np.hypot(*(p[:, None, :] - nearest).transpose(2, 0, 1))


def _route_distance(polygon: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> float:
    """Exact least distance from the legs starts-ends to the closed convex `polygon` (0 if a
    leg enters it): for segments that do not cross, the least distance is between an end
    point of one and the other segment."""
    if _inside(polygon, starts).any() or _inside(polygon, ends).any():
        return 0.0
    a, b = polygon, np.roll(polygon, -1, axis=0)
    # Proper crossings of a leg and an edge (orientation signs differ on both).
    def cross(o, p, q):
        return (p[..., 0] - o[..., 0]) * (q[..., 1] - o[..., 1]) - (
            p[..., 1] - o[..., 1]) * (q[..., 0] - o[..., 0])
    s0, s1 = starts[:, None, :], ends[:, None, :]
    e0, e1 = a[None], b[None]
    d1, d2 = cross(e0, e1, s0), cross(e0, e1, s1)
    d3, d4 = cross(s0, s1, e0), cross(s0, s1, e1)
    if (((d1 > 0) != (d2 > 0)) & ((d3 > 0) != (d4 > 0))).any():
        return 0.0
    return float(min(
        _point_segment_distance(starts, a, b).min(),
        _point_segment_distance(ends, a, b).min(),
        _point_segment_distance(a, starts, ends).min(),
    ))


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
