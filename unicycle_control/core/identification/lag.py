"""The wheel servos' first-order lag fitted at the odometry's own rate (output error).

Within each held command the odometry samples the base's approach to it
(20-200 Hz on a diff_drive_controller base, against a control period of
0.1 s). In the regression of :mod:`.regression` at the control period that
approach is a fraction of one period, and a servo's lag of tens of ms looks
like the odometry's rolling mean. Here each axis's first-order response to
its held commands is simulated at the odometry's period Ts, read as the
odometry reads it, and compared with the measured twist sample by sample
(output error)::

    v_k+1 = a v_k + (1 - a) (g1 c_k + g2 z_k),   a = exp(-Ts / tau)
    reading at t_k+1 = the mean of v over the last ``window`` updates [t_j, t_j+1]
    linear:   c = u_cmd, z = w^2   (g1 = 1/theta4, g2 = theta3/theta4, tau = theta1/theta4)
    angular:  c = w_cmd, z = u w   (g1 = 1/theta6, g2 = -theta5/theta6, tau = theta2/theta6)

exact for a first-order base with the command held over each sample: the
mean of v over an update is (1 - beta) c_k + beta v_k, beta = tau (1 - a) / Ts,
and the twist of diff_drive_controller is the rolling mean of those (its
delay N / (2 f) is the one the README's ``--delay`` takes out; here the
rolling mean itself is modelled, whose spread the first-order fit would
otherwise read as lag). For a given tau the reading is linear in (g1, g2,
v_0), so those come by least squares and tau by a bounded search of the
residual (:func:`fit_axis`). The measurement noise is in the regressand
only, never in a regressor (z is taken from the smoothed velocities), so
the fit carries no errors-in-variables bias toward a lag of zero, which a
regression on noisy differences at this rate would. A dead time beyond the
rolling mean's is searched in whole samples (:func:`fit_lags`). The
standard error of tau comes from the linearised model with a Newey-West
covariance.

:func:`refine_lags` puts the lags this fit determines into an
:class:`~.fit.Identification` of the same run (the other entries of theta,
the steady gains theta4, theta6 included, stay the regression's), each at
its lower bound tau - LEAD_STDS std: the first-order fit reads the time a
servo takes to approach its command, and a wheel servo with integral
action (or a torque limit) approaches it in a shape that is not
first-order: its rise is slower than the lag its velocity carries on
average (the overshoot of the integral action pays part of it back), and
a compensator leading by more than that pushes the base ahead of its
command. The bound is the lead the data are sure of. A measurement delay
beyond the one taken out that :func:`fit_lags` does not find (its search
compares residuals that the odometry's noise dominates) is read as lag,
and the notes then say so: from commands and odometry alone a late
reading and a late base look the same, and only the base's lag is to be
led.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.signal import lfilter

from .record import IdentificationError, Record
from .regression import least_squares, smooth, window_samples

#: Longest time constant the search considers [s], and the shortest as a share of Ts.
TAU_MAX = 2.0
TAU_MIN_SHARE = 0.05
#: Largest extra measurement delay :func:`fit_lags` looks for [s], and its step (at least one sample) [s].
MAX_EXTRA_DELAY = 0.05
DELAY_STEP = 0.005
#: :func:`refine_lags` takes a lag whose standard error is at most this share of it (the fit determines it) ...
LAG_REL_STD_MAX = 1.0 / 3.0
#: ... at this many standard errors under the fit (its lower bound: module docstring).
LEAD_STDS = 2.0


@dataclass(frozen=True)
class AxisLag:
    """One axis's output-error fit: time constant tau [s] = theta1/theta4 (theta2/theta6), its
    standard error, the steady gain g1 (1/theta4, 1/theta6) and the residual's rms."""

    tau: float
    tau_std: float
    gain: float
    rms: float


def _measured(tau: float, step: float, x: np.ndarray, window: int) -> np.ndarray:
    """The odometry's reading at t_k+1 of each column of ``x`` (held over [t_k, t_k+1)) through a
    first-order lag ``tau`` from rest, and of a unit initial velocity (the last column), with the
    twist the mean of the wheel travel over the last ``window`` updates (module docstring; 0: the
    velocity at t_k itself, read at t_k)."""
    a = math.exp(-step / tau)
    v = lfilter([0.0, 1.0 - a], [1.0, -a], x, axis=0)
    if window == 0:  # the velocity itself at t_k
        return np.column_stack((v, a ** np.arange(len(x))))
    beta = tau * (1.0 - a) / step  # the interval mean: (1 - beta) x_k + beta v_k
    mean = np.column_stack(((1.0 - beta) * x + beta * v, beta * a ** np.arange(len(x))))
    if window > 1:
        mean = lfilter(np.ones(window) / window, [1.0], mean, axis=0)
    return np.vstack((mean[:1], mean[:-1]))  # read at t_k+1 (the first reading taken as the second's)


def _solve(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least squares of a few columns by the normal equations (no threaded BLAS call: the fit
    solves many small problems, which a loaded machine's BLAS threads slow tenfold): (coef, residual)."""
    gram = np.einsum("ki,kj->ij", x, x)
    coef = np.linalg.solve(gram, np.einsum("ki,k->i", x, y))
    return coef, y - np.einsum("ki,i->k", x, coef)


def _search(y: np.ndarray, inputs: np.ndarray, step: float, window: int) -> tuple[float, float]:
    """(tau, residual sum of squares) of the best first-order fit: a grid in log tau, then a bounded search."""
    def sse(log_tau: float) -> float:
        e = _solve(_measured(math.exp(log_tau), step, inputs, window), y)[1]
        return float(np.einsum("k,k->", e, e))

    grid = np.linspace(math.log(TAU_MIN_SHARE * step), math.log(TAU_MAX), 31)
    values = [sse(g) for g in grid]
    i = int(np.argmin(values))
    best = minimize_scalar(sse, bounds=(grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]), method="bounded",
                           options={"xatol": 1e-4})
    return math.exp(best.x), float(best.fun)


def fit_axis(y: np.ndarray, inputs: np.ndarray, step: float, lags: int, window: int = 0) -> AxisLag:
    """The first-order output-error fit of one axis: y [N] the odometry's twist at period ``step`` [s]
    (a rolling mean of ``window`` updates), ``inputs`` [N, m] held over each sample (the command
    first); the standard error of tau by Newey-West over ``lags`` samples (module docstring)."""
    y, inputs = np.asarray(y, dtype=float), np.asarray(inputs, dtype=float)
    tau = _search(y, inputs, step, window)[0]
    x = _measured(tau, step, inputs, window)
    coef, e = _solve(x, y)
    h = 1e-4 * tau
    dx = (_measured(tau + h, step, inputs, window) - _measured(tau - h, step, inputs, window)) / (2.0 * h)
    jac = np.column_stack((dx @ coef, x))  # d reading / d (tau, coefficients)
    ls = least_squares(jac, e, lags=lags)
    return AxisLag(tau, float(ls.std[0]), float(coef[0]), float(np.sqrt(np.mean(e * e))))


def _shifted(c: np.ndarray, m: int) -> np.ndarray:
    """c[k - m] (m >= 0), the first value held before the record."""
    return c.copy() if m == 0 else np.concatenate((np.full(m, c[0]), c[:-m]))


@dataclass(frozen=True)
class Lags:
    """:func:`fit_lags`'s result: each axis's lag and the delay found beyond the rolling mean's [s]."""

    linear: AxisLag
    angular: AxisLag
    delay: float


def fit_lags(rec: Record, u_max: float = math.inf, w_max: float = math.inf, window: int = 0,
             smoothing: float = 3.0, lags: float = 0.5, max_delay: float = MAX_EXTRA_DELAY) -> Lags:
    """Both axes' :class:`AxisLag` of a record at the odometry's rate (see the module docstring).

    ``window``: the odometry's twist is the mean of the wheel travel over
    the last ``window`` updates (diff_drive_controller's rolling mean; 1:
    over the last update; 0: the velocity itself, as the regression reads it). The commands are clipped to ``u_max``, ``w_max``
    as the base clips them; the coupling regressors w^2 and u w come from
    the velocities smoothed over ``smoothing`` [s]; ``lags`` [s]: the
    Newey-West reach of the standard errors. The commands are delayed by
    whole samples (every DELAY_STEP) up to ``max_delay`` [s] and the delay
    whose fits leave the least residual on the two axes together (each
    relative to its own without delay) is kept: at the odometry's rate a
    dead time and a lag shape the approach to a held command differently,
    so a measurement delay beyond the rolling mean's is not read as lag.
    """
    step = rec.period
    steps = window_samples(smoothing, step)
    if len(rec.u) <= max(steps, 10):
        raise IdentificationError(f"too short: {len(rec.u)} odometry samples for the lag (the filter: {steps})")
    su, sw = smooth(rec.u, steps), smooth(rec.w, steps)
    uc = np.clip(rec.u_cmd, -u_max, u_max)
    wc = np.clip(rec.w_cmd, -w_max, w_max)

    def inputs(m: int) -> tuple[np.ndarray, np.ndarray]:
        """Each axis's inputs with the commands ``m`` samples late: (u_cmd, w^2), (w_cmd, u w)."""
        return np.column_stack((_shifted(uc, m), sw * sw)), np.column_stack((_shifted(wc, m), su * sw))

    best = None
    for m in range(0, int(math.floor(max_delay / step + 1e-9)) + 1, max(1, int(round(DELAY_STEP / step)))):
        fits = [_search(y, x, step, window) for y, x in zip((rec.u, rec.w), inputs(m))]
        if best is None:
            base = [f[1] for f in fits]
        score = sum(f[1] / b for f, b in zip(fits, base))
        if best is None or score < best[0]:
            best = (score, m)
    m = best[1]
    nl = max(1, int(round(lags / step)))
    lin, ang = (fit_axis(y, x, step, nl, window) for y, x in zip((rec.u, rec.w), inputs(m)))
    return Lags(lin, ang, m * step)


def refine_lags(result, records: Sequence[Record], u_max: float = math.inf, w_max: float = math.inf):
    """``result`` (an :class:`~.fit.Identification`) with theta1, theta2 from :func:`fit_lags` on
    ``records`` (the same run at the odometry's rate, ``result.delay`` not yet taken out), the
    delay taken out read as the odometry's rolling mean of N = 2 delay / Ts updates (the
    README's ``--delay`` N / (2 f); none: the velocity itself, as the regression reads it).

    An axis whose lag the regression holds unresolved (at T/10, standard
    error NaN) and this fit determines (standard error at most
    LAG_REL_STD_MAX of it) gets the lag's lower bound, tau_u - LEAD_STDS
    std (theta1 = that times theta4; theta2 alike with theta6; module
    docstring), with the fit's standard error, where that bound is longer
    than the regression's T/10; an axis this fit does not determine keeps
    the regression's, and so does one whose lag the
    regression resolves: there the period's fit is the one the
    compensator's period sees, and on the family of physics bases replacing
    it tracked worse (docs/identify.md). A delay found beyond the one taken
    out, on the axes replaced, is added to ``delay`` (the predictor's). Each
    axis gets a note.
    """
    if len(records) != 1:
        raise ValueError("refine_lags takes the one record of the run at the odometry's rate")
    rec = records[0]
    window = int(round(2.0 * result.delay / rec.period))  # the rolling mean whose delay was taken out
    lags = fit_lags(rec, u_max, w_max, window)
    theta, std, notes = list(result.theta), list(result.theta_std), list(result.notes)
    changed = []
    for i, gain_i, name, fit in ((0, 3, "theta1", lags.linear), (1, 5, "theta2", lags.angular)):
        found = f"a lag of {1000 * fit.tau:.0f} +- {1000 * fit.tau_std:.0f} ms"
        lead = fit.tau - LEAD_STDS * fit.tau_std  # the lower bound (module docstring)
        if math.isfinite(std[i]):
            notes.append(f"{name}: the regression resolves it and it stands (at the odometry's rate: {found})")
        elif fit.tau_std > LAG_REL_STD_MAX * fit.tau:
            notes.append(f"{name}: the odometry's rate does not determine it either ({found}); the regression's stands")
        elif lead * theta[gain_i] <= theta[i]:
            notes.append(f"{name}: at the odometry's rate {found}, whose lower bound ({LEAD_STDS:g} standard errors "
                         f"under it) is no longer than the regression's T/10; the regression's stands")
        else:
            theta[i], std[i] = lead * theta[gain_i], fit.tau_std * theta[gain_i]
            notes = [n for n in notes if not n.startswith(f"{name}:")]
            changed.append(name)
            notes.append(f"{name}: fitted sample by sample at the odometry's period ({1000 * rec.period:g} ms): "
                         f"{found}; {1000 * lead:.0f} ms taken, its lower bound ({LEAD_STDS:g} standard errors "
                         "under it: the lead the data are sure of)")
    delay = result.delay
    if changed and lags.delay > 0.0:
        delay += lags.delay
        notes.append(f"the velocities are {1000 * lags.delay:.0f} ms later than the delay taken out, at the odometry's "
                     f"rate: the measurement delay is {1000 * delay:.0f} ms")
    elif changed:
        notes.append(f"{' and '.join(changed)}: a measurement delay beyond the {1000 * delay:.0f} ms taken out reads as "
                     "lag in these data, and leading it pushes the base ahead of its command: if the odometry is later "
                     "than its rolling mean (driver, transport), give the whole delay with --delay")
    return replace(result, theta=tuple(theta), theta_std=tuple(std), notes=notes, delay=delay)
