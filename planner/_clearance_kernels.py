"""Compiled kernels behind `planner.clearance`. Everything here works in cell units.

Geometry (cell coordinates): cell ``(x, y)`` is the closed square ``[x-0.5, x+0.5] x [y-0.5,
y+0.5]``; arrays are indexed ``[y, x]``. The clearance of a point is its Euclidean distance to
the union of the blocked squares (plus, with a wall edge, the outside of the map rectangle
``[-0.5, W-0.5] x [-0.5, H-0.5]``).

Two facts carry the whole module:

1. Cell-centre clearance is an exact lattice distance transform. The point of a square nearest
   to an integer point is ``clamp(c, q - 0.5, q + 0.5)``, whose coordinates are integers or
   half-integers. So on the half-cell lattice (coordinates doubled) the nearest blocked point of
   a cell centre is itself a lattice point, and a separable exact EDT over "lattice points that
   lie in a closed blocked square" gives the exact clearance. We only ever need the rows and
   columns of cell centres as outputs, so the doubled lattice is never stored.
2. Clearance is 1-Lipschitz. A point p within distance m of a cell centre c has clearance in
   ``[C(c) - m, C(c) + m]``, and any square closer to p than some bound b is closer to c than
   b + m. So the exact value only needs the blocked squares in the annulus
   ``C(c) <= d(c, square) <= b + m`` around the centres of the cells the query touches, and
   the threshold test (`segment_clears`) is decided by the centre field alone almost everywhere.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# Sentinel for "no obstacle anywhere" (open edge, nothing blocked in that direction).
BIG = np.int64(1 << 40)
# Slack for comparisons between values computed along different float paths (sqrt of a sum
# versus hypot); far below anything geometric (cells).
TOL = 1e-9
# Segments are cut into pieces at most this long; each piece is bounded by one cell centre.
PIECE = 0.5
# Farthest a point of a cell's square lies from its centre, sqrt(0.5), rounded up.
_CELL_REACH = 0.70711


@njit(cache=True)
def centre_clearance_cells(blocked, wall):
    """Exact clearance of every cell centre (cells); inf if nothing is blocked and no wall."""
    h, w = blocked.shape
    # Vertical distance, in cells, from each centre to the nearest blocked cell of its column.
    vert = np.empty((h, w), dtype=np.int64)
    for x in range(w):
        last = -BIG
        for y in range(h):
            if blocked[y, x]:
                last = y
            vert[y, x] = y - last if last > -BIG else BIG
        last = h if wall else BIG
        for y in range(h - 1, -1, -1):
            if blocked[y, x]:
                last = y
            if last < BIG and last - y < vert[y, x]:
                vert[y, x] = last - y
        if wall:
            for y in range(h):
                if y + 1 < vert[y, x]:
                    vert[y, x] = y + 1
    out = np.empty((h, w), dtype=np.float64)
    n = 2 * w + 1
    f = np.empty(n, dtype=np.float64)
    v = np.empty(n, dtype=np.int64)
    z = np.empty(n + 1, dtype=np.float64)
    inf = np.inf
    for y in range(h):
        # f[u]: squared vertical lattice distance (doubled units) at lattice column u.
        for u in range(n):
            if u % 2 == 1:
                hv = vert[y, (u - 1) // 2]
            else:
                x = u // 2
                hv = BIG
                if x - 1 >= 0 and vert[y, x - 1] < hv:
                    hv = vert[y, x - 1]
                if x < w and vert[y, x] < hv:
                    hv = vert[y, x]
                if wall and (u == 0 or u == n - 1):
                    hv = 0
            if hv >= BIG:
                f[u] = inf
            elif hv == 0:
                f[u] = 0.0
            else:
                d = 2.0 * hv - 1.0
                f[u] = d * d
        # Felzenszwalb-Huttenlocher lower envelope over the finite samples.
        k = -1
        for q in range(n):
            if f[q] == inf:
                continue
            if k < 0:
                k = 0
                v[0] = q
                z[0] = -inf
                z[1] = inf
                continue
            while True:
                p = v[k]
                s = ((f[q] + q * q) - (f[p] + p * p)) / (2.0 * q - 2.0 * p)
                if s <= z[k]:
                    k -= 1
                    if k < 0:
                        break
                else:
                    break
            k += 1
            v[k] = q
            z[k] = s if k > 0 else -inf
            z[k + 1] = inf
        if k < 0:
            for x in range(w):
                out[y, x] = inf
            continue
        j = 0
        for x in range(w):
            u = 2 * x + 1
            while z[j + 1] < u:
                j += 1
            d = u - v[j]
            out[y, x] = math.sqrt(d * d + f[v[j]]) / 2.0
    return out


@njit(cache=True, inline="always")
def _point_box(px, py, qx, qy):
    ex = abs(px - qx) - 0.5
    ey = abs(py - qy) - 0.5
    if ex < 0.0:
        ex = 0.0
    if ey < 0.0:
        ey = 0.0
    return math.sqrt(ex * ex + ey * ey)


@njit(cache=True, inline="always")
def _point_segment(px, py, ax, ay, bx, by):
    dx = bx - ax
    dy = by - ay
    ll = dx * dx + dy * dy
    t = 0.0
    if ll > 0.0:
        t = ((px - ax) * dx + (py - ay) * dy) / ll
        if t < 0.0:
            t = 0.0
        elif t > 1.0:
            t = 1.0
    ex = ax + t * dx - px
    ey = ay + t * dy - py
    return math.sqrt(ex * ex + ey * ey)


@njit(cache=True)
def segment_box(ax, ay, bx, by, qx, qy):
    """Exact distance from segment ab to the square of cell (qx, qy)."""
    x0 = qx - 0.5
    x1 = qx + 0.5
    y0 = qy - 0.5
    y1 = qy + 0.5
    # Liang-Barsky clip against the closed square: any overlap means distance 0.
    t0 = 0.0
    t1 = 1.0
    dx = bx - ax
    dy = by - ay
    hit = True
    for i in range(4):
        if i == 0:
            p, r = -dx, ax - x0
        elif i == 1:
            p, r = dx, x1 - ax
        elif i == 2:
            p, r = -dy, ay - y0
        else:
            p, r = dy, y1 - ay
        if p == 0.0:
            if r < 0.0:
                hit = False
                break
        else:
            t = r / p
            if p < 0.0:
                if t > t1:
                    hit = False
                    break
                if t > t0:
                    t0 = t
            else:
                if t < t0:
                    hit = False
                    break
                if t < t1:
                    t1 = t
    if hit:
        return 0.0
    # Disjoint convex sets: the minimum is from a vertex of one to the other.
    best = _point_box(ax, ay, qx, qy)
    d = _point_box(bx, by, qx, qy)
    if d < best:
        best = d
    for cx, cy in ((x0, y0), (x0, y1), (x1, y0), (x1, y1)):
        d = _point_segment(cx, cy, ax, ay, bx, by)
        if d < best:
            best = d
    return best


@njit(cache=True, inline="always")
def _wall_point(px, py, w, h):
    d = px + 0.5
    e = (w - 0.5) - px
    if e < d:
        d = e
    e = py + 0.5
    if e < d:
        d = e
    e = (h - 0.5) - py
    if e < d:
        d = e
    return d if d > 0.0 else 0.0


@njit(cache=True)
def _annulus_min(cx, cy, lo, hi, blocked, ax, ay, bx, by, best, stop_below):
    """Min of `best` and d(ab, square q) over blocked q with lo <= d(c, square q) <= hi.

    Returns early once the value drops below `stop_below` (the threshold test needs no more).
    """
    h, w = blocked.shape
    r = math.ceil(hi) + 1
    lo2 = lo * lo
    hi2 = hi * hi
    for dy in range(-r, r + 1):
        y = cy + dy
        if y < 0 or y >= h:
            continue
        ey = abs(dy) - 0.5
        if ey < 0.0:
            ey = 0.0
        rem_hi = hi2 - ey * ey
        if rem_hi < 0.0:
            continue
        xmax = math.floor(math.sqrt(rem_hi) + 0.5)
        rem_lo = lo2 - ey * ey
        xmin = 0
        if lo > 0.0 and rem_lo > 0.0:
            xmin = math.ceil(math.sqrt(rem_lo) + 0.5) - 1
            if xmin < 0:
                xmin = 0
        if xmin > xmax:
            continue
        for side in range(2):
            a0 = 1 if side == 1 and xmin == 0 else xmin
            for adx in range(a0, xmax + 1):
                x = cx + adx if side == 0 else cx - adx
                if x < 0 or x >= w or not blocked[y, x]:
                    continue
                d = segment_box(ax, ay, bx, by, float(x), float(y))
                if d < best:
                    best = d
                    if best < stop_below:
                        return best
    return best


@njit(cache=True, inline="always")
def _clamp_cell(v, n):
    c = math.floor(v + 0.5)
    if c < 0:
        c = 0
    elif c > n - 1:
        c = n - 1
    return c


@njit(cache=True)
def segment_clearance(blocked, centre, wall, ax, ay, bx, by):
    """Exact minimum clearance (cells) over segment ab (a point when a == b)."""
    h, w = blocked.shape
    best = np.inf
    if wall:
        best = min(_wall_point(ax, ay, w, h), _wall_point(bx, by, w, h))
        if best <= 0.0:
            return 0.0
    length = math.hypot(bx - ax, by - ay)
    n = max(1, math.ceil(length / PIECE))
    # Pass 1: an upper bound (1-Lipschitz around each piece's nearest centre).
    ub = best
    cxs = np.empty(n, dtype=np.int64)
    cys = np.empty(n, dtype=np.int64)
    ms = np.empty(n, dtype=np.float64)
    for i in range(n):
        s0 = i / n
        s1 = (i + 1) / n
        px0 = ax + s0 * (bx - ax)
        py0 = ay + s0 * (by - ay)
        px1 = ax + s1 * (bx - ax)
        py1 = ay + s1 * (by - ay)
        cx = _clamp_cell(0.5 * (px0 + px1), w)
        cy = _clamp_cell(0.5 * (py0 + py1), h)
        m = max(math.hypot(px0 - cx, py0 - cy), math.hypot(px1 - cx, py1 - cy))
        cxs[i] = cx
        cys[i] = cy
        ms[i] = m
        u = centre[cy, cx] + _point_segment(cx, cy, px0, py0, px1, py1)
        if u < ub:
            ub = u
    if ub == np.inf:
        return np.inf
    # Pass 2: exact distances to the squares that can still beat the bound.
    for i in range(n):
        c = centre[cys[i], cxs[i]]
        bound = min(best, ub)
        if c - ms[i] > bound + TOL:
            continue
        best = _annulus_min(cxs[i], cys[i], c - TOL, bound + ms[i] + TOL, blocked,
                            ax, ay, bx, by, best, -1.0)
    return best


@njit(cache=True)
def segment_clears(blocked, centre, wall, ax, ay, bx, by, required):
    """Whether every point of ab has clearance >= required - TOL (cells); early exit."""
    h, w = blocked.shape
    need = required - TOL
    if wall and min(_wall_point(ax, ay, w, h), _wall_point(bx, by, w, h)) < need:
        return False
    length = math.hypot(bx - ax, by - ay)
    n = max(1, math.ceil(length / PIECE))
    # Cheap accept/reject from the centre field first, exact geometry only where undecided.
    undecided = np.empty(n, dtype=np.int64)
    nu = 0
    for i in range(n):
        s0 = i / n
        s1 = (i + 1) / n
        px0 = ax + s0 * (bx - ax)
        py0 = ay + s0 * (by - ay)
        px1 = ax + s1 * (bx - ax)
        py1 = ay + s1 * (by - ay)
        cx = _clamp_cell(0.5 * (px0 + px1), w)
        cy = _clamp_cell(0.5 * (py0 + py1), h)
        c = centre[cy, cx]
        m = max(math.hypot(px0 - cx, py0 - cy), math.hypot(px1 - cx, py1 - cy))
        if c - m >= need:
            continue
        if c + _point_segment(cx, cy, px0, py0, px1, py1) < need:
            return False
        undecided[nu] = i
        nu += 1
    for k in range(nu):
        i = undecided[k]
        s0 = i / n
        s1 = (i + 1) / n
        px0 = ax + s0 * (bx - ax)
        py0 = ay + s0 * (by - ay)
        px1 = ax + s1 * (bx - ax)
        py1 = ay + s1 * (by - ay)
        cx = _clamp_cell(0.5 * (px0 + px1), w)
        cy = _clamp_cell(0.5 * (py0 + py1), h)
        m = max(math.hypot(px0 - cx, py0 - cy), math.hypot(px1 - cx, py1 - cy))
        c = centre[cy, cx]
        d = _annulus_min(cx, cy, c - TOL, required + m + TOL, blocked,
                         px0, py0, px1, py1, np.inf, need)
        if d < need:
            return False
    return True


@njit(cache=True)
def points_clearance(blocked, centre, wall, pts):
    out = np.empty(pts.shape[0], dtype=np.float64)
    for i in range(pts.shape[0]):
        out[i] = segment_clearance(blocked, centre, wall, pts[i, 0], pts[i, 1],
                                   pts[i, 0], pts[i, 1])
    return out


@njit(cache=True)
def polyline_clearance(blocked, centre, wall, pts):
    if pts.shape[0] == 1:
        return segment_clearance(blocked, centre, wall, pts[0, 0], pts[0, 1],
                                 pts[0, 0], pts[0, 1])
    best = np.inf
    for i in range(pts.shape[0] - 1):
        d = segment_clearance(blocked, centre, wall, pts[i, 0], pts[i, 1],
                              pts[i + 1, 0], pts[i + 1, 1])
        if d < best:
            best = d
    return best


@njit(cache=True, inline="always")
def _local_target(req, centre, scale, floor, own, x, y):
    """A cell's pointwise clearance target (cells), never below `floor`: its requirement;
    for a band cell (clearance below requirement) the requirement still holds - a chord may
    not cut through a safety band the grid path went round - unless the cell is one of the
    path's own (`own`: sorted ``y * width + x`` keys), e.g. a lead-in from an endpoint inside
    the band, where it is the cell's own clearance."""
    t = req[y, x] * scale
    c = centre[y, x]
    if c < t:
        key = y * req.shape[1] + x
        i = np.searchsorted(own, key)
        if i < own.shape[0] and own[i] == key:
            t = c
    if t < floor:
        t = floor
    return t


# `leg_clears` steps over cells in a disk it has proved clear only when the disk's radius is
# at least this (cells): smaller ones cost more to compute than they save. The disk is shrunk
# by `_DISK_TOL` against rounding.
_DISK_MIN = 2.0
_DISK_TOL = 1e-7

# A square two or more cells from cell c (Chebyshev) lies >= 1.5 from c's centre: an annulus
# that reaches less far holds only c and its 8 neighbours.
_NEAR_REACH = 1.5
_HALF_DIAGONAL = math.sqrt(0.5)


@njit(cache=True, inline="always")
def _near_min(cx, cy, hi, blocked, px0, py0, px1, py1, stop_below):
    """`_annulus_min` for ``hi < _NEAR_REACH`` (no lower bound): the blocked squares among
    cell (cx, cy) and its 8 neighbours whose distance from its centre (0, 0.5 or sqrt(0.5))
    is at most `hi`, without the annulus' row bounds (square roots per row). Any blocked
    square left out lies farther than `hi` from the centre, so farther than ``hi - m`` from a
    piece within m of it: the caller's verdict (below ``hi - m - TOL``?) is the same."""
    h, w = blocked.shape
    best = np.inf
    for dy in range(-1, 2):
        y = cy + dy
        if y < 0 or y >= h:
            continue
        for dx in range(-1, 2):
            x = cx + dx
            if x < 0 or x >= w or not blocked[y, x]:
                continue
            if dx != 0 and dy != 0:
                if hi < _HALF_DIAGONAL:
                    continue
            elif (dx != 0 or dy != 0) and hi < 0.5:
                continue
            d = segment_box(px0, py0, px1, py1, float(x), float(y))
            if d < best:
                best = d
                if best < stop_below:
                    return best
    return best


@njit(cache=True, inline="always")
def _piece_fails(blocked, centre, wall, cx, cy, px0, py0, px1, py1, base, target):
    """Whether some point of the piece (inside cell (cx, cy)'s square) has clearance below
    max(base, target - m), m the piece's largest distance from the cell centre."""
    h, w = blocked.shape
    c = centre[cy, cx]
    m = max(math.hypot(px0 - cx, py0 - cy), math.hypot(px1 - cx, py1 - cy))
    need = max(base, target - m)
    need_tol = need - TOL
    if c - m >= need_tol:
        return False
    if c + _point_segment(cx, cy, px0, py0, px1, py1) < need_tol:
        return True
    if wall and min(_wall_point(px0, py0, w, h), _wall_point(px1, py1, w, h)) < need_tol:
        return True
    hi = need + m + TOL
    if hi < _NEAR_REACH:
        return _near_min(cx, cy, hi, blocked, px0, py0, px1, py1, need_tol) < need_tol
    d = _annulus_min(cx, cy, c - TOL, hi, blocked, px0, py0, px1, py1, np.inf, need_tol)
    return d < need_tol


@njit(cache=True, inline="always")
def _in_square(px, py, cx, cy):
    """Whether p lies in cell (cx, cy)'s square, allowing float noise well below
    `_CELL_REACH` - sqrt(0.5)."""
    return abs(px - cx) <= 0.5 + 1e-7 and abs(py - cy) <= 0.5 + 1e-7


@njit(cache=True)
def leg_clears(blocked, centre, wall, req, scale, floor, own, ax, ay, bx, by, base, top):
    """Whether every point p of ab keeps clearance >= max(base, T(c) - m).

    c is the cell p lies in, T(c) its `_local_target` and m <= 0.71 the distance from c's
    centre of the farthest point of p's piece: the target a cell centre has, relaxed by
    1-Lipschitz continuity across the cell, so that a grid step between two cells that meet
    their targets always passes this part of the test (its points are no farther from their
    centres than that). The segment is walked cell by cell (Amanatides & Woo); a point on a
    cell boundary belongs to both stretches. Stretches are cut into pieces of at most
    `PIECE`.

    `top` is an upper bound of every cell's target (cells; inf if unknown). Where a cell
    centre clears ``max(base, top)`` by a margin R, every point within R of it keeps its
    target, so the cells whose stretch lies in that disk are stepped over unread (the same
    verdict: each would pass).
    """
    h, w = blocked.shape
    dx = bx - ax
    dy = by - ay
    bound = max(base, top) + _DISK_TOL
    safe_until = -1.0
    ix = _clamp_cell(ax, w)
    iy = _clamp_cell(ay, h)
    sx = 1 if dx > 0 else -1
    sy = 1 if dy > 0 else -1
    inf = np.inf
    if dx != 0.0:
        t_max_x = ((ix + 0.5 * sx) - ax) / dx
        t_dx = 1.0 / abs(dx)
    else:
        t_max_x = inf
        t_dx = inf
    if dy != 0.0:
        t_max_y = ((iy + 0.5 * sy) - ay) / dy
        t_dy = 1.0 / abs(dy)
    else:
        t_max_y = inf
        t_dy = inf
    length = math.hypot(dx, dy)
    t = 0.0
    while True:
        t_end = min(t_max_x, t_max_y, 1.0)
        if t_end < t:
            t_end = t
        cx = min(max(ix, 0), w - 1)
        cy = min(max(iy, 0), h - 1)
        if t_end <= safe_until:
            if t_end >= 1.0:
                return True
            t = t_end
            step_x = t_max_x <= t_max_y + 1e-15
            step_y = t_max_y <= t_max_x + 1e-15
            if step_x:
                ix += sx
                t_max_x += t_dx
            if step_y:
                iy += sy
                t_max_y += t_dy
            continue
        target = _local_target(req, centre, scale, floor, own, cx, cy)
        # When the stretch lies in the cell's square (both ends do: every piece has
        # m <= sqrt(0.5)), the centre keeps the target and keeps base that far out, every
        # piece passes `_piece_fails`'s first test (c - m >= max(base, target - m)) anyway:
        # skip them (the same verdict, fewer square roots).
        c_here = centre[cy, cx]
        reach = c_here - bound
        if reach >= _DISK_MIN and length > 0.0:
            # The stretch of ab within `reach` of this centre: from its projection t0,
            # +- sqrt(reach^2 - perp^2) / |ab|.
            t0 = ((cx - ax) * dx + (cy - ay) * dy) / (length * length)
            ex = ax + t0 * dx - cx
            ey = ay + t0 * dy - cy
            half = reach * reach - (ex * ex + ey * ey)
            if half > 0.0:
                safe_until = max(safe_until, t0 + math.sqrt(half) / length)
        passes = False
        if c_here >= target:
            qx0 = ax + t * dx
            qy0 = ay + t * dy
            qx1 = ax + t_end * dx
            qy1 = ay + t_end * dy
            if (c_here - _CELL_REACH >= base and _in_square(qx0, qy0, cx, cy)
                    and _in_square(qx1, qy1, cx, cy)):
                passes = True
            else:
                # The same test with the stretch's own reach from the centre (its farthest
                # point is an end): a stretch near the centre of a cell next to an obstacle.
                # Every piece then passes `_piece_fails`' first test too (TOL covers the
                # pieces' rounding).
                passes = c_here - max(math.hypot(qx0 - cx, qy0 - cy),
                                      math.hypot(qx1 - cx, qy1 - cy)) >= base
        if not passes:
            n = max(1, math.ceil((t_end - t) * length / PIECE))
            for k in range(n):
                s0 = t + (t_end - t) * k / n
                s1 = t + (t_end - t) * (k + 1) / n
                if _piece_fails(blocked, centre, wall, cx, cy, ax + s0 * dx, ay + s0 * dy,
                                ax + s1 * dx, ay + s1 * dy, base, target):
                    return False
        if t_end >= 1.0:
            return True
        t = t_end
        # Equal crossings pass a corner: step both (the side cells meet the segment in a point).
        step_x = t_max_x <= t_max_y + 1e-15
        step_y = t_max_y <= t_max_x + 1e-15
        if step_x:
            ix += sx
            t_max_x += t_dx
        if step_y:
            iy += sy
            t_max_y += t_dy
