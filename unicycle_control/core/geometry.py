"""Planar pose helpers shared by the nodes and the offline simulation, so
both do the same floating-point operations (lockstep equality to 1e-9)."""
from __future__ import annotations

import math


def yaw_to_quaternion(psi: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of the rotation by ``psi`` [rad] about z."""
    return (0.0, 0.0, math.sin(0.5 * psi), math.cos(0.5 * psi))


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw [rad] of a unit quaternion (ZYX convention)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_is_unit(x: float, y: float, z: float, w: float, tol: float = 1e-3) -> bool:
    """True when the quaternion is finite and its norm is 1 within ``tol``."""
    n2 = x * x + y * y + z * z + w * w
    return math.isfinite(n2) and abs(n2 - 1.0) <= 2.0 * tol


def base_from_h(xh: float, yh: float, psi: float, a: float) -> tuple[float, float]:
    """Position of the wheel-axis midpoint B (base_link) from point h."""
    return xh - a * math.cos(psi), yh - a * math.sin(psi)


def h_from_base(xb: float, yb: float, psi: float, a: float) -> tuple[float, float]:
    """Position of point h, ``a`` metres ahead of B along the heading."""
    return xb + a * math.cos(psi), yb + a * math.sin(psi)


def step_time_ns(k: int, period: float) -> int:
    """Time of control step ``k`` in integer nanoseconds (as message stamps carry it)."""
    return k * period_ns(period)


def period_ns(period: float) -> int:
    """The control period in integer nanoseconds."""
    return int(round(period * 1e9))


def ns_to_seconds(ns: int) -> float:
    """Seconds as a float from integer nanoseconds (the one conversion used everywhere)."""
    return ns / 1e9
