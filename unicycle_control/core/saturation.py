"""Saturation functions S(x) used by the kinematic controller and by T(),
and the saturated correction l S(k/l x) both laws are built of.

Both S have unit slope at zero and tend to +-1 for large |x|:

    tanh(x)                          -- reference [16]
    sin(arctan(x)) = x / sqrt(1+x^2) -- the seed paper

They work on Python floats and on numpy arrays alike, and give +-1 at
+-inf (NaN stays NaN).
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .numeric import bounded

Saturation = Callable[[float], float]

SATURATIONS = ("tanh", "sinatan")

#: Beyond |x| = 2^27 (about 1.3e8), x / hypot(1, x) is 1.0 exactly in double
#: precision; holding x within 1e20 therefore changes no finite result and
#: gives S(+-inf) = +-1 instead of inf / inf.
SINATAN_FLAT = 1e20


def tanh(x):
    """Hyperbolic tangent, the saturation of reference [16]."""
    if x.__class__ is np.ndarray:
        return np.tanh(x)
    return math.tanh(x)


def sinatan(x):
    """sin(arctan(x)) computed as x / hypot(1, x) (the seed paper), x held
    within :data:`SINATAN_FLAT`: no overflow for any x, +-1 at +-inf.

    On arrays as x / sqrt(1 + x^2) (safe within SINATAN_FLAT; equal to
    rounding): numpy's hypot costs about five times its sqrt, a tenth of a
    batch step of 10,000 runs.
    """
    if x.__class__ is np.ndarray:
        x = bounded(x, SINATAN_FLAT)
        return x / np.sqrt(1.0 + x * x)
    x = SINATAN_FLAT if x > SINATAN_FLAT else (-SINATAN_FLAT if x < -SINATAN_FLAT else x)  # bounded(), inline: the hot path
    return x / math.hypot(1.0, x)


def get_saturation(name: str) -> Saturation:
    """Return the saturation function called ``name`` ("tanh" or "sinatan")."""
    if name == "tanh":
        return tanh
    if name == "sinatan":
        return sinatan
    raise ValueError(f"unknown saturation {name!r}: expected one of {', '.join(SATURATIONS)}")


def saturated(sat: Saturation, k, l, x):
    """l S(k/l x): slope k at zero, level l (the correction terms of eq. 7 and
    of T() in eq. 10).

    Evaluated as l S(k (x / l)), so that with k, l > 0 finite it is never
    NaN for a non-NaN x, however large k/l or x (k = 100, l = 1e-308, or an
    error x that overflowed to +-inf: the argument saturates at +-inf and S
    gives +-1), and always within [-l, l].
    """
    return l * sat(k * (x / l))
