"""ArduPilot's S-curve leg (``libraries/AP_Math/SCurve.cpp``), ported for the loopback's
simulated ArduCopter.

One straight leg from an origin to a destination, flown as a jerk-limited speed profile whose
jerk is itself a raised cosine (limited snap): 23 segments (accelerate, speed change, cruise,
decelerate). ArduCopter's waypoint navigator (``AC_WPNav``) moves a position target along
such a leg, and starts the next leg's profile before this one ends so that the two add up to
a rounded corner (`advance_target_along_track`). Units here are metres and seconds (the
firmware works in centimetres; every formula is homogeneous, so the profile is the same).

Only horizontal legs are needed (the loopback flies 2-D missions at one altitude), so the
kinematic limits are the horizontal ones. Ported: `calculate_track`, `set_origin_speed_max`,
`set_destination_speed_max`, `advance_target_along_track` and the segment algebra;
`set_speed_max` (a speed change in the middle of a leg) is not: a new speed applies from the
next leg on.
"""

from __future__ import annotations

import math

_SEG_INIT = 0
_SEG_ACCEL_MAX = 4
_SEG_ACCEL_END = 7
_SEG_SPEED_CHANGE_END = 14
_SEG_CONST = 15
_SEG_DECEL_START = 15
_SEG_DECEL_END = 22
_SEGMENTS_MAX = 23

_CONST, _POS, _NEG = 0, 1, 2  # SegmentType: constant, increasing (raised cosine), decreasing


def _safe_sqrt(v: float) -> float:
    return math.sqrt(v) if v > 0.0 else 0.0


def _calculate_path(sm: float, jm: float, v0: float, am: float, vm: float, length: float):
    """``SCurve::calculate_path``: jerk, jerk time and the three constant-phase times of a speed
    change from `v0` to at most `vm` within `length` (returns ``Jm, tj, t2, t4, t6``)."""
    if not (sm > 0 and jm > 0 and am > 0 and vm > 0 and length > 0):
        return 0.0, 0.0, 0.0, 0.0, 0.0
    if v0 >= vm:
        return 0.0, 0.0, 0.0, 0.0, 0.0
    tj = jm * math.pi / (2 * sm)
    at = min(am, (vm - v0) / (2.0 * tj), (length + 4.0 * v0 * tj) / (4.0 * tj * tj))
    t2 = t4 = t6 = 0.0
    if abs(at) < jm * tj:
        if v0 == 0.0:
            tj = min(
                tj,
                ((length * math.pi) / (8.0 * sm)) ** 0.25,
                ((vm * math.pi) / (4.0 * sm)) ** (1.0 / 3.0),
                _safe_sqrt((am * math.pi) / (2.0 * sm)),
            )
            jm = 2.0 * sm * tj / math.pi
            am = jm * tj
        else:
            am = at
            jm = am / tj
        if (vm <= v0 + 2.0 * am * tj) or (length <= 4.0 * v0 * tj + 4.0 * am * tj * tj):
            t2 = t4 = t6 = 0.0
        else:
            t4 = max(_t4(am, jm, v0, vm, tj, length), 0.0)
    else:
        if (vm < v0 + am * tj + am * am / jm) or (
            length < 1.0 / (jm * jm) * (am**3 + am * jm * (v0 * 2.0 + am * tj * 2.0))
            + v0 * tj * 2.0 + am * tj * tj
        ):
            s = _safe_sqrt((v0 * -4.0 + vm * 4.0 + jm * tj * tj) / jm)
            q = (jm * jm) * (tj * tj) / 9.0 - jm * v0 * (2.0 / 3.0)
            r = (
                (jm * jm) * length * 0.5
                - (jm**3) * (tj**3) * (8.0 / 27.0)
                + jm * tj * ((jm * jm) * (tj * tj) + jm * v0 * 2.0) / 3.0
                - (jm * jm) * v0 * tj
            )
            root = _safe_sqrt(r * r - q**3) + r
            cube = math.copysign(abs(root) ** (1.0 / 3.0), root) if root != 0 else 0.0
            # powf of a negative base is NaN in C; ArduPilot's inputs keep it positive.
            third = jm * tj * (-2.0 / 3.0) + (q / cube if cube != 0 else 0.0) + cube
            am = min(am, max(jm * (tj + s) * -0.5, jm * (tj - s) * -0.5), third)
            t2 = am / jm - tj
            t4 = 0.0
            t6 = t2
        else:
            t2 = am / jm - tj
            t4 = max(_t4(am, jm, v0, vm, tj, length), 0.0)
            t6 = t2
    values = (jm, tj, t2, t4, t6)
    if not all(math.isfinite(v) and v >= -1e-9 for v in values):
        return 0.0, tj if math.isfinite(tj) else 0.0, 0.0, 0.0, 0.0
    return jm, tj, max(t2, 0.0), max(t4, 0.0), max(t6, 0.0)


def _t4(am: float, jm: float, v0: float, vm: float, tj: float, length: float) -> float:
    root = _safe_sqrt(
        am**4 / 4.0 + jm * jm * v0 * v0 + am * am * jm * jm * tj * tj / 4.0
        + am * jm * jm * length * 2.0 - am * am * jm * v0 + am**3 * jm * tj / 2.0
        - am * jm * jm * v0 * tj
    )
    base = -(am * am) * 1.5 - jm * v0 - am * jm * tj * 1.5
    return min(
        -(v0 - vm + am * tj + am * am / jm) / am,
        max((base + root) / (am * jm), (base - root) / (am * jm)),
    )


def _javp(kind: int, t: float, tj: float, jm: float, a0: float, v0: float, p0: float):
    """Jerk, acceleration, velocity and position `t` seconds into a segment."""
    if kind == _CONST:
        return (jm, a0 + jm * t, v0 + a0 * t + 0.5 * jm * t * t,
                p0 + v0 * t + 0.5 * a0 * t * t + jm * t**3 / 6.0)  # fmt: skip
    if tj <= 0.0:
        return 0.0, a0, v0, p0
    alpha = jm * 0.5
    beta = math.pi / tj
    if kind == _POS:
        return (
            alpha * (1.0 - math.cos(beta * t)),
            a0 + alpha * t - (alpha / beta) * math.sin(beta * t),
            v0 + a0 * t + alpha * 0.5 * t * t + (alpha / beta**2) * math.cos(beta * t)
            - alpha / beta**2,
            p0 + v0 * t + 0.5 * a0 * t * t - (alpha / beta**2) * t + alpha * t**3 / 6.0
            + (alpha / beta**3) * math.sin(beta * t),
        )
    at_ = alpha * tj
    vt = alpha * (tj * tj * 0.5 - 2.0 / beta**2)
    pt = alpha * (-tj / beta**2 + tj**3 / 6.0)
    u = t + tj
    return (
        alpha * (1.0 - math.cos(beta * u)),
        (a0 - at_) + alpha * u - (alpha / beta) * math.sin(beta * u),
        (v0 - vt) + (a0 - at_) * t + 0.5 * alpha * u * u + (alpha / beta**2) * math.cos(beta * u)
        - alpha / beta**2,
        (p0 - pt) + (v0 - vt) * t + 0.5 * (a0 - at_) * t * t - (alpha / beta**2) * u
        + alpha * u**3 / 6.0 + (alpha / beta**3) * math.sin(beta * u),
    )


class SCurve:
    """One leg of ArduPilot's S-curve navigator (see the module docstring)."""

    def __init__(self) -> None:
        self.init()

    def init(self) -> None:
        self.snap_max = self.jerk_max = self.accel_max = self.vel_max = 0.0
        self.time = 0.0
        # Per segment: end_time, type, jerk_ref, end_accel, end_vel, end_pos.
        self.seg = [[0.0, _CONST, 0.0, 0.0, 0.0, 0.0] for _ in range(_SEGMENTS_MAX)]
        self.num_segs = 1
        self.track = (0.0, 0.0)
        self.length = 0.0
        self.unit = (0.0, 0.0)
        self.position = 0.0

    def copy(self) -> SCurve:
        other = SCurve.__new__(SCurve)
        other.__dict__.update(self.__dict__)
        other.seg = [list(s) for s in self.seg]
        return other

    # -- building ------------------------------------------------------------------------

    def _add(self, index: int, end_time, kind, jerk, accel, vel, pos) -> int:
        self.seg[index] = [end_time, kind, jerk, accel, vel, pos]
        return index + 1

    def _const(self, index: int, tj: float, j0: float) -> int:
        t0, _, _, a0, v0, p0 = self.seg[index - 1]
        if not tj > 0.0:
            return self._add(index, t0, _CONST, j0, a0, v0, p0)
        return self._add(index, t0 + tj, _CONST, j0, a0 + j0 * tj,
                         v0 + a0 * tj + 0.5 * j0 * tj * tj,
                         p0 + v0 * tj + 0.5 * a0 * tj * tj + j0 * tj**3 / 6.0)  # fmt: skip

    def _incr(self, index: int, tj: float, jm: float) -> int:
        t0, _, _, a0, v0, p0 = self.seg[index - 1]
        if not tj > 0.0:
            return self._add(index, t0, _CONST, 0.0, a0, v0, p0)
        beta = math.pi / tj
        alpha = jm * 0.5
        at_ = alpha * tj
        vt = alpha * (tj * tj * 0.5 - 2.0 / beta**2)
        pt = alpha * (-tj / beta**2 + tj**3 / 6.0)
        return self._add(index, t0 + tj, _POS, jm, a0 + at_, v0 + a0 * tj + vt,
                         p0 + v0 * tj + 0.5 * a0 * tj * tj + pt)  # fmt: skip

    def _decr(self, index: int, tj: float, jm: float) -> int:
        t0, _, _, a0, v0, p0 = self.seg[index - 1]
        if not tj > 0.0:
            return self._add(index, t0, _CONST, 0.0, a0, v0, p0)
        beta = math.pi / tj
        alpha = jm * 0.5
        at_ = alpha * tj
        vt = alpha * (tj * tj * 0.5 - 2.0 / beta**2)
        pt = alpha * (-tj / beta**2 + tj**3 / 6.0)
        a2t, v2t = jm * tj, jm * tj * tj
        p2t = alpha * (-2.0 * tj / beta**2 + (4.0 / 3.0) * tj**3)
        return self._add(index, t0 + tj, _NEG, jm, (a0 - at_) + a2t,
                         (v0 - vt) + (a0 - at_) * tj + v2t,
                         (p0 - pt) + (v0 - vt) * tj + 0.5 * (a0 - at_) * tj * tj + p2t)  # fmt: skip

    def _jerks(self, index: int, tj: float, jm: float, tcj: float) -> int:
        index = self._incr(index, tj, jm)
        index = self._const(index, tcj, jm)
        return self._decr(index, tj, jm)

    def _flat_from(self, first: int, last: int, source: int) -> None:
        t, _, _, _, v, p = self.seg[source]
        for i in range(first, last + 1):
            self.seg[i] = [t, _CONST, 0.0, 0.0, v, p]

    def _shift(self, first: int, last: int, dt: float, dp: float) -> None:
        for i in range(first, last + 1):
            self.seg[i][0] += dt
            self.seg[i][5] += dp

    def calculate_track(
        self, origin, destination, speed: float, accel: float, snap: float, jerk: float
    ) -> None:
        """A leg from `origin` to `destination` (east, north) at most `speed` m/s."""
        self.init()
        tx, ty = destination[0] - origin[0], destination[1] - origin[1]
        length = math.hypot(tx, ty)
        if length <= 0.0:
            return
        self.snap_max, self.jerk_max = snap, jerk
        self.vel_max, self.accel_max = abs(speed), abs(accel)
        if not (snap > 0 and jerk > 0 and self.accel_max > 0 and self.vel_max > 0):
            return
        self.track = (tx, ty)
        self.length = length
        self.unit = (tx / length, ty / length)
        self._add_segments(length)

    def _add_segments(self, length: float) -> None:
        jm, tj, t2, t4, t6 = _calculate_path(self.snap_max, self.jerk_max, 0.0, self.accel_max,
                                             self.vel_max, length * 0.5)  # fmt: skip
        n = self._jerks(1, tj, jm, t2)
        n = self._const(n, t4, 0.0)
        n = self._jerks(n, tj, -jm, t6)
        self.seg[_SEG_ACCEL_END][3] = 0.0
        for _ in range(7):
            n = self._const(n, 0.0, 0.0)
        v = self.seg[_SEG_SPEED_CHANGE_END][4]
        t15 = max(0.0, (length - 2.0 * self.seg[_SEG_SPEED_CHANGE_END][5]) / v) if v > 0 else 0.0
        n = self._const(n, t15, 0.0)
        n = self._jerks(n, tj, -jm, t6)
        n = self._const(n, t4, 0.0)
        n = self._jerks(n, tj, jm, t2)
        self.seg[_SEG_DECEL_END][3] = 0.0
        self.seg[_SEG_DECEL_END][4] = 0.0
        self.num_segs = n

    @property
    def _valid(self) -> bool:
        return self.num_segs == _SEGMENTS_MAX

    def _finish_decel(self, speed_end: float) -> None:
        """Segments 15-22 for a deceleration to `speed_end` and a cruise that fills the leg."""
        vm = self.seg[_SEG_CONST - 1][4]
        jm, tj, t2, t4, t6 = _calculate_path(self.snap_max, self.jerk_max, speed_end,
                                             self.accel_max, vm, self.length * 0.5)  # fmt: skip
        n = self._const(_SEG_CONST, 0.0, 0.0)
        n = self._jerks(n, tj, -jm, t6)
        n = self._const(n, t4, 0.0)
        self._jerks(n, tj, jm, t2)
        end = self.seg[_SEG_DECEL_END]
        end[3] = 0.0
        end[4] = max(0.0, end[4])
        dp = max(0.0, self.length - end[5])
        v = self.seg[_SEG_CONST][4]
        self._shift(_SEG_CONST, _SEG_DECEL_END, dp / v if v > 0 else 0.0, dp)

    def set_origin_speed_max(self, speed: float) -> float:
        """Start the leg at `speed` (at most its cruise speed); the speed used."""
        if not self._valid:
            return 0.0
        if self.seg[_SEG_INIT][4] == speed:
            return speed
        vm = self.seg[_SEG_ACCEL_END][4]
        speed = min(speed, vm)
        jm, tj, t2, t4, t6 = _calculate_path(self.snap_max, self.jerk_max, speed, self.accel_max,
                                             vm, self.length * 0.5)  # fmt: skip
        n = self._add(_SEG_INIT, 0.0, _CONST, 0.0, 0.0, speed, 0.0)
        n = self._jerks(n, tj, jm, t2)
        n = self._const(n, t4, 0.0)
        self._jerks(n, tj, -jm, t6)
        self.seg[_SEG_ACCEL_END][3] = 0.0
        dp = min(0.0, self.length * 0.5 - self.seg[_SEG_ACCEL_END][5])
        v = self.seg[_SEG_ACCEL_END][4]
        self._shift(_SEG_INIT, _SEG_ACCEL_END, dp / v if v > 0 else 0.0, dp)
        self._flat_from(_SEG_ACCEL_END + 1, _SEG_SPEED_CHANGE_END, _SEG_ACCEL_END)
        # The deceleration to a stop, as calculate_track builds it (v0 = 0).
        self._finish_decel(0.0)
        return speed

    def set_destination_speed_max(self, speed: float) -> None:
        """End the leg at `speed` instead of a stop."""
        if not self._valid or self.seg[_SEGMENTS_MAX - 1][4] == speed:
            return
        self._finish_decel(min(speed, self.seg[_SEG_CONST][4]))

    # -- flying --------------------------------------------------------------------------

    def time_end(self) -> float:
        return self.seg[_SEG_DECEL_END][0] if self._valid else 0.0

    def time_remaining(self) -> float:
        return self.seg[_SEG_DECEL_END][0] - self.time if self._valid else 0.0

    def time_accel_end(self) -> float:
        return self.seg[_SEG_ACCEL_END][0] if self._valid else 0.0

    def time_decel_start(self) -> float:
        return self.seg[_SEG_DECEL_START][0] if self._valid else 0.0

    def finished(self) -> bool:
        return self.time >= self.time_end() or self.position * self.position >= self.length**2

    def speed_along_track(self) -> float:
        # SCurve::get_speed_along_track: the leg's speed limit, not the speed it reaches.
        return self.vel_max

    def at_time(self, t: float) -> tuple[float, float, float]:
        """Acceleration, velocity and position along the leg at time `t`."""
        if not self._valid:
            return 0.0, 0.0, 0.0
        n = self.num_segs
        pnt = n
        for i in range(n - 1, -1, -1):
            if t < self.seg[i][0]:
                pnt = i
        if pnt == 0:
            t0, _, _, a0, v0, p0 = self.seg[0]
            kind, jm, tj = _CONST, 0.0, 0.0
        elif pnt == n:
            t0, _, _, a0, v0, p0 = self.seg[n - 1]
            kind, jm, tj = _CONST, 0.0, 0.0
        else:
            t0, _, _, a0, v0, p0 = self.seg[pnt - 1]
            kind, jm = int(self.seg[pnt][1]), self.seg[pnt][2]
            tj = self.seg[pnt][0] - t0
        _, a, v, p = _javp(kind, t - t0, tj, jm, a0, v0, p0)
        return a, v, max(0.0, p)

    def move(self, dt: float, target: list[float], *, to_end: bool = False) -> None:
        """Advance the leg's time by `dt` and add its position, velocity and acceleration to
        `target` = ``[pe, pn, ve, vn, ae, an]`` (`to_end`: relative to the destination, the
        previous leg's contribution)."""
        self.time = min(self.time + dt, self.time_end())
        self._add_at(self.time, target)
        _, _, p = self.at_time(self.time)
        self.position = p
        if to_end:
            target[0] -= self.track[0]
            target[1] -= self.track[1]

    def _add_at(self, t: float, target: list[float]) -> None:
        a, v, p = self.at_time(t)
        ux, uy = self.unit
        target[0] += ux * p
        target[1] += uy * p
        target[2] += ux * v
        target[3] += uy * v
        target[4] += ux * a
        target[5] += uy * a

    def advance_target_along_track(
        self, prev: SCurve, nxt: SCurve, wp_radius: float, accel_corner: float,
        fast_waypoint: bool, dt: float, target: list[float],
    ) -> bool:
        """``SCurve::advance_target_along_track``: move the target on this leg (and the end of
        the previous one, and the start of the next once the corner may begin); whether this
        leg is finished."""
        prev.move(dt, target, to_end=True)
        self.move(dt, target)
        finished = self.finished()
        remaining = self.time_remaining()
        if (
            fast_waypoint
            and nxt.time == 0.0
            and self.time >= self.time_decel_start()
            and remaining <= nxt.time_accel_end()
        ):
            turn = [-self.track[0], -self.track[1], 0.0, 0.0, 0.0, 0.0]
            self._add_at(self.time + remaining * 0.5, turn)
            nxt._add_at(remaining * 0.5, turn)
            speed_min = min(self.speed_along_track(), nxt.speed_along_track())
            if (
                math.hypot(turn[0], turn[1]) < wp_radius
                and math.hypot(turn[2], turn[3]) < speed_min
                and math.hypot(turn[4], turn[5]) < accel_corner
            ):
                nxt.move(dt, target)
        elif nxt.time > 0.0:
            nxt.move(dt, target)
            if nxt.time >= self.time_remaining():
                finished = True
        return finished
