"""Velocity and acceleration limits of a robot: the one :class:`Limits`
class the plants apply to themselves and the controllers' output stage
applies to its command.

The output stage (:func:`limit_command`) is applied after the control law
(the kinematic controller's eq. 7 or the compensator's eq. 10/11), in one
place, in this order::

    1. velocity:      u <- clip(u, -u_max, u_max),  w <- clip(w, -w_max, w_max)
    2. acceleration:  u <- clip(u, p_u - du_max dt, p_u + du_max dt)
                      w <- clip(w, p_w - dw_max dt, p_w + dw_max dt)

where (p_u, p_w) is the previous output (u_prev, w_prev) clipped to the
velocity limits and dt [s] the time since it. The result is always finite,
within the velocity limits (both bounds of step 2 straddle a value within
them), and within the acceleration limits of the previous output whenever
that was within the velocity limits; a lowered velocity limit holds from
the next command, the step down to it the only one beyond du_max. A
non-finite command or previous output is a fault
(:class:`~unicycle_control.core.numeric.NonFiniteError`), never limited
into a command. The two components are limited independently, as the
reference model's plant does (a limited command can therefore turn on a
different curvature than asked).

:func:`transient_floor` bounds from below what any controller within the
limits can reach from rest (the IAE of the start).

Defaults are the limits of the Pioneer 3-DX of the facts sheet (the same
numbers the simulated plant applies to itself).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

import numpy as np

from .numeric import require_finite

#: Names of the limits, as :attr:`LimitedCommand.bound` reports them.
LIMIT_NAMES = ("u_max", "w_max", "du_max", "dw_max")


@dataclass(frozen=True)
class Limits:
    """Velocity and acceleration limits (all positive and finite)."""

    u_max: float = 0.75  # [m/s] |u|
    w_max: float = 1.745  # [rad/s] |w| (100 deg/s)
    du_max: float = 0.3  # [m/s^2] |du/dt|
    dw_max: float = 1.745  # [rad/s^2] |dw/dt|

    @classmethod
    def from_params(cls, p) -> "Limits":
        """From a node's u_max, w_max, du_max and dw_max parameters."""
        return cls(*(p[name] for name in LIMIT_NAMES))

    def __post_init__(self) -> None:
        for name in LIMIT_NAMES:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"limit {name} must be a positive finite number, got {value!r}")


class LimitedCommand(NamedTuple):
    u: float  # [m/s]
    w: float  # [rad/s]
    bound: tuple[str, ...]  # the limits that changed the command (names of LIMIT_NAMES), () if none


def clip_velocity(limits: Limits, u: float, w: float) -> tuple[float, float]:
    """(u, w) clipped to the velocity limits only."""
    return min(max(u, -limits.u_max), limits.u_max), min(max(w, -limits.w_max), limits.w_max)


def limit_command(limits: Limits, u: float, w: float, u_prev: float, w_prev: float, dt: float) -> LimitedCommand:
    """The command (u, w) limited in velocity, then in acceleration from the
    previous output (u_prev, w_prev) over ``dt`` [s] (see the module docstring).

    Args:
        u, w: command of the control law [m/s, rad/s].
        u_prev, w_prev: previous output.
        dt: time since the previous output [s], > 0.
    Returns the limited command and which limits changed it. Raises
    NonFiniteError when u, w, u_prev or w_prev is not finite.
    """
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
    require_finite("command from the control law", u=u, w=w)
    require_finite("previous output", u_prev=u_prev, w_prev=w_prev)
    bound = []
    uc, wc = clip_velocity(limits, u, w)
    if uc != u:
        bound.append("u_max")
    if wc != w:
        bound.append("w_max")
    pu, pw = clip_velocity(limits, u_prev, w_prev)
    du, dw = limits.du_max * dt, limits.dw_max * dt
    ua = min(max(uc, pu - du), pu + du)
    wa = min(max(wc, pw - dw), pw + dw)
    if ua != uc:
        bound.append("du_max")
    if wa != wc:
        bound.append("dw_max")
    return LimitedCommand(ua, wa, tuple(bound))


def transient_floor(limits: Limits, a: float, start: tuple[float, float], position: Callable[[float], Sequence[float]],
                    horizon: float = 20.0, dt: float = 1e-4) -> float:
    """A lower bound [m s] on the IAE over [0, ``horizon``] of any controller
    within ``limits`` that starts at rest with h at ``start`` and tracks
    ``position(t)`` (its first two entries: hd(t) [m]).

    h moves at |h'| = |(u, a w)| (h' is (u, a w) rotated by psi), and from
    rest |u| <= du_max t, |w| <= dw_max t (and the velocity limits), so
    |h(t) - h(0)| <= R(t) = int_0^t min(t' sqrt(du_max^2 + a^2 dw_max^2),
    sqrt(u_max^2 + a^2 w_max^2)) dt' (trapezoids of ``dt`` [s]) and
    d(t) >= |hd(t) - h(0)| - R(t); the floor is the integral of that where positive.
    """
    t = np.arange(0.0, horizon, dt)
    speed = np.minimum(t * math.hypot(limits.du_max, a * limits.dw_max), math.hypot(limits.u_max, a * limits.w_max))
    reach = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * dt)])
    ref = np.array([position(float(x))[:2] for x in t])
    gap = np.hypot(ref[:, 0] - start[0], ref[:, 1] - start[1]) - reach
    return float(np.sum(np.maximum(gap, 0.0)) * dt)
