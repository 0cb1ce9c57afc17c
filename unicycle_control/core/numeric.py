"""Arithmetic that takes Python floats and numpy arrays alike.

Every equation of the core is written once, over "numbers": a Python float
for one run (a node, :func:`~unicycle_control.core.simulation.simulate`), or
a numpy array with one element per run
(:func:`~unicycle_control.core.simulation.simulate_batch`). The few
operations whose float and array spellings differ live here; each picks the
array form when any operand is a numpy array, else the ``math`` form (the
cheaper one for a single float).
"""
from __future__ import annotations

import math
import sys

import numpy as np

#: Largest finite float; a result beyond it is held here (see :func:`bounded`).
FLOAT_MAX = sys.float_info.max

_ARRAY = np.ndarray


def cos_sin(psi):
    """(cos psi, sin psi)."""
    if psi.__class__ is _ARRAY:
        return np.cos(psi), np.sin(psi)
    return math.cos(psi), math.sin(psi)


def atan2(y, x):
    """The angle of (x, y) in (-pi, pi]."""
    if y.__class__ is _ARRAY or x.__class__ is _ARRAY:
        return np.arctan2(y, x)
    return math.atan2(y, x)


def hypot(x, y):
    """sqrt(x^2 + y^2) without intermediate overflow."""
    if x.__class__ is _ARRAY or y.__class__ is _ARRAY:
        return np.hypot(x, y)
    return math.hypot(x, y)


def clip(v, lo, hi):
    """v held within [lo, hi] (lo <= hi; NaN stays NaN)."""
    if v.__class__ is _ARRAY or lo.__class__ is _ARRAY or hi.__class__ is _ARRAY:
        return np.minimum(np.maximum(v, lo), hi)
    return lo if v < lo else (hi if v > hi else v)


def bounded(v, limit=FLOAT_MAX):
    """v held within [-limit, limit]: with the default, +-inf becomes the
    largest finite float of its sign (an overflow saturates instead of
    spreading; NaN stays NaN)."""
    return clip(v, -limit, limit)


def all_finite(*values) -> bool:
    """True when every value (float or array) is finite."""
    for v in values:
        if v.__class__ is _ARRAY:
            if not np.isfinite(v).all():
                return False
        elif not math.isfinite(v):
            return False
    return True


def number(name: str, value, *, positive: bool = False, nonnegative: bool = False):
    """``value`` as a float, or as a float array (one value per run), checked
    finite (and > 0 with ``positive``, >= 0 with ``nonnegative``); raises
    ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.ndarray, np.floating, np.integer)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = np.array(value, dtype=float) if isinstance(value, np.ndarray) else float(value)
    ok = np.isfinite(v)
    if positive:
        ok = ok & (v > 0.0)
    if nonnegative:
        ok = ok & (v >= 0.0)
    if not np.all(ok):
        what = "a positive finite number" if positive else ("a non-negative finite number" if nonnegative else "finite")
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return v


def six(name: str, values, *, positive: bool = False, nonnegative: bool = False) -> tuple:
    """Six numbers (floats, or arrays of one value per run) as a tuple, each
    checked as :func:`number` does. A (6, N) array gives its six rows."""
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or len(values) != 6:
        raise ValueError(f"{name} must hold 6 finite numbers, got {values!r}")
    try:
        vals = tuple(number(name, v) for v in values)
    except ValueError:
        raise ValueError(f"{name} must hold 6 finite numbers, got {values!r}") from None
    if positive and not all(np.all(v > 0.0) for v in vals):
        raise ValueError(f"{name} must be positive, got {values!r}")
    if nonnegative and not all(np.all(v >= 0.0) for v in vals):
        raise ValueError(f"{name} must not be negative, got {values!r}")
    return vals


class NonFiniteError(ArithmeticError):
    """A non-finite value (NaN or inf) where the control chain needs a
    finite one; ``str()`` is the cause, for a node to log as ``fault: ...``."""


def require_finite(what: str, **values) -> None:
    """Raise :class:`NonFiniteError` naming ``what`` and the non-finite
    values among ``values`` (floats or arrays)."""
    if all_finite(*values.values()):
        return
    bad = {name: v for name, v in values.items() if not all_finite(v)}
    if bad:
        raise NonFiniteError(f"non-finite {what}: {', '.join(shown(name, v) for name, v in bad.items())}")


def shown(name: str, value) -> str:
    """``name = value`` for a number or a list of numbers, ``name (an array)``
    for the values of a batch (an array's repr runs over many lines): the
    form of a one-line message."""
    values = value if isinstance(value, (list, tuple)) else (value,)
    if any(v.__class__ is _ARRAY for v in values):
        return f"{name} (an array)"
    return f"{name} = {value!r}"
