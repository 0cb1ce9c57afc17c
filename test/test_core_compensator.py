"""Dynamic compensator (eq. 10/11), its regressor G and the adaptive law (eq. 13)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_control.core.compensator import (
    DEFAULT_GAMMA,
    DEFAULT_GAMMA_SIGMA,
    DEFAULT_THETA_HAT0,
    CompensatorGains,
    DynamicCompensator,
    adaptation_rate,
    compensate,
    compensates,
    mode,
    regressor,
)
from unicycle_control.core.model import PIONEER_3DX_THETA

# Hand example: ud - u = 0.1875 and wd - w = 1/3, so that with the default
# gains (k = 4, l = 1) sin(arctan(4 * 0.1875)) = 0.6 and sin(arctan(4/3)) = 0.8;
# for tanh the gains k are chosen so that the arguments are ln 2 and ln 3 (same values).
UD, WD, DUD, DWD, U, W = 0.3, 0.5, 0.1, -0.2, 0.1125, 1.0 / 6.0
GAINS = {
    "sinatan": CompensatorGains(saturation="sinatan"),
    "tanh": CompensatorGains(saturation="tanh", ku=math.log(2.0) / 0.1875, kw=math.log(3.0) * 3.0),
}
# s1 = ud' + lu S = 0.1 + 0.6 = 0.7,  s2 = wd' + lw S = -0.2 + 0.8 = 0.6
G1 = (0.7, 0.0, -WD * W, UD, 0.0, 0.0)  # (s1, 0, -wd w, ud, 0, 0)
G2 = (0.0, 0.6, UD * W - U * WD, 0.0, U * WD, WD)  # (0, s2, ud w - u wd, 0, u wd, wd)
THETA = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)


@pytest.mark.parametrize("saturation", sorted(GAINS))
def test_regressor_matches_the_hand_computed_rows(saturation):
    g1, g2 = regressor(GAINS[saturation], UD, WD, DUD, DWD, U, W)
    assert g1 == pytest.approx(G1, rel=1e-13, abs=1e-16)
    assert g2 == pytest.approx(G2, rel=1e-13, abs=1e-16)
    assert G2[2] == pytest.approx(-0.00625) and G2[4] == pytest.approx(0.05625)


def test_command_is_g_times_theta_hat():
    # u_ref = 0.7*1 + (-1/12)*3 + 0.3*4 = 1.65
    # w_ref = 0.6*2 + (-0.00625)*3 + 0.05625*5 + 0.5*6 = 4.4625
    assert compensate(THETA, G1, G2) == pytest.approx((1.65, 4.4625), rel=1e-13)
    g = np.array([G1, G2])
    assert compensate(THETA, G1, G2) == pytest.approx(tuple(g @ np.array(THETA)), rel=1e-14)


def test_adaptation_rate_matches_the_hand_computed_eq13():
    # G^T e with e = (0.1875, 1/3):
    #   (0.13125, 0.2, -1/12*0.1875 - 0.00625/3, 0.05625, 0.01875, 1/6)
    # rate_i = gamma_i ((G^T e)_i - Gamma_i theta_i)
    gains = CompensatorGains()
    rate = adaptation_rate(gains, THETA, G1, G2, UD - U, WD - W)
    expected = (
        1.7 * (0.13125 - 0.0005 * 1.0),
        1.1 * (0.2 - 0.001 * 2.0),
        0.5 * (-0.015625 - 0.00625 / 3.0 - 0.001 * 3.0),
        0.3 * (0.05625 - 0.00006 * 4.0),
        0.01 * (0.01875 - 0.001 * 5.0),
        0.5 * (1.0 / 6.0 - 0.001 * 6.0),
    )
    assert rate == pytest.approx(expected, rel=1e-12)
    assert rate[0] == pytest.approx(0.222275) and rate[5] == pytest.approx(0.0803333333)


def test_adaptation_rate_is_the_matrix_form_of_eq13():
    rng = np.random.default_rng(2)
    gains = CompensatorGains(gamma=tuple(rng.uniform(0.1, 2, 6)), gamma_sigma=tuple(rng.uniform(0, 0.01, 6)))
    for _ in range(10):
        theta = rng.uniform(-1, 1, 6)
        g = rng.uniform(-1, 1, (2, 6)) * np.array([[1, 0, 1, 1, 0, 0], [0, 1, 1, 0, 1, 1]])
        e = rng.uniform(-1, 1, 2)
        want = np.diag(gains.gamma) @ g.T @ e - np.diag(gains.gamma) @ np.diag(gains.gamma_sigma) @ theta
        got = adaptation_rate(gains, tuple(theta), tuple(g[0]), tuple(g[1]), *e)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)


def test_sigma_modification_pulls_the_estimate_toward_zero_when_tracking_is_perfect():
    """With vd = v the gradient term vanishes and eq. 13 is th' = -gamma Gamma th."""
    gains = CompensatorGains()
    g1, g2 = regressor(gains, UD, WD, DUD, DWD, UD, WD)
    rate = adaptation_rate(gains, THETA, g1, g2, 0.0, 0.0)
    assert rate == pytest.approx(tuple(-gm * gs * th for gm, gs, th in zip(DEFAULT_GAMMA, DEFAULT_GAMMA_SIGMA, THETA)))
    # ...so 100 s of Euler steps shrink each estimate by (1 - T gamma_i Gamma_i)^1000.
    comp = DynamicCompensator(gains, THETA, adapt_start=0.0)
    for k in range(1001):
        comp.step(0.1 * k, UD, WD, UD, WD)
    for i in range(6):
        factor = (1.0 - 0.1 * DEFAULT_GAMMA[i] * DEFAULT_GAMMA_SIGMA[i]) ** 1000
        assert comp.theta_hat[i] == pytest.approx(THETA[i] * factor, rel=1e-9), i
        assert abs(comp.theta_hat[i]) < abs(THETA[i])


def test_with_the_true_theta_a_robot_on_vd_gets_exactly_the_desired_accelerations():
    """eq. 10 with theta_hat = theta inverts eq. 1: if v = vd, then v' = vd'
    (perfect tracking is invariant)."""
    t1, t2, t3, t4, t5, t6 = PIONEER_3DX_THETA
    gains = CompensatorGains()
    for ud, wd, dud, dwd in ((0.3, 0.5, 0.1, -0.2), (-0.2, 1.1, 0.0, 0.7), (0.5, -0.4, -0.3, 0.05)):
        g1, g2 = regressor(gains, ud, wd, dud, dwd, ud, wd)
        u_ref, w_ref = compensate(PIONEER_3DX_THETA, g1, g2)
        du = t3 / t1 * wd * wd - t4 / t1 * ud + u_ref / t1  # eq. 1 at u = ud, w = wd
        dw = -t5 / t2 * ud * wd - t6 / t2 * wd + w_ref / t2
        assert (du, dw) == pytest.approx((dud, dwd), abs=1e-14)


# --- the compensator as a discrete system -------------------------------------

def test_first_step_takes_zero_derivatives_and_the_next_ones_differences_over_the_period():
    gains = CompensatorGains()
    comp = DynamicCompensator(gains, THETA, adapt=False)
    out = comp.step(0.0, UD, WD, U, W)
    assert (out.u_ref, out.w_ref) == pytest.approx(compensate(THETA, *regressor(gains, UD, WD, 0.0, 0.0, U, W)))
    out = comp.step(0.1, UD + 0.01, WD - 0.02, U, W)
    dud, dwd = 0.01 / 0.1, -0.02 / 0.1
    want = compensate(THETA, *regressor(gains, UD + 0.01, WD - 0.02, dud, dwd, U, W))
    assert (out.u_ref, out.w_ref) == pytest.approx(want, rel=1e-12)
    comp.reset_derivative()
    out = comp.step(0.2, UD + 0.05, WD, U, W)
    assert (out.u_ref, out.w_ref) == pytest.approx(compensate(THETA, *regressor(gains, UD + 0.05, WD, 0.0, 0.0, U, W)))


@pytest.mark.parametrize("broken", ["compensate", "adaptation_rate"])
def test_a_step_giving_a_non_finite_command_or_estimate_raises_and_keeps_the_whole_state(monkeypatch, broken):
    """Finite inputs cannot give one (test_core_finite); should the law ever,
    nothing of that step is returned or kept: estimate, previous vd, its
    derivative and the predictor's commands stay as before."""
    from unicycle_control.core import compensator as module
    from unicycle_control.core.numeric import NonFiniteError

    comp = DynamicCompensator(CompensatorGains(), THETA, adapt_start=0.0, measurement_delay=0.15)
    comp.step(0.0, UD, WD, U, W)
    comp.step(0.1, UD + 0.01, WD - 0.02, U, W)
    state = lambda: (comp.theta_hat, comp._prev, comp._dvd, list(comp._predictor._sent))  # noqa: E731
    before = state()
    assert before[0] != THETA and before[2] != (0.0, 0.0), "adapted, with a derivative"
    monkeypatch.setattr(module, broken, lambda *args: (math.nan,) * (2 if broken == "compensate" else 6))
    with pytest.raises(NonFiniteError, match=r"the compensator gave .* at t = 0.2 s"):
        comp.step(0.2, UD + 0.05, WD, U, W)
    assert state() == before


def test_a_batch_giving_a_non_finite_command_says_so_in_one_short_line(monkeypatch):
    """A batch (arrays of N runs) names its values as require_finite does,
    "(an array)", rather than their multi-line reprs."""
    from unicycle_control.core import compensator as module
    from unicycle_control.core.numeric import NonFiniteError

    n = 1000
    runs = lambda v: np.full(n, v)  # noqa: E731
    comp = DynamicCompensator(CompensatorGains(), np.ascontiguousarray(np.tile(THETA, (n, 1)).T), adapt_start=0.0)
    comp.step(0.0, runs(UD), runs(WD), runs(U), runs(W))
    monkeypatch.setattr(module, "compensate", lambda *args: (runs(math.nan), runs(0.0)))
    with pytest.raises(NonFiniteError) as err:
        comp.step(0.1, runs(UD), runs(WD), runs(U), runs(W))
    message = str(err.value)
    assert "\n" not in message and len(message) < 300, message
    assert message.startswith("the compensator gave u_ref (an array), w_ref (an array), theta_hat (an array) "
                              "from desired ud (an array)") and message.endswith("at t = 0.1 s"), message


def test_estimate_moves_only_from_adapt_start_by_one_euler_step_per_period():
    gains = CompensatorGains()
    comp = DynamicCompensator(gains, THETA, adapt_start=0.3)
    for k in range(4):  # t = 0, 0.1, 0.2, 0.3
        th_before = comp.theta_hat
        out = comp.step(0.1 * k, UD, WD, U, W)
        assert out.theta_hat == th_before, "the command uses the estimate held before the update"
    # Unchanged through t = 0.2; at t = 0.3 one step of 0.1 s with the rate of eq. 13.
    g1, g2 = regressor(gains, UD, WD, 0.0, 0.0, U, W)
    rate = adaptation_rate(gains, THETA, g1, g2, UD - U, WD - W)
    assert comp.theta_hat == pytest.approx(tuple(th + 0.1 * r for th, r in zip(THETA, rate)), rel=1e-14)


def test_adapt_false_or_adapt_enabled_false_keeps_the_estimate():
    comp = DynamicCompensator(CompensatorGains(), THETA, adapt=False, adapt_start=0.0)
    for k in range(5):
        comp.step(0.1 * k, UD, WD, U, W)
    assert comp.theta_hat == THETA
    comp = DynamicCompensator(CompensatorGains(), THETA, adapt_start=0.0)
    comp.step(0.0, UD, WD, U, W)
    comp.step(0.1, UD, WD, U, W, adapt_enabled=False)
    assert comp.theta_hat == THETA
    comp.step(0.2, UD, WD, U, W)
    assert comp.theta_hat != THETA


def test_compensate_false_passes_the_desired_velocities_through_and_holds_the_estimate():
    comp = DynamicCompensator(CompensatorGains(), THETA, adapt_start=0.0, compensate=False)
    for k in range(5):
        out = comp.step(0.1 * k, UD + k, WD - k, U, W)
        assert (out.u_ref, out.w_ref) == (UD + k, WD - k) and out.theta_hat == THETA
    assert comp.theta_hat == THETA
    # switched on again, it starts as after a stop: zero derivatives at its first step
    comp.compensate = True
    out = comp.step(0.5, UD, WD, U, W)
    g1, g2 = regressor(comp.gains, UD, WD, 0.0, 0.0, U, W)
    assert (out.u_ref, out.w_ref) == pytest.approx(compensate(THETA, g1, g2), rel=1e-14)


@pytest.mark.parametrize("asked, source, runs", [
    (True, "identified", True), (True, "paper", True), (True, "none", False),
    (False, "identified", False), (False, "paper", False), (False, "none", False),
])
def test_the_compensation_runs_only_when_asked_and_from_an_identified_or_the_paper_s_theta(asked, source, runs):
    assert compensates(asked, source) is runs, (asked, source)


def test_an_unknown_theta_source_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match="^theta_source must be one of none, identified, paper, got 'robot'$"):
        compensates(True, "robot")


def test_the_modes_are_named_as_unicycle_identify_recommends_them():
    assert [mode(True, True), mode(True, False), mode(False, True), mode(False, False)] == \
        ["adaptive", "fixed", "off", "off"]


def test_fixed_compensation_is_eq_11_with_the_estimate_held():
    comp = DynamicCompensator(CompensatorGains(), THETA, adapt=False, adapt_start=0.0)
    comp.step(0.0, UD - DUD * 0.1, WD - DWD * 0.1, U, W)
    out = comp.step(0.1, UD, WD, U, W)
    g1, g2 = regressor(comp.gains, UD, WD, DUD, DWD, U, W)
    assert (out.u_ref, out.w_ref) == pytest.approx(compensate(THETA, g1, g2), rel=1e-9)
    assert comp.theta_hat == THETA


def test_defaults_are_the_published_ones():
    g = CompensatorGains()
    assert (g.ku, g.kw, g.lu, g.lw) == (4.0, 4.0, 1.0, 1.0)
    assert g.gamma == (1.7, 1.1, 0.5, 0.3, 0.01, 0.5)
    assert g.gamma_sigma == (0.0005, 0.001, 0.001, 0.00006, 0.001, 0.001)
    assert DEFAULT_THETA_HAT0 == pytest.approx(tuple(v / 1.5 for v in PIONEER_3DX_THETA))
    comp = DynamicCompensator()
    assert comp.theta_hat == DEFAULT_THETA_HAT0 and comp.adapt_start == 100.0


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(ku=0.0), "ku"),
        (dict(lw=-1.0), "lw"),
        (dict(kw=math.nan), "kw"),
        (dict(saturation="atan"), "unknown saturation"),
        (dict(gamma=(1.0, 1.0, 1.0, 1.0, 1.0, 0.0)), "gamma must be positive"),
        (dict(gamma=(1.0, 1.0)), "gamma must hold 6"),
        (dict(gamma_sigma=(0.0, 0.0, 0.0, 0.0, 0.0, -1e-3)), "gamma_sigma must not be negative"),
    ],
)
def test_bad_gains_are_refused(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        CompensatorGains(**kwargs)


def test_bad_initial_estimate_is_refused():
    with pytest.raises(ValueError, match="theta_hat"):
        DynamicCompensator(theta_hat=(1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="theta_hat"):
        DynamicCompensator(theta_hat=(1.0, 2.0, 3.0, 4.0, 5.0, math.inf))
