"""The real-time loop's pure helpers (core/timing.py): the rate gate and the
loop statistics."""
from __future__ import annotations

import math

import pytest

from unicycle_control.core.timing import LoopStats, RateGate, percentile


def steps(gate: RateGate, times):
    return [t for t in times if gate.due(t)]


def test_rate_gate_steps_on_every_event_at_the_matched_rate_despite_jitter():
    ms = 1_000_000
    arrivals = [0, 16 * ms, 20 * ms, 30 * ms, 39 * ms, 51 * ms]  # 10 ms period, one late
    assert steps(RateGate(10 * ms), arrivals) == arrivals


def test_rate_gate_decimates_fast_events_to_the_rate():
    ms = 1_000_000
    taken = steps(RateGate(100 * ms), range(0, 2000 * ms, 20 * ms))  # 50 Hz events, 10 Hz rate
    assert len(taken) == 21  # 0, 60, 160, ..., 1960 ms
    assert taken[1] - taken[0] >= 50 * ms  # the first due event: half a period of tolerance
    assert all(b - a == 100 * ms for a, b in zip(taken[1:], taken[2:]))


def test_rate_gate_never_steps_twice_within_a_quarter_period():
    ms = 1_000_000
    taken = steps(RateGate(10 * ms), [0, 16 * ms, 16 * ms + 100_000, 17 * ms, 20 * ms])
    assert taken == [0, 16 * ms, 20 * ms]


def test_rate_gate_steps_on_every_slow_event_and_restarts_after_reset():
    ms = 1_000_000
    slow = list(range(0, 1500 * ms, 111 * ms))
    gate = RateGate(100 * ms)
    assert steps(gate, slow) == slow
    gate.reset()
    assert gate.due(slow[-1] + 1)


def test_percentile_is_nearest_rank():
    values = list(range(1, 101))
    assert percentile(values, 50) == 50 and percentile(values, 99) == 99 and percentile(values, 100) == 100
    assert math.isnan(percentile([], 50))


def test_loop_stats_summarise_a_window_and_start_the_next():
    ms = 1_000_000
    stats = LoopStats(0)
    for k in range(10):
        stats.record(k * 10 * ms, k * 10 * ms + (k + 1) * 100_000, limited=k < 3)
    s = stats.summary(100 * ms)
    assert s.steps == 10 and s.rate_hz == pytest.approx(100.0)
    assert s.period_mean_ms == pytest.approx(10.0) and s.period_max_ms == pytest.approx(10.0)
    assert s.compute_p50_ms == pytest.approx(0.5) and s.compute_max_ms == pytest.approx(1.0)
    assert s.limited == 3
    assert stats.summary(200 * ms).steps == 0


def test_loop_stats_count_no_period_across_a_pause():
    stats = LoopStats(0)
    stats.record(0, 1)
    stats.break_sequence()
    stats.record(10_000_000_000, 10_000_000_001)
    assert math.isnan(stats.summary(10_000_000_002).period_mean_ms)
