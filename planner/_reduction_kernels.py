"""Compiled kernels behind `planner.reduction` (cell units throughout).

The path is a sequence of cell centres ``pts[0..n-1]`` with a per-cell clearance target
``q[l]``. A shortcut from ``pts[i]`` to ``pts[j]`` replaces the grid sub-path ``i..j`` and is
allowed iff every point of the straight segment keeps ``min(q[i..j])`` and, pointwise, the
target of the cells it passes over (`leg_clears`): a chord into a narrow passage may come as
close as the passage needs, but not while it still crosses the open space or the safety band
where the grid path kept the full margin. Waypoints are always path cells, so every flown segment
corresponds to a well-defined grid sub-path.

``field`` is the tuple ``(req, scale, floor, own)`` of `leg_clears`: the requirement array
in metres, 1 / resolution, the floor (r, or the tiny "do not touch" target of mode none) and
the path's own cells as sorted ``y * width + x`` keys.

Development note: numba's on-disk cache keys these kernels on this file only. After editing
`planner._clearance_kernels`, delete ``planner/__pycache__/_reduction_kernels.*.nb?`` (or touch
this file) or the cached machine code keeps calling the old geometry.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from planner._clearance_kernels import leg_clears, segment_clears


@njit(cache=True, inline="always")
def _range_min(q, i, j):
    m = q[i]
    for k in range(i + 1, j + 1):
        if q[k] < m:
            m = q[k]
    return m


@njit(cache=True, inline="always")
def _visible(blocked, centre, wall, field, pts, q, i, j):
    req, scale, floor, own = field
    return leg_clears(blocked, centre, wall, req, scale, floor, own,
                      pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1], _range_min(q, i, j))


@njit(cache=True)
def greedy_shortcuts(blocked, centre, wall, field, pts, q, cand, lookahead):
    """Farthest-visible string pulling over the path.

    From each anchor, test the candidate points (turning points and jump points) in order;
    inside the first straight run that is not fully visible, binary-search the farthest visible
    cell; then keep testing up to `lookahead` further candidates, since visibility can return
    past an obstacle's shadow. The anchor moves to the farthest point found visible; with none,
    to the next cell (the grid step itself, which the caller audits).
    """
    n = pts.shape[0]
    out = np.empty(n, dtype=np.int64)
    k = 0
    out[k] = 0
    k += 1
    i = 0
    nc = cand.shape[0]
    ci = 0
    while i < n - 1:
        best = i + 1
        while ci < nc and cand[ci] <= i:
            ci += 1
        c = ci
        fails = 0
        while c < nc and fails <= lookahead:
            e = cand[c]
            if e > best and _visible(blocked, centre, wall, field, pts, q, i, e):
                best = e
                fails = 0
            elif e > best:
                if fails == 0 and e - 1 > best:
                    lo = best
                    hi = e
                    while hi - lo > 1:
                        mid = (lo + hi) // 2
                        if _visible(blocked, centre, wall, field, pts, q, i, mid):
                            lo = mid
                        else:
                            hi = mid
                    # `lo` is visible unless it is still the unchecked fallback i + 1.
                    if lo > best:
                        best = lo
                fails += 1
            c += 1
        out[k] = best
        k += 1
        i = best
    return out[:k].copy()


@njit(cache=True)
def pull_waypoints(blocked, centre, wall, field, pts, q, idx, max_checks, passes):
    """Shorten the polyline by dropping or sliding interior waypoints along the path.

    A waypoint is dropped when its neighbours see each other, otherwise moved to the path cell
    between its neighbours that gives the shortest valid two-segment detour (the candidates are
    tried shortest first, at most `max_checks` of them). Only strictly shorter, fully checked
    replacements are taken, so the length never grows and no unchecked segment is introduced.
    """
    idx = idx.copy()
    for _ in range(passes):
        changed = False
        k = 1
        while k < idx.shape[0] - 1:
            a = idx[k - 1]
            b = idx[k + 1]
            cur = idx[k]
            if _visible(blocked, centre, wall, field, pts, q, a, b):
                idx = np.concatenate((idx[:k], idx[k + 1:]))
                changed = True
                continue
            m_count = b - a - 1
            if m_count > 1:
                lengths = np.empty(m_count, dtype=np.float64)
                for t in range(m_count):
                    m = a + 1 + t
                    lengths[t] = (math.hypot(pts[m, 0] - pts[a, 0], pts[m, 1] - pts[a, 1])
                                  + math.hypot(pts[b, 0] - pts[m, 0], pts[b, 1] - pts[m, 1]))
                now = lengths[cur - a - 1]
                order = np.argsort(lengths)
                checks = 0
                for t in order:
                    if lengths[t] >= now - 1e-12 or checks >= max_checks:
                        break
                    m = a + 1 + t
                    checks += 1  # noqa: SIM113 - counts only candidates actually tested
                    if (_visible(blocked, centre, wall, field, pts, q, a, m)
                            and _visible(blocked, centre, wall, field, pts, q, m, b)):
                        idx[k] = m
                        changed = True
                        break
            k += 1
        if not changed:
            break
    return idx


@njit(cache=True)
def audit_steps(blocked, centre, wall, pts, q, radius):
    """Per grid step: 1 if it dips below its own target min(q[l], q[l+1]), and (separately)
    1 if it dips below `radius` (the checks cell centres cannot make)."""
    n = pts.shape[0]
    below_q = np.zeros(max(n - 1, 0), dtype=np.bool_)
    below_r = np.zeros(max(n - 1, 0), dtype=np.bool_)
    for s in range(n - 1):
        ax = pts[s, 0]
        ay = pts[s, 1]
        bx = pts[s + 1, 0]
        by = pts[s + 1, 1]
        t = min(q[s], q[s + 1])
        if not segment_clears(blocked, centre, wall, ax, ay, bx, by, t):
            below_q[s] = True
            if radius > 0.0 and not segment_clears(blocked, centre, wall, ax, ay, bx, by, radius):
                below_r[s] = True
    return below_q, below_r


@njit(cache=True)
def repair_step(blocked, centre, wall, ax, ay, bx, by, target, floor):
    """A detour point for a grid step that dips: the midpoint pushed sideways.

    Returns (found, x, y). Offsets grow from 0.1 cell to the neighbouring cell centre
    (0.7071 on a diagonal); the first that keeps `target`, else `floor`, on both halves wins.
    """
    mx = 0.5 * (ax + bx)
    my = 0.5 * (ay + by)
    dx = bx - ax
    dy = by - ay
    ll = math.hypot(dx, dy)
    nx = -dy / ll
    ny = dx / ll
    offsets = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.5 * ll])
    for need in (target, floor):
        for off in offsets:
            for s in (1.0, -1.0):
                px = mx + s * off * nx
                py = my + s * off * ny
                if (segment_clears(blocked, centre, wall, ax, ay, px, py, need)
                        and segment_clears(blocked, centre, wall, px, py, bx, by, need)):
                    return True, px, py
    return False, mx, my



@njit(cache=True)
def window_dp(blocked, centre, wall, field, pts, q, cand, greedy, window):
    """Shortest chord sequence over the candidate points, each chord spanning at most
    `window` candidates, plus the (already checked) legs of the greedy solution, so the
    result is never longer than `greedy`. Returns path indices of the waypoints."""
    # Candidates: the turning / jump points and the greedy waypoints, in path order.
    allc = np.unique(np.concatenate((cand, greedy)))
    m = allc.shape[0]
    pos = np.full(pts.shape[0], -1, dtype=np.int64)
    for k in range(m):
        pos[allc[k]] = k
    best = np.full(m, np.inf)
    prev = np.full(m, -1, dtype=np.int64)
    best[0] = 0.0
    # Greedy legs as always-available edges (end index -> start index).
    gfrom = np.full(m, -1, dtype=np.int64)
    for k in range(1, greedy.shape[0]):
        gfrom[pos[greedy[k]]] = pos[greedy[k - 1]]
    for jj in range(1, m):
        j = allc[jj]
        g = gfrom[jj]
        if g >= 0 and best[g] < np.inf:
            i = allc[g]
            best[jj] = best[g] + math.hypot(pts[j, 0] - pts[i, 0], pts[j, 1] - pts[i, 1])
            prev[jj] = g
        for ii in range(max(0, jj - window), jj):
            if best[ii] == np.inf or ii == g:
                continue
            i = allc[ii]
            d = best[ii] + math.hypot(pts[j, 0] - pts[i, 0], pts[j, 1] - pts[i, 1])
            if d >= best[jj] - 1e-12:
                continue
            if _visible(blocked, centre, wall, field, pts, q, i, j):
                best[jj] = d
                prev[jj] = ii
    if best[m - 1] == np.inf:
        return greedy.copy()
    count = 0
    k = m - 1
    while k >= 0:
        count += 1
        k = prev[k]
    out = np.empty(count, dtype=np.int64)
    k = m - 1
    c = count - 1
    while k >= 0:
        out[c] = allc[k]
        c -= 1
        k = prev[k]
    return out
