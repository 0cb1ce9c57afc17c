"""The velocity predictor over the odometry's measurement delay (core.predictor)
and its use by the compensator's feedback (measurement_delay)."""
from __future__ import annotations

import math

import pytest

from unicycle_control.core.compensator import DynamicCompensator
from unicycle_control.core.model import PIONEER_3DX_THETA
from unicycle_control.core.predictor import DelayPredictor, propagate

LINEAR = (0.2, 0.3, 0.0, 1.0, 0.0, 1.5)  # no coupling terms: each axis a first-order lag


def test_propagate_is_the_exact_first_order_response_without_coupling():
    # u' = (u_ref - theta4 u) / theta1: u(t) = u_ref/theta4 + (u0 - u_ref/theta4) exp(-theta4 t / theta1)
    u, w = propagate(LINEAR, 0.1, -0.2, 0.5, 0.4, 0.045)
    assert u == pytest.approx(0.5 + (0.1 - 0.5) * math.exp(-0.045 / 0.2), rel=1e-12)
    assert w == pytest.approx(0.4 / 1.5 + (-0.2 - 0.4 / 1.5) * math.exp(-1.5 * 0.045 / 0.3), rel=1e-12)


def test_propagate_is_stable_for_a_lag_far_below_its_step():
    u, _ = propagate((0.001, 0.001, 0.0, 1.0, 0.0, 1.0), 0.0, 0.0, 0.3, 0.0, 0.05)
    assert u == pytest.approx(0.3, rel=1e-9)


def test_predict_runs_the_model_under_the_commands_held_within_the_delay():
    p = DelayPredictor(0.05)
    assert p.predict(1.0, 0.2, 0.1, LINEAR) == (0.2, 0.1)  # no command known yet: nothing to predict with
    p.sent(0.90, 0.5, 0.0)  # held over [0.90, 0.98)
    p.sent(0.98, 0.3, 0.2)  # held from 0.98
    # measured at t = 1.0, the base at 0.95: 0.03 s under the first command, then 0.02 s under the second
    want = propagate(LINEAR, *propagate(LINEAR, 0.2, 0.1, 0.5, 0.0, 0.03), 0.3, 0.2, 0.02)
    assert p.predict(1.0, 0.2, 0.1, LINEAR) == pytest.approx(want, rel=1e-12)
    p.clear()
    assert p.predict(1.0, 0.2, 0.1, LINEAR) == (0.2, 0.1)


def test_the_compensator_feeds_back_the_predicted_velocity():
    theta = PIONEER_3DX_THETA
    late = DynamicCompensator(theta_hat=theta, adapt=False, measurement_delay=0.04)
    plain = DynamicCompensator(theta_hat=theta, adapt=False)
    first = late.step(0.0, 0.3, 0.1, 0.0, 0.0)
    assert first == plain.step(0.0, 0.3, 0.1, 0.0, 0.0)  # no command sent before: nothing predicted
    u, w = propagate(theta, 0.05, 0.02, first.u_ref, first.w_ref, 0.04)
    assert late.step(0.1, 0.3, 0.1, 0.05, 0.02)[:2] == pytest.approx(plain.step(0.1, 0.3, 0.1, u, w)[:2], rel=1e-12)


def test_measurement_delay_zero_is_the_plain_law_and_a_negative_one_is_refused():
    a, b = DynamicCompensator(measurement_delay=0.0), DynamicCompensator()
    for k in range(5):
        assert a.step(0.1 * k, 0.3, 0.1 * k, 0.2, 0.05) == b.step(0.1 * k, 0.3, 0.1 * k, 0.2, 0.05)
    with pytest.raises(ValueError, match="measurement_delay"):
        DynamicCompensator(measurement_delay=-0.01)


def test_the_command_actually_sent_replaces_the_computed_one():
    theta = PIONEER_3DX_THETA
    late = DynamicCompensator(theta_hat=theta, adapt=False, measurement_delay=0.04)
    plain = DynamicCompensator(theta_hat=theta, adapt=False)
    late.step(0.0, 0.3, 0.1, 0.0, 0.0)
    plain.step(0.0, 0.3, 0.1, 0.0, 0.0)
    late.command_sent(0.0, 0.02, 0.01)  # an output limit cut it: the base got this
    u, w = propagate(theta, 0.05, 0.02, 0.02, 0.01, 0.04)
    assert late.step(0.1, 0.3, 0.1, 0.05, 0.02)[:2] == pytest.approx(plain.step(0.1, 0.3, 0.1, u, w)[:2], rel=1e-12)
