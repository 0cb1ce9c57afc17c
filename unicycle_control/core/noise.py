"""Measurement noise of the reference model (its adaptive example).

Band-limited white noise sampled every control period is added to what the
controllers measure, never to the true state: ``std_xy`` [m] on the position
of h, ``std_uw`` [m/s, rad/s] on u and w. Simulink's noise *power* P gives a
variance P / Ts: power 1e-5 at Ts = 0.1 s is a standard deviation of 0.01 m,
power 2e-5 gives about 0.0141.

Draws are seeded (``numpy.random.default_rng(seed)``) and consumed one row
``(nx, ny, nu, nw)`` per control step, so a node and the offline simulation
that use this class with the same seed see the same sequence.
"""
from __future__ import annotations

import math

import numpy as np

DEFAULT_STD_XY = 0.01  # [m]
DEFAULT_STD_UW = math.sqrt(2e-4)  # [m/s] and [rad/s]


class MeasurementNoise:
    """Seeded per-step noise rows (nx, ny, nu, nw); zeros when disabled."""

    _BLOCK = 1024

    def __init__(self, seed: int = 0, std_xy: float = DEFAULT_STD_XY, std_uw: float = DEFAULT_STD_UW, enabled: bool = True) -> None:
        if std_xy < 0.0 or std_uw < 0.0:
            raise ValueError("noise standard deviations must not be negative")
        self.enabled = enabled
        self._rng = np.random.default_rng(seed)
        self._scale = np.array([std_xy, std_xy, std_uw, std_uw])
        self._block = np.zeros((0, 4))
        self._i = 0

    def draw(self) -> tuple[float, float, float, float]:
        """Noise for the next control step."""
        if not self.enabled:
            return (0.0, 0.0, 0.0, 0.0)
        if self._i >= len(self._block):
            self._block = self._rng.standard_normal((self._BLOCK, 4)) * self._scale
            self._i = 0
        row = self._block[self._i]
        self._i += 1
        return (float(row[0]), float(row[1]), float(row[2]), float(row[3]))
