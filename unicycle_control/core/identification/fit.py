"""theta identified from records: :func:`identify` and its result :class:`Identification`.

:func:`identify` checks the records (one period, long enough, finite,
excited), estimates the measurement delay when asked (:mod:`.delay`) and
takes a known or estimated one out, fits theta on the whole records in two
passes (:func:`~.regression.two_pass`), refuses a theta the data do not
determine, and scores a fit without the held-out ends on those ends
(:mod:`.validation`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from ..model import Limits
from .delay import DELAY_SIGNIFICANCE, MAX_DELAY, DelayEstimate, delayed, estimate_delay
from .record import IdentificationError, Record
from .regression import REL_STD_MAX, UNRESOLVED_LAG, split_holdout, two_pass, window_samples
from .validation import held_out_vaf


#: Shortest record the tool accepts [s] (a few filter windows and loops of the excitation).
MIN_DURATION = 20.0
#: The names of theta's entries, as messages and the tool's output spell them.
THETA_NAMES = ("theta1", "theta2", "theta3", "theta4", "theta5", "theta6")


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
    #: with a delay given: the held-out VAF of the fit without it (the data's say on taking it out), and the delay given
    vaf_without_delay: dict = field(default_factory=lambda: {"u": math.nan, "w": math.nan})
    vaf_given_delay: dict = field(default_factory=lambda: {"u": math.nan, "w": math.nan})
    delay_given: float = 0.0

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
            "delay_given_s": self.delay_given,
            "vaf_without_delay": {k: finite(v) for k, v in self.vaf_without_delay.items()},
            "vaf_given_delay": {k: finite(v) for k, v in self.vaf_given_delay.items()},
        }


#: Share of the periods on a limit from which a theta the data do not determine is put down to the limits.
LIMIT_SHARE = 0.5
#: A theta the data do not determine is put down to the record's length when this many times the data
#: would bring its standard error within REL_STD_MAX (the error falls as 1 / sqrt(duration)).
LONGER_MAX = 4.0
#: The length a too-short refusal asks for aims at a standard error this many times under REL_STD_MAX: the
#: 1 / sqrt(duration) law holds on average, and a run of just the length that law gives lands on either side.
LENGTH_MARGIN = 1.2
#: What an axis's terms need to vary, for the refusal's advice.
_VARIES = {0: "the speed's rate of change u'", 1: "the turn rate's rate of change w'", 3: "the speed u",
           5: "the turn rate w"}


def _unresolved_note(name: str, why: str, value: float, period: float, delay: float) -> str:
    """The note of an unresolved lag (:func:`~.regression._lag`'s ``why``)."""
    tail = (f"{name} set to {value:.3g} (a lag of T/{UNRESOLVED_LAG:g}, no different from none at this period; its "
            "standard error is unknown)")
    if why == "within":
        return (f"{name}: the base's velocity follows its command within one period (T = {period:g} s), faster than "
                f"this period resolves; {tail}. Record at a shorter period to resolve it")
    left = f"with the {1000 * delay:.0f} ms delay taken out, what is left of " if delay > 0.0 else ""
    return (f"{name}: {left}the base's lag may be shorter than one period (T = {period:g} s) and is below what "
            f"these data resolve; {tail}. Record at a shorter period, or longer, to resolve it")


def _undetermined(i: int, theta, std, used: int, total: int, duration: float, delay: float) -> str:
    """The one-line refusal of a theta_i the data do not determine, with the cause the data show.

    * on a limit: more than LIMIT_SHARE of the periods were left out on a
      limit, so what is left is too little: slow the excitation down.
    * too short: more data would bring the error within REL_STD_MAX (it falls
      as 1 / sqrt(duration)) with at most LONGER_MAX times as much: record longer,
      by the amount that takes with LENGTH_MARGIN to spare.
    * unexcited: anything more: the run does not vary what the term multiplies.
    """
    name, rel = THETA_NAMES[i], std[i] / abs(theta[i])
    what = (f"these data do not determine {name} (standard error {100 * rel:.0f} % of its value, more than "
            f"{100 * REL_STD_MAX:.0f} %")
    what += f", with the {1000 * delay:.0f} ms delay taken out)" if delay > 0.0 else ")"
    share = (total - used) / total if total else 0.0
    if share > LIMIT_SHARE:
        return (f"on a limit: {what}: {100 * share:.0f} % of the periods were on a limit and left out; slow the "
                "excitation down (excitation_speed) or give the base's limits")
    need = duration * (rel / REL_STD_MAX) ** 2
    if need <= LONGER_MAX * duration:
        ask = need * LENGTH_MARGIN ** 2
        return (f"too short: {what}: {duration:.0f} s of data; record about {math.ceil(ask / 10.0) * 10:.0f} s "
                "(duration), or fit several bags of the run together")
    return (f"no excitation: {what}, and {LONGER_MAX:g} times the data would not: the run hardly varies "
            f"{_VARIES[i]} against the odometry's noise; drive an excitation run (trajectory: excitation) over a wider excitation_speed")


def identify(records: Sequence[Record], *, limits: Limits = Limits(), window: float = 3.0,
             holdout: float = 0.25, delay: float | str = 0.0, max_delay: float = 0.0) -> Identification:
    """theta by least squares from ``records`` (the model: :mod:`~unicycle_control.core.identification`;
    the fit: :mod:`~unicycle_control.core.identification.regression`).

    Args:
        records: one or more records with the same period.
        limits: the plant's limits (periods on them are left out).
        window: Savitzky-Golay window [s].
        holdout: share of each record (its end) kept out of the fit for the VAF; 0 = none.
        delay: the velocities' measurement delay [s] to take out, known (e.g. a
            rolling mean of N velocities at f Hz: N / (2 f)), or "estimate" (the estimate's):
            theta is fitted (and the VAF scored) with the commands delayed by it
            (:func:`delayed`); 0: the velocities are taken as the base's. With a delay
            taken out the fit without it is scored on the held-out data too
            (``vaf_without_delay``): where the replay is clearly worse with the delay
            (:data:`DELAY_WORSE`), the data say the velocities are not that late and
            the result is the fit without it, with a note (``delay_given`` keeps the delay).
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
    steps = window_samples(window, period)
    splits = [split_holdout(r, holdout) for r in records]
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
    raw = records
    if delay > 0.0:
        records = [delayed(r, delay) for r in records]
        splits = [split_holdout(r, holdout) for r in records]
        fits = [f for f, _ in splits if len(f.u) > steps]
    whole = [r for r in records if len(r.u) > steps]
    try:
        theta, std, (used, total), cond, fast, _, why = two_pass(whole, limits, steps, delay > 0.0)
    except IdentificationError as exc:
        if delay > 0.0:
            raise IdentificationError(f"with the {1000 * delay:.0f} ms delay taken out: {exc}") from None
        raise
    notes += [_unresolved_note(name, why[name], theta[THETA_NAMES.index(name)], period, delay) for name in fast]
    for i in (0, 1, 3, 5):
        if std[i] > REL_STD_MAX * abs(theta[i]):
            raise IdentificationError(_undetermined(i, theta, std, used, total, duration, delay))
    tests = [h for _, h in splits if h is not None and len(h.u) > 2]
    scores = {"u": math.nan, "w": math.nan}
    if tests:
        try:
            held = two_pass(fits, limits, steps, delay > 0.0)[0]
        except IdentificationError as exc:
            notes.append(f"no VAF: the fit without the held-out part failed ({exc})")
        else:
            scores = held_out_vaf(held, tests, limits)
    elif holdout > 0.0:
        notes.append("no held-out part long enough for the VAF")
    without = {"u": math.nan, "w": math.nan}
    if delay > 0.0 and tests and math.isfinite(scores["u"]):
        without = _vaf_without_delay(raw, holdout, steps, limits)
        if _clearly_worse(scores, without):
            result = identify(raw, limits=limits, window=window, holdout=holdout, delay=0.0, max_delay=max_delay)
            note = (f"the {1000 * delay:.0f} ms delay was not taken out: the held-out replay is clearly worse with it "
                    f"(VAF u {scores['u']:.2f} %, w {scores['w']:.2f} %) than without (u {without['u']:.2f} %, w "
                    f"{without['w']:.2f} %), so the velocities are not that late; the fit is the one without")
            return replace(result, notes=[note] + result.notes, vaf_given_delay=scores, delay_given=float(delay))
    return Identification(
        theta=tuple(float(v) for v in theta), theta_std=tuple(float(v) for v in std), vaf=scores,
        periods_used=used, periods_total=total, periods_on_limit=total - used,
        periods_holdout=sum(len(h.u) - 1 for h in tests), window=steps * period, period=period,
        condition=(float(cond[0]), float(cond[1])), notes=notes, delay=float(delay),
        delay_estimate=estimate.delay, delay_std=estimate.std, vaf_without_delay=without, delay_given=float(delay))


#: A delay taken out is dropped when the held-out unexplained variance with it is at least this many times that
#: without it, on the two axes together (and by at least DELAY_WORSE_POINTS percentage points).
DELAY_WORSE = 1.2
DELAY_WORSE_POINTS = 0.2


def _vaf_without_delay(raw: Sequence[Record], holdout: float, steps: int, limits: Limits) -> dict[str, float]:
    """The held-out VAF of the fit with no delay taken out (NaN where that fit fails)."""
    splits = [split_holdout(r, holdout) for r in raw]
    fits = [f for f, _ in splits if len(f.u) > steps]
    tests = [h for _, h in splits if h is not None and len(h.u) > 2]
    try:
        return held_out_vaf(two_pass(fits, limits, steps)[0], tests, limits)
    except IdentificationError:
        return {"u": math.nan, "w": math.nan}


def _clearly_worse(with_delay: dict[str, float], without: dict[str, float]) -> bool:
    """Whether the held-out data say the delay taken out makes the model worse (:data:`DELAY_WORSE`)."""
    a = (100.0 - with_delay["u"]) + (100.0 - with_delay["w"])
    b = (100.0 - without["u"]) + (100.0 - without["w"])
    return math.isfinite(a) and math.isfinite(b) and a >= DELAY_WORSE * b and a - b >= DELAY_WORSE_POINTS
