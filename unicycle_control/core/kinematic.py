"""Kinematic controller of point h (seed paper eq. 7)::

    [ud, wd]^T = A^-1(psi) [xd' + lx S(kx/lx ex),  yd' + ly S(ky/ly ey)]^T
    A^-1(psi)  = [[cos psi, sin psi], [-sin(psi)/a, cos(psi)/a]]
    e = hd - h

S is ``tanh`` (reference [16]) or ``sinatan`` (sin(arctan(x)), the seed
paper). With kx = lx^2 this is the paper's ``lx sin(arctan(lx ex))``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .saturation import SATURATIONS, get_saturation


@dataclass(frozen=True)
class KinematicGains:
    """Gains of eq. 7 and the point offset a the controller assumes."""

    kx: float = 0.1  # [1/s]
    ky: float = 0.1  # [1/s]
    lx: float = 0.1  # [m/s] saturation level
    ly: float = 0.1  # [m/s]
    a: float = 0.2  # [m]
    saturation: str = "sinatan"
    sat: Callable[[float], float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("kx", "ky", "lx", "ly", "a"):
            value = getattr(self, name)
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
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
    vx = vxd + gains.lx * sat(gains.kx / gains.lx * (xd - x))
    vy = vyd + gains.ly * sat(gains.ky / gains.ly * (yd - y))
    if cos_sin is not None:
        c, s = cos_sin
    elif psi.__class__ is float:
        c, s = math.cos(psi), math.sin(psi)
    else:  # numpy arrays: many robots at once
        c, s = np.cos(psi), np.sin(psi)
    return c * vx + s * vy, (-s * vx + c * vy) / gains.a
