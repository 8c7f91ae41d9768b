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
from numba import njit, types
from numba.typed import Dict

from planner._clearance_kernels import (
    leg_clears,
    points_clearance,
    segment_clearance,
    segment_clears,
)

# Margin of `_probe_fails` below the walk's own tolerance (cells; TOL is 1e-9).
_PROBE_TOL = 1e-9


@njit(cache=True, inline="always")
def _range_min(q, i, j):
    m = q[i]
    for k in range(i + 1, j + 1):
        if q[k] < m:
            m = q[k]
    return m


@njit(cache=True)
def _unique(a):
    """``np.unique`` of an int64 array (values below 2**53), through the float64 mergesort
    the kernels compile anyway: numba's ``np.unique`` would compile its own quicksort (~1.5 s
    of a cold start)."""
    n = a.shape[0]
    if n == 0:
        return a.copy()
    order = np.argsort(a.astype(np.float64), kind="mergesort")
    out = np.empty(n, dtype=np.int64)
    out[0] = a[order[0]]
    k = 1
    for t in range(1, n):
        v = a[order[t]]
        if v != out[k - 1]:
            out[k] = v
            k += 1
    return out[:k].copy()


# Not inlined: `_visible` is, into each pass, and the probe's loop compiled once costs a
# call per chord instead of seconds of a cold start.
@njit(cache=True)
def _probe_fails(blocked, centre, ax, ay, bx, by, base):
    """A quick, sound "no" for `leg_clears`: sample points p of ab about a cell apart,
    coarse first (the middle, the quarters, ...), and report a p that certainly has
    clearance below `base` (every point's own target is at least that): p inside a blocked
    square (clearance 0), or C(c) + |p - c| below it for the cell c it lies in (clearance is
    1-Lipschitz). A chord through an obstacle is then refused after a few look-ups instead
    of a walk up to the obstacle; a False says nothing (`leg_clears` decides)."""
    need = base - 2.0 * _PROBE_TOL
    if need <= 0.0:
        return False
    dx = bx - ax
    dy = by - ay
    length = max(abs(dx), abs(dy))
    parts = 1
    while parts < length:
        parts *= 2
    step = parts // 2
    while step >= 1:
        for k in range(step, parts, 2 * step):
            t = k / parts
            px = ax + t * dx
            py = ay + t * dy
            cx = math.floor(px + 0.5)
            cy = math.floor(py + 0.5)
            if cx < 0 or cy < 0 or cx >= blocked.shape[1] or cy >= blocked.shape[0]:
                continue
            c = centre[cy, cx]
            # (A blocked cell's centre clearance is 0, below any need.)
            if c < need and (blocked[cy, cx] or c + math.hypot(px - cx, py - cy) < need):
                return True
        step //= 2
    return False


@njit(cache=True, inline="always")
def _visible(blocked, centre, wall, field, pts, q, i, j, memo, flip):
    """Whether the chord pts[i] -> pts[j] (i < j) keeps its targets (`leg_clears`).

    `memo` holds every verdict of this reduction call, keyed by the chord's ends in the
    forward path (`flip`: `pts` is the path reversed), so no chord is walked twice: not by
    the greedy pass, the programme and the pull pass of one direction, nor by the other
    direction (the same segment, the same sub-path minimum target)."""
    n = pts.shape[0]
    key = (n - 1 - j) * n + (n - 1 - i) if flip else i * n + j
    if key in memo:
        return memo[key]
    req, scale, floor, own, top = field
    base = _range_min(q, i, j)
    ok = not _probe_fails(blocked, centre, pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1], base)
    if ok:
        ok = leg_clears(blocked, centre, wall, req, scale, floor, own,
                        pts[i, 0], pts[i, 1], pts[j, 0], pts[j, 1], base, top)
    memo[key] = ok
    return ok


@njit(cache=True)
def greedy_shortcuts(blocked, centre, wall, field, pts, q, cand, lookahead, memo, flip):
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
            if e > best and _visible(blocked, centre, wall, field, pts, q, i, e, memo, flip):
                best = e
                fails = 0
            elif e > best:
                if fails == 0 and e - 1 > best:
                    lo = best
                    hi = e
                    while hi - lo > 1:
                        mid = (lo + hi) // 2
                        if _visible(blocked, centre, wall, field, pts, q, i, mid, memo, flip):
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
def pull_waypoints(blocked, centre, wall, field, pts, q, idx, max_checks, passes, memo,
                   flip):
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
            if _visible(blocked, centre, wall, field, pts, q, a, b, memo, flip):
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
                    if (_visible(blocked, centre, wall, field, pts, q, a, m, memo, flip)
                            and _visible(blocked, centre, wall, field, pts, q, m, b, memo, flip)):
                        idx[k] = m
                        changed = True
                        break
            k += 1
        if not changed:
            break
    return idx


@njit(cache=True, inline="always")
def _clearance_below(centre, px, py):
    """A lower bound of point p's clearance: its nearest cell centre's, less the distance."""
    h, w = centre.shape
    cx = min(max(math.floor(px + 0.5), 0), w - 1)
    cy = min(max(math.floor(py + 0.5), 0), h - 1)
    return centre[cy, cx] - math.hypot(px - cx, py - cy)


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
        # Each point of the step lies within half its length of an end, and clearance is
        # 1-Lipschitz: ends that clear t by that much decide it without the exact test.
        if (min(_clearance_below(centre, ax, ay), _clearance_below(centre, bx, by))
                - 0.5 * math.hypot(bx - ax, by - ay) >= t):
            continue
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


# Lengths the programme treats as equal (the comparison `window_dp` has always made), and
# how far above the shortest visible chord it still walks near-ties: any value of at least
# (window + 4) * _DP_TIE gives the same answer (see `window_dp`).
_DP_TIE = 1e-12
_DP_SLACK = 1e-9


@njit(cache=True)
def window_dp(blocked, centre, wall, field, pts, q, cand, greedy, window, memo, flip):
    """Shortest chord sequence over the candidate points, each chord spanning at most
    `window` candidates, plus the (already checked) legs of the greedy solution, so the
    result is never longer than `greedy`. Returns path indices of the waypoints.

    The choice at each point is the left-to-right fold "take chord ii -> jj if visible and
    shorter than the best so far by more than `_DP_TIE`", with the greedy leg first.

    On the reversed path (`flip`) it is computed with fewer chord walks, the same answer:
    the chords are tried shortest total first, up to the first visible one (length d*,
    earliest such ii*). Every shorter one is then known blocked, and nothing after ii* can
    still win (the best is then within `_DP_TIE` of d*). Over ii < ii* the fold is replayed,
    walking what it reaches, except chords longer than d* + `_DP_SLACK`, taken as blocked: a
    chord that much longer cannot change which near-tie the fold ends on (each step by which
    it could pass its influence on lowers the best by more than `_DP_TIE`, and there are at
    most `window` steps; `_DP_SLACK` is far above (window + 4) * `_DP_TIE`).

    The forward pass walks every chord the fold reaches, as it always has: a chord's verdict
    is the walk of whichever pass reached it first (`_visible`'s memo), and a walk can come
    out differently reversed (its pieces and its corner steps are cut from its start: with
    this shortcut in both passes and every chord walked from its forward end, 3 of 480
    benchmark routes changed). Chords the backward pass skips are ones only backward passes
    could still ask for, so no verdict changes.
    """
    # Candidates: the turning / jump points and the greedy waypoints, in path order.
    allc = _unique(np.concatenate((cand, greedy)))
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
    # This point's chords sorted by (total length, ii), and what is known of each.
    total = np.empty(window, dtype=np.float64)
    start = np.empty(window, dtype=np.int64)
    known = np.zeros(window, dtype=np.int8)  # 0 not walked, 1 visible, 2 blocked
    slack = _DP_SLACK
    for jj in range(1, m):
        j = allc[jj]
        g = gfrom[jj]
        if g >= 0 and best[g] < np.inf:
            i = allc[g]
            best[jj] = best[g] + math.hypot(pts[j, 0] - pts[i, 0], pts[j, 1] - pts[i, 1])
            prev[jj] = g
        lo = max(0, jj - window)
        if not flip:
            # Forward: the fold itself, walking every chord it reaches (see below).
            for ii in range(lo, jj):
                if best[ii] == np.inf or ii == g:
                    continue
                i = allc[ii]
                d = best[ii] + math.hypot(pts[j, 0] - pts[i, 0], pts[j, 1] - pts[i, 1])
                if d >= best[jj] - _DP_TIE:
                    continue
                if _visible(blocked, centre, wall, field, pts, q, i, j, memo, flip):
                    best[jj] = d
                    prev[jj] = ii
            continue
        nc = 0
        for ii in range(lo, jj):
            if best[ii] == np.inf or ii == g:
                continue
            i = allc[ii]
            d = best[ii] + math.hypot(pts[j, 0] - pts[i, 0], pts[j, 1] - pts[i, 1])
            p = nc
            while p > 0 and total[p - 1] > d:
                total[p] = total[p - 1]
                start[p] = start[p - 1]
                p -= 1
            total[p] = d
            start[p] = ii
            nc += 1
        # The shortest visible chord that could beat the greedy leg at all.
        star = -1
        for p in range(nc):
            known[p] = 0
        for p in range(nc):
            if total[p] >= best[jj] - _DP_TIE:
                break
            if _visible(blocked, centre, wall, field, pts, q, allc[start[p]], j, memo, flip):
                known[p] = 1
                star = p
                break
            known[p] = 2
        if star < 0:
            continue
        limit = total[star] + slack
        for ii in range(lo, start[star] + 1):
            if best[ii] == np.inf or ii == g:
                continue
            p = 0
            while start[p] != ii:
                p += 1
            d = total[p]
            if d >= best[jj] - _DP_TIE:
                continue
            if known[p] == 1:
                seen = True
            elif known[p] == 2 or d > limit:
                seen = False
            else:
                seen = _visible(blocked, centre, wall, field, pts, q, allc[ii], j, memo, flip)
            if seen:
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


@njit(cache=True)
def merge_collinear(pts, idx):
    """Drop waypoints lying exactly on the line between their neighbours (integer cell
    centres or half-cell lattice points, so the test is exact). Always valid: the merged leg
    covers the same points and cells, and its sub-path target is the lower of the two it
    replaces."""
    n = idx.shape[0]
    keep = np.empty(n, dtype=np.int64)
    keep[0] = idx[0]
    nk = 1
    for k in range(1, n - 1):
        a = keep[nk - 1]
        m = idx[k]
        b = idx[k + 1]
        ux = pts[m, 0] - pts[a, 0]
        uy = pts[m, 1] - pts[a, 1]
        vx = pts[b, 0] - pts[m, 0]
        vy = pts[b, 1] - pts[m, 1]
        if ux * vy - uy * vx == 0 and ux * vx + uy * vy > 0:
            continue
        keep[nk] = m
        nk += 1
    keep[nk] = idx[n - 1]
    nk += 1
    return keep[:nk].copy()


@njit(cache=True)
def _length(pts, idx):
    total = 0.0
    for k in range(idx.shape[0] - 1):
        a = idx[k]
        b = idx[k + 1]
        total += math.hypot(pts[b, 0] - pts[a, 0], pts[b, 1] - pts[a, 1])
    return total


@njit(cache=True, inline="always")
def _one_direction(blocked, centre, wall, field, pts, q, cand, dp_cand, lookahead, window,
                   checks, passes, memo, flip):
    idx = greedy_shortcuts(blocked, centre, wall, field, pts, q, cand, lookahead, memo, flip)
    idx = window_dp(blocked, centre, wall, field, pts, q, dp_cand, idx, window, memo, flip)
    idx = pull_waypoints(blocked, centre, wall, field, pts, q, idx, checks, passes, memo, flip)
    return merge_collinear(pts, idx)


@njit(cache=True, inline="always")
def best_of_both_directions(blocked, centre, wall, field, pts, q, cand, stride, lookahead,
                            window, checks, passes):
    """Greedy string pulling, a windowed dynamic programme over candidate points, one pull
    pass, collinear merge. String pulling is order-dependent: run all of it from both ends
    and keep the shorter (ties: the forward one). The programme also tries every `stride`-th
    point (the optimum often turns mid-run)."""
    n = pts.shape[0]
    dp_cand = _unique(np.concatenate((cand, np.arange(0, n, stride))))
    memo = Dict.empty(key_type=types.int64, value_type=types.boolean)
    # `flip` goes in as a run-time bool (n >= 2 here), not the constants False / True: numba
    # specialises a callee on each literal bool it is called with, which compiled
    # `_one_direction` and the three passes under it twice (~5 s of a cold start).
    forward = n < 0
    fwd = _one_direction(blocked, centre, wall, field, pts, q, cand, dp_cand, lookahead,
                         window, checks, passes, memo, forward)
    # A forward result as short as the straight line between the ends cannot be beaten (and
    # ties keep the forward one): skip the backward pass, the same answer.
    if _length(pts, fwd) <= math.hypot(pts[n - 1, 0] - pts[0, 0], pts[n - 1, 1] - pts[0, 1]):
        return fwd
    rpts = pts[::-1].copy()
    rq = q[::-1].copy()
    rcand = (n - 1 - cand)[::-1].copy()
    rdp_cand = (n - 1 - dp_cand)[::-1].copy()
    bwd = _one_direction(blocked, centre, wall, field, rpts, rq, rcand, rdp_cand, lookahead,
                         window, checks, passes, memo, not forward)
    bwd = (n - 1 - bwd)[::-1].copy()
    if _length(pts, bwd) < _length(pts, fwd) - 1e-9:
        return bwd
    return fwd


@njit(cache=True, inline="always")
def reduce_and_audit(blocked, centre, wall, field, pts, q, cand, radius, floor, stride,
                     lookahead, window, checks, passes):
    """The whole reduction in one call: audit the grid steps (`audit_steps`), reduce
    (`best_of_both_directions`), give each kept grid step that dips below its target a
    sideways detour point (`repair_step`), then audit the flown legs exactly.

    Returns ``(waypoints, path_index, target, segment_clearance, waypoint_clearance,
    steps_below_target, steps_below_radius, repaired)``, lengths in cells; a detour point has
    path index -1 and its two halves the target of the step it replaces."""
    n = pts.shape[0]
    below_q, below_r = audit_steps(blocked, centre, wall, pts, q, radius)
    if n == 1:
        idx = np.zeros(1, dtype=np.int64)
    else:
        idx = best_of_both_directions(blocked, centre, wall, field, pts, q, cand, stride,
                                      lookahead, window, checks, passes)
    k_max = 2 * idx.shape[0]
    way = np.empty((k_max, 2), dtype=np.float64)
    pidx = np.empty(k_max, dtype=np.int64)
    target = np.empty(k_max, dtype=np.float64)
    way[0, 0] = pts[idx[0], 0]
    way[0, 1] = pts[idx[0], 1]
    pidx[0] = idx[0]
    nw = 1
    nt = 0
    repaired = 0
    for k in range(idx.shape[0] - 1):
        a = idx[k]
        b = idx[k + 1]
        t = _range_min(q, a, b)
        if b == a + 1 and below_q[a]:
            ok, px, py = repair_step(blocked, centre, wall, pts[a, 0], pts[a, 1], pts[b, 0],
                                     pts[b, 1], t, floor)
            if ok:
                repaired += 1
                way[nw, 0] = px
                way[nw, 1] = py
                pidx[nw] = -1
                nw += 1
                target[nt] = t
                nt += 1
        way[nw, 0] = pts[b, 0]
        way[nw, 1] = pts[b, 1]
        pidx[nw] = b
        nw += 1
        target[nt] = t
        nt += 1
    way = way[:nw].copy()
    seg = np.empty(nw - 1, dtype=np.float64)
    for k in range(nw - 1):
        seg[k] = segment_clearance(blocked, centre, wall, way[k, 0], way[k, 1], way[k + 1, 0],
                                   way[k + 1, 1])
    wpc = points_clearance(blocked, centre, wall, way)
    return (way, pidx[:nw].copy(), target[:nt].copy(), seg, wpc, int(below_q.sum()),
            int(below_r.sum()), repaired)


@njit(cache=True)
def check_cells(cells, width, height):
    """``(0, -1)`` if every cell lies on the map and every step goes to an 8-neighbour; else
    ``(1, k)`` for the first cell off the map or ``(2, k)`` for the first bad step k -> k+1."""
    n = cells.shape[0]
    for k in range(n):
        x = cells[k, 0]
        y = cells[k, 1]
        if x < 0 or x >= width or y < 0 or y >= height:
            return 1, k
    for k in range(n - 1):
        dx = abs(cells[k + 1, 0] - cells[k, 0])
        dy = abs(cells[k + 1, 1] - cells[k, 1])
        if dx > 1 or dy > 1 or dx + dy == 0:
            return 2, k
    return 0, -1


@njit(cache=True)
def candidates(pts, jumps):
    """Turning points of the path (direction changes), its ends, and the first visit of each
    jump point. Returns ``(indices, -1)``, or ``(empty, j)`` when jump point j is not on the
    path. Jump points are looked up in the path sorted by (y, x), so this is O(n log n)."""
    n = pts.shape[0]
    marks = np.zeros(n, dtype=np.bool_)
    marks[0] = True
    marks[n - 1] = True
    for i in range(1, n - 1):
        if (pts[i, 0] - pts[i - 1, 0] != pts[i + 1, 0] - pts[i, 0]
                or pts[i, 1] - pts[i - 1, 1] != pts[i + 1, 1] - pts[i, 1]):
            marks[i] = True
    m = jumps.shape[0]
    if m > 0:
        # Stable two-pass sort: by y, ties by x, ties by path index (the first visit first).
        # (The column copied to a contiguous array: both sorts then share one compiled
        # mergesort instead of a second one for a strided view, ~1 s of a cold start.)
        order = np.argsort(pts[:, 0].copy(), kind="mergesort")
        order = order[np.argsort(pts[order, 1], kind="mergesort")]
        for j in range(m):
            jx = jumps[j, 0]
            jy = jumps[j, 1]
            lo = 0
            hi = n
            while lo < hi:
                mid = (lo + hi) // 2
                o = order[mid]
                if pts[o, 1] < jy or (pts[o, 1] == jy and pts[o, 0] < jx):
                    lo = mid + 1
                else:
                    hi = mid
            if lo == n or pts[order[lo], 0] != jx or pts[order[lo], 1] != jy:
                return np.zeros(0, dtype=np.int64), j
            marks[order[lo]] = True
    return np.flatnonzero(marks).astype(np.int64), -1


@njit(cache=True)
def reduce_points(blocked, centre, wall, required, chord_req, chord_top, res, pts, q_given,
                  own_cells, cand, none_mode, radius, none_target, stride, lookahead, window,
                  checks, passes):
    """`planner.reduction._reduce_points` in one call: the per-point targets, the route's own
    cells, then `reduce_and_audit` and the leg verdicts.

    ``required`` is the mode's requirement (metres) the per-point targets come from,
    ``chord_req`` the field chords are held to and ``chord_top`` an upper bound of it (metres,
    inf if not known: `leg_clears`' ``top``); ``q_given`` has one target per point (NaN:
    the cell's own) or is empty; ``radius`` and ``none_target`` are in cells. Returns the
    `reduce_and_audit` tuple followed by ``(below_target, below_radius, length, grid_length)``
    (cells).
    """
    n = pts.shape[0]
    width = blocked.shape[1]
    floor = none_target if none_mode else radius
    q = np.empty(n, dtype=np.float64)
    for i in range(n):
        if none_mode:
            q[i] = none_target
        else:
            x = int(np.floor(pts[i, 0] + 0.5))
            y = int(np.floor(pts[i, 1] + 0.5))
            # An endpoint inside the band cannot have the mode's clearance: target what it has.
            q[i] = max(min(required[y, x] / res, centre[y, x]), radius)
        if q_given.shape[0] > 0 and not np.isnan(q_given[i]):
            q[i] = max(q_given[i], floor)
    keys = np.empty(own_cells.shape[0], dtype=np.int64)
    for i in range(own_cells.shape[0]):
        keys[i] = own_cells[i, 1] * width + own_cells[i, 0]
    own = _unique(keys)
    scale = 1.0 / res
    field = (chord_req, scale, floor, own, chord_top * scale)
    out = reduce_and_audit(blocked, centre, wall, field, pts, q, cand,
                           0.0 if none_mode else radius, floor, stride, lookahead, window,
                           checks, passes)
    way, pidx, target, seg, wpc, n_below_q, n_below_r, repaired = out
    if none_mode:
        # Reported as "no clearance needed"; a leg fails only by touching an obstacle.
        below_target = np.flatnonzero(seg <= 0.0)
        below_radius = np.zeros(0, dtype=np.int64)
        target = np.zeros_like(target)
    else:
        below_target = np.flatnonzero(seg < target - 1e-9)
        below_radius = np.flatnonzero(seg < radius - 1e-9)
    length = 0.0
    for k in range(way.shape[0] - 1):
        length += math.hypot(way[k + 1, 0] - way[k, 0], way[k + 1, 1] - way[k, 1])
    grid_length = 0.0
    for k in range(n - 1):
        grid_length += math.hypot(pts[k + 1, 0] - pts[k, 0], pts[k + 1, 1] - pts[k, 1])
    return (way, pidx, target, seg, wpc, n_below_q, n_below_r, repaired,
            below_target.astype(np.int64), below_radius.astype(np.int64), length, grid_length)
