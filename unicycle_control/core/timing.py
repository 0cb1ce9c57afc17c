"""Small pure helpers of the real-time loop: when to step, and the loop's
own timing statistics. Times are integer nanoseconds of a monotonic clock.
"""
from __future__ import annotations

import math
from typing import NamedTuple, Sequence


class RateGate:
    """Decimates an event stream (e.g. odometry at 50 Hz) to about one step
    per ``period``, stepping on the event itself, so a step runs as soon as
    its data arrives (no timer phase lag).

    The steps follow a schedule t_due, t_due + period, ...: an event steps if
    it comes at or after ``t_due - period / 2`` (jitter tolerance) and at
    least ``period / 4`` after the previous step (so a burst of late events
    does not give near-zero step intervals, which would amplify noise in
    derivatives). When events come slower than the rate, every event steps
    and the schedule restarts from the event once it is a period behind.
    The first event always steps.
    """

    def __init__(self, period_ns: int) -> None:
        if period_ns <= 0:
            raise ValueError(f"period must be positive, got {period_ns} ns")
        self.period_ns = int(period_ns)
        self._next_due = 0
        self._last: int | None = None

    def due(self, now_ns: int) -> bool:
        """True when a step should run at ``now_ns``; then the step counts as taken."""
        period = self.period_ns
        if self._last is None:
            self._next_due = now_ns + period
        else:
            if now_ns < self._next_due - period // 2 or now_ns - self._last < period // 4:
                return False
            late = now_ns - self._next_due
            self._next_due = self._next_due + period if late < period else now_ns + period
        self._last = now_ns
        return True

    def reset(self) -> None:
        """Forget the schedule: the next event steps."""
        self._last = None


def percentile(sorted_values: Sequence[float], q: float) -> float:
    """The q-th percentile (0..100) of sorted values, nearest-rank method
    (an observed value: with 100 samples p99 is the second largest)."""
    if not sorted_values:
        return math.nan
    if not 0.0 <= q <= 100.0:
        raise ValueError(f"percentile must be in [0, 100], got {q!r}")
    rank = max(1, math.ceil(q / 100.0 * len(sorted_values)))
    return sorted_values[rank - 1]


class LoopSummary(NamedTuple):
    """Loop timing over one report window (times in milliseconds)."""

    steps: int
    rate_hz: float  # steps / window length
    period_mean_ms: float  # between consecutive steps (nan with < 2 steps)
    period_max_ms: float
    compute_p50_ms: float  # from the input's arrival in the node to the command's publication
    compute_p99_ms: float
    compute_max_ms: float
    limited: int  # steps whose command the output limits changed


class LoopStats:
    """Collects, per step, the step time and its compute time; summarises a
    window and starts the next."""

    def __init__(self, start_ns: int) -> None:
        self._start = start_ns
        self._periods: list[int] = []
        self._computes: list[int] = []
        self._last_step: int | None = None
        self._limited = 0

    def record(self, arrival_ns: int, done_ns: int, limited: bool = False) -> None:
        """A step whose input arrived at ``arrival_ns`` and whose command was
        published at ``done_ns``."""
        if self._last_step is not None:
            self._periods.append(arrival_ns - self._last_step)
        self._last_step = arrival_ns
        self._computes.append(done_ns - arrival_ns)
        self._limited += bool(limited)

    def break_sequence(self) -> None:
        """The loop stopped (no period is counted across the pause)."""
        self._last_step = None

    def summary(self, now_ns: int, reset: bool = True) -> LoopSummary:
        window = (now_ns - self._start) / 1e9
        comp = sorted(self._computes)
        per = self._periods
        out = LoopSummary(
            steps=len(comp),
            rate_hz=len(comp) / window if window > 0 else math.nan,
            period_mean_ms=(sum(per) / len(per) / 1e6) if per else math.nan,
            period_max_ms=(max(per) / 1e6) if per else math.nan,
            compute_p50_ms=percentile(comp, 50.0) / 1e6,
            compute_p99_ms=percentile(comp, 99.0) / 1e6,
            compute_max_ms=(comp[-1] / 1e6) if comp else math.nan,
            limited=self._limited,
        )
        if reset:
            self._start = now_ns
            self._periods, self._computes, self._limited = [], [], 0
        return out
