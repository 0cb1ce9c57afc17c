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
    """sin(arctan(x)) computed as x / (1 + x^2)^0.5 (the seed paper)."""
    return x / (1.0 + x * x) ** 0.5


def get_saturation(name: str) -> Saturation:
    """Return the saturation function called ``name`` ("tanh" or "sinatan")."""
    if name == "tanh":
        return tanh
    if name == "sinatan":
        return sinatan
    raise ValueError(f"unknown saturation {name!r}: expected one of {', '.join(SATURATIONS)}")
