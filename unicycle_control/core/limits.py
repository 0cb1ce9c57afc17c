"""Velocity and acceleration limits of a robot: the one :class:`Limits`
class the plants apply to themselves and the controllers' output stage
applies to its command.

The output stage (:func:`limit_command`) is applied after the control law (the kinematic controller's eq. 7 or the
compensator's eq. 10/11), in one place, in this order::

    1. velocity:      u <- clip(u, -u_max, u_max),  w <- clip(w, -w_max, w_max)
    2. acceleration:  u <- clip(u, u_prev - du_max dt, u_prev + du_max dt)
                      w <- clip(w, w_prev - dw_max dt, w_prev + dw_max dt)

(u_prev, w_prev) is the previous output and dt [s] the time since it. As the
previous output is within the velocity limits, so is the result. The two
components are limited independently, as the reference model's plant does
(a limited command can therefore turn on a different curvature than asked).

Defaults are the limits of the Pioneer 3-DX of the facts sheet (the same
numbers the simulated plant applies to itself).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

#: Names of the limits, as :attr:`LimitedCommand.bound` reports them.
LIMIT_NAMES = ("u_max", "w_max", "du_max", "dw_max")


@dataclass(frozen=True)
class Limits:
    """Velocity and acceleration limits (all positive and finite)."""

    u_max: float = 0.75  # [m/s] |u|
    w_max: float = 1.745  # [rad/s] |w| (100 deg/s)
    du_max: float = 0.3  # [m/s^2] |du/dt|
    dw_max: float = 1.745  # [rad/s^2] |dw/dt|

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
        u, w: command of the control law [m/s, rad/s] (finite).
        u_prev, w_prev: previous output; should be within the velocity limits.
        dt: time since the previous output [s], > 0.
    Returns the limited command and which limits changed it.
    """
    if not (dt > 0.0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive finite number of seconds, got {dt!r}")
    bound = []
    uc, wc = clip_velocity(limits, u, w)
    if uc != u:
        bound.append("u_max")
    if wc != w:
        bound.append("w_max")
    du, dw = limits.du_max * dt, limits.dw_max * dt
    ua = min(max(uc, u_prev - du), u_prev + du)
    wa = min(max(wc, w_prev - dw), w_prev + dw)
    if ua != uc:
        bound.append("du_max")
    if wa != wc:
        bound.append("dw_max")
    return LimitedCommand(ua, wa, tuple(bound))
