"""The least-squares fit of theta: the per-period regression of the model
(:mod:`~unicycle_control.core.identification`), filtered and off the limits,
in two passes (:func:`two_pass`).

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
(a sampled pole at or below zero) has a lag this period cannot resolve, and
so has one whose time constant is under a period but which the data do not
determine while they determine the axis's gain (what is left of a lag after
a measurement delay is taken out): theta1 (theta2) is then set to a time
constant of T/10 with a note, and the rest of the fit stands (:func:`_lag`).

Uncertainty. The filtered residuals are correlated over about one window, so
the standard errors come from a Newey-West (Bartlett) covariance with that
many lags, not from the textbook (X'X)^-1 s^2; theta1 and theta2 carry the
delta-method error of :func:`from_tustin`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.signal import savgol_filter

from ..model import Limits, RobotParams, acceleration_demand, dynamic_coefficients
from .record import IdentificationError, Record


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


def window_samples(window: float, period: float) -> int:
    """The filter window ``window`` [s] in samples of ``period`` [s]: odd, at least 5."""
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


def split_holdout(rec: Record, holdout: float) -> tuple[Record, Record | None]:
    """The fit part and the held-out tail of a record."""
    n = len(rec.u)
    k = int(round(n * (1.0 - holdout))) if holdout > 0.0 else n
    if k >= n - 1:
        return rec, None
    def part(a: slice, t0: float) -> Record:
        return Record(rec.period, rec.u[a], rec.w[a], rec.u_cmd[a], rec.w_cmd[a], t0, rec.label)
    return part(slice(0, k), rec.t0), part(slice(k, n), rec.t0 + k * rec.period)


def filtered_rows(parts: Sequence[Record], limits: Limits, window: int, fit, extra=None) -> tuple:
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
            f"on a limit: the plant is on a limit most of the time: {used} of {total} periods off the limits (with the filter's "
            f"reach), need at least {MIN_PERIODS}; slow the excitation down (excitation_speed) or give the base's limits")
    return np.concatenate(rows_u), np.concatenate(rows_w), used, total


def one_pass(parts: Sequence[Record], limits: Limits, window: int, fit, delayed: bool = False) -> tuple:
    """One least-squares pass over the fit parts; returns (theta, std, counts, conditions, unresolved, (lsu, lsw),
    why), ``why`` mapping each unresolved lag's name to :func:`_lag`'s reason ("within" or "undetermined")."""
    au, aw, used, total = filtered_rows(parts, limits, window, fit)
    lsu = least_squares(au[:, :3], au[:, 3], lags=window)
    lsw = least_squares(aw[:, :3], aw[:, 3], lags=window)
    for axis, ls in (("linear", lsu), ("angular", lsw)):
        if ls.condition > COND_MAX:
            raise IdentificationError(
                f"no excitation on the {axis} axis: the regressors are nearly dependent (condition {ls.condition:.3g} > "
                f"{COND_MAX:g}); drive an excitation run whose speed and turn rate vary (trajectory: excitation)")
    period = parts[0].period
    t1, s1, why1 = _lag(lsu, period, "theta1", delayed)
    t2, s2, why2 = _lag(lsw, period, "theta2", delayed)
    theta = (t1, t2, lsu.coef[1], lsu.coef[2], lsw.coef[1], lsw.coef[2])
    std = (s1, s2, *(math.sqrt(max(v, 0.0)) for v in (lsu.cov[1, 1], lsu.cov[2, 2], lsw.cov[1, 1], lsw.cov[2, 2])))
    why = {name: w for name, w in (("theta1", why1), ("theta2", why2)) if w}
    return theta, std, (used, total), (lsu.condition, lsw.condition), tuple(why), (lsu, lsw), why


def _lag(ls: LeastSquares, period: float, name: str, delayed: bool = False) -> tuple[float, float, str]:
    """(theta1 or theta2, its standard error, why unresolved: "" if resolved) from one axis's fit (c, theta3|5, theta4|6).

    A fitted Tustin coefficient c at or below k T / 2 (a sampled pole <= 0) is
    what a base gives whose velocity follows its command within a period: if
    c is at or below k T / 2 (no first-order lag has that response), or
    well determined (standard error below REL_STD_MAX of k T / 2) and not
    above k T / 2 by more than two standard errors, the lag is taken as
    unresolved ("within"), theta = k T / :data:`UNRESOLVED_LAG` (a time
    constant of T/10, no different from none at this period) and its standard
    error NaN.

    A lag the data do not determine (relative standard error over
    REL_STD_MAX) while they do determine the axis's gain k (so the axis is
    excited), and whose time constant may be under the period (theta - 2 std
    below k T), is unresolved too ("undetermined"): the data cannot tell it
    from a base that reaches more than 63 % of any command within a period.
    What is left of a fast servo's lag after its measurement delay is taken
    out (the delay and the lag trade) is typically this, and so is a fast
    servo behind a short rolling mean at this period. A lag surely a period
    or more stays resolved, and :func:`~.fit.identify` refuses it with its
    cause when the data do not determine it. (``delayed``: a delay was taken
    out, which the notes say.)
    """
    c, _, k = ls.coef
    std_c = math.sqrt(max(ls.cov[0, 0], 0.0))
    std_k = math.sqrt(max(ls.cov[2, 2], 0.0))
    bound = 0.5 * k * period
    if k > 0.0 and (c <= bound or (std_c < REL_STD_MAX * bound and c - 2.0 * std_c <= bound)):
        return k * period / UNRESOLVED_LAG, math.nan, "within"
    try:
        theta, (jc, jk) = from_tustin(c, k, period)
    except IdentificationError as exc:
        raise IdentificationError(f"the model does not fit: {exc}, so the base does not move with its command as a "
                                  "first-order lag; check that the commands and the odometry are the same base's "
                                  "(topics, remaps, signs)") from None
    var = jc**2 * ls.cov[0, 0] + 2.0 * jc * jk * ls.cov[0, 2] + jk**2 * ls.cov[2, 2]
    std = math.sqrt(max(var, 0.0))
    reach = theta - 2.0 * std  # the shortest lag the data do not exclude
    if std > REL_STD_MAX * theta and reach / k < period and std_k <= REL_STD_MAX * k:
        return k * period / UNRESOLVED_LAG, math.nan, "undetermined"
    return theta, std, ""


def two_pass(records: Sequence[Record], limits: Limits, window: int, delayed: bool = False) -> tuple:
    """:func:`one_pass` twice: the second pass also leaves out the periods where the
    first fit predicts an acceleration beyond the limits (on the axes whose lag
    it resolved)."""
    first = one_pass(records, limits, window, None, delayed)
    _check_physical(first[0])
    out = one_pass(records, limits, window, (first[0], first[4]), delayed)
    _check_physical(out[0])
    return out


def _check_physical(theta) -> None:
    try:
        RobotParams(theta=tuple(theta))
    except ValueError as exc:
        raise IdentificationError(f"the data do not identify the model: {exc}") from None
