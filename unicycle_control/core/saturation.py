"""Saturation functions S(x) used by the kinematic controller and by T().

Both have unit slope at zero and tend to +-1 for large |x|:

    tanh(x)                          -- reference [16]
    sin(arctan(x)) = x / sqrt(1+x^2) -- the seed paper

They work on Python floats and on numpy arrays alike.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

Saturation = Callable[[float], float]

SATURATIONS = ("tanh", "sinatan")


def tanh(x):
    """Hyperbolic tangent, the saturation of reference [16]."""
    if x.__class__ is float:
        return math.tanh(x)
    return np.tanh(x)


def sinatan(x):
    """sin(arctan(x)) computed as x / hypot(1, x) (the seed paper): no
    overflow for any finite x (inputs are finite: the nodes reject NaN/inf)."""
    if x.__class__ is float:
        return x / math.hypot(1.0, x)
    return x / np.hypot(1.0, x)


def get_saturation(name: str) -> Saturation:
    """Return the saturation function called ``name`` ("tanh" or "sinatan")."""
    if name == "tanh":
        return tanh
    if name == "sinatan":
        return sinatan
    raise ValueError(f"unknown saturation {name!r}: expected one of {', '.join(SATURATIONS)}")
