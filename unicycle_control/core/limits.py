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

Defaults are the limits of the Pioneer 3-DX of the facts sheet (the same
numbers the simulated plant applies to itself).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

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
