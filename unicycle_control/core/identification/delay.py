"""The measurement delay of the velocities against the commands.

The odometry's velocity lags the base's (a diff_drive_controller twist is a
rolling mean: about half its window late). A measurement delayed by d is the
model's response to the commands delayed by d (:func:`delay_commands`), so a
known delay is taken out of a record by delaying its commands
(:func:`delayed`), and an unknown one is the delay whose delayed commands
the model fits best (:func:`estimate_delay`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from ..model import Limits
from .record import IdentificationError, Record
from .regression import filtered_rows, least_squares, one_pass, split_holdout, window_samples


#: Default largest measurement delay :func:`estimate_delay` considers [s], and its grid step [s].
MAX_DELAY = 0.2
DELAY_STEP = 0.005
#: An estimated delay beyond this many standard errors is noted as one (it is taken out only when asked).
DELAY_SIGNIFICANCE = 2.0


def _lagged(c: np.ndarray, m: int) -> np.ndarray:
    """c[k - m] for every k (m may be negative), the end values held beyond the record."""
    if m == 0:
        return c.copy()
    if m > 0:
        return np.concatenate((np.full(m, c[0]), c[:-m]))
    return np.concatenate((c[-m:], np.full(-m, c[-1])))


def delay_commands(c, delay: float, period: float) -> np.ndarray:
    """The period means of the held commands ``c`` delayed by ``delay`` [s] >= 0.

    With delay = (m + f) T (m whole, 0 <= f < 1) the mean over [t_k - delay,
    t_k+1 - delay) of a command held over each period is::

        c_d[k] = (1 - f) c[k - m] + f c[k - m - 1]

    exact for commands held on the grid (lockstep), the linear interpolation
    of the period means otherwise; before the record the first command is held.
    """
    c = np.asarray(c, dtype=float)
    if not 0.0 <= delay < len(c) * period:
        raise ValueError(f"delay must be in [0, {len(c) * period:g}) s, got {delay!r}")
    m = int(math.floor(delay / period + 1e-9))
    f = max(delay / period - m, 0.0)
    return (1.0 - f) * _lagged(c, m) + f * _lagged(c, m + 1)


def delay_slope(c, delay: float, period: float) -> np.ndarray:
    """-d c_d / d delay of :func:`delay_commands`: (c[k - m] - c[k - m - 1]) / T
    (on a grid point, f = 0, the mean of the two one-sided slopes)."""
    c = np.asarray(c, dtype=float)
    m = int(math.floor(delay / period + 1e-9))
    slope = (_lagged(c, m) - _lagged(c, m + 1)) / period
    if delay / period - m < 1e-9:
        slope = 0.5 * (slope + (_lagged(c, m - 1) - _lagged(c, m)) / period)
    return slope


def delayed(rec: Record, delay: float) -> Record:
    """``rec`` with its commands delayed by ``delay`` [s] (:func:`delay_commands`):
    the record a base without the measurement delay would give, the velocities
    read ``delay`` earlier."""
    if delay == 0.0:
        return rec
    return replace(rec, u_cmd=delay_commands(rec.u_cmd, delay, rec.period),
                   w_cmd=delay_commands(rec.w_cmd, delay, rec.period))


@dataclass(frozen=True)
class DelayEstimate:
    """Result of :func:`estimate_delay`."""

    delay: float  # [s]
    std: float  # [s] standard error
    grid: np.ndarray  # [s] the delays tried
    cost: np.ndarray  # the criterion at each (inf where no stable lag fits)


def _delay_cost(parts: Sequence[Record], limits: Limits, window: int, delay: float) -> float:
    """N (ln RSS_u/N + ln RSS_w/N) of the first-pass fit with the commands delayed by ``delay``."""
    try:
        ls = one_pass([delayed(r, delay) for r in parts], limits, window, None)[5]
    except IdentificationError:
        return math.inf
    n = len(ls[0].residual)
    return n * sum(math.log(max(float(np.mean(x.residual ** 2)), 1e-300)) for x in ls)


def estimate_delay(records: Sequence[Record], *, limits: Limits = Limits(), window: float = 3.0,
                   holdout: float = 0.25, max_delay: float = MAX_DELAY, step: float = DELAY_STEP) -> DelayEstimate:
    """The measurement delay of the velocities against the commands [s], with its standard error.

    The odometry's velocity lags the base's (a diff_drive_controller twist is a
    rolling mean: about half its window). A measurement delayed by d is the
    model's response to the commands delayed by d, so each delay d of a grid
    (0 to ``max_delay`` in ``step``) is tried by regressing on
    :func:`delay_commands` (the first-pass fit of
    :func:`~unicycle_control.core.identification.fit.identify`, theta free
    at each d) and scored by the Gaussian profile criterion
    N (ln RSS_u/N + ln RSS_w/N) of the two axes (one delay for both); the
    minimum is refined by a parabola through its grid neighbours and held to
    [0, max_delay]. Only the fit parts are used (``holdout`` as in
    :func:`~unicycle_control.core.identification.fit.identify`), so the held-out VAF stays held out.

    Standard error: one Gauss-Newton step at the estimate, per axis:
    c_d(d + e) ~ c_d(d) - e delay_slope(c, d) adds the filtered slope as a
    fourth column, whose Newey-West standard error (theta free, so the lag it
    trades with counts) is the delay's; the two axes are combined by inverse
    variance.
    """
    if not records:
        raise IdentificationError("no records")
    if not (max_delay >= 0.0 and step > 0.0):
        raise ValueError(f"max_delay must be >= 0 and step > 0, got {max_delay!r}, {step!r}")
    period = records[0].period
    steps = window_samples(window, period)
    parts = [f for f, _ in (split_holdout(r, holdout) for r in records) if len(f.u) > steps]
    if not parts:
        raise IdentificationError(f"too short: no record is longer than the filter window ({steps * period:g} s)")
    grid = np.arange(0.0, max_delay + 0.5 * step, step)
    cost = np.array([_delay_cost(parts, limits, steps, float(d)) for d in grid])
    if not np.isfinite(cost).any():
        raise IdentificationError(f"no delay in [0, {max_delay:g}] s gives a stable first-order lag: not this model")
    i = int(np.argmin(cost))
    best = float(grid[i])
    j = min(max(i, 1), len(grid) - 2) if len(grid) >= 3 else None
    if j is not None and np.all(np.isfinite(cost[j - 1:j + 2])):
        c0, c1, c2 = cost[j - 1:j + 2]
        curvature = c0 - 2.0 * c1 + c2
        if curvature > 0.0:
            vertex = float(grid[j]) + 0.5 * step * (c0 - c2) / curvature
            best = min(max(vertex, best - step, 0.0), best + step, max_delay)
    return DelayEstimate(best, _delay_std(parts, limits, steps, best), grid, cost)


def _delay_std(parts: Sequence[Record], limits: Limits, window: int, delay: float) -> float:
    """The Gauss-Newton standard error of the delay (:func:`estimate_delay`)."""
    shifted = [delayed(r, delay) for r in parts]
    extra = [(delay_slope(r.u_cmd, delay, r.period)[:-1], delay_slope(r.w_cmd, delay, r.period)[:-1]) for r in parts]
    try:
        au, aw, _, _ = filtered_rows(shifted, limits, window, None, extra)
    except IdentificationError:
        return math.nan
    inv = []
    for a in (au, aw):
        var = least_squares(a[:, :4], a[:, 4], lags=window).cov[3, 3]
        if var > 0.0:
            inv.append(1.0 / var)
    return 1.0 / math.sqrt(sum(inv)) if inv else math.nan
