"""Kinematic controller of point h (seed paper eq. 7)::

    [ud, wd]^T = A^-1(psi) [xd' + lx S(kx/lx ex),  yd' + ly S(ky/ly ey)]^T
    A^-1(psi)  = [[cos psi, sin psi], [-sin(psi)/a, cos(psi)/a]]
    e = hd - h

S is ``tanh`` (reference [16]) or ``sinatan`` (sin(arctan(x)), the seed
paper). With kx = lx^2 this is the paper's ``lx sin(arctan(lx ex))``.

Finite by construction: for finite inputs and gains the corrections
l S(k/l e) are within [-l, l] (:func:`~unicycle_control.core.saturation.saturated`,
also when e overflows), and a velocity beyond the float range is held at
the largest float (:func:`~unicycle_control.core.numeric.bounded`), so
(ud, wd) is always finite; the output stage then clips it to the limits.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from .geometry import base_velocity, h_from_base
from .numeric import bounded, cos_sin as _cos_sin, number
from .saturation import SATURATIONS, get_saturation, saturated


@dataclass(frozen=True)
class KinematicGains:
    """Gains of eq. 7 and the point offset a the controller assumes.

    Each number is a float, or (in a batch) a numpy array of one value per run.
    """

    kx: float = 0.1  # [1/s]
    ky: float = 0.1  # [1/s]
    lx: float = 0.1  # [m/s] saturation level
    ly: float = 0.1  # [m/s]
    a: float = 0.2  # [m]
    saturation: str = "sinatan"
    sat: Callable[[float], float] = field(init=False, repr=False, compare=False)

    @classmethod
    def from_params(cls, p) -> "KinematicGains":
        """From the kinematic_controller parameters (the table's names)."""
        return cls(kx=p["kx"], ky=p["ky"], lx=p["lx"], ly=p["ly"], a=p["a"], saturation=p["saturation"])

    def __post_init__(self) -> None:
        for name in ("kx", "ky", "lx", "ly", "a"):
            object.__setattr__(self, name, number(name, getattr(self, name), positive=True))
        if self.saturation not in SATURATIONS:
            raise ValueError(f"unknown saturation {self.saturation!r}: expected one of {', '.join(SATURATIONS)}")
        # S itself, looked up once (the control laws call it every step).
        object.__setattr__(self, "sat", get_saturation(self.saturation))


def kinematic_control(
    gains: KinematicGains,
    xd: float, yd: float, vxd: float, vyd: float,
    x: float, y: float, psi: float,
    cos_sin: tuple[float, float] | None = None,
) -> tuple[float, float]:
    """Desired velocities (ud [m/s], wd [rad/s]) of eq. 7 for h = (x, y), heading psi.

    Takes floats, or numpy arrays for many robots at once; ``cos_sin`` may
    pass (cos psi, sin psi) already computed.
    """
    sat = gains.sat
    vx = bounded(vxd + saturated(sat, gains.kx, gains.lx, xd - x))
    vy = bounded(vyd + saturated(sat, gains.ky, gains.ly, yd - y))
    c, s = _cos_sin(psi) if cos_sin is None else cos_sin
    u, w = base_velocity(c, s, vx, vy, gains.a)
    return bounded(u), bounded(w)


def kinematic_control_from_base(gains: KinematicGains, xd: float, yd: float, vxd: float, vyd: float,
                                xb: float, yb: float, psi: float, cos_sin=None) -> tuple[float, float]:
    """:func:`kinematic_control` for a measured base pose: B = (xb, yb), the
    wheel-axis midpoint (what odometry gives), and heading psi; point h is
    ``gains.a`` ahead of B. The one composition the node and the simulation use."""
    c_s = _cos_sin(psi) if cos_sin is None else cos_sin
    x, y = h_from_base(xb, yb, psi, gains.a, c_s)
    return kinematic_control(gains, xd, yd, vxd, vyd, x, y, psi, c_s)
