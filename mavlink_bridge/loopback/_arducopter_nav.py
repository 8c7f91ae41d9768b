"""ArduCopter's waypoint navigator and horizontal position controller, for the loopback's
simulated ArduCopter (``profile="ardupilot"``).

What the firmware does (ArduCopter 4.7.0-dev, ``libraries/AC_WPNav/AC_WPNav.cpp``,
``ArduCopter/mode_auto.cpp``): each waypoint is a straight S-curve leg (`SCurve`) from the
previous destination. A waypoint without a hold time whose next navigation command is a
waypoint is "fast": the next leg is built at once, and its profile starts while this one
decelerates, as soon as the mid point of the blended turn lies within ``WPNAV_RADIUS`` of the
corner and its speed and acceleration are below the leg speed and the corner acceleration
(``2 * WPNAV_ACCEL`` when ``WPNAV_ACCEL_C`` is 0). The two profiles add up to a corner
rounded on the inside; a fast waypoint is reached when the leg's profile is finished. A
waypoint with a hold (or before a land) is flown to a stop and reached once the profile is
finished and the vehicle is within ``WPNAV_RADIUS``. The S-curve's jerk is ``WPNAV_JERK``
and its snap ``jerk * pi / (2 * ATC_INPUT_TC) / 2`` (``calc_scurve_jerk_and_snap``).

The vehicle follows the moving target with ArduCopter's position controller, reduced to its
gains: velocity = target velocity + ``PSC_POSXY_P`` * position error, acceleration = target
acceleration + ``PSC_VELXY_P`` * velocity error, and the acceleration the airframe reaches
follows the demanded one with a first-order lag (the attitude loop: `lag_s`). The track time
scalar (``_track_dt_scalar``: the target slows when the vehicle falls behind) is kept.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

from mavlink_bridge.loopback._scurve import SCurve

__all__ = ["ArduCopterNav", "ArduCopterParams"]


# ArduPilot parameter -> (ArduCopterParams field, factor to its SI unit).
_PARAM_UNITS = {"WPNAV_SPEED": ("wpnav_speed_m_s", 0.01), "WPNAV_RADIUS": ("wpnav_radius_m", 0.01),
                "WPNAV_ACCEL": ("wpnav_accel_m_s2", 0.01),
                "WPNAV_ACCEL_C": ("wpnav_accel_c_m_s2", 0.01),
                "WPNAV_JERK": ("wpnav_jerk_m_s3", 1.0), "PSC_POSXY_P": ("psc_posxy_p", 1.0),
                "PSC_VELXY_P": ("psc_velxy_p", 1.0),
                "PSC_VELXY_I": ("psc_velxy_i", 1.0), "PSC_VELXY_D": ("psc_velxy_d", 1.0),
                "PSC_VELXY_FLTE": ("psc_velxy_filt_hz", 1.0),
                "ATC_INPUT_TC": ("atc_input_tc_s", 1.0),
                "ANGLE_MAX": ("angle_max_deg", 0.01)}  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class ArduCopterParams:
    """The ArduCopter parameters the simulated navigator reads, with the firmware's defaults
    (ArduCopter 4.7.0-dev; the recorded SITL tracks hold ``WPNAV_*`` / ``PSC_*`` values).

    `from_params` takes the parameter table a vehicle exposes (``{"WPNAV_RADIUS": 200.0,
    ...}``, ArduPilot's own units: cm, cm/s, cm/s/s).
    """

    wpnav_speed_m_s: float = 10.0  # WPNAV_SPEED 1000 cm/s
    wpnav_radius_m: float = 2.0  # WPNAV_RADIUS 200 cm
    wpnav_accel_m_s2: float = 2.5  # WPNAV_ACCEL 250 cm/s/s
    wpnav_accel_c_m_s2: float = 0.0  # WPNAV_ACCEL_C (0: twice WPNAV_ACCEL)
    wpnav_jerk_m_s3: float = 1.0  # WPNAV_JERK
    psc_posxy_p: float = 1.0
    psc_velxy_p: float = 2.0
    psc_velxy_i: float = 1.0
    psc_velxy_d: float = 0.25
    psc_velxy_filt_hz: float = 5.0  # PSC_VELXY_FLTE, and PSC_VELXY_FLTD for the D term
    atc_input_tc_s: float = 0.15  # ATC_INPUT_TC
    angle_max_deg: float = 30.0  # ANGLE_MAX 3000 cdeg
    # The attitude loop as two first-order lags (input shaping, ATC_INPUT_TC 0.15 s, and the
    # angle loop, 1 / ATC_ANG_RLL_P 4.5 = 0.22 s): fitted to the recorded SITL corners, 0.2 s
    # each (the best of a Nelder-Mead search over both, bench/results/sitl_vs_loopback.json).
    lag_s: float = 0.2
    lag2_s: float = 0.2
    # SITL's default frame (libraries/SITL/SIM_Frame.cpp, 3 kg, momentum drag coefficient
    # 0.2 on 0.385 m^2 of disc, 45 degrees at 15.08 m/s): momentum drag 0.249 v and body
    # drag 0.0333 v^2 (m/s/s) at hover thrust.
    drag_per_s: float = 0.249
    drag_per_m: float = 0.0333

    @classmethod
    def from_params(
        cls, params: Mapping[str, float], base: ArduCopterParams | None = None
    ) -> ArduCopterParams:
        """From ArduPilot parameter names and units; missing names keep the
        defaults, or the values of `base`."""
        values = {field: float(params[name]) * k for name, (field, k) in _PARAM_UNITS.items()
                  if name in params}  # fmt: skip
        return dataclasses.replace(base, **values) if base is not None else cls(**values)

    def to_params(self) -> dict[str, float]:
        """These values by ArduPilot parameter name, in its units (cm, cm/s, cdeg): the
        inverse of `from_params`, e.g. a simulated vehicle's boot table."""
        return {name: getattr(self, field) / k for name, (field, k) in _PARAM_UNITS.items()}

    @property
    def accel_max_m_s2(self) -> float:
        """The horizontal acceleration at ANGLE_MAX: g * tan(angle_max_deg)."""
        return 9.80665 * math.tan(math.radians(self.angle_max_deg))

    @property
    def radius_m(self) -> float:
        return max(self.wpnav_radius_m, 0.05)  # WPNAV_WP_RADIUS_MIN_CM 5

    @property
    def corner_accel_m_s2(self) -> float:
        if self.wpnav_accel_c_m_s2 > 0:
            return self.wpnav_accel_c_m_s2
        return 2.0 * self.wpnav_accel_m_s2

    @property
    def jerk_m_s3(self) -> float:
        return self.wpnav_jerk_m_s3 if self.wpnav_jerk_m_s3 > 0 else self.wpnav_accel_m_s2

    @property
    def snap_m_s4(self) -> float:
        # calc_scurve_jerk_and_snap; the roll/pitch acceleration limit (ATC_ACCEL_R/P_MAX
        # 110000 cd/s/s * g) is far above this at the default jerk.
        return self.jerk_m_s3 * math.pi / (2.0 * max(self.atc_input_tc_s, 0.1)) * 0.5


class ArduCopterNav:
    """AC_WPNav's straight-leg navigator and the vehicle's horizontal response.

    Positions are ``(east, north)`` metres; `update` advances the target and the vehicle."""

    def __init__(self, params: ArduCopterParams, speed_m_s: float) -> None:
        self.p = params
        self.speed = speed_m_s
        self.cruise_m_s = speed_m_s
        self.prev, self.this, self.next = SCurve(), SCurve(), SCurve()
        self.origin = (0.0, 0.0)
        self.destination = (0.0, 0.0)
        self.fast = False
        self.reached = True
        self.active = False
        self.track_scalar = 1.0
        self.accel = [0.0, 0.0]  # the airframe's horizontal acceleration (lagged)
        self.accel1 = [0.0, 0.0]  # after the first lag stage
        self.error = [0.0, 0.0]  # the velocity PID's filtered error, derivative, integrator
        self.derivative = [0.0, 0.0]
        self.integrator = [0.0, 0.0]
        self.target = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

    def _leg(self, origin, destination) -> SCurve:
        leg = SCurve()
        leg.calculate_track(origin, destination, self.speed, self.p.wpnav_accel_m_s2,
                            self.p.snap_m_s4, self.p.jerk_m_s3)  # fmt: skip
        return leg

    def init(self, stop_point: tuple[float, float]) -> None:
        """``wp_and_spline_init``: origin and destination at the vehicle's stopping point."""
        self.prev.init()
        self.this.init()
        self.next.init()
        self.track_scalar = 1.0
        self.reached = True
        self.fast = False
        self.origin = self.destination = stop_point
        self.active = True

    def set_destination(self, destination, stop_point) -> None:
        """``set_wp_destination``: fly from the previous destination to `destination`."""
        if not self.active or not self.reached:
            self.init(stop_point)
        self.prev = self.this
        self.origin = self.destination
        self.destination = destination
        if self.fast and not self.next.finished():
            self.this = self.next
        else:
            self.this = self._leg(self.origin, destination)
        self.next = SCurve()
        self.fast = False
        self.reached = False

    def set_destination_next(self, destination) -> None:
        """``set_wp_destination_next``: the corner at the current destination is flown through."""
        self.next = self._leg(self.destination, destination)
        self.fast = True

    def stop_point(self, pos, vel) -> tuple[float, float]:
        """Where the vehicle would stop braking at ``WPNAV_ACCEL`` (``get_stopping_point``)."""
        speed = math.hypot(vel[0], vel[1])
        if speed < 1e-6:
            return (pos[0], pos[1])
        kp, accel = self.p.psc_posxy_p, self.p.wpnav_accel_m_s2
        linear_v = accel / kp
        if speed < linear_v:
            dist = speed / kp
        else:
            dist = accel / (2.0 * kp * kp) + speed * speed / (2.0 * accel)
        return (pos[0] + vel[0] / speed * dist, pos[1] + vel[1] / speed * dist)

    def update(self, dt: float, pos: list[float], vel: list[float]) -> None:
        """Advance the target by `dt` and the vehicle's horizontal `pos` / `vel` (in place)."""
        p = self.p
        t = self.target
        # _track_dt_scalar: slow the target when the vehicle cannot keep up.
        scalar = 1.0
        tv = math.hypot(t[2], t[3])
        if tv > 0.0:
            ux, uy = t[2] / tv, t[3] / tv
            err = (t[0] - pos[0]) * ux + (t[1] - pos[1]) * uy
            along = vel[0] * ux + vel[1] * uy
            scalar = min(max(0.05 + (along - p.psc_posxy_p * err) / tv, 0.0), 1.0)
        tc = 0.01 * p.wpnav_accel_m_s2 * 100.0 / p.jerk_m_s3
        self.track_scalar += (scalar - self.track_scalar) * (dt / tc)
        target = [self.origin[0], self.origin[1], 0.0, 0.0, 0.0, 0.0]
        finished = self.this.advance_target_along_track(
            self.prev, self.next, p.radius_m, p.corner_accel_m_s2, self.fast,
            self.track_scalar * dt, target,
        )
        self.target = target
        if not self.reached and finished:
            if self.fast:
                self.reached = True
            else:
                d = math.hypot(pos[0] - self.destination[0], pos[1] - self.destination[1])
                self.reached = d <= p.radius_m
        # Position controller (P on position; PID on velocity, AC_PID_2D: filtered error and
        # derivative; feed-forward of both), the airframe's lag on the demanded acceleration
        # and its drag.
        alpha = min(dt / (dt + 1.0 / (2.0 * math.pi * p.psc_velxy_filt_hz)), 1.0)
        drag = p.drag_per_s + p.drag_per_m * math.hypot(vel[0], vel[1])
        a_cmd = [0.0, 0.0]
        for i in (0, 1):
            v_cmd = target[2 + i] + p.psc_posxy_p * (target[i] - pos[i])
            last = self.error[i]
            self.error[i] += (v_cmd - vel[i] - self.error[i]) * alpha
            self.derivative[i] += ((self.error[i] - last) / dt - self.derivative[i]) * alpha
            self.integrator[i] += self.error[i] * p.psc_velxy_i * dt
            self.integrator[i] = max(-10.0, min(10.0, self.integrator[i]))  # IMAX 1000 cm/s/s
            a_cmd[i] = (target[4 + i] + p.psc_velxy_p * self.error[i] + self.integrator[i]
                        + p.psc_velxy_d * self.derivative[i])  # fmt: skip
        # limit_accel_xy: the lean angle limit (ANGLE_MAX) bounds the horizontal acceleration.
        norm = math.hypot(a_cmd[0], a_cmd[1])
        if norm > p.accel_max_m_s2:
            a_cmd = [a * p.accel_max_m_s2 / norm for a in a_cmd]
        for i in (0, 1):
            self.accel1[i] += (a_cmd[i] - self.accel1[i]) * min(dt / p.lag_s, 1.0)
            self.accel[i] += (self.accel1[i] - self.accel[i]) * min(dt / p.lag2_s, 1.0)
            vel[i] += (self.accel[i] - drag * vel[i]) * dt
            pos[i] += vel[i] * dt
