"""Finite by construction: the control laws (eq. 7, eq. 10/11 with
eq. 13) and the output stage over the whole float range, by Hypothesis.

Finite inputs and in-envelope parameters give finite outputs, and the
output stage's are within the limits; NaN or inf inputs are refused
(NonFiniteError), never turned into a command.
"""
from __future__ import annotations

import math
import sys

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from unicycle_control.core.compensator import (
    ESTIMATE_ENVELOPE,
    GAIN_ENVELOPE,
    CompensatorGains,
    DynamicCompensator,
    finite_problem,
    project,
)
from unicycle_control.core.kinematic import KinematicGains, kinematic_control
from unicycle_control.core.limits import Limits, limit_command
from unicycle_control.core.numeric import NonFiniteError
from unicycle_control.core.saturation import SATURATIONS, get_saturation, saturated

MAX = sys.float_info.max
TINY = 5e-324  # the smallest positive float
FAST = settings(max_examples=200, deadline=None)

finite = st.floats(allow_nan=False, allow_infinity=False)
positive = st.floats(min_value=TINY, max_value=MAX)
in_envelope = st.floats(min_value=TINY, max_value=GAIN_ENVELOPE)
estimate = st.floats(min_value=-ESTIMATE_ENVELOPE, max_value=ESTIMATE_ENVELOPE)
non_finite = st.sampled_from([math.nan, math.inf, -math.inf])
saturation = st.sampled_from(SATURATIONS)
six_estimates = st.tuples(*[estimate] * 6)
six_gains = st.tuples(*[in_envelope] * 6)
six_sigmas = st.tuples(*[st.floats(min_value=0.0, max_value=GAIN_ENVELOPE)] * 6)


# --- the saturated correction l S(k/l x) -----------------------------------

@FAST
@given(saturation, positive, positive, st.floats(allow_nan=False))
@example("sinatan", 100.0, TINY, 0.0)  # k/l overflows: once 0 * inf = NaN
@example("sinatan", 100.0, 1e-308, 1e308)
@example("tanh", 100.0, 1e-308, -math.inf)
def test_saturated_correction_is_finite_and_within_its_level(name, k, l, x):
    value = saturated(get_saturation(name), k, l, x)
    assert math.isfinite(value) and abs(value) <= l


# --- eq. 7 -------------------------------------------------------------------

@FAST
@given(saturation, *[positive] * 5, *[finite] * 7)
@example("sinatan", 100.0, 0.1, 1e-308, 0.1, 0.2, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # kx / lx overflows
@example("sinatan", 0.1, 0.1, 0.1, 0.1, 0.2, 1e308, 0.0, 0.0, 0.0, -1e308, 0.0, 0.0)  # odom -1e308, ref 1e308
@example("tanh", 0.1, 0.1, MAX, MAX, TINY, 0.0, 0.0, MAX, MAX, 0.0, 0.0, 0.0)  # sin psi = 0, vx overflows
def test_kinematic_law_gives_finite_velocities_for_any_finite_input(name, kx, ky, lx, ly, a, xd, yd, vxd, vyd, x, y, psi):
    gains = KinematicGains(kx=kx, ky=ky, lx=lx, ly=ly, a=a, saturation=name)
    ud, wd = kinematic_control(gains, xd, yd, vxd, vyd, x, y, psi)
    assert math.isfinite(ud) and math.isfinite(wd)


# --- eq. 10/11 and eq. 13 ----------------------------------------------------------

steps = st.lists(st.tuples(finite, finite, finite, finite, finite), min_size=1, max_size=4)


@FAST
@given(saturation, *[in_envelope] * 4, six_gains, six_sigmas, six_estimates, steps)
@example("sinatan", 4.0, 4.0, 1.0, 1.0, (1.7, 1.1, 0.5, 0.3, 0.01, 0.5), (0.0,) * 6, (0.17, 0.17, 0.0, 0.66, 0.0, 0.72),
         [(100.0, 1e308, 1e308, 0.0, 0.0), (100.1, 0.3, 0.2, 0.0, 0.0)])  # a desired (1e308, 1e308)
@example("tanh", GAIN_ENVELOPE, GAIN_ENVELOPE, GAIN_ENVELOPE, GAIN_ENVELOPE, (GAIN_ENVELOPE,) * 6, (GAIN_ENVELOPE,) * 6,
         (ESTIMATE_ENVELOPE,) * 6, [(-MAX, MAX, -MAX, MAX, -MAX), (MAX, -MAX, MAX, -MAX, MAX), (MAX, 0.0, 0.0, 0.0, 0.0)])
def test_compensator_gives_finite_commands_and_estimates_for_any_finite_input(
        name, ku, kw, lu, lw, gamma, gamma_sigma, theta_hat0, inputs):
    gains = CompensatorGains(ku=ku, kw=kw, lu=lu, lw=lw, saturation=name, gamma=gamma, gamma_sigma=gamma_sigma)
    comp = DynamicCompensator(gains, theta_hat0, adapt=True, adapt_start=-MAX)
    for t, ud, wd, u, w in inputs:
        out = comp.step(t, ud, wd, u, w)
        assert math.isfinite(out.u_ref) and math.isfinite(out.w_ref)
        assert all(math.isfinite(v) and abs(v) <= ESTIMATE_ENVELOPE for v in comp.theta_hat)


@FAST
@given(st.tuples(finite, finite, finite, finite, finite), st.integers(0, 4), non_finite)
def test_compensator_refuses_a_non_finite_input_and_keeps_its_state(inputs, which, bad):
    comp = DynamicCompensator(adapt_start=0.0, measurement_delay=0.15)
    comp.step(0.0, 0.3, 0.2, 0.0, 0.0)
    comp.step(0.1, 0.35, 0.2, 0.1, 0.0)
    state = lambda: (comp.theta_hat, comp._prev, comp._dvd, list(comp._predictor._sent))  # noqa: E731
    before = state()
    values = list(inputs)
    values[which] = bad
    with pytest.raises(NonFiniteError, match="non-finite compensator input"):
        comp.step(*values)
    assert state() == before, "estimate, previous vd, its derivative and the predictor's commands as before"


def test_parameters_beyond_the_envelopes_are_named_and_refused():
    assert finite_problem({"ku": 1000.0, "gamma": (1.0,) * 6, "theta_hat0": (0.1,) * 6}) is None
    assert "gamma_sigma" in finite_problem({"gamma_sigma": (1e300,) + (0.0,) * 5})
    with pytest.raises(ValueError, match="lu must be at most"):
        CompensatorGains(lu=1e200)
    with pytest.raises(ValueError, match="theta_hat0 must be at most"):
        DynamicCompensator(theta_hat=(1e200,) + (0.1,) * 5)
    KinematicGains(kx=100.0, lx=1e-308)  # eq. 7 is finite for every positive finite gain: accepted


# --- the output stage ---------------------------------------------------------

@FAST
@given(*[st.floats(min_value=TINY, max_value=MAX)] * 4, *[finite] * 4, st.floats(min_value=TINY, max_value=MAX))
@example(0.75, 1.745, 0.3, 1.745, MAX, -MAX, 1.0, -2.0, 0.1)  # previous output beyond a lowered limit
@example(MAX, MAX, MAX, MAX, MAX, -MAX, -MAX, MAX, MAX)
def test_output_stage_is_finite_and_within_the_velocity_and_acceleration_limits(
        u_max, w_max, du_max, dw_max, u, w, u_prev, w_prev, dt):
    lim = Limits(u_max, w_max, du_max, dw_max)
    out = limit_command(lim, u, w, u_prev, w_prev, dt)
    assert math.isfinite(out.u) and math.isfinite(out.w)
    assert abs(out.u) <= u_max and abs(out.w) <= w_max
    pu, pw = min(max(u_prev, -u_max), u_max), min(max(w_prev, -w_max), w_max)
    # From the previous output clipped to the velocity limits (that output itself when it was within them).
    assert abs(out.u - pu) <= du_max * dt * (1 + 1e-15) + 2e-16 * abs(pu)
    assert abs(out.w - pw) <= dw_max * dt * (1 + 1e-15) + 2e-16 * abs(pw)


@FAST
@given(st.tuples(finite, finite, finite, finite), st.integers(0, 3), non_finite)
def test_output_stage_refuses_non_finite_commands(values, which, bad):
    values = list(values)
    values[which] = bad
    with pytest.raises(NonFiniteError, match="non-finite"):
        limit_command(Limits(), *values, 0.1)


# --- the whole chain ------------------------------------------------------------

@FAST
@given(*[finite] * 9, st.floats(min_value=1e-3, max_value=10.0))
@example(1e308, 0.0, 1e308, 1e308, -1e308, 0.0, 0.0, 1e308, -1e308, 0.1)
def test_kinematic_law_then_compensator_then_output_stage_commands_within_the_limits(
        xd, yd, vxd, vyd, x, y, psi, u, w, dt):
    lim = Limits()
    ud, wd = kinematic_control(KinematicGains(kx=100.0, lx=1e-308), xd, yd, vxd, vyd, x, y, psi)
    comp = DynamicCompensator(adapt_start=0.0)
    comp.step(0.0, 0.0, 0.0, 0.0, 0.0)
    out = comp.step(dt, ud, wd, u, w)
    cmd = limit_command(lim, out.u_ref, out.w_ref, 0.0, 0.0, dt)
    assert abs(cmd.u) <= lim.u_max and abs(cmd.w) <= lim.w_max


# --- projection ----------------------------------------------------------------------

box_bounds = st.tuples(*[st.floats(min_value=-10.0, max_value=10.0)] * 6)


@FAST
@given(box_bounds, box_bounds, st.lists(st.tuples(finite, finite, finite, finite), min_size=1, max_size=6))
def test_projection_keeps_the_estimate_in_the_box_under_adversarial_data(a, b, data):
    lo, hi = tuple(map(min, a, b)), tuple(map(max, a, b))
    gains = CompensatorGains(theta_min=lo, theta_max=hi)
    comp = DynamicCompensator(gains, tuple((x + y) / 2 for x, y in zip(lo, hi)), adapt_start=0.0)
    for k, (ud, wd, u, w) in enumerate(data):
        comp.step(0.1 * k, ud, wd, u, w)
        assert all(x <= th <= y for x, th, y in zip(lo, comp.theta_hat, hi)), comp.theta_hat


@FAST
@given(box_bounds, box_bounds, st.tuples(*[st.floats(0.0, 1.0)] * 6), st.tuples(*[finite] * 6))
def test_projection_never_moves_the_estimate_away_from_a_theta_inside_the_box(a, b, where, x):
    """|P(x)_i - theta_i| <= |x_i - theta_i| for theta in the box: projection adds no parameter error."""
    lo, hi = tuple(map(min, a, b)), tuple(map(max, a, b))
    theta = tuple(l + f * (h - l) for l, f, h in zip(lo, where, hi))
    theta = tuple(min(max(t, l), h) for t, l, h in zip(theta, lo, hi))
    projected = project(x, (lo, hi))
    assert all(abs(p - t) <= abs(v - t) for p, t, v in zip(projected, theta, x))
