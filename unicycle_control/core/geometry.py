"""Planar pose helpers shared by the nodes and the offline simulation, so
both do the same floating-point operations (lockstep equality to 1e-9).

The pose functions take floats or numpy arrays (one pose per element).
Time conversions between float seconds and integer nanoseconds (as message
stamps carry them) are :func:`seconds_to_ns` and :func:`ns_to_seconds`.
"""
from __future__ import annotations

import math

from .numeric import atan2, cos_sin


def yaw_to_quaternion(psi):
    """(x, y, z, w) of the rotation by ``psi`` [rad] about z."""
    c, s = cos_sin(0.5 * psi)
    return (0.0, 0.0, s, c)


def quaternion_to_yaw(x, y, z, w):
    """Yaw [rad] of a unit quaternion (ZYX convention)."""
    return atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_is_unit(x: float, y: float, z: float, w: float, tol: float = 1e-3) -> bool:
    """True when the quaternion is finite and its norm is 1 within ``tol``."""
    n2 = x * x + y * y + z * z + w * w
    return math.isfinite(n2) and abs(n2 - 1.0) <= 2.0 * tol


def base_from_h(xh, yh, psi, a):
    """Position of the wheel-axis midpoint B (base_link) from point h."""
    c, s = cos_sin(psi)
    return xh - a * c, yh - a * s


def h_from_base(xb, yb, psi, a, cos_sin_psi=None):
    """Position of point h, ``a`` metres ahead of B along the heading
    (``cos_sin_psi``: (cos psi, sin psi) if already computed)."""
    c, s = cos_sin(psi) if cos_sin_psi is None else cos_sin_psi
    return xb + a * c, yb + a * s


def base_velocity(c, s, vx, vy, a):
    """(u, w) of a base with heading (cos psi, sin psi) = (c, s) whose point h
    moves at (vx, vy): the inverse of eq. 1's kinematics of h,
    u = vx c + vy s, w = (-vx s + vy c) / a (eq. 7's A^-1(psi); floats or arrays)."""
    return c * vx + s * vy, (-s * vx + c * vy) / a


def seconds_to_ns(seconds: float) -> int:
    """Float seconds as integer nanoseconds, rounded to the nearest (the one conversion used everywhere)."""
    return int(round(seconds * 1e9))


def period_ns(period: float) -> int:
    """The control period [s] in integer nanoseconds."""
    return seconds_to_ns(period)


def step_time_ns(k: int, period: float) -> int:
    """Time of control step ``k`` in integer nanoseconds (as message stamps carry it)."""
    return k * period_ns(period)


def ns_to_seconds(ns: int) -> float:
    """Seconds as a float from integer nanoseconds (the one conversion used everywhere)."""
    return ns / 1e9
