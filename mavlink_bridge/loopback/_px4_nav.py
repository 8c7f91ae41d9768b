"""PX4's multicopter mission navigation and horizontal position control, for the loopback's
simulated PX4 (``profile="px4"``).

What the firmware does (PX4 v1.15.2): the navigator hands the flight task a triplet
(previous, current, next waypoint; next = current when the vehicle stops there: a hold time,
the last waypoint) and switches to the next item once the vehicle is within the acceptance
radius (param2, else ``NAV_ACC_RAD``). ``FlightTaskAuto`` (``tasks/Auto/FlightTaskAuto.cpp``)
feeds ``PositionSmoothing`` (``lib/motion_planning/PositionSmoothing.cpp``), which every step
asks for a velocity towards the target at the largest speed from which it can still slow to
the speed allowed in the corner (``computeXYSpeedFromWaypoints``: ``sqrt(MPC_XY_TRAJ_P *
MPC_ACC_HOR * acceptance radius * tan(alpha / 2))``, jerk ``MPC_JERK_AUTO``), and while the
trajectory is still turning towards a new target it aims at an L1 point 5 m down the new leg
(``_getL1Point``); one jerk-limited `VelocitySmoothing` per axis turns that velocity into the
position / velocity / acceleration setpoints. So PX4 flies through the acceptance circle,
switches, and swings out past the corner before it comes back to the next leg.

The position controller (``PositionControl.cpp``) tracks the setpoints: velocity = setpoint
velocity + ``MPC_XY_P`` * position error, acceleration = setpoint acceleration +
``MPC_XY_VEL_P_ACC`` * velocity error + integral (``MPC_XY_VEL_I_ACC``) - ``MPC_XY_VEL_D_ACC``
* the vehicle's acceleration. The airframe reaches the demanded acceleration after a first
order lag (attitude loop, `lag_s`) and feels SIH's linear drag (``SIH_KDV`` / ``SIH_MASS``:
1 N/(m/s) on 1 kg), which only the integral compensates: the vehicle falls behind in speed
and swings wider in turns than its setpoints.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

__all__ = ["PX4Nav", "PX4Params"]


# PX4 parameter -> PX4Params field (the same units).
_PARAM_NAMES = {"MPC_XY_CRUISE": "mpc_xy_cruise_m_s", "MPC_XY_VEL_MAX": "mpc_xy_vel_max_m_s",
                "MPC_ACC_HOR": "mpc_acc_hor_m_s2", "MPC_JERK_AUTO": "mpc_jerk_auto_m_s3",
                "MPC_XY_TRAJ_P": "mpc_xy_traj_p", "MPC_XY_ERR_MAX": "mpc_xy_err_max_m",
                "NAV_ACC_RAD": "nav_acc_rad_m", "MPC_XY_P": "mpc_xy_p",
                "MPC_XY_VEL_P_ACC": "mpc_xy_vel_p_acc", "MPC_XY_VEL_I_ACC": "mpc_xy_vel_i_acc",
                "MPC_XY_VEL_D_ACC": "mpc_xy_vel_d_acc"}  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class PX4Params:
    """The PX4 parameters the simulated navigator reads, with the firmware's defaults
    (v1.15.2; the recorded SITL tracks hold their ``MPC_*`` / ``NAV_ACC_RAD`` values).

    `from_params` takes the parameter table a vehicle exposes (``{"MPC_XY_CRUISE": 5.0,
    ...}``, PX4's own units: m, m/s, m/s/s)."""

    mpc_xy_cruise_m_s: float = 5.0
    mpc_xy_vel_max_m_s: float = 12.0
    mpc_acc_hor_m_s2: float = 3.0
    mpc_jerk_auto_m_s3: float = 4.0
    mpc_xy_traj_p: float = 0.5
    mpc_xy_err_max_m: float = 2.0
    nav_acc_rad_m: float = 2.0
    mpc_xy_p: float = 0.95
    mpc_xy_vel_p_acc: float = 1.8
    mpc_xy_vel_i_acc: float = 0.4
    mpc_xy_vel_d_acc: float = 0.2
    drag_per_s: float = 1.0  # SIH_KDV / SIH_MASS
    lag_s: float = 0.1  # the attitude loop's lag

    @classmethod
    def from_params(
        cls, params: Mapping[str, float], base: PX4Params | None = None
    ) -> PX4Params:
        """From PX4 parameter names; missing names keep the
        defaults, or the values of `base`."""
        values = {field: float(params[name]) for name, field in _PARAM_NAMES.items()
                  if name in params}  # fmt: skip
        if "SIH_KDV" in params:
            values["drag_per_s"] = float(params["SIH_KDV"]) / float(params.get("SIH_MASS", 1.0))
        return dataclasses.replace(base, **values) if base is not None else cls(**values)

    def to_params(self) -> dict[str, float]:
        """These values by PX4 parameter name (the inverse of `from_params`, without the
        SIH airframe's drag), e.g. a simulated vehicle's boot table."""
        return {name: getattr(self, field) for name, field in _PARAM_NAMES.items()}


class _Axis:
    """``VelocitySmoothing``: one axis of the jerk-limited trajectory (state j, a, v, x)."""

    __slots__ = (
        "a",
        "a0",
        "dir",
        "max_accel",
        "max_jerk",
        "max_vel",
        "t",
        "t1",
        "t2",
        "t3",
        "v",
        "v0",
        "vel_sp",
        "x",
        "x0",
    )  # fmt: skip

    def __init__(self) -> None:
        self.a = self.v = self.x = 0.0
        self.a0 = self.v0 = self.x0 = 0.0
        self.t = self.t1 = self.t2 = self.t3 = 0.0
        self.dir = 0
        self.vel_sp = 0.0
        self.max_jerk = self.max_accel = self.max_vel = 1.0

    def reset(self, a: float, v: float, x: float) -> None:
        self.a, self.v, self.x = a, v, x
        self.a0, self.v0, self.x0 = a, v, x
        self.t = self.t1 = self.t2 = self.t3 = 0.0

    def _sat_t1(self, a0: float, j: float, t1: float) -> float:
        at1 = a0 + j * t1
        if at1 > self.max_accel:
            return (self.max_accel - a0) / j
        if at1 < -self.max_accel:
            return (-self.max_accel - a0) / j
        return t1

    def _t1(self, a0: float, v3: float, j: float) -> float:
        delta = 2.0 * a0 * a0 + 4.0 * j * v3
        if delta < 0.0:
            return 0.0
        sq = math.sqrt(delta)
        tp, tm = (-a0 + 0.5 * sq) / j, (-a0 - 0.5 * sq) / j
        t1 = 0.0
        if tp >= 0.0 and a0 / j + tp >= 0.0:
            t1 = tp
        elif tm >= 0.0 and a0 / j + tm >= 0.0:
            t1 = tm
        return max(self._sat_t1(a0, j, t1), 0.0)

    def _t1_given(self, total: float, a0: float, v3: float, j: float) -> float:
        a = -j
        b = j * total - a0
        delta = total * total * j * j + 2.0 * total * a0 * j - a0 * a0 - 4.0 * j * v3
        if delta < 0.0:
            return 0.0
        sq = math.sqrt(delta)
        inv = 1.0 / (2.0 * a)
        tp, tm = max((-b + sq) * inv, 0.0), max((-b - sq) * inv, 0.0)
        t3p, t3m = a0 / j + tp, a0 / j + tm
        t1 = 0.0
        if tp >= 0.0 and t3p >= 0.0 and tp + t3p <= total:
            t1 = tp
        elif tm >= 0.0 and t3m >= 0.0 and tm + t3m <= total:
            t1 = tm
        return self._sat_t1(a0, j, t1)

    def _t2(self, t1: float, t3: float, a0: float, v3: float, j: float) -> float:
        den = a0 + j * t1
        if abs(den) <= 1.2e-7:
            return 0.0
        t2 = (-0.5 * t1 * t1 * j - t1 * t3 * j - t1 * a0 + 0.5 * t3 * t3 * j - t3 * a0 + v3) / den
        return max(t2, 0.0)

    def total_time(self) -> float:
        return self.t1 + self.t2 + self.t3

    def update_durations(self, vel_sp: float) -> None:
        self.vel_sp = max(-self.max_vel, min(self.max_vel, vel_sp))
        self.t = 0.0
        self.a0, self.v0, self.x0 = self.a, self.v, self.x
        # computeDirection: towards the setpoint from the speed reached when a goes to 0.
        v_zero = self.v
        if abs(self.a) > 1.2e-7:
            j0 = -math.copysign(self.max_jerk, self.a)
            tz = -self.a / j0
            v_zero = self.v + self.a * tz + 0.5 * j0 * tz * tz
        d = self.vel_sp - v_zero
        self.dir = (d > 0) - (d < 0)
        if self.dir == 0:
            self.dir = (self.a > 0) - (self.a < 0)
        self._minimize_time()

    def _minimize_time(self) -> None:
        j = self.dir * self.max_jerk
        dv = self.vel_sp - self.v
        if abs(j) > 1.2e-7:
            self.t1 = self._t1(self.a, dv, j)
            self.t3 = max(self.a / j + self.t1, 0.0)
            self.t2 = self._t2(self.t1, self.t3, self.a, dv, j)
        else:
            self.t1 = self.t2 = self.t3 = 0.0

    def durations_given_total(self, total: float) -> None:
        j = self.dir * self.max_jerk
        dv = self.vel_sp - self.v
        if abs(j) > 1.2e-7:
            self.t1 = self._t1_given(total, self.a, dv, j)
            self.t3 = max(self.a / j + self.t1, 0.0)
            self.t2 = max(total - self.t1 - self.t3, 0.0)
        else:
            self.t1 = self.t2 = self.t3 = 0.0

    def update_traj(self, dt: float, stretch: float) -> None:
        self.t += dt * stretch
        rem = self.t
        jm = self.max_jerk * self.dir
        a, v, x = self.a0, self.v0, self.x0
        t1 = min(rem, self.t1)
        a, v, x = _poly(jm, a, v, x, t1)
        rem -= t1
        if rem > 0.0:
            t2 = min(rem, self.t2)
            a, v, x = _poly(0.0, a, v, x, t2)
            rem -= t2
        if rem > 0.0:
            t3 = min(rem, self.t3)
            a, v, x = _poly(-jm, a, v, x, t3)
            rem -= t3
        if rem > 0.0:
            a, v, x = _poly(0.0, 0.0, v, x, rem)
        self.a, self.v, self.x = a, v, x


def _poly(j: float, a0: float, v0: float, x0: float, t: float) -> tuple[float, float, float]:
    return (a0 + j * t, v0 + a0 * t + 0.5 * j * t * t,
            x0 + v0 * t + 0.5 * a0 * t * t + j * t**3 / 6.0)  # fmt: skip


def _max_speed_from_distance(jerk: float, accel: float, distance: float, final: float) -> float:
    b = 4.0 * accel * accel / jerk
    c = -2.0 * accel * distance - final * final
    return max(0.5 * (-b + math.sqrt(max(b * b - 4.0 * c, 0.0))), final)


def _start_speed(start, target, nxt, exit_speed: float, *, accept_radius: float, accel: float,
                 jerk: float, max_speed: float, radius_scale: float) -> float:
    """``computeStartXYSpeedFromWaypoints`` (``TrajectoryConstraints.hpp``, horizontal)."""
    d_next = math.hypot(target[0] - nxt[0], target[1] - nxt[1])
    at_target = 0.0
    if d_next > 0.001 and not d_next < accept_radius:
        a = _unit(target[0] - start[0], target[1] - start[1])
        b = _unit(target[0] - nxt[0], target[1] - nxt[1])
        alpha = math.acos(max(-1.0, min(1.0, a[0] * b[0] + a[1] * b[1])))
        alpha = max(0.0, min(math.pi - 1.2e-7, alpha))
        # computeMaxSpeedInWaypoint: the speed of a circle tangent to both legs at the
        # acceptance radius, at radius_scale * accel.
        turn = math.sqrt(max(radius_scale * accel * accept_radius * math.tan(alpha / 2.0), 0.0))
        at_target = min(turn, exit_speed, max_speed)
    dist = math.hypot(start[0] - target[0], start[1] - target[1])
    return min(max_speed, _max_speed_from_distance(jerk, accel, dist, at_target))


def xy_speed_from_waypoints(points, *, accept_radius: float, accel: float, jerk: float,
                            max_speed: float, radius_scale: float) -> float:
    """``computeXYSpeedFromWaypoints<N>``: the largest speed at ``points[0]`` from which the
    vehicle can still slow to the speed allowed at each following waypoint."""
    n = len(points)
    speed = 0.0
    for i in range(n - 2, -1, -1):
        speed = _start_speed(points[i], points[i + 1], points[min(i + 2, n - 1)], speed,
                             accept_radius=accept_radius, accel=accel, jerk=jerk,
                             max_speed=max_speed, radius_scale=radius_scale)  # fmt: skip
    return speed


def _unit(x: float, y: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    return (x / n, y / n) if n > 1e-9 else (0.0, 0.0)


class PX4Nav:
    """FlightTaskAuto + PositionSmoothing + PositionControl, horizontally (see the module
    docstring). Positions are ``(east, north)`` metres."""

    def __init__(self, params: PX4Params) -> None:
        self.p = params
        self.axes = (_Axis(), _Axis())
        self.active = False
        self.cruise = params.mpc_xy_cruise_m_s
        self.cruise_m_s = params.mpc_xy_cruise_m_s  # the speed before any DO_CHANGE_SPEED
        self.radius = params.nav_acc_rad_m
        self.prev = self.target = self.next = (0.0, 0.0)
        self.triplet = (self.prev, self.target, self.next)
        self.closest = (0.0, 0.0)
        self.state = "none"
        self.max_speed_previous = 0.0
        self.vel_int = [0.0, 0.0]
        self.accel = [0.0, 0.0]
        self.vel_dot = [0.0, 0.0]  # the vehicle's acceleration (for the D term)

    def start(self, pos, vel) -> None:
        """Reset the trajectory to the vehicle's state (entering mission flight)."""
        for i, axis in enumerate(self.axes):
            axis.reset(0.0, vel[i], pos[i])
        self.vel_int = [0.0, 0.0]
        self.accel = [0.0, 0.0]
        self.vel_dot = [0.0, 0.0]
        self.active = True

    def set_triplet(self, prev, target, nxt, radius: float, cruise: float, pos) -> None:
        """A new navigator triplet (previous, current, next waypoint)."""
        self.radius = radius
        self.cruise = min(cruise, self.p.mpc_xy_vel_max_m_s)
        self.triplet = (prev, target, nxt)
        self._internal_waypoints(self._state(pos), pos)

    def _state(self, pos) -> str:
        """``FlightTaskAuto::_getCurrentState``: where the vehicle is against the triplet."""
        prev, target, _ = self.triplet
        ux, uy = _unit(target[0] - prev[0], target[1] - prev[1])
        from_prev = (pos[0] - prev[0], pos[1] - prev[1])
        along = from_prev[0] * ux + from_prev[1] * uy
        self.closest = (prev[0] + ux * along, prev[1] + uy * along)
        if ux == 0.0 and uy == 0.0:
            return "none"
        if ux * (target[0] - pos[0]) + uy * (target[1] - pos[1]) < 0.0:
            return "target_behind"
        if along < 0.0 and math.hypot(*from_prev) > self.radius:
            return "previous_infront"
        if math.hypot(pos[0] - self.closest[0], pos[1] - self.closest[1]) > self.radius:
            return "offtrack"
        return "none"

    def _internal_waypoints(self, state: str, pos) -> None:
        """``_updateInternalWaypoints``: fly straight to the target when it is behind, to the
        previous waypoint when that is still ahead, back to the track when off it."""
        prev, target, nxt = self.triplet
        here = (pos[0], pos[1])
        if state == "target_behind":
            self.prev, self.target, self.next = here, target, nxt
        elif state == "previous_infront":
            self.prev, self.target, self.next = here, prev, target
        elif state == "offtrack":
            self.prev, self.target, self.next = here, self.closest, target
        else:
            self.prev, self.target, self.next = prev, target, nxt
        self.state = state

    # -- PositionSmoothing --------------------------------------------------------------

    def _traj_pos(self) -> tuple[float, float]:
        return (self.axes[0].x, self.axes[1].x)

    def _is_turning(self) -> bool:
        vx, vy = self.axes[0].v, self.axes[1].v
        px, py = self._traj_pos()
        to = (self.target[0] - px, self.target[1] - py)
        u = _unit(vx, vy)
        w = _unit(*to)
        return (math.hypot(vx, vy) > 0.2 and u[0] * w[0] + u[1] * w[1] < 0.98
                and math.hypot(*to) > self.radius)  # fmt: skip

    def _max_xy_speed(self) -> float:
        p = self.p
        return xy_speed_from_waypoints(
            (self._traj_pos(), self.target, self.next), accept_radius=self.radius,
            accel=p.mpc_acc_hor_m_s2, jerk=p.mpc_jerk_auto_m_s3, max_speed=self.cruise,
            radius_scale=p.mpc_xy_traj_p,
        )  # fmt: skip

    def _crossing_point(self) -> tuple[float, float]:
        if not self._is_turning():
            return self.target
        px, py = self._traj_pos()
        ux, uy = _unit(self.target[0] - self.prev[0], self.target[1] - self.prev[1])
        along = (px - self.prev[0]) * ux + (py - self.prev[1]) * uy
        cx, cy = self.prev[0] + ux * along, self.prev[1] + uy * along
        cross = math.hypot(cx - px, cy - py)
        l1 = max(self.radius, 5.0)
        ahead = math.sqrt(l1 * l1 - cross * cross) if l1 > cross else 0.0
        return (cx + ahead * ux, cy + ahead * uy)

    def update(self, dt: float, pos: list[float], vel: list[float]) -> None:
        """One step: setpoints from the trajectory, then the vehicle (in place)."""
        p = self.p
        state = self._state(pos)
        if state != self.state or state == "offtrack":
            self._internal_waypoints(state, pos)
        for axis in self.axes:
            axis.max_jerk = p.mpc_jerk_auto_m_s3
            axis.max_accel = p.mpc_acc_hor_m_s2
            axis.max_vel = p.mpc_xy_vel_max_m_s
        # _generateVelocitySetpoint
        px, py = self._traj_pos()
        cross = self._crossing_point()
        ux, uy = _unit(cross[0] - px, cross[1] - py)
        speed = self._max_xy_speed()
        if self._is_turning():
            speed = min(self.max_speed_previous, speed)
        else:
            self.max_speed_previous = speed
        vsp = (ux * speed, uy * speed)
        # _generateTrajectory: slow the trajectory when the vehicle lags behind it.
        ex, ey = px - pos[0], py - pos[1]
        tvx, tvy = self.axes[0].v, self.axes[1].v
        stretch = 1.0
        if p.mpc_xy_err_max_m > 1.2e-7 and ex * tvx + ey * tvy >= 0:
            stretch = 1.0 - max(0.0, min(math.hypot(ex, ey) / p.mpc_xy_err_max_m, 1.0))
        for axis in self.axes:
            axis.update_traj(dt, stretch)
        sp = [(a.x, a.v, a.a) for a in self.axes]
        for i, axis in enumerate(self.axes):
            axis.update_durations(vsp[i])
        longest = max(range(2), key=lambda i: self.axes[i].total_time())
        total = self.axes[longest].total_time()
        if total > 1.2e-7:
            for i, axis in enumerate(self.axes):
                if i != longest and axis.total_time() < total:
                    axis.durations_given_total(total)
        # PositionControl and the airframe.
        vel_sp = [sp[i][1] + p.mpc_xy_p * (sp[i][0] - pos[i]) for i in (0, 1)]
        norm = math.hypot(*vel_sp)
        if norm > p.mpc_xy_vel_max_m_s:
            vel_sp = [v * p.mpc_xy_vel_max_m_s / norm for v in vel_sp]
        for i in (0, 1):
            err = vel_sp[i] - vel[i]
            acc_sp = sp[i][2] + p.mpc_xy_vel_p_acc * err + self.vel_int[i] \
                - p.mpc_xy_vel_d_acc * self.vel_dot[i]
            self.vel_int[i] += err * p.mpc_xy_vel_i_acc * dt
            self.accel[i] += (acc_sp - self.accel[i]) * min(dt / p.lag_s, 1.0)
            self.vel_dot[i] = self.accel[i] - p.drag_per_s * vel[i]
            vel[i] += self.vel_dot[i] * dt
            pos[i] += vel[i] * dt
