"""Speeds, acceptance radii and holds that keep a route's flown clearance >= r under a
firmware's measured tracking envelope (`missions.envelope`).

The vehicle does not fly the drawn polyline: around each corner it leaves the planned legs by
up to the envelope's deviation (overshoot outside, cut inside, the offset carried into the next
leg), and on straight legs by the cross-track error. A point flown within ``d`` of the planned
legs has clearance >= (the legs' clearance there) - d (clearance is 1-Lipschitz), so

- corner i keeps r when ``min clearance of the segments within reach of it - r >= deviation``;
  "within reach" is every segment that starts or ends within `window_m` (half a measured leg,
  where the envelope's carried offset was measured) of the corner, along the route;
- segment j keeps r when ``its clearance - r >= cross-track error at its speed``;
- the goal keeps r when the segments within reach of it leave the deviation of a stop there
  (the vehicle brakes to the goal and lands: measured as a stop at a corner, the worst over
  the measured turns) at the speed it arrives with; the last leg is slowed until it does.

`plan_flown` chooses, per corner, the fastest measured speed (not above the cruise speed) and
the acceptance radius that keep this; where no speed does while flying through, a stop at the
corner (hold time: the vehicle decelerates to the waypoint, measured as ``hold_corners``);
where not even that does, it refuses (`FlownClearanceError`, naming the corner or leg and the
shortfall). Leg speeds are the smallest of their two corners' speeds and their own straight
limit, lowered further where the vehicle could not brake from the previous leg's speed within
the leg (at half of MPC_ACC_HOR).

The reported worst case is the smallest ``clearance - deviation`` over all corners and legs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from missions.envelope import TrackingEnvelope
from missions.errors import MissionValueError

__all__ = [
    "FlownClearanceError",
    "FlownPlan",
    "goal_window_m",
    "plan_flown",
    "route_tail",
    "split_tight_segments",
    "steady_corner_splits",
    "turn_angles_deg",
]

_COLLINEAR_DEG = 1.0


class FlownClearanceError(MissionValueError):
    """No speed, acceptance radius or stop keeps clearance >= r under the tracking envelope.

    Attributes
    ----------
    where : str
        The corner (waypoint cell) or leg at fault.
    shortfall_m : float
        How much clearance is missing there at the gentlest measured way of flying it.
    """

    def __init__(self, message: str, *, where: str, shortfall_m: float) -> None:
        self.where = where
        self.shortfall_m = shortfall_m
        super().__init__(message)


@dataclass(frozen=True, kw_only=True)
class FlownPlan:
    """Per polyline vertex / segment choices and the worst case under the envelope.

    Arrays of length N (vertices; index 0 is the start, N-1 the goal) or N-1 (segments).
    """

    points_xy: np.ndarray  # (N, 2) the flown polyline, cells (approach / exit waypoints in)
    segment_speed_m_s: np.ndarray  # (N-1,) commanded speed on each segment
    acceptance_radius_m: np.ndarray  # (N,) per vertex (0 at the start)
    hold: np.ndarray  # (N,) bool: stop at this corner
    deviation_m: np.ndarray  # (N,) corner deviation allowed by the envelope (0: start/goal)
    worst_clearance_m: float  # min over corners and legs of clearance - deviation
    worst_at_xy: tuple[float, float]  # the vertex (or segment midpoint) of that minimum
    envelope_version: str
    hold_s: float


def turn_angles_deg(points: np.ndarray) -> np.ndarray:
    """Turn at each vertex (0 straight on, 180 reversal); 0 at both ends."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    turns = np.zeros(len(p))
    if len(p) < 3:
        return turns
    d = np.diff(p, axis=0)
    d /= np.linalg.norm(d, axis=1)[:, None]
    cos = np.clip(np.einsum("ij,ij->i", d[:-1], d[1:]), -1.0, 1.0)
    turns[1:-1] = np.degrees(np.arccos(cos))
    return turns


def split_tight_segments(
    points_xy: np.ndarray,
    point_slack_m,
    *,
    resolution_m: float,
    cruise_speed_m_s: float,
    envelope: TrackingEnvelope,
    step_cells: float = 0.125,
) -> tuple[np.ndarray, np.ndarray]:
    """Approach and exit waypoints around the tight part of each straight segment.

    Where a segment passes a tight place (a door) whose slack only allows a lower speed than
    the rest of the segment, two collinear waypoints are inserted: an approach waypoint a
    braking distance (at half MPC_ACC_HOR) before the tight part, and an exit waypoint where it
    ends, so the vehicle enters the door on a straight line, slow, and speeds up after it.

    `point_slack_m(points (M, 2)) -> (M,)` is ``clearance - r`` (and the fence limit) at points.
    Returns the new polyline and, per vertex, the index of the original vertex (-1: inserted).
    """
    p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    speeds = [v for v in envelope.speeds_m_s if v <= cruise_speed_m_s + 1e-9]
    if len(p) < 2 or not speeds:
        return p, np.arange(len(p))
    limits = [(v, envelope.straight_m(speed_m_s=v)) for v in sorted(speeds)]
    accel = 0.5 * float(envelope.params.get("MPC_ACC_HOR", 3.0))

    def allowed(slack: np.ndarray) -> np.ndarray:
        out = np.zeros(len(slack))
        for v, dev in limits:
            out = np.where(slack >= dev - 1e-9, v, out)
        return out

    out = [p[0]]
    origin = [0]
    for j in range(len(p) - 1):
        a, b = p[j], p[j + 1]
        length = float(np.hypot(*(b - a)))
        count = max(math.ceil(length / step_cells), 1) + 1
        t = np.linspace(0.0, 1.0, count)
        speed = allowed(point_slack_m(a + t[:, None] * (b - a)))
        free, tight = float(speed.max()), float(speed.min())
        if tight < free and tight > 0:
            low = np.flatnonzero(speed < free)
            t0, t1 = t[max(low[0] - 1, 0)], t[min(low[-1] + 1, count - 1)]
            brake_cells = (free**2 - tight**2) / (2 * accel) / resolution_m
            t0 = max(t0 - brake_cells / length, 0.0)
            for cut in (t0, t1):
                if 1e-6 < cut < 1 - 1e-6 and length * min(cut, 1 - cut) >= 2 * step_cells:
                    out.append(a + cut * (b - a))
                    origin.append(-1)
        out.append(b)
        origin.append(j + 1)
    return np.asarray(out), np.asarray(origin)


def _deviation(envelope: TrackingEnvelope, speed: float, turn: float, radius: float,
               hold: bool) -> float:  # fmt: skip
    """The envelope's worst deviation for one way of flying a corner; infinite where that
    combination was not measured (it is never chosen then)."""
    try:
        return envelope.corner(
            speed_m_s=speed, turn_deg=turn, acceptance_radius_m=radius, hold=hold
        ).worst_m
    except MissionValueError:
        return math.inf


def steady_corner_splits(
    points_xy: np.ndarray, segment_speed_m_s: np.ndarray, window_cells: float
) -> tuple[np.ndarray, np.ndarray]:
    """Collinear waypoints that keep each corner's speed over its window.

    The envelope measures a corner flown at one speed on both legs. Where `plan_flown` gave
    the two legs of a corner different speeds (a ``DO_CHANGE_SPEED`` at the corner), the
    slower leg is split `window_cells` from the corner: the corner is then flown at the faster
    speed over its whole window, and the speed changes on the straight line after (or
    before) it. (Seen on PX4 1.15.2 SIH: a 28-degree corner at 2 m/s whose next leg slowed to
    1 m/s at the corner carried 1.1-1.3 m to the outside 9-14 m into the next leg in 3 of 6
    flights, more than the 1.14 m the constant-speed corners bound.) Returns the polyline and,
    per vertex, the index of the original vertex (-1: inserted).
    """
    p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    seg = np.asarray(segment_speed_m_s, dtype=np.float64)
    turns = turn_angles_deg(p)
    out, origin = [p[0]], [0]
    for j in range(len(p) - 1):
        a, b = p[j], p[j + 1]
        length = float(np.hypot(*(b - a)))
        cuts = []
        if length > window_cells + 1.0:
            if j > 0 and turns[j] >= _COLLINEAR_DEG and seg[j] < seg[j - 1] - 1e-9:
                cuts.append(window_cells / length)
            if j + 1 < len(p) - 1 and turns[j + 1] >= _COLLINEAR_DEG and seg[j] < seg[j + 1] - 1e-9:
                cuts.append(1.0 - window_cells / length)
        for t in sorted(set(cuts)):
            out.append(a + t * (b - a))
            origin.append(-1)
        out.append(b)
        origin.append(j + 1)
    return np.asarray(out), np.asarray(origin)


def goal_window_m(cruise_speed_m_s: float) -> float:
    """How far along the route a corner's (or the goal's stop's) deviation reaches: half a
    measured leg (6 m), or 2 s at cruise speed."""
    return max(6.0, 2.0 * cruise_speed_m_s)


def route_tail(points_xy: np.ndarray, length_cells: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The segments (a, b) of the polyline's last `length_cells` (the first one clipped)."""
    p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    out = []
    left = length_cells
    for j in range(len(p) - 1, 0, -1):
        a, b = p[j - 1], p[j]
        length = float(np.hypot(*(b - a)))
        if length >= left:
            out.append((b + (a - b) * (left / length if length > 0 else 0.0), b))
            break
        out.append((a, b))
        left -= length
    return out


def _stop_deviation(envelope: TrackingEnvelope, speed: float, radius: float) -> float:
    """The worst deviation of a stop at a waypoint flown at `speed` (any measured turn): how
    far the vehicle strays braking to the goal and holding there. Infinite where no stop was
    measured at that speed and radius."""
    turns = sorted({k[1] for k in envelope._hold})
    return max((_deviation(envelope, speed, t, radius, True) for t in turns), default=math.inf)


def _window_segments(lengths_m: np.ndarray, corner: int, window_m: float) -> list[int]:
    """Segments that start or end within `window_m` along the route of vertex `corner`."""
    cum = np.concatenate([[0.0], np.cumsum(lengths_m)])
    here = cum[corner]
    near = []
    for j in range(len(lengths_m)):
        gap = max(cum[j] - here, here - cum[j + 1], 0.0)
        if gap <= window_m:
            near.append(j)
    return near


def plan_flown(
    points_xy: np.ndarray,
    segment_clearance_m: np.ndarray,
    *,
    resolution_m: float,
    radius_m: float,
    cruise_speed_m_s: float,
    envelope: TrackingEnvelope,
    single_radius: bool = False,
    stops: np.ndarray | None = None,
    segment_fence_m: np.ndarray | None = None,
    goal_window_slack_m: float | None = None,
) -> FlownPlan:
    """Choose speeds, radii and stops for the polyline `points_xy` (cells).

    Parameters
    ----------
    segment_clearance_m : ndarray (N-1,)
        Exact minimum clearance of each segment against the map (metres).
    single_radius : bool
        One acceptance radius for every waypoint (ArduCopter's WPNAV_RADIUS).
    stops : ndarray of bool (N,), optional
        Vertices where the mission stops anyway (intermediate goals with a hold).
    segment_fence_m : ndarray (N-1,), optional
        Distance of each segment from an inclusion fence (the centre must stay inside it):
        a limit on the slack like ``clearance - r``.
    goal_window_slack_m : float, optional
        ``clearance - r`` (and the fence limit) of the route's last `window` metres only, where
        the vehicle brakes to the goal; default: the whole segments that reach into it.

    Raises
    ------
    FlownClearanceError
        No measured way of flying a corner or leg keeps clearance >= r.
    MissionValueError
        The cruise speed is below the slowest measured speed.
    """
    p = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    n = len(p)
    clear = np.asarray(segment_clearance_m, dtype=np.float64)
    if n < 2:
        raise MissionValueError("plan_flown needs at least two points")
    lengths = np.hypot(*np.diff(p, axis=0).T) * resolution_m
    turns = turn_angles_deg(p)
    speeds = [s for s in envelope.speeds_m_s if s <= cruise_speed_m_s + 1e-9]
    if not speeds:
        raise FlownClearanceError(
            f"cruise speed {cruise_speed_m_s:g} m/s is below the slowest speed measured for "
            f"{envelope.firmware_version} ({envelope.speeds_m_s[0]:g} m/s): no flown clearance "
            "is known",
            where="cruise speed", shortfall_m=math.inf,
        )  # fmt: skip
    floor = envelope.min_acceptance_radius_m or 0.0
    radii = [r for r in envelope.radii_m if r >= floor - 1e-9]
    if not radii:
        raise MissionValueError(f"{envelope.firmware_version}: no usable acceptance radius")
    fixed = np.zeros(n, dtype=bool) if stops is None else np.asarray(stops, dtype=bool)
    slack_seg = clear - radius_m
    if segment_fence_m is not None:
        slack_seg = np.minimum(slack_seg, np.asarray(segment_fence_m, dtype=np.float64))

    def where_vertex(i: int) -> str:
        return f"waypoint {i} at cell ({p[i][0]:g}, {p[i][1]:g})"

    # Straight legs: the fastest speed whose cross-track error fits the leg's slack.
    seg_limit = np.zeros(n - 1)
    leg_ok: list[list[float]] = []

    def leg_refusal(j: int, allowed: list[float]) -> FlownClearanceError:
        need, at_speed = min((envelope.straight_m(speed_m_s=s), s) for s in allowed)
        return FlownClearanceError(
            f"leg {j + 1} from cell ({p[j][0]:g}, {p[j][1]:g}) to ({p[j + 1][0]:g}, "
            f"{p[j + 1][1]:g}): clearance {clear[j]:.3f} m leaves {slack_seg[j]:.3f} m over "
            f"the drone radius {radius_m:g} m, but {envelope.firmware_version} strays "
            f"{need:.3f} m from a straight leg even at {at_speed:g} m/s "
            f"(short by {need - slack_seg[j]:.3f} m)",
            where=f"leg {j + 1}", shortfall_m=need - slack_seg[j],
        )  # fmt: skip

    for j in range(n - 1):
        ok = [s for s in speeds if envelope.straight_m(speed_m_s=s) <= slack_seg[j] + 1e-9]
        if not ok:
            raise leg_refusal(j, speeds)
        leg_ok.append(ok)
        seg_limit[j] = max(ok)

    def corner_options(i: int, slack: float, radius_set: list[float]):
        """(speed, radius, hold, deviation) of the fastest way through corner i, or None."""
        for hold in (False, True):
            if hold and not envelope.hold_speeds_m_s:
                break
            if fixed[i] and not hold:
                continue
            best = None
            for s in sorted(speeds, reverse=True):
                for r in radius_set:
                    dev = _deviation(envelope, s, turns[i], r, hold)
                    if dev <= slack + 1e-9 and (best is None or dev < best[3]):
                        best = (s, r, hold, dev)
                if best is not None:
                    return best
        return None

    def gentlest(i: int, radius_set: list[float]) -> tuple[float, float, bool]:
        return min(
            (_deviation(envelope, s, turns[i], r, hold), s, hold)
            for s in speeds
            for r in radius_set
            for hold in (False, True)
        )

    radius_sets = [[r] for r in sorted(radii, reverse=True)] if single_radius else [radii]
    failure: FlownClearanceError | None = None
    for radius_set in radius_sets:
        corner_speed = np.full(n, np.inf)
        radius = np.zeros(n)
        hold = fixed.copy()
        deviation = np.zeros(n)
        window_slack = np.full(n, np.inf)
        try:
            for i in range(1, n - 1):
                if turns[i] < _COLLINEAR_DEG and not fixed[i]:
                    # A collinear waypoint (a door's approach or exit): straight flight on
                    # both sides, each leg limited by its own cross-track error.
                    corner_speed[i], radius[i] = np.inf, radius_set[0]
                    continue
                window = goal_window_m(cruise_speed_m_s)
                near = _window_segments(lengths, i, window)
                slack = float(slack_seg[near].min())
                window_slack[i] = slack
                choice = corner_options(i, slack, radius_set)
                if choice is None:
                    need, at_speed, stopped = gentlest(i, radius_set)
                    if not math.isfinite(need):
                        raise FlownClearanceError(
                            f"{where_vertex(i)}: a turn of {turns[i]:.0f} degrees at "
                            f"{speeds[0]:g}-{speeds[-1]:g} m/s with acceptance radii "
                            + "/".join(f"{r:g}" for r in radius_set)
                            + f" m is not in the measured envelope of "
                            f"{envelope.firmware_version} (turns up to "
                            f"{envelope.turns_deg[-1]:g} degrees flying through; "
                            + (f"with a stop up to {max(k[1] for k in envelope._hold):g}"
                               if envelope._hold else "no usable stop measured")
                            + "): no flown clearance is known",
                            where=where_vertex(i), shortfall_m=math.inf,
                        )  # fmt: skip
                    raise FlownClearanceError(
                        f"{where_vertex(i)} (turn {turns[i]:.0f} degrees): clearance leaves "
                        f"{slack:.3f} m over the drone radius {radius_m:g} m, but "
                        f"{envelope.firmware_version} strays {need:.3f} m there even at "
                        f"{at_speed:g} m/s" + (" with a stop" if stopped else "")
                        + f" (short by {need - slack:.3f} m)",
                        where=where_vertex(i), shortfall_m=need - slack,
                    )  # fmt: skip
                corner_speed[i], radius[i], hold[i], deviation[i] = choice
            radius[n - 1] = radius_set[0] if single_radius else min(radius_set)
            if envelope._hold:
                # The goal: the vehicle brakes to a stop over it and lands there (measured as
                # a stop at a corner, `hold_corners`): the fastest arrival whose stop fits.
                window = goal_window_m(cruise_speed_m_s)
                if goal_window_slack_m is not None:
                    slack = float(goal_window_slack_m)
                else:
                    slack = float(slack_seg[_window_segments(lengths, n - 1, window)].min())
                window_slack[n - 1] = slack
                goal_stops = [(s, _stop_deviation(envelope, s, radius[n - 1]))
                              for s in sorted(speeds, reverse=True)]  # fmt: skip
                goal_stop = next(((s, d) for s, d in goal_stops if d <= slack + 1e-9), None)
                if goal_stop is None:
                    need, at_speed = min((d, s) for s, d in goal_stops)
                    raise FlownClearanceError(
                        f"the goal at cell ({p[-1][0]:g}, {p[-1][1]:g}): clearance leaves "
                        f"{slack:.3f} m over the drone radius {radius_m:g} m, but "
                        f"{envelope.firmware_version} strays {need:.3f} m stopping there even "
                        f"at {at_speed:g} m/s (short by {need - slack:.3f} m)",
                        where="the goal", shortfall_m=need - slack,
                    )  # fmt: skip
                corner_speed[n - 1], deviation[n - 1] = goal_stop
            failure = None
            break
        except FlownClearanceError as exc:
            if failure is None or exc.shortfall_m < failure.shortfall_m:
                failure = exc
    if failure is not None:
        raise failure

    # Leg speeds: their own limit and both corners' (a stop resets the speed to 0 there).
    # The measured straight-leg error is not monotonic in speed: each leg takes the fastest
    # speed at or below its corners' limits whose own error fits it.
    seg = np.zeros(n - 1)
    for j in range(n - 1):
        cap = min(cruise_speed_m_s, corner_speed[j], corner_speed[j + 1])
        fits = [s for s in leg_ok[j] if s <= cap + 1e-9]
        if not fits:
            raise leg_refusal(j, [s for s in speeds if s <= cap + 1e-9] or speeds[:1])
        seg[j] = max(fits)
    # Braking: the vehicle enters segment j at the speed it had at vertex j (after a stop:
    # 0) and slows to seg[j] over it at half MPC_ACC_HOR; it must arrive at vertex j + 1 no
    # faster than that corner allows. Lower the previous leg until it does.
    accel = 0.5 * float(envelope.params.get("MPC_ACC_HOR", 3.0))
    for _ in range(4 * n):
        changed = False
        arrive = 0.0  # the takeoff: from a hover
        for j in range(n - 1):
            entry = 0.0 if hold[j] else arrive
            if entry > seg[j]:
                arrive = max(seg[j], math.sqrt(max(entry**2 - 2 * accel * lengths[j], 0.0)))
            else:
                arrive = seg[j]
            if arrive > corner_speed[j + 1] + 1e-9 and j > 0:
                lowered = [s for s in leg_ok[j - 1] if s < seg[j - 1] - 1e-9]
                if not lowered:
                    raise leg_refusal(j - 1, [s for s in speeds if s < seg[j - 1] - 1e-9]
                                      or speeds[:1])  # fmt: skip
                seg[j - 1] = max(lowered)
                changed = True
                break
        if not changed:
            break
    # Each corner as it is flown: at the faster of its two legs' final speeds, which the leg
    # limits may have lowered below the corner's own choice. The measurement there (the next
    # measured speed at or above) must exist for the chosen radius and fit the slack; else
    # another measured radius, or a stop, at that speed.
    if math.isfinite(window_slack[n - 1]):
        # The goal as flown: at its leg's final speed.
        v, slack = float(seg[n - 2]), float(window_slack[n - 1])
        deviation[n - 1] = _stop_deviation(envelope, v, radius[n - 1])
        if deviation[n - 1] > slack + 1e-9:
            raise FlownClearanceError(
                f"the goal at cell ({p[-1][0]:g}, {p[-1][1]:g}): flown at {v:g} m/s, "
                f"clearance leaves {slack:.3f} m over the drone radius {radius_m:g} m, but "
                f"{envelope.firmware_version} strays {deviation[n - 1]:.3f} m stopping there "
                f"(short by {deviation[n - 1] - slack:.3f} m)",
                where="the goal", shortfall_m=float(deviation[n - 1] - slack),
            )  # fmt: skip
    for i in range(1, n - 1):
        if not math.isfinite(window_slack[i]):
            continue
        v = float(max(seg[i - 1], seg[i]))
        slack = float(window_slack[i])
        options = [(radius[i], bool(hold[i]))] + [
            (r, h) for h in (bool(hold[i]), True) for r in (radius_sets[0] if not single_radius
                                                           else [radius[i]])
            if not (fixed[i] and not h)
        ]  # fmt: skip
        devs = [(_deviation(envelope, v, turns[i], r, h), r, h) for r, h in options]
        fit = next(((d, r, h) for d, r, h in devs if d <= slack + 1e-9), None)
        if fit is None:
            need = min(d for d, _, _ in devs)
            raise FlownClearanceError(
                f"{where_vertex(i)} (turn {turns[i]:.0f} degrees): flown at {v:g} m/s (its "
                f"legs' speed), clearance leaves {slack:.3f} m over the drone radius "
                f"{radius_m:g} m, but {envelope.firmware_version} strays {need:.3f} m there "
                f"(short by {need - slack:.3f} m)",
                where=where_vertex(i), shortfall_m=need - slack,
            )  # fmt: skip
        deviation[i], radius[i], hold[i] = fit
    # Worst case: corners over their window, legs by their own cross-track error.
    worst = math.inf
    at: tuple[float, float] = (float(p[0][0]), float(p[0][1]))
    for i in range(1, n):
        if not math.isfinite(window_slack[i]):
            continue  # collinear (or the goal without a measured stop): its legs count below
        value = window_slack[i] + radius_m - deviation[i]
        if value < worst:
            worst, at = value, (float(p[i][0]), float(p[i][1]))
    for j in range(n - 1):
        value = clear[j] - envelope.straight_m(speed_m_s=float(seg[j]))
        if value < worst:
            mid = (p[j] + p[j + 1]) / 2
            worst, at = value, (float(mid[0]), float(mid[1]))
    return FlownPlan(
        points_xy=p,
        segment_speed_m_s=seg,
        acceptance_radius_m=radius,
        hold=hold,
        deviation_m=deviation,
        worst_clearance_m=float(worst),
        worst_at_xy=at,
        envelope_version=envelope.firmware_version,
        hold_s=envelope.hold_s,
    )
