"""Prediction of the velocity over the odometry's measurement delay
(Smith-predictor style), for the compensator's feedback.

The odometry reports the base's velocity as it was ``delay`` seconds ago
(a diff_drive_controller twist is a rolling mean, about half its window
late; ``unicycle-identify`` estimates the delay with theta). Feedback on
that old velocity pushes the base ahead of its command. The predictor
carries the measured velocity forward over the delay with the model of
eq. 1 (theta of the compensator's estimate), driven by the commands the
compensator sent in the last ``delay`` seconds::

    u' = c1 w^2 - c2 u + c3 u_ref,   w' = -c4 u w - c5 w + c6 w_ref

(:func:`~unicycle_control.core.model.acceleration_demand`): the (u, w) the
odometry gives at t is the base at t - delay, propagated over
[t - delay, t) under the commands held then. Each piece of a held
command is integrated in substeps of at most :data:`MAX_STEP` with the
coupling terms (c1 w^2, c4 u w) held over the substep and the linear part
exact (an exponential: stable for any lag, also one far below the step)::

    u(t + h) = u + u' (1 - exp(-c2 h)) / c2

Commands older than the history (after :meth:`DelayPredictor.clear`, e.g.
at start or after a stop) are unknown: that part of the delay is not
predicted. The command the compensator computed is what is recorded, unless
the caller reports the one actually sent (:meth:`DelayPredictor.sent` at
the same time: the real-time node does, after its output limits); a limit
of the base itself is not seen (the model has no limits here). Floats or
numpy arrays (one run per element).
"""
from __future__ import annotations

import math
from collections import deque
from typing import Sequence

import numpy as np

from .model import acceleration_demand, dynamic_coefficients

#: Longest substep of the prediction [s] (the coupling terms are held over it).
MAX_STEP = 0.01


def _advance(x, rate, decay, h: float):
    """x + rate (1 - exp(-decay h)) / decay: the exact step of x' = rate - decay (x - x0) from x0 = x."""
    z = decay * h
    if isinstance(z, np.ndarray):
        small = np.abs(z) < 1e-9
        return x + rate * h * np.where(small, 1.0, -np.expm1(-z) / np.where(small, 1.0, z))
    if abs(z) < 1e-9:
        return x + rate * h
    return x + rate * h * (-math.expm1(-z) / z)


def propagate(theta: Sequence[float], u, w, u_ref, w_ref, duration: float) -> tuple:
    """(u, w) after ``duration`` [s] of eq. 1 under the held command (u_ref, w_ref) (module docstring)."""
    coef = dynamic_coefficients(theta)
    bu, bw = coef[2] * u_ref, coef[5] * w_ref
    n = max(1, math.ceil(duration / MAX_STEP - 1e-9))
    h = duration / n
    for _ in range(n):
        du, dw = acceleration_demand(u, w, bu, bw, coef)
        u, w = _advance(u, du, coef[1], h), _advance(w, dw, coef[4], h)
    return u, w


class DelayPredictor:
    """The velocity now from the one measured ``delay`` seconds late (module docstring)."""

    def __init__(self, delay: float) -> None:
        if not (delay > 0.0 and math.isfinite(delay)):
            raise ValueError(f"measurement delay must be a positive number of seconds, got {delay!r}")
        self.delay = float(delay)
        self._sent: deque[tuple[float, object, object]] = deque()  # (t from which held, u_ref, w_ref)

    def clear(self) -> None:
        """Forget the commands sent (the next prediction has none to use)."""
        self._sent.clear()

    def sent(self, t: float, u_ref, w_ref) -> None:
        """The command held from ``t`` [s] on (at the time of the last one: it replaces it, e.g. as an
        output limit changed it); commands wholly older than the delay are dropped."""
        sent = self._sent
        if sent and t == sent[-1][0]:
            sent.pop()
        elif sent and t < sent[-1][0]:
            sent.clear()  # time went back: the history no longer applies
        sent.append((t, u_ref, w_ref))
        while len(sent) > 1 and sent[1][0] <= t - self.delay:
            sent.popleft()

    def predict(self, t: float, u, w, theta: Sequence[float]) -> tuple:
        """(u, w) at ``t`` [s] from (u, w) measured at t (the base at t - delay), with the model ``theta``."""
        start = t - self.delay
        sent = self._sent
        for i, (t_on, u_ref, w_ref) in enumerate(sent):
            t_off = sent[i + 1][0] if i + 1 < len(sent) else t
            lo, hi = max(t_on, start), min(t_off, t)
            if hi > lo:
                u, w = propagate(theta, u, w, u_ref, w_ref, hi - lo)
        return u, w
