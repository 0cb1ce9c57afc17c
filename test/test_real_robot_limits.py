"""The pure helpers of the real-time mode: output limits (core/limits.py),
the rate gate and the loop statistics (core/timing.py)."""
from __future__ import annotations

import itertools
import math

import pytest

from unicycle_control.core.limits import OutputLimits, clip_velocity, limit_command
from unicycle_control.core.timing import LoopStats, RateGate, percentile

L = OutputLimits()  # the facts sheet's: 0.75 m/s, 1.745 rad/s, 0.3 m/s^2, 1.745 rad/s^2


def test_defaults_are_the_facts_sheet_limits():
    assert (L.u_max, L.w_max, L.du_max, L.dw_max) == (0.75, 1.745, 0.3, 1.745)


@pytest.mark.parametrize("name, value", [("u_max", 0.0), ("w_max", -1.0), ("du_max", math.inf), ("dw_max", math.nan),
                                         ("u_max", True)])
def test_a_limit_must_be_positive_and_finite(name, value):
    with pytest.raises(ValueError, match=name):
        OutputLimits(**{name: value})


def test_a_command_within_the_limits_passes_unchanged():
    out = limit_command(L, 0.1, -0.2, 0.09, -0.19, 0.1)
    assert out == (0.1, -0.2, ())


def test_velocity_is_clipped_then_the_acceleration_from_the_previous_output():
    out = limit_command(L, 2.0, -3.0, 0.74, -1.74, 0.1)
    assert out.u == pytest.approx(0.75) and out.w == pytest.approx(-1.745)
    assert set(out.bound) == {"u_max", "w_max"}
    out = limit_command(L, 0.75, 0.0, 0.0, 0.0, 0.1)
    assert out.u == pytest.approx(0.03) and out.bound == ("du_max",)
    out = limit_command(L, 0.0, -1.0, 0.0, 0.0, 0.1)
    assert out.w == pytest.approx(-0.1745) and out.bound == ("dw_max",)


def test_zero_dt_is_refused():
    with pytest.raises(ValueError, match="dt"):
        limit_command(L, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_the_output_is_always_within_both_limits():
    grid = itertools.product((-5.0, -0.5, 0.0, 0.2, 5.0), (-9.0, -0.3, 0.0, 1.0, 9.0), (-0.75, 0.0, 0.5),
                             (-1.745, 0.0, 1.0), (0.01, 0.1, 1.0))
    for u, w, u_prev, w_prev, dt in grid:
        out = limit_command(L, u, w, u_prev, w_prev, dt)
        case = f"u={u} w={w} prev=({u_prev}, {w_prev}) dt={dt}"
        assert abs(out.u) <= L.u_max + 1e-12 and abs(out.w) <= L.w_max + 1e-12, case
        assert abs(out.u - u_prev) <= L.du_max * dt + 1e-12, case
        assert abs(out.w - w_prev) <= L.dw_max * dt + 1e-12, case
        assert bool(out.bound) == ((out.u, out.w) != (u, w)), case


def test_clip_velocity_only_clips():
    assert clip_velocity(L, 1.0, -2.0) == (0.75, -1.745)
    assert clip_velocity(L, 0.1, 0.2) == (0.1, 0.2)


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
