"""Dynamic compensator (paper eq. 10/11, "controller 2" of [16]) and the
robust adaptive law (eq. 13, sigma-modification).

Control law, with th = the current estimate theta_hat::

    s1 = ud' + lu S(ku/lu (ud - u))
    s2 = wd' + lw S(kw/lw (wd - w))
    G  = [[s1, 0, -wd w,          ud, 0,    0 ],
          [0,  s2, ud w - u wd,   0,  u wd, wd]]
    [u_ref, w_ref]^T = G th

Adaptive law (continuous, discretised by forward Euler at the control period)::

    th' = gamma G^T (vd - v) - gamma Gamma_sigma th

ud', wd' are numerical derivatives of the kinematic controller's outputs, as a
discrete controller at the sampling time takes them: (vd_k - vd_{k-1}) / T,
zero at the first step (and after :meth:`DynamicCompensator.reset_derivative`).

Parameter projection (optional): after each update the estimate is
projected onto the box [theta_min, theta_max] elementwise (clipped), the
bounds of :class:`CompensatorGains` (default: none, so Cases I-III run as
the paper's law; theta_min_i = theta_max_i holds theta_hat_i fixed, a known
parameter). What it guarantees: the estimate stays in the box
whatever the data (noise, unmodelled dynamics, a bad excitation); and when
the box contains the true theta, a projected step is never farther from
theta than the unprojected one, elementwise |P(x)_i - theta_i| <=
|x_i - theta_i| (projection onto a convex set containing theta), so
projection never adds parameter error. It bounds the estimate; it does not
make it converge (that needs persistent excitation).

Finite by construction: for finite inputs and gains within
:data:`GAIN_ENVELOPE`, every intermediate is finite. The velocities
entering the law are held within :data:`VELOCITY_ENVELOPE`, ud' and wd'
within :data:`RATE_ENVELOPE`, the estimate within :data:`ESTIMATE_ENVELOPE`
(a projection that is always on; all far beyond any robot, so no run of
the paper's cases meets them), and the saturated terms use
:func:`~unicycle_control.core.saturation.saturated`; then no product or sum
can overflow (G entries <= 1e100, G theta_hat <= 4e200, the rates <= 2e300)
and the command is finite. Non-finite inputs raise
:class:`~unicycle_control.core.numeric.NonFiniteError` and leave the state
as it was; so does a non-finite command or estimate, should the law ever
give one (:meth:`DynamicCompensator.step` checks its own output: nothing
of that step is kept). :func:`finite_problem` says which parameter values
fall outside the envelopes.

The compensator is a system whose state is the estimate (and the previous
desired velocities); :meth:`DynamicCompensator.step` is its update.

Modes (what ``unicycle-identify`` recommends, core.identification.recommend):
``compensate`` and ``adapt`` (the default) is eq. 10/11 with eq. 13;
``compensate`` without ``adapt`` is eq. 10/11 with the estimate held
("fixed"); without ``compensate`` the desired velocities pass through
unchanged, (u_ref, w_ref) = (ud, wd), and the estimate is held ("off": the
kinematic controller alone; output limits, where the node applies them,
still apply).

Where the estimate starts (``theta_source``, :func:`compensates`): the
compensation runs only from a theta of the robot (``identified``, what
``unicycle-identify --out`` writes) or from the paper's Pioneer start when
asked for (``paper``: the paper's Case III). With neither (``none``) it is
"off" whatever ``compensate`` says: started from an estimate that is not
the robot's, eq. 10/11 can track worse than the kinematic controller alone
(on a base whose speed loop is faster than the Pioneer's, several times
worse), while passing the command through never does.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, NamedTuple, Sequence

import numpy as np

from .model import PIONEER_3DX_THETA
from .numeric import NonFiniteError, all_finite, bounded, clip, number, require_finite, shown, six
from .predictor import DelayPredictor
from .saturation import SATURATIONS, get_saturation, saturated

#: Adaptation gains of the published model.
DEFAULT_GAMMA = (1.7, 1.1, 0.5, 0.3, 0.01, 0.5)
DEFAULT_GAMMA_SIGMA = (0.0005, 0.001, 0.001, 0.00006, 0.001, 0.001)
#: Initial estimate of the published model: theta / 1.5.
DEFAULT_THETA_HAT0 = tuple(v / 1.5 for v in PIONEER_3DX_THETA)
#: What theta_hat0 is (dynamic_compensator theta_source): no theta of the robot,
#: the robot's identified theta, or the paper's Pioneer start.
THETA_SOURCES = ("none", "identified", "paper")

#: |ud|, |wd|, |u|, |w| entering the law are held within this [m/s, rad/s].
VELOCITY_ENVELOPE = 1e30
#: |ud'|, |wd'| are held within this [m/s^2, rad/s^2].
RATE_ENVELOPE = 1e60
#: |theta_hat_i| is held within this (theta_hat0 beyond it is refused).
ESTIMATE_ENVELOPE = 1e100
#: ku, kw, lu, lw, gamma_i, gamma_sigma_i at most this for the finite guarantee.
GAIN_ENVELOPE = 1e100
#: Time between two steps used by the law is held within this [s].
PERIOD_ENVELOPE = 1e30


def _bound(values, sign: float) -> tuple[float, ...] | None:
    """A projection bound (theta_min: ``sign`` -1, theta_max: +1): None when
    it bounds nothing (every entry at or beyond the estimate envelope)."""
    if values is None or all(sign * v >= ESTIMATE_ENVELOPE for v in values):
        return None
    return tuple(float(v) for v in values)


@dataclass(frozen=True)
class CompensatorGains:
    """Gains of T() and of the adaptive law.

    Each number is a float, or (in a batch) a numpy array of one value per run.
    """

    ku: float = 4.0  # [1/s]
    kw: float = 4.0  # [1/s]
    lu: float = 1.0  # [m/s^2] saturation level of T()
    lw: float = 1.0  # [rad/s^2]
    saturation: str = "sinatan"
    sat: Callable[[float], float] = field(init=False, repr=False, compare=False)
    gamma: tuple[float, ...] = DEFAULT_GAMMA
    gamma_sigma: tuple[float, ...] = DEFAULT_GAMMA_SIGMA
    #: Projection box of the estimate (None: no bound; entries may be +-inf).
    theta_min: tuple[float, ...] | None = None
    theta_max: tuple[float, ...] | None = None
    #: (lower, upper) six-tuples the estimate is clipped to: the bounds within +-ESTIMATE_ENVELOPE.
    box: tuple = field(init=False, repr=False, compare=False)

    @classmethod
    def from_params(cls, p) -> "CompensatorGains":
        """From the dynamic_compensator parameters (the table's names). A box
        entry at or beyond the estimate envelope (the parameters' default)
        bounds nothing and is None; a bag of an older version may lack the box."""
        return cls(ku=p["ku"], kw=p["kw"], lu=p["lu"], lw=p["lw"], saturation=p["saturation"],
                   gamma=tuple(p["gamma"]), gamma_sigma=tuple(p["gamma_sigma"]),
                   theta_min=_bound(p.get("theta_min"), -1.0), theta_max=_bound(p.get("theta_max"), 1.0))

    def __post_init__(self) -> None:
        for name in ("ku", "kw", "lu", "lw"):
            object.__setattr__(self, name, number(name, getattr(self, name), positive=True))
        if self.saturation not in SATURATIONS:
            raise ValueError(f"unknown saturation {self.saturation!r}: expected one of {', '.join(SATURATIONS)}")
        # S itself, looked up once (the control laws call it every step).
        object.__setattr__(self, "sat", get_saturation(self.saturation))
        object.__setattr__(self, "gamma", six("gamma", self.gamma, positive=True))
        object.__setattr__(self, "gamma_sigma", six("gamma_sigma", self.gamma_sigma, nonnegative=True))
        problem = finite_problem({n: getattr(self, n) for n in ("ku", "kw", "lu", "lw", "gamma", "gamma_sigma")})
        if problem:
            raise ValueError(problem)
        object.__setattr__(self, "box", _box(self.theta_min, self.theta_max))


def _bounds(name: str, values, default: float) -> tuple:
    """Six bounds (floats or +-inf, or arrays of one per run); None: all ``default``."""
    if values is None:
        return (default,) * 6
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or len(values) != 6:
        raise ValueError(f"{name} must hold 6 numbers (or be unset), got {values!r}")
    out = tuple(np.array(v, dtype=float) if isinstance(v, np.ndarray) else float(v) for v in values)
    if any(np.any(np.isnan(v)) for v in out):
        raise ValueError(f"{name} must not hold NaN, got {values!r}")
    return out


def _text(value) -> str:
    """A bound for a message: a float as %g, an array (a batch) as its list."""
    return f"{value:g}" if isinstance(value, float) else str(np.asarray(value).tolist())


def _box(theta_min, theta_max) -> tuple:
    """(lower, upper) of the projection: the bounds within +-ESTIMATE_ENVELOPE.
    theta_min <= theta_max in every entry; equal bounds fix that entry of the
    estimate (theta_hat0's, which must lie in the box)."""
    lo = _bounds("theta_min", theta_min, -math.inf)
    hi = _bounds("theta_max", theta_max, math.inf)
    for i, (a, b) in enumerate(zip(lo, hi)):
        if np.any(a > b):  # a == b is a box of one value: theta_hat_i held there
            raise ValueError(f"theta_min[{i}] = {_text(a)} must not exceed theta_max[{i}] = {_text(b)}")
    env = ESTIMATE_ENVELOPE
    return tuple(clip(v, -env, env) for v in lo), tuple(clip(v, -env, env) for v in hi)


def finite_problem(values) -> str | None:
    """Why parameter values could give non-finite commands, or None.

    ``values`` maps compensator parameter names (as in params.py: ku, kw,
    lu, lw, gamma, gamma_sigma, theta_hat0) to their values (missing ones
    are not checked). The law is finite for every finite input when ku, kw,
    lu, lw, every gamma_i and gamma_sigma_i are at most GAIN_ENVELOPE and
    |theta_hat0_i| at most ESTIMATE_ENVELOPE (with the positivity the
    dataclasses check). Eq. 7 needs nothing: it is finite for every
    positive finite kx, ky, lx, ly and a (e.g. kx = 100, lx = 1e-308).
    """
    limits = {"ku": GAIN_ENVELOPE, "kw": GAIN_ENVELOPE, "lu": GAIN_ENVELOPE, "lw": GAIN_ENVELOPE,
              "gamma": GAIN_ENVELOPE, "gamma_sigma": GAIN_ENVELOPE, "theta_hat0": ESTIMATE_ENVELOPE}
    for name, limit in limits.items():
        if name in values and not np.all(np.abs(np.asarray(values[name], dtype=float)) <= limit):
            return (f"{name} must be at most {limit:g} in magnitude (beyond it the compensator "
                    f"could overflow), got {values[name]!r}")
    return None


def project(theta_hat: Sequence[float], box: tuple) -> tuple:
    """theta_hat clipped elementwise to the box (lower, upper): the projection
    onto [theta_min, theta_max] (see the module docstring)."""
    lo, hi = box
    return tuple(map(clip, theta_hat, lo, hi))


def regressor(
    gains: CompensatorGains, ud: float, wd: float, dud: float, dwd: float, u: float, w: float
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The two rows of G (eq. 11)."""
    sat = gains.sat
    s1 = dud + saturated(sat, gains.ku, gains.lu, ud - u)
    s2 = dwd + saturated(sat, gains.kw, gains.lw, wd - w)
    return (s1, 0.0, -wd * w, ud, 0.0, 0.0), (0.0, s2, ud * w - u * wd, 0.0, u * wd, wd)


def compensate(theta_hat: Sequence[float], g1: Sequence[float], g2: Sequence[float]) -> tuple[float, float]:
    """(u_ref, w_ref) = G theta_hat (eq. 11), using the zeros of G."""
    t1, t2, t3, t4, t5, t6 = theta_hat
    return (
        g1[0] * t1 + g1[2] * t3 + g1[3] * t4,
        g2[1] * t2 + g2[2] * t3 + g2[4] * t5 + g2[5] * t6,
    )


def adaptation_rate(
    gains: CompensatorGains,
    theta_hat: Sequence[float],
    g1: Sequence[float],
    g2: Sequence[float],
    eu: float,
    ew: float,
) -> tuple[float, ...]:
    """theta_hat' of eq. 13: gamma G^T (vd - v) - gamma Gamma_sigma theta_hat,
    with (eu, ew) = vd - v."""
    gm, gs = gains.gamma, gains.gamma_sigma
    # G^T (vd - v) written out over the non-zero entries of G (eq. 11).
    return (
        gm[0] * (g1[0] * eu - gs[0] * theta_hat[0]),
        gm[1] * (g2[1] * ew - gs[1] * theta_hat[1]),
        gm[2] * (g1[2] * eu + g2[2] * ew - gs[2] * theta_hat[2]),
        gm[3] * (g1[3] * eu - gs[3] * theta_hat[3]),
        gm[4] * (g2[4] * ew - gs[4] * theta_hat[4]),
        gm[5] * (g2[5] * ew - gs[5] * theta_hat[5]),
    )


def noise_drift_rate(gamma1: float, ku: float, noise_std_u: float) -> float:
    """The mean drift [theta1 units / s] that velocity noise of standard
    deviation ``noise_std_u`` [m/s] gives theta_hat1 in eq. 13: s1 holds
    lu S(ku/lu (ud - u)), of slope ku at 0, and the velocity error (vd - v)_1
    = ud - u, both with the noise -n_u of the measured u, so
    E[theta_hat1'] gains gamma1 ku sigma_u^2."""
    return gamma1 * ku * noise_std_u ** 2


class CompensatorOutput(NamedTuple):
    u_ref: float  # [m/s] command to the robot
    w_ref: float  # [rad/s]
    theta_hat: tuple[float, ...]  # estimate used for this command


def compensates(compensate: bool, theta_source: str) -> bool:
    """Whether eq. 10/11 runs: asked for (``compensate``) and with an
    estimate to run it from (``theta_source`` 'identified' or 'paper'); with
    'none' the desired velocities pass through (module docstring)."""
    if theta_source not in THETA_SOURCES:
        raise ValueError(f"theta_source must be one of {', '.join(THETA_SOURCES)}, got {theta_source!r}")
    return bool(compensate) and theta_source != "none"


def mode(compensate: bool, adapt: bool) -> str:
    """The mode's name, as ``unicycle-identify`` recommends it: 'adaptive'
    (eq. 10/11 with eq. 13), 'fixed' (eq. 10/11, estimate held) or 'off'
    (pass-through)."""
    return "off" if not compensate else ("adaptive" if adapt else "fixed")


@dataclass
class DynamicCompensator:
    """Adaptive dynamic compensator: state is theta_hat and the previous vd."""

    gains: CompensatorGains = field(default_factory=CompensatorGains)
    theta_hat: tuple[float, ...] = DEFAULT_THETA_HAT0
    adapt: bool = True
    adapt_start: float = 100.0  # [s] adaptation switched on from this time
    #: False: pass the desired velocities through, estimate held (mode "off", module docstring).
    compensate: bool = True
    #: [s] > 0: the measured u, w are this late; the law uses them predicted over it (core.predictor).
    measurement_delay: float = 0.0
    _prev: tuple[float, float, float] | None = field(default=None, repr=False)
    _dvd: tuple[float, float] = field(default=(0.0, 0.0), repr=False)
    _predictor: DelayPredictor | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.measurement_delay = delay = number("measurement_delay", self.measurement_delay, nonnegative=True)
        self._predictor = DelayPredictor(delay) if delay > 0.0 else None
        self.theta_hat = six("theta_hat", self.theta_hat)
        problem = finite_problem({"theta_hat0": self.theta_hat})
        if problem:
            raise ValueError(problem)
        lo, hi = self.gains.box
        if not all(np.all((a <= th) & (th <= b)) for th, a, b in zip(self.theta_hat, lo, hi)):
            raise ValueError(f"theta_hat0 must lie within [theta_min, theta_max], got {list(self.theta_hat)!r}")

    def reset_derivative(self) -> None:
        """Forget the previous vd (the next step takes ud' = wd' = 0) and the commands sent (the predictor's)."""
        self._prev = None
        self._dvd = (0.0, 0.0)
        if self._predictor is not None:
            self._predictor.clear()

    def command_sent(self, t: float, u_ref: float, w_ref: float) -> None:
        """The command actually sent for the step at ``t`` [s] (e.g. after output limits), for the
        predictor over the measurement delay (nothing without one)."""
        if self._predictor is not None:
            self._predictor.sent(t, u_ref, w_ref)

    def step(self, t: float, ud: float, wd: float, u: float, w: float, *, adapt_enabled: bool = True) -> CompensatorOutput:
        """One control step at time ``t`` [s].

        Args:
            ud, wd: desired velocities from the kinematic controller.
            u, w: measured robot velocities (with ``measurement_delay``: predicted
                over it from the commands this compensator sent, core.predictor).
            adapt_enabled: ``False`` freezes the estimate for this step (e.g.
                while odometry is stale) without changing the configuration.
        Returns the command computed with the estimate held before the update
        (without ``compensate``: (ud, wd) and the estimate, unchanged);
        the estimate then moves by one Euler step of eq. 13 over the period
        since the previous call, and is projected onto the gains' box.

        Raises NonFiniteError, leaving the whole state as it was before the
        call (estimate, previous vd and its derivative, the commands sent
        for the predictor), for a non-finite input, or for a non-finite
        command or new estimate (which finite inputs cannot give: module
        docstring; checked all the same, so none is ever returned or kept).
        Nothing is commanded then: the caller stops the robot (the nodes:
        one zero command) and, as after any stop, calls :meth:`reset_derivative`.
        """
        require_finite("compensator input", t=t, ud=ud, wd=wd, u=u, w=w)
        if not self.compensate:
            self.reset_derivative()  # switched back on, it starts as after a stop
            return CompensatorOutput(ud, wd, self.theta_hat)
        given = (ud, wd, u, w)
        v = VELOCITY_ENVELOPE
        ud, wd, u, w = bounded(ud, v), bounded(wd, v), bounded(u, v), bounded(w, v)
        period, dvd = 0.0, self._dvd
        if self._prev is not None:
            t_prev, ud_prev, wd_prev = self._prev
            period = bounded(t - t_prev, PERIOD_ENVELOPE)
            if period > 0.0:
                r = RATE_ENVELOPE
                dvd = (bounded((ud - ud_prev) / period, r), bounded((wd - wd_prev) / period, r))
        th = new_th = self.theta_hat
        if self._predictor is not None:
            u, w = self._predictor.predict(t, u, w, th)
            u, w = bounded(u, v), bounded(w, v)
        g1, g2 = regressor(self.gains, ud, wd, dvd[0], dvd[1], u, w)
        u_ref, w_ref = compensate(th, g1, g2)
        if self.adapt and adapt_enabled and t >= self.adapt_start and period > 0.0:
            rate = adaptation_rate(self.gains, th, g1, g2, ud - u, wd - w)
            new_th = project((
                th[0] + period * rate[0], th[1] + period * rate[1], th[2] + period * rate[2],
                th[3] + period * rate[3], th[4] + period * rate[4], th[5] + period * rate[5],
            ), self.gains.box)
        if not all_finite(u_ref, w_ref, *new_th):
            raise NonFiniteError(f"the compensator gave {shown('u_ref', u_ref)}, {shown('w_ref', w_ref)}, "
                                 f"{shown('theta_hat', list(new_th))} from desired {shown('ud', given[0])}, "
                                 f"{shown('wd', given[1])} and measured {shown('u', given[2])}, "
                                 f"{shown('w', given[3])} at t = {t:g} s")
        self._prev, self._dvd, self.theta_hat = (t, ud, wd), dvd, new_th
        self.command_sent(t, u_ref, w_ref)
        return CompensatorOutput(u_ref, w_ref, th)
