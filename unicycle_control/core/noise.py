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


class MeasurementNoiseBatch:
    """:class:`MeasurementNoise` for N seeds at once: :meth:`draw` gives the
    next step's (nx, ny, nu, nw) as four arrays of N, element i the row
    ``MeasurementNoise(seeds[i])`` draws.

    Each run keeps its own generator and draws its rows a block of steps at a
    time (the sequence does not depend on how the draws are split, see the
    noise tests); the block is then transposed to (steps, 4, N) in one pass.
    The raw rows of consecutive runs are padded apart to an odd number of
    cache lines (a power-of-two stride makes the transpose several times
    slower).
    """

    VALUES_PER_BLOCK = 4_000_000  # about 32 MB for each of the two buffers

    def __init__(self, seeds, std_xy: float = DEFAULT_STD_XY, std_uw: float = DEFAULT_STD_UW) -> None:
        if std_xy < 0.0 or std_uw < 0.0:
            raise ValueError("noise standard deviations must not be negative")
        self._gens = [np.random.default_rng(s) for s in seeds]
        count = len(self._gens)
        self.block = max(16, min(500, self.VALUES_PER_BLOCK // (4 * count)))  # [steps]
        self._scale = np.array([std_xy, std_xy, std_uw, std_uw])[:, None]
        width = 4 * self.block
        width += (8 - width) % 16  # row stride = 8 doubles mod 16 = an odd number of 64-byte lines
        self._raw = np.empty((count, width))
        self._rows = np.empty((self.block, 4, count))
        self._i = self.block  # next row of self._rows to hand out

    def draw(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Noise for the next control step: (nx, ny, nu, nw), arrays of N."""
        if self._i >= self.block:
            raw = self._raw[:, : 4 * self.block]
            for j, gen in enumerate(self._gens):
                gen.standard_normal(out=raw[j])
            # The same product as MeasurementNoise: standard normal times the std.
            np.multiply(raw.reshape(-1, self.block, 4).transpose(1, 2, 0), self._scale, out=self._rows)
            self._i = 0
        row = self._rows[self._i]
        self._i += 1
        return row[0], row[1], row[2], row[3]
