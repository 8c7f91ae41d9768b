"""Guidance and point-mass dynamics of the simulated multicopter, without any mission logic.

`loopback.flight.FlightSimulator` decides what to fly (the item, the phase, when an item
is reached); the functions here decide how: the velocity that tracks a segment and brakes for
the next corner, the speed allowed through a corner, and one integration step of a point mass
with a first-order velocity loop and acceleration, speed and climb limits. Positions and
velocities are ``[east, north, up]`` lists in metres and m/s from home.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from mavlink_bridge.loopback.flight import FlightParams

VELOCITY_TAU_S = 0.25  # time constant of the simulated velocity loop


@dataclass
class NavTarget:
    """The navigation goal of the item being executed, in the local frame."""

    kind: str  # "takeoff", "waypoint", "land", "loiter", "rtl"
    seq: int
    east: float
    north: float
    up: float
    radius: float
    hold_s: float
    from_east: float
    from_north: float
    v_end: float = 0.0  # speed allowed on arrival (corner speed; 0 = stop)


def at_xy(pos: Sequence[float], target: NavTarget, radius: float) -> bool:
    """Whether `pos` is within `radius` of `target` horizontally."""
    return math.hypot(target.east - pos[0], target.north - pos[1]) <= radius


def vertical_speed(params: FlightParams, error_up: float) -> float:
    """Climb (+) or descent (-) rate towards an altitude `error_up` metres away."""
    v = error_up * 1.5  # proportional approach to the target altitude
    return max(-params.descent_rate_m_s, min(params.climb_rate_m_s, v))


def hold_velocity(pos: Sequence[float], target: NavTarget, speed: float) -> tuple[float, float]:
    """Horizontal velocity straight at the target, at most `speed`."""
    vx = (target.east - pos[0]) * 1.5
    vy = (target.north - pos[1]) * 1.5
    norm = math.hypot(vx, vy)
    if norm > speed:
        vx, vy = vx * speed / norm, vy * speed / norm
    return (vx, vy)


def corner_speed(
    target: NavTarget, following: tuple[float, float], speed: float, max_accel_m_s2: float
) -> float:
    """Speed allowed when reaching waypoint `target` on the way to `following` (east, north):
    the cruise `speed` for a straight line, less for sharper turns, 0 for a reversal."""
    ax, ay = target.east - target.from_east, target.north - target.from_north
    bx, by = following[0] - target.east, following[1] - target.north
    la, lb = math.hypot(ax, ay), math.hypot(bx, by)
    if la < 1e-6 or lb < 1e-6:
        return 0.0
    cos_turn = (ax * bx + ay * by) / (la * lb)
    allowed = speed * (1.0 + cos_turn) / 2.0
    if cos_turn < math.cos(math.radians(10)):
        # A point mass at speed v needs about v^2 / a to turn; keep that inside the
        # acceptance radius so the flown corner stays near the planned one.
        radius = max(target.radius, 0.1)
        allowed = min(allowed, 0.7 * math.sqrt(max_accel_m_s2 * radius))
    return allowed


def track_velocity(
    params: FlightParams,
    pos: Sequence[float],
    vel: Sequence[float],
    target: NavTarget,
    speed: float,
) -> tuple[float, float]:
    """Horizontal velocity along the segment ``from -> target`` with cross-track correction,
    braking so that it arrives at the target's corner speed."""
    e, n = pos[0], pos[1]
    sx, sy = target.east - target.from_east, target.north - target.from_north
    seg = math.hypot(sx, sy)
    if seg < 1e-6:
        return hold_velocity(pos, target, speed)
    tx, ty = sx / seg, sy / seg
    # Along-track distance left and signed cross-track error.
    rx, ry = e - target.from_east, n - target.from_north
    along = rx * tx + ry * ty
    cross = -rx * ty + ry * tx
    remaining = max(seg - along, 0.0)
    # Brake so the speed is down to the corner speed where the vehicle switches (the edge
    # of the acceptance radius), allowing for the velocity loop's lag; 70 % of the
    # acceleration limit leaves the loop room to follow.
    v_end = target.v_end
    brake = 0.7 * params.max_accel_m_s2
    to_switch = max(remaining - (target.radius if v_end > 0 else 0.0), 0.0)
    current = math.hypot(vel[0], vel[1])
    to_switch = max(to_switch - current * VELOCITY_TAU_S, 0.0)
    cruise = min(speed, math.sqrt(v_end * v_end + 2.0 * brake * to_switch))
    if remaining <= 1e-3 and v_end == 0.0:
        return hold_velocity(pos, target, speed)
    if along > seg:
        # Overshot: come back to the waypoint.
        return hold_velocity(pos, target, speed)
    k_cross = 1.5  # 1/s: cross-track errors decay with ~0.7 s time constant
    vx = tx * cruise - (-ty) * cross * k_cross
    vy = ty * cruise - tx * cross * k_cross
    norm = math.hypot(vx, vy)
    limit = max(cruise, 0.3)
    if norm > limit:
        vx, vy = vx * limit / norm, vy * limit / norm
    return (vx, vy)


def integrate(
    params: FlightParams,
    pos: list[float],
    vel: list[float],
    dt: float,
    vel_xy: tuple[float, float],
    vel_up: float,
    *,
    armed: bool,
) -> None:
    """Advance `pos` and `vel` (in place) by `dt` towards the commanded velocity."""
    tau = VELOCITY_TAU_S
    ax = (vel_xy[0] - vel[0]) / tau
    ay = (vel_xy[1] - vel[1]) / tau
    a = math.hypot(ax, ay)
    if a > params.max_accel_m_s2:
        ax, ay = ax * params.max_accel_m_s2 / a, ay * params.max_accel_m_s2 / a
    vel[0] += ax * dt
    vel[1] += ay * dt
    speed = math.hypot(vel[0], vel[1])
    if speed > params.max_speed_m_s:
        vel[0] *= params.max_speed_m_s / speed
        vel[1] *= params.max_speed_m_s / speed
    pos[0] += vel[0] * dt
    pos[1] += vel[1] * dt
    integrate_vertical(params, pos, vel, dt, vel_up, armed=armed)


def integrate_vertical(
    params: FlightParams, pos: list[float], vel: list[float], dt: float, vel_up: float,
    *, armed: bool,
) -> None:
    """The vertical part of `integrate` (for navigators that move the vehicle horizontally
    themselves)."""
    tau = VELOCITY_TAU_S
    az_limit = 2.0 * params.max_accel_m_s2
    az = max(-az_limit, min(az_limit, (vel_up - vel[2]) / tau))
    vel[2] += az * dt
    vel[2] = max(-params.descent_rate_m_s * 1.2, min(params.climb_rate_m_s * 1.2, vel[2]))
    pos[2] += vel[2] * dt
    if pos[2] <= 0.0:
        pos[2] = 0.0
        vel[2] = max(vel[2], 0.0)
        if not armed:
            vel[:] = [0.0, 0.0, 0.0]
