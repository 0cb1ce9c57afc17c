"""Identification of theta from recorded commands and measured velocities.

The dynamic model of reference [16] is linear in theta::

    u_ref = theta1 u' - theta3 w^2 + theta4 u
    w_ref = theta2 w' + theta5 u w + theta6 w

and the line of work of [16] identifies it by least squares from an
excitation run: the commands the base received (cmd_vel) and the velocities
it measured (odometry twist).

Discretisation. The command is held over each period [t_k, t_k+1) (zero-order
hold) while the odometry samples u, w at t_k. Integrating the model over one
period and writing the period means of u and w^2 by the trapezoid rule gives,
per period k (T = t_k+1 - t_k)::

    u_ref_k = c1 (u_k+1 - u_k)/T - theta3 (w_k^2 + w_k+1^2)/2 + theta4 (u_k + u_k+1)/2

This is the Tustin (bilinear) form of the model, and for the linear part it
is not an approximation: with the input held, the exact sampled response
u_k+1 = alpha u_k + (1 - alpha) u_ref_k / theta4, alpha = exp(-theta4 T / theta1),
is the same recursion with c1 = theta4 T (1/(1 - alpha) - 1/2), i.e.::

    theta1 = theta4 T / ln((2 c1 + theta4 T) / (2 c1 - theta4 T))

(:func:`from_tustin`). Regressing on the sampled derivative as if the input
were continuous would instead find c1, about 1 % above theta1 at T = 0.1 s
for the Pioneer. The small w^2 (u w) term is taken as its trapezoid mean over
the period, a second-order approximation on a term that is itself small.
The angular axis is the same with (w, theta2, theta5 u w, theta6).

Noise. The odometry's velocities are noisy and they are regressors here, so
plain least squares on raw differences is biased toward zero (errors in
variables): at T = 0.1 s and the reference model's noise the raw (u_k+1 -
u_k)/T has a noise variance several times the signal's. Every column and the
regressand are therefore filtered by one Savitzky-Golay smoother
(``scipy.signal.savgol_filter``, quadratic, ``window`` seconds): the same
linear filter on both sides keeps the relation exact, and on the difference
column it is a smoothing differentiator (its kernel is the difference of the
smoothing kernel). The filter trades noise only, not bias.

Limits. Where the plant is on a limit (a velocity at u_max / w_max, or an
acceleration clipped to du_max / dw_max) the model does not hold; those
periods, and the filter's half window around them, are left out: first by
the measured (smoothed) velocities and accelerations, then by the
accelerations the first fit predicts from the commands.

Fast bases. A base whose velocity follows its command within one period
(a sampled pole at or below zero) has a lag this period cannot resolve:
theta1 (theta2) is then set to a time constant of T/10 with a note, and the
rest of the fit stands (:func:`_lag`).

Uncertainty. The filtered residuals are correlated over about one window, so
the standard errors come from a Newey-West (Bartlett) covariance with that
many lags, not from the textbook (X'X)^-1 s^2; theta1 and theta2 carry the
delta-method error of :func:`from_tustin`.

Validation. The last ``holdout`` share of each record is not used by the
fit: the fitted model (:class:`~unicycle_control.core.model.DynamicPlant`,
with the plant's limits) is driven there by the recorded commands from the
measured initial velocity, and the variance accounted for,
VAF = 1 - var(measured - replayed) / var(measured), is reported per axis.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
from scipy.signal import savgol_filter

from .model import DynamicPlant, Limits, PlantState, RobotParams, acceleration_demand, dynamic_coefficients

#: Shortest record the tool accepts [s] (a few filter windows and loops of the excitation).
MIN_DURATION = 20.0
#: Fewest periods the fit must keep after the limits are left out.
MIN_PERIODS = 100
#: Largest condition number of a column-normalised regressor matrix that still identifies.
COND_MAX = 1e3
#: Largest relative standard error of theta1, theta2, theta4, theta6 that counts as identified.
REL_STD_MAX = 0.2
#: An unresolved lag (the base follows within a period) is taken as theta = k T / this.
UNRESOLVED_LAG = 10.0
#: Share of a limit from which the plant counts as on it.
LIMIT_MARGIN = 0.95
THETA_NAMES = ("theta1", "theta2", "theta3", "theta4", "theta5", "theta6")


class IdentificationError(ValueError):
    """The data cannot identify the model (message is one line naming why)."""


@dataclass(frozen=True)
class Record:
    """Signals on a uniform grid t_k = t0 + k T (k = 0..N-1).

    ``u``, ``w`` [m/s, rad/s] are the measured velocities at t_k; ``u_cmd``,
    ``w_cmd`` the commands held over [t_k, t_k+1) (the mean of the command
    over that period when it changes within it; the last entry is unused).
    """

    period: float  # [s] T
    u: np.ndarray
    w: np.ndarray
    u_cmd: np.ndarray
    w_cmd: np.ndarray
    t0: float = 0.0  # [s]
    label: str = ""

    def __post_init__(self) -> None:
        n = len(self.u)
        if not all(len(v) == n for v in (self.w, self.u_cmd, self.w_cmd)):
            raise ValueError("u, w, u_cmd and w_cmd must have the same length")
        if not (self.period > 0.0 and math.isfinite(self.period)):
            raise ValueError(f"period must be positive, got {self.period!r}")

    @property
    def duration(self) -> float:
        """Time covered by the record [s]."""
        return max(len(self.u) - 1, 0) * self.period


def hold_average(t_cmd: np.ndarray, v_cmd: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mean over each [edges[i], edges[i+1]) of the piecewise-constant signal
    that takes ``v_cmd[j]`` from ``t_cmd[j]`` to ``t_cmd[j+1]`` (zero before
    the first command, the last command after the last stamp).

    Returns len(edges) - 1 means. ``t_cmd`` must be increasing.
    """
    t_cmd, v_cmd, edges = (np.asarray(a, dtype=float) for a in (t_cmd, v_cmd, edges))
    knots = np.concatenate(([min(edges[0], t_cmd[0])], t_cmd, [max(edges[-1], t_cmd[-1])]))
    values = np.concatenate(([0.0], v_cmd))
    integral = np.concatenate(([0.0], np.cumsum(values * np.diff(knots))))  # F(knot)

    def F(t: np.ndarray) -> np.ndarray:
        j = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(values) - 1)
        return integral[j] + values[j] * (t - knots[j])

    return np.diff(F(edges)) / np.diff(edges)


def resample(t_odom, u, w, t_cmd, u_cmd, w_cmd, *, period: float | None = None, label: str = "") -> Record:
    """A :class:`Record` from time-stamped samples [s].

    The grid runs from the first odometry stamp at or after the first command
    to the last odometry stamp, with ``period`` (default: the median odometry
    interval); u, w are interpolated linearly onto it (an identity when the
    odometry is already on the grid, as in lockstep) and each command is the
    mean of the held commands over the grid period (:func:`hold_average`).
    """
    t_odom, u, w = (np.asarray(a, dtype=float) for a in (t_odom, u, w))
    t_cmd, u_cmd, w_cmd = (np.asarray(a, dtype=float) for a in (t_cmd, u_cmd, w_cmd))
    if len(t_odom) < 2 or len(t_cmd) < 1:
        raise IdentificationError(f"too short: {len(t_odom)} odometry and {len(t_cmd)} command messages")
    if period is None:
        period = float(np.median(np.diff(t_odom)))
    if not period > 0.0:
        raise IdentificationError("odometry stamps do not increase: cannot build a time grid")
    start = t_odom[np.searchsorted(t_odom, t_cmd[0] - 1e-9 * period)] if t_cmd[0] <= t_odom[-1] else t_odom[-1]
    n = int(math.floor((t_odom[-1] - start) / period + 1e-6)) + 1
    grid = start + period * np.arange(n)
    edges = np.append(grid, grid[-1] + period)
    return Record(period, np.interp(grid, t_odom, u), np.interp(grid, t_odom, w),
                  hold_average(t_cmd, u_cmd, edges), hold_average(t_cmd, w_cmd, edges), float(start), label)


def regressors(u, w, u_cmd, w_cmd, period: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The per-period regression of both axes (see the module docstring).

    For k = 0..N-2, with mean(x) = (x_k + x_k+1)/2 and D(x) = (x_k+1 - x_k)/T::

        Xu[k] = [D(u), -mean(w^2), mean(u)],   yu[k] = u_cmd[k]   (coefficients c1, theta3, theta4)
        Xw[k] = [D(w),  mean(u w), mean(w)],   yw[k] = w_cmd[k]   (coefficients c2, theta5, theta6)

    Returns (Xu, yu, Xw, yw), X of shape (N-1, 3).
    """
    u, w, u_cmd, w_cmd = (np.asarray(a, dtype=float) for a in (u, w, u_cmd, w_cmd))

    def mean(x: np.ndarray) -> np.ndarray:
        return 0.5 * (x[:-1] + x[1:])

    xu = np.column_stack((np.diff(u) / period, -mean(w * w), mean(u)))
    xw = np.column_stack((np.diff(w) / period, mean(u * w), mean(w)))
    return xu, u_cmd[:-1].copy(), xw, w_cmd[:-1].copy()


def smooth(a: np.ndarray, window: int) -> np.ndarray:
    """The Savitzky-Golay smoother (quadratic, ``window`` samples, odd) along axis 0, applied twice.

    Twice: one pass has a kernel that ends in a step at the window's edges,
    which as a differentiator lets through several times more noise than
    the two-pass kernel, which tapers to zero (2-3x less noise std on
    D(u) for the same window in the reference model's noise).
    """
    once = savgol_filter(np.asarray(a, dtype=float), window, 2, axis=0, mode="interp")
    return savgol_filter(once, window, 2, axis=0, mode="interp")


@dataclass(frozen=True)
class LeastSquares:
    """Result of :func:`least_squares`: coefficients, their covariance, residuals."""

    coef: np.ndarray
    cov: np.ndarray
    residual: np.ndarray
    condition: float  # of the column-normalised regressor matrix

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(np.diag(self.cov))


def least_squares(x: np.ndarray, y: np.ndarray, lags: int = 0) -> LeastSquares:
    """Ordinary least squares y ~ x b with a Newey-West covariance.

    cov(b) = (X'X)^-1 S (X'X)^-1, S = sum_{l=-L..L} (1 - |l|/(L+1)) sum_k e_k e_k-l x_k x_k-l'
    (L = ``lags``; L = 0 is the heteroscedasticity-robust White covariance).
    """
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    scale = np.sqrt(np.mean(x * x, axis=0))
    scale[scale == 0.0] = 1.0
    sv = np.linalg.svd(x / scale, compute_uv=False)
    condition = float(sv[0] / sv[-1]) if sv[-1] > 0.0 else math.inf
    coef, *_ = np.linalg.lstsq(x, y, rcond=None)
    e = y - x @ coef
    xe = x * e[:, None]
    s = xe.T @ xe
    for lag in range(1, min(lags, len(y) - 1) + 1):
        g = xe[lag:].T @ xe[:-lag]
        s += (1.0 - lag / (lags + 1.0)) * (g + g.T)
    inv = np.linalg.pinv(x.T @ x)
    return LeastSquares(coef, inv @ s @ inv, e, condition)


def from_tustin(c: float, k: float, period: float) -> tuple[float, tuple[float, float]]:
    """theta1 (or theta2) from the Tustin coefficient ``c`` and theta4 (theta6) ``k``.

    theta = k T / ln((2c + kT) / (2c - kT)); returns (theta, (d theta/dc, d theta/dk)).
    Raises IdentificationError when 2c <= kT (no first-order lag has that response).
    """
    kt = k * period
    if not (k > 0.0 and 2.0 * c > kt):
        raise IdentificationError(f"the fit is not a stable first-order lag (c = {c:.4g}, k = {k:.4g} at T = {period:g} s)")
    lo, hi = 2.0 * c - kt, 2.0 * c + kt
    log = math.log(hi / lo)
    theta = kt / log
    dlog_dc = 2.0 / hi - 2.0 / lo
    dlog_dk = period / hi + period / lo
    return theta, (-kt / log**2 * dlog_dc, period / log - kt / log**2 * dlog_dk)


@dataclass(frozen=True)
class Identification:
    """theta identified from one or more records, with what qualifies it."""

    theta: tuple[float, ...]
    theta_std: tuple[float, ...]
    vaf: dict[str, float]  # held-out variance accounted for [%], keys "u", "w" (NaN without holdout)
    periods_used: int  # periods the fit used
    periods_total: int  # periods in the fit parts of the records
    periods_on_limit: int  # of those, left out (on a limit, with the filter's half window)
    periods_holdout: int
    window: float  # [s] filter window
    period: float  # [s]
    condition: tuple[float, float]  # of the linear and angular regressor matrices
    notes: list[str] = field(default_factory=list)
    delay: float = 0.0  # [s] measurement delay the fit took out (identify's ``delay``)
    delay_estimate: float = math.nan  # [s] estimate_delay's (NaN when not estimated)
    delay_std: float = math.nan  # [s] its standard error (NaN when not estimated)

    def summary(self) -> dict:
        """A JSON-ready dictionary (the object of ``unicycle-identify --json``; NaN written as null)."""
        def finite(v: float):
            return v if math.isfinite(v) else None

        return {
            "theta": list(self.theta), "theta_std": [finite(v) for v in self.theta_std],
            "vaf": {k: finite(v) for k, v in self.vaf.items()},
            "periods_used": self.periods_used, "periods_total": self.periods_total,
            "periods_on_limit": self.periods_on_limit, "periods_holdout": self.periods_holdout,
            "window": self.window, "period": self.period, "condition": list(self.condition),
            "notes": list(self.notes), "delay_s": self.delay,
            "delay_estimate_s": finite(self.delay_estimate), "delay_std_s": finite(self.delay_std),
        }


def _window_samples(window: float, period: float) -> int:
    n = int(round(window / period))
    return max(5, n + 1 - n % 2)  # odd, at least 5 (a quadratic needs 3)


def _limit_mask(rec: Record, limits: Limits, half: int, window: int, fit=None) -> np.ndarray:
    """True for each period k of ``rec`` (N-1) where the plant may be on a limit, widened by ``half``.

    ``fit``: None, or (theta, names of the unresolved lags) of a first fit."""
    su, sw = smooth(rec.u, window), smooth(rec.w, window)
    du, dw = np.diff(su) / rec.period, np.diff(sw) / rec.period
    m = LIMIT_MARGIN
    on = (np.abs(su[:-1]) >= m * limits.u_max) | (np.abs(su[1:]) >= m * limits.u_max)
    on |= (np.abs(sw[:-1]) >= m * limits.w_max) | (np.abs(sw[1:]) >= m * limits.w_max)
    on |= (np.abs(du) >= m * limits.du_max) | (np.abs(dw) >= m * limits.dw_max)
    if fit is not None:  # accelerations the model predicts right after each command
        theta, unresolved = fit
        c = dynamic_coefficients(theta)
        du_model, dw_model = acceleration_demand(su[:-1], sw[:-1], c[2] * rec.u_cmd[:-1], c[5] * rec.w_cmd[:-1], c)
        if "theta1" not in unresolved:
            on |= np.abs(du_model) >= limits.du_max
        if "theta2" not in unresolved:
            on |= np.abs(dw_model) >= limits.dw_max
    if half > 0 and on.any():  # the two passes reach 2 * half periods
        on = np.convolve(on.astype(float), np.ones(2 * half + 1), mode="same") > 0.0
    return on


def _split(rec: Record, holdout: float) -> tuple[Record, Record | None]:
    """The fit part and the held-out tail of a record."""
    n = len(rec.u)
    k = int(round(n * (1.0 - holdout))) if holdout > 0.0 else n
    if k >= n - 1:
        return rec, None
    def part(a: slice, t0: float) -> Record:
        return Record(rec.period, rec.u[a], rec.w[a], rec.u_cmd[a], rec.w_cmd[a], t0, rec.label)
    return part(slice(0, k), rec.t0), part(slice(k, n), rec.t0 + k * rec.period)


def _filtered_rows(parts: Sequence[Record], limits: Limits, window: int, fit, extra=None) -> tuple:
    """The filtered regression rows of both axes off the limits: (au, aw, used, total).

    Each row is [X, y] (:func:`regressors`), or [X, z, y] with ``extra``, one
    (zu, zw) per part: one more column per axis (a value per period, N-1)."""
    half = 2 * (window // 2)  # reach of the two filter passes
    rows_u, rows_w = [], []
    total = used = 0
    for i, rec in enumerate(parts):
        xu, yu, xw, yw = regressors(rec.u, rec.w, rec.u_cmd, rec.w_cmd, rec.period)
        if extra is not None:
            zu, zw = extra[i]
            xu, xw = np.column_stack((xu, zu)), np.column_stack((xw, zw))
        keep = ~_limit_mask(rec, limits, half, window, fit)
        total += len(keep)
        # Filter first (on the whole record: the filter needs its neighbours), then drop.
        rows_u.append(smooth(np.column_stack((xu, yu)), window)[keep])
        rows_w.append(smooth(np.column_stack((xw, yw)), window)[keep])
        used += int(keep.sum())
    if used < MIN_PERIODS:
        raise IdentificationError(
            f"the plant is on a limit most of the time: {used} of {total} periods off the limits (with the filter's "
            f"reach), need at least {MIN_PERIODS}; slow the excitation down (excitation_speed) or give the base's limits")
    return np.concatenate(rows_u), np.concatenate(rows_w), used, total


def _fit(parts: Sequence[Record], limits: Limits, window: int, fit) -> tuple:
    """One least-squares pass over the fit parts; returns (theta, std, counts, conditions, unresolved, (lsu, lsw))."""
    au, aw, used, total = _filtered_rows(parts, limits, window, fit)
    lsu = least_squares(au[:, :3], au[:, 3], lags=window)
    lsw = least_squares(aw[:, :3], aw[:, 3], lags=window)
    for axis, ls in (("linear", lsu), ("angular", lsw)):
        if ls.condition > COND_MAX:
            raise IdentificationError(
                f"no excitation on the {axis} axis: the regressors are nearly dependent (condition {ls.condition:.3g} > "
                f"{COND_MAX:g}); drive an excitation run whose speed and turn rate vary (trajectory: excitation)")
    period = parts[0].period
    t1, s1, fast1 = _lag(lsu, period, "theta1")
    t2, s2, fast2 = _lag(lsw, period, "theta2")
    theta = (t1, t2, lsu.coef[1], lsu.coef[2], lsw.coef[1], lsw.coef[2])
    std = (s1, s2, *(math.sqrt(max(v, 0.0)) for v in (lsu.cov[1, 1], lsu.cov[2, 2], lsw.cov[1, 1], lsw.cov[2, 2])))
    fast = tuple(name for name, f in (("theta1", fast1), ("theta2", fast2)) if f)
    return theta, std, (used, total), (lsu.condition, lsw.condition), fast, (lsu, lsw)


def _lag(ls: LeastSquares, period: float, name: str) -> tuple[float, float, bool]:
    """(theta1 or theta2, its standard error, unresolved) from one axis's fit (c, theta3|5, theta4|6).

    A fitted Tustin coefficient c at or below k T / 2 (a sampled pole <= 0) is
    what a base gives whose velocity follows its command within a period: if
    c is at or below k T / 2 (no first-order lag has that response), or
    well determined (standard error below REL_STD_MAX of k T / 2) and not
    above k T / 2 by more than two standard errors, the lag is taken as
    unresolved, theta = k T / :data:`UNRESOLVED_LAG` (a time
    constant of T/10, no different from none at this period) and its standard
    error NaN; otherwise the data do not determine it (IdentificationError).
    """
    c, _, k = ls.coef
    std_c = math.sqrt(max(ls.cov[0, 0], 0.0))
    bound = 0.5 * k * period
    if k > 0.0 and (c <= bound or (std_c < REL_STD_MAX * bound and c - 2.0 * std_c <= bound)):
        return k * period / UNRESOLVED_LAG, math.nan, True
    try:
        theta, (jc, jk) = from_tustin(c, k, period)
    except IdentificationError as exc:
        raise IdentificationError(f"no excitation, or not this model: {exc}; drive an excitation run "
                                  "(trajectory: excitation)") from None
    var = jc**2 * ls.cov[0, 0] + 2.0 * jc * jk * ls.cov[0, 2] + jk**2 * ls.cov[2, 2]
    return theta, math.sqrt(max(var, 0.0)), False


def _two_pass(records: Sequence[Record], limits: Limits, window: int) -> tuple:
    """:func:`_fit` twice: the second pass also leaves out the periods where the
    first fit predicts an acceleration beyond the limits (on the axes whose lag
    it resolved)."""
    first = _fit(records, limits, window, None)
    _check_physical(first[0])
    out = _fit(records, limits, window, (first[0], first[4]))
    _check_physical(out[0])
    return out


def _check_physical(theta) -> None:
    try:
        RobotParams(theta=tuple(theta))
    except ValueError as exc:
        raise IdentificationError(f"the data do not identify the model: {exc}") from None


def replay(theta: Sequence[float], rec: Record, limits: Limits) -> tuple[np.ndarray, np.ndarray]:
    """u, w of the model ``theta`` driven by the record's commands from its first measured velocity.

    RK4 substeps of at most half the faster time constant (theta1/theta4,
    theta2/theta6): an unresolved lag of T/10 in one step per period would be
    outside RK4's stability region and the replay would diverge."""
    tau = min(theta[0] / theta[3], theta[1] / theta[5])
    substeps = max(1, math.ceil(2.0 * rec.period / tau)) if tau > 0.0 else 1
    plant = DynamicPlant(RobotParams(theta=tuple(theta), limits=limits), PlantState(0.0, 0.0, 0.0, float(rec.u[0]), float(rec.w[0])),
                         substeps)
    n = len(rec.u)
    out = np.empty((n, 2))
    out[0] = rec.u[0], rec.w[0]
    for k in range(n - 1):
        s = plant.step(float(rec.u_cmd[k]), float(rec.w_cmd[k]), rec.period)
        out[k + 1] = s.u, s.w
    return out[:, 0], out[:, 1]


def vaf(measured: np.ndarray, predicted: np.ndarray) -> float:
    """Variance accounted for [%]: 100 (1 - var(measured - predicted) / var(measured))."""
    measured, predicted = np.asarray(measured, dtype=float), np.asarray(predicted, dtype=float)
    spread = float(np.var(measured))
    return 100.0 * (1.0 - float(np.var(measured - predicted)) / spread) if spread > 0.0 else math.nan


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
        ls = _fit([delayed(r, delay) for r in parts], limits, window, None)[5]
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
    :func:`delay_commands` (the first-pass fit of :func:`identify`, theta free
    at each d) and scored by the Gaussian profile criterion
    N (ln RSS_u/N + ln RSS_w/N) of the two axes (one delay for both); the
    minimum is refined by a parabola through its grid neighbours and held to
    [0, max_delay]. Only the fit parts are used (``holdout`` as in
    :func:`identify`), so the held-out VAF stays held out.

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
    steps = _window_samples(window, period)
    parts = [f for f, _ in (_split(r, holdout) for r in records) if len(f.u) > steps]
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
        au, aw, _, _ = _filtered_rows(shifted, limits, window, None, extra)
    except IdentificationError:
        return math.nan
    inv = []
    for a in (au, aw):
        var = least_squares(a[:, :4], a[:, 4], lags=window).cov[3, 3]
        if var > 0.0:
            inv.append(1.0 / var)
    return 1.0 / math.sqrt(sum(inv)) if inv else math.nan



def identify(records: Sequence[Record], *, limits: Limits = Limits(), window: float = 3.0,
             holdout: float = 0.25, delay: float | str = 0.0, max_delay: float = 0.0) -> Identification:
    """theta by least squares from ``records`` (see the module docstring).

    Args:
        records: one or more records with the same period.
        limits: the plant's limits (periods on them are left out).
        window: Savitzky-Golay window [s].
        holdout: share of each record (its end) kept out of the fit for the VAF; 0 = none.
        delay: the velocities' measurement delay [s] to take out, known (e.g. a
            rolling mean of N velocities at f Hz: N / (2 f)), or "estimate" (the estimate's):
            theta is fitted (and the VAF scored) with the commands delayed by it
            (:func:`delayed`); 0: the velocities are taken as the base's.
        max_delay: > 0: estimate the delay in [0, max_delay] s (:func:`estimate_delay`)
            and report it (``delay_estimate``, ``delay_std``; a note when it exceeds
            :data:`DELAY_SIGNIFICANCE` standard errors) without taking it out.
    Raises IdentificationError (one line) when the records cannot identify the model.
    """
    if not records:
        raise IdentificationError("no records")
    period = records[0].period
    if any(abs(r.period - period) > 1e-6 * period for r in records):
        raise IdentificationError("the records have different periods: " + ", ".join(f"{r.period:g} s" for r in records))
    if not 0.0 <= holdout < 1.0:
        raise ValueError(f"holdout must be in [0, 1), got {holdout!r}")
    duration = sum(r.duration for r in records)
    if duration < MIN_DURATION:
        raise IdentificationError(f"too short: {duration:.1f} s of odometry with commands, need at least {MIN_DURATION:g} s")
    for r in records:
        for name in ("u", "w", "u_cmd", "w_cmd"):
            if not np.all(np.isfinite(getattr(r, name))):
                raise IdentificationError(f"{r.label or 'record'}: {name} holds NaN or inf")
    steps = _window_samples(window, period)
    splits = [_split(r, holdout) for r in records]
    fits = [f for f, _ in splits if len(f.u) > steps]
    if not fits:
        raise IdentificationError(f"too short: no record is longer than the filter window ({steps * period:g} s)")
    std_u = max(float(np.std(f.u)) for f in fits)
    std_w = max(float(np.std(f.w)) for f in fits)
    if std_u < 0.01 or std_w < 0.02:
        raise IdentificationError(
            f"no excitation: the measured velocities hardly vary (std u {std_u:.3g} m/s, w {std_w:.3g} rad/s); "
            "drive an excitation run (trajectory: excitation)")
    notes: list[str] = []
    estimate = DelayEstimate(math.nan, math.nan, np.zeros(0), np.zeros(0))
    if max_delay > 0.0 or delay == "estimate":
        estimate = estimate_delay(records, limits=limits, window=window, holdout=holdout, max_delay=max_delay or MAX_DELAY)
        if delay == "estimate":
            delay = estimate.delay
        elif estimate.delay > DELAY_SIGNIFICANCE * estimate.std:
            notes.append(f"the velocities seem {1000 * estimate.delay:.0f} +- {1000 * estimate.std:.0f} ms late: fit "
                         "with that delay taken out (--delay estimate, or the known delay --delay S)")
    if isinstance(delay, str) or not (delay >= 0.0 and math.isfinite(delay)):
        raise ValueError(f"delay must be a non-negative number of seconds or 'estimate', got {delay!r}")
    if delay > 0.0:
        records = [delayed(r, delay) for r in records]
        splits = [_split(r, holdout) for r in records]
        fits = [f for f, _ in splits if len(f.u) > steps]
    whole = [r for r in records if len(r.u) > steps]
    try:
        theta, std, (used, total), cond, fast, _ = _two_pass(whole, limits, steps)
    except IdentificationError as exc:
        if delay > 0.0:
            raise IdentificationError(f"with the {1000 * delay:.0f} ms delay taken out (perhaps no lag this period "
                                      f"resolves is left: try a shorter delay, or none): {exc}") from None
        raise
    notes += [
        f"{name}: the base's velocity follows its command within one period (T = {period:g} s), faster than this "
        f"period resolves; {name} set to {theta[THETA_NAMES.index(name)]:.3g} (a lag of T/{UNRESOLVED_LAG:g}, no "
        "different from none at this period; its standard error is unknown). Record at a shorter period to resolve it"
        for name in fast]
    for i in (0, 1, 3, 5):
        if std[i] > REL_STD_MAX * abs(theta[i]):
            raise IdentificationError(
                f"no excitation: these data do not determine {THETA_NAMES[i]} (standard error {100 * std[i] / abs(theta[i]):.0f} % "
                f"of its value, more than {100 * REL_STD_MAX:.0f} %); drive an excitation run (trajectory: excitation)")
    tests = [h for _, h in splits if h is not None and len(h.u) > 2]
    scores = {"u": math.nan, "w": math.nan}
    if tests:
        try:
            held = _two_pass(fits, limits, steps)[0]
        except IdentificationError as exc:
            notes.append(f"no VAF: the fit without the held-out part failed ({exc})")
        else:
            pred = [replay(held, h, limits) for h in tests]
            scores["u"] = vaf(np.concatenate([h.u for h in tests]), np.concatenate([p[0] for p in pred]))
            scores["w"] = vaf(np.concatenate([h.w for h in tests]), np.concatenate([p[1] for p in pred]))
    elif holdout > 0.0:
        notes.append("no held-out part long enough for the VAF")
    return Identification(
        theta=tuple(float(v) for v in theta), theta_std=tuple(float(v) for v in std), vaf=scores,
        periods_used=used, periods_total=total, periods_on_limit=total - used,
        periods_holdout=sum(len(h.u) - 1 for h in tests), window=steps * period, period=period,
        condition=(float(cond[0]), float(cond[1])), notes=notes, delay=float(delay),
        delay_estimate=estimate.delay, delay_std=estimate.std)


def record_from_simulation(result, label: str = "simulation") -> Record:
    """The :class:`Record` an offline run (:func:`~unicycle_control.core.simulation.simulate`)
    would have recorded: the commands it sent (u_ref, w_ref) and the
    velocities robot_sim publishes on odom (um, wm: as the controllers
    measured them, noise and the physics plant's wheel odometry included)."""
    exp, s = result.experiment, result.series
    return Record(exp.period, s["um"].copy(), s["wm"].copy(), s["u_ref"].copy(), s["w_ref"].copy(),
                  float(s["t"][0]) if len(s["t"]) else 0.0, label)


#: Half-width of the projection box of a well-determined theta_i, in standard errors.
BOUND_STDS = 4.0
#: Smallest half-width of the box of theta1, theta2, theta4, theta6, as a share of the value.
BOUND_REL = 0.5


@dataclass(frozen=True)
class Recommendation:
    """How to run dynamic_compensator on the identified base (:func:`recommend`)."""

    compensate: bool  # dynamic_compensator.compensate
    adapt: bool  # dynamic_compensator.adapt
    time_constants: tuple[float, float]  # [s] theta1/theta4, theta2/theta6
    period: float  # [s] control period T
    theta_min: tuple[float, ...]  # projection box, should adaptation be switched on
    theta_max: tuple[float, ...]
    reason: str  # one sentence: the rule and its physical reason
    measurement_delay: float = 0.0  # [s] dynamic_compensator.measurement_delay (the delay taken out, when compensating)

    @property
    def mode(self) -> str:
        """'adaptive', 'fixed' (eq. 10/11, estimate held) or 'off' (pass-through)."""
        return "off" if not self.compensate else ("adaptive" if self.adapt else "fixed")

    def params(self) -> dict:
        """dynamic_compensator's parameters for this recommendation."""
        return {"compensate": self.compensate, "adapt": self.adapt, "measurement_delay": self.measurement_delay,
                "theta_min": list(self.theta_min), "theta_max": list(self.theta_max)}


def projection_box(theta: Sequence[float], theta_std: Sequence[float]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Bounds for the adaptive law around an identified theta.

    theta1, theta2, theta4, theta6 (time-constant and gain terms, positive
    for any base that moves forward when told to): theta_i +- max(BOUND_STDS
    std_i, BOUND_REL theta_i), so within [theta_i / 2, 3 theta_i / 2] at
    least, and never below zero; an unresolved lag (std NaN) gets
    [0, 2 theta_i]. theta3, theta5 (the small Coriolis-like terms, either
    sign): theta_i +- max(BOUND_STDS std_i, |theta_i|).
    """
    lo, hi = [], []
    for i, (v, s) in enumerate(zip(theta, theta_std)):
        signed = i in (0, 1, 3, 5)
        if not math.isfinite(s):
            half = abs(v)
        else:
            half = max(BOUND_STDS * float(s), BOUND_REL * v if signed else abs(v))
        lo.append(max(v - half, 0.0) if signed else v - half)
        hi.append(v + half)
    return tuple(lo), tuple(hi)


def recommend(theta: Sequence[float], theta_std: Sequence[float], period: float, delay: float = 0.0) -> Recommendation:
    """Whether dynamic compensation helps this base, from its identified model and measurement delay.

    The rule compares the base's time constants tau_u = theta1/theta4 and
    tau_w = theta2/theta6 with the control period T, and looks at the
    odometry's measurement delay d taken out of the fit (``--delay``):

    * min(tau_u, tau_w) + d >= T: compensate, with the estimate held at the
      identified theta (``fixed``), and with d > 0 the velocities predicted
      over the delay (``measurement_delay: d``, core.predictor). The lag the
      controllers see spans a control period or more, so the kinematic
      controller alone tracks with a velocity that trails its command over
      several periods, and eq. 10/11 (a feed-forward of the model's inverse
      plus feedback on the velocity error) can take that lag out at this
      sampling rate. Held, not adapting: theta is already the least-squares
      estimate of the data; the gradient law on a base that is not exactly
      the model (wheel servos, odometry filtering) moves theta_hat to absorb
      what the model lacks, not toward theta.
    * otherwise, with d > 0: ``fixed`` with the predictor too. The base
      follows its command within a period, and what made compensation push
      such a base ahead of its command, feedback on a late velocity, is
      gone: the feedback acts on the velocity predicted over d, and the lead
      terms are those of the short lag fitted without the delay.
    * otherwise (d = 0): ``off`` (pass the desired velocity through). Within
      one period the base reaches more than 1 - 1/e of any command (sampled
      pole exp(-T/tau) < 0.37): at this period it is a unit gain, which is
      what the kinematic controller assumes. The compensator's lead terms
      theta1 ud', theta2 wd' (a backward difference over the period) and its
      feedback on the (lagged) odometry then push the velocity ahead of the
      command: nothing is left to compensate that a period can resolve.

    The rule uses no tracking figure (docs/physics.md has those that support
    each branch). The box (for switching adaptation on, e.g. for a payload) is
    :func:`projection_box`.
    """
    tau = (theta[0] / theta[3], theta[1] / theta[5])
    lo, hi = projection_box(theta, theta_std)
    tau_min = min(tau)
    held = ("compensate with the identified theta held (adapt: false)" +
            (", the velocities predicted over the delay (measurement_delay)" if delay > 0.0 else ""))
    if tau_min + delay >= period:
        seen = (f"time constants {1000 * tau[0]:.0f} ms (linear) and {1000 * tau[1]:.0f} ms (angular)" +
                (f" plus the measurement delay {1000 * delay:.0f} ms" if delay > 0.0 else ""))
        reason = (f"{seen} are at least the control period {1000 * period:.0f} ms: the base lags over a period or "
                  f"more, which eq. 10/11 can take out at this rate; {held}")
        return Recommendation(True, False, tau, period, lo, hi, reason, delay)
    fast = (f"time constant {1000 * tau_min:.0f} ms is less than the control period {1000 * period:.0f} ms: the base "
            "follows its command within a period")
    if delay > 0.0:
        reason = (f"{fast}, but its odometry is {1000 * delay:.0f} ms late and that is taken out: with the feedback on "
                  f"the velocity predicted over the delay the compensator no longer pushes it ahead of its command; {held}")
        return Recommendation(True, False, tau, period, lo, hi, reason, delay)
    reason = (f"{fast} (what the kinematic controller assumes), and the compensator's lead and velocity feedback would "
              "only push it ahead of the command; pass the command through (compensate: false)")
    return Recommendation(False, False, tau, period, lo, hi, reason, 0.0)
