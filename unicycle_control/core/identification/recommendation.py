"""The compensation policy: whether dynamic_compensator helps an identified
base, and how to run it (:func:`recommend`, :func:`projection_box`).

Judged on the family of physics bases (core.physics_family,
bench/bench_family.py): the compensator starts from the identified theta
with the coupling terms theta3 and theta5 held at zero
(:data:`HELD_AT_ZERO`, :attr:`Recommendation.theta_hat0`; robot_sim's twin
keeps them). Their terms (-theta3 wd w in u_ref; theta3 (ud w - u wd) +
theta5 u wd in w_ref) are a few per cent of the command, but the kinematic
controller's gentle position loop turns a steady velocity bias of that
size into centimetres of error; and an excitation run does not determine
them well enough for that: theta5's standard error is typically half its
value or more, and theta3's estimate comes out of either sign at 2-3
standard errors. Started from them as identified, the compensator tracked
some of the family's bases up to 1.4 times worse than the kinematic
controller alone (and as badly with theta3 alone at zero); with both at
zero it tracked none of them more than about 5 % worse, at the price of
part of the gain where the identified couplings were right
(docs/identify.md has the figures).

The steady gains theta4 and theta6 start at 1 where the data do not put
them farther from it than :data:`GAIN_REL` (or :data:`GAIN_STDS` standard
errors, where that is wider): 1 is the unit gain the kinematic controller
assumes, and what every base with a speed loop of integral action has in
steady state. An excitation run puts such a base's gains off 1 by a per
cent or so, more than their standard errors say (the velocities are
regressors with noise, and the model's first-order shape is not the
servo's): so it does on the family of physics bases, whose servos all
have integral action. Started from such a gain, the compensator commands
a per cent less speed or turn rate than the kinematic controller asked
for, which its gentle position loop integrates into centimetres of
error: on the family, more error than with the gains at 1
(docs/identify.md).

The lags theta1 and theta2 start at :data:`LEAD_SHARE` of their
identified value, so the compensator leads the base by that share of its
fitted lag. The fitted lag is the time the odometry takes to follow the
command: the base's own lag and any measurement delay beyond the one
taken out (a driver's, a transport's), which commands and odometry alone
do not tell apart (core.identification.lag); and on a servo with integral
action the rise that the first-order fit reads is longer than the lag its
velocity carries on average. Led by the whole of it, a base with either
is pushed ahead of its command; led by a share, it is not while the part
that is not its own lag stays under 1 - LEAD_SHARE of the fitted one,
and a base whose lag is all its own gives up part of its gain
(docs/identify.md has both on the family of physics bases).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence


#: Half-width of the projection box of a well-determined theta_i, in standard errors.
BOUND_STDS = 4.0
#: Smallest half-width of the box of theta1, theta2, theta4, theta6, as a share of the value.
BOUND_REL = 0.5
#: A base faster than the period whose slower axis's lag plus the delay taken out is at least this share of
#: the period is compensated for its delay (the reason given names it).
LATE_SHARE = 0.5
#: theta entries (0-based) the compensator starts at zero instead of their identified value (module docstring).
HELD_AT_ZERO = (2, 4)
#: theta entries (0-based) of the steady gains, which start at 1 when near it (GAIN_REL, GAIN_STDS).
GAINS = (3, 5)
#: theta entries (0-based) of the lags, which start at LEAD_SHARE of their identified value (module docstring).
LAGS = (0, 1)
#: Share of the identified lags the compensator leads by.
LEAD_SHARE = 0.75
#: A gain within this share of 1, or within GAIN_STDS standard errors of it, starts at 1 (module docstring).
GAIN_REL = 0.05
GAIN_STDS = 2.0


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
    theta_hat0: tuple[float, ...] = ()  # dynamic_compensator.theta_hat0: :func:`compensator_start`

    @property
    def mode(self) -> str:
        """'adaptive', 'fixed' (eq. 10/11, estimate held) or 'off' (pass-through)."""
        return "off" if not self.compensate else ("adaptive" if self.adapt else "fixed")

    def params(self) -> dict:
        """dynamic_compensator's parameters for this recommendation."""
        return {"theta_hat0": list(self.theta_hat0), "compensate": self.compensate, "adapt": self.adapt,
                "measurement_delay": self.measurement_delay, "theta_min": list(self.theta_min),
                "theta_max": list(self.theta_max)}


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


def compensator_start(theta: Sequence[float], theta_std: Sequence[float]) -> tuple[float, ...]:
    """Where the compensator's estimate starts (dynamic_compensator theta_hat0) from an identified theta.

    The identified theta, with the couplings :data:`HELD_AT_ZERO` at zero,
    the lags :data:`LAGS` at :data:`LEAD_SHARE` of theirs and each steady
    gain (:data:`GAINS`) at 1 when it is within :data:`GAIN_REL` of 1, or
    within :data:`GAIN_STDS` standard errors (module docstring).
    """
    start = []
    for i, (v, s) in enumerate(zip(theta, theta_std)):
        if i in HELD_AT_ZERO:
            start.append(0.0)
        elif i in LAGS:
            start.append(LEAD_SHARE * float(v))
        elif i in GAINS and abs(v - 1.0) <= max(GAIN_REL, GAIN_STDS * s if math.isfinite(s) else 0.0):
            start.append(1.0)
        else:
            start.append(float(v))
    return tuple(start)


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
    * otherwise, with max(tau) + d >= LATE_SHARE T (the slower axis's lag and
      the delay at least half a period): ``fixed`` with the
      predictor too. The base follows its command within a period, and what
      makes compensation push such a base ahead of its command, feedback on
      a late velocity, is taken away: the feedback acts on the velocity
      predicted over d, and the lead terms are those of the short lag
      fitted without the delay.
    * otherwise ``fixed`` as well (with the predictor over d > 0): the base
      follows its command within a period, and the lead the compensator
      adds on an axis under the period is short: a tenth of a period's
      where the data do not resolve the lag (standard error NaN: the fit
      holds it at T/10, core.identification.regression), or the lag's
      lower bound where the odometry's own rate determines it
      (core.identification.lag). What the compensator does there is that
      lead, its feedback on the (predicted) velocity and the steady gains
      the data tell from 1; on the family of physics bases
      (bench/bench_family.py) that tracked such bases better than passing
      the command through (docs/identify.md).

    Whenever it compensates, the estimate starts at the identified theta
    with the lags at :data:`LEAD_SHARE` of theirs, :data:`HELD_AT_ZERO` at
    zero and the gains near 1 at 1 (:func:`compensator_start`, module
    docstring). The rule uses no tracking figure of the base it is given. The box (for switching
    adaptation on, e.g. for a payload) is :func:`projection_box`.
    """
    tau = (theta[0] / theta[3], theta[1] / theta[5])
    lo, hi = projection_box(theta, theta_std)
    start = compensator_start(theta, theta_std)
    tau_min = min(tau)
    held = (f"compensate with the identified theta held (adapt: false; theta1, theta2 at {100 * LEAD_SHARE:.0f} % "
            "(the lead), theta3, theta5 at zero" +
            "".join(f", theta{i + 1} at 1" for i in GAINS if start[i] == 1.0 and theta[i] != 1.0) + ")" +
            (", the velocities predicted over the delay (measurement_delay)" if delay > 0.0 else ""))
    if tau_min + delay >= period:
        seen = (f"time constants {1000 * tau[0]:.0f} ms (linear) and {1000 * tau[1]:.0f} ms (angular)" +
                (f" plus the measurement delay {1000 * delay:.0f} ms" if delay > 0.0 else ""))
        reason = (f"{seen} are at least the control period {1000 * period:.0f} ms: the base lags over a period or "
                  f"more, which eq. 10/11 can take out at this rate; {held}")
        return Recommendation(True, False, tau, period, lo, hi, reason, delay, start)
    fast = (f"time constant {1000 * tau_min:.0f} ms is less than the control period {1000 * period:.0f} ms: the base "
            "follows its command within a period")
    if delay > 0.0 and max(tau) + delay >= LATE_SHARE * period:
        reason = (f"{fast}, but its odometry is {1000 * delay:.0f} ms late and that is taken out: with the feedback on "
                  f"the velocity predicted over the delay the compensator no longer pushes it ahead of its command; {held}")
        return Recommendation(True, False, tau, period, lo, hi, reason, delay, start)
    short = [i for i in (0, 1) if tau[i] + delay < period]
    axes = " and ".join(("linear", "angular")[i] for i in short)
    if all(not math.isfinite(theta_std[i]) for i in short):
        lead = f"its {axes} lag is below what the data resolve (held at T/10)"
    else:
        lead = f"the lead on its {axes} axis is the short lag the data are sure of"
    reason = (f"{fast}, and {lead}: no lead that would push it ahead of its command; the compensator adds the "
              f"model's steady gains and its feedback to the command; {held}")
    return Recommendation(True, False, tau, period, lo, hi, reason, delay, start)
