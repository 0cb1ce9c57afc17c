"""Identification of theta (core, no ROS): the regressor and the least
squares against hand-computed values, the exact discretisation, the periods
on a limit left out, the errors for data that cannot identify, and a round
trip on a simulated excitation run with the reference model's noise."""
from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_control.core import identification as I
from unicycle_control.core.model import DynamicPlant, Limits, PlantState, RobotParams
from unicycle_control.core.simulation import Experiment, simulate
from unicycle_control.core.trajectory import Trajectory

TRUE = RobotParams().theta


def excitation_run(duration: float = 180.0, noise: bool = True, seed: int = 0, **traj):
    exp = Experiment(case=2, duration=duration, trajectory=Trajectory(kind="excitation", **traj),
                     noise=noise, noise_seed=seed)
    return exp, I.record_from_simulation(simulate(exp))


def test_regressor_rows_are_period_differences_and_trapezoid_means():
    T = 0.5
    u, w = [0.0, 1.0, 3.0], [1.0, 2.0, 0.0]
    xu, yu, xw, yw = I.regressors(u, w, [7.0, 8.0, 9.0], [4.0, 5.0, 6.0], T)
    # Xu = [D(u), -mean(w^2), mean(u)], Xw = [D(w), mean(u w), mean(w)], y = the command held over the period
    assert xu.tolist() == [[2.0, -2.5, 0.5], [4.0, -2.0, 2.0]]
    assert xw.tolist() == [[2.0, 1.0, 1.5], [-4.0, 1.0, 1.0]]
    assert yu.tolist() == [7.0, 8.0] and yw.tolist() == [4.0, 5.0]


def test_least_squares_matches_the_hand_computed_solution_and_covariance():
    x = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    y = np.array([1.0, 2.0, 4.0])
    ls = I.least_squares(x, y, lags=0)
    # X'X = [[2, 1], [1, 2]], X'y = [5, 6]  ->  b = [4/3, 7/3], e = [-1/3, -1/3, 1/3]
    assert ls.coef == pytest.approx([4 / 3, 7 / 3], abs=1e-12)
    assert ls.residual == pytest.approx([-1 / 3, -1 / 3, 1 / 3], abs=1e-12)
    # White: S = sum e^2 x x' = X'X / 9  ->  cov = (X'X)^-1 / 9 = [[2, -1], [-1, 2]] / 27
    assert ls.cov == pytest.approx(np.array([[2.0, -1.0], [-1.0, 2.0]]) / 27.0, abs=1e-12)
    assert ls.std == pytest.approx([math.sqrt(2 / 27)] * 2, abs=1e-12)


def test_newey_west_lag_one_adds_the_weighted_neighbour_products():
    x = np.array([[1.0], [1.0], [1.0]])
    y = np.array([1.0, 2.0, 6.0])
    ls = I.least_squares(x, y, lags=1)
    # b = 3, e = [-2, -1, 3]; S = sum e^2 + 2 (1 - 1/2)(e1 e0 + e2 e1) = 14 + (2 - 3) = 13; cov = 13 / 9
    assert ls.coef == pytest.approx([3.0])
    assert ls.cov[0, 0] == pytest.approx(13.0 / 9.0)


@pytest.mark.parametrize("theta, k, T", [(0.2604, 0.9965, 0.1), (0.2509, 1.0768, 0.1), (1.3, 2.0, 0.05)])
def test_from_tustin_inverts_the_exact_zoh_response_of_a_first_order_lag(theta, k, T):
    alpha = math.exp(-k * T / theta)
    c = k * T * (1.0 / (1.0 - alpha) - 0.5)  # the Tustin coefficient of the exact sampled response
    got, (dc, dk) = I.from_tustin(c, k, T)
    assert got == pytest.approx(theta, rel=1e-12)
    h = 1e-7
    assert dc == pytest.approx((I.from_tustin(c + h, k, T)[0] - I.from_tustin(c - h, k, T)[0]) / (2 * h), rel=1e-5)
    assert dk == pytest.approx((I.from_tustin(c, k + h, T)[0] - I.from_tustin(c, k - h, T)[0]) / (2 * h), rel=1e-5)


def test_from_tustin_refuses_what_no_stable_lag_produces():
    with pytest.raises(I.IdentificationError, match="stable first-order lag"):
        I.from_tustin(0.04, 1.0, 0.1)


def test_hold_average_is_the_mean_of_the_held_command_over_each_period():
    # 1 from t = 0, 3 from t = 0.25; periods [0, 0.5), [0.5, 1.0)
    assert I.hold_average([0.0, 0.25], [1.0, 3.0], [0.0, 0.5, 1.0]).tolist() == pytest.approx([2.0, 3.0])
    # before the first command: zero
    assert I.hold_average([0.5], [2.0], [0.0, 1.0]).tolist() == pytest.approx([1.0])


def test_resample_on_the_odometry_grid_keeps_the_samples():
    t = np.arange(5) * 0.1
    rec = I.resample(t, [0, 1, 2, 3, 4], [4, 3, 2, 1, 0], t, [5, 6, 7, 8, 9], [1, 1, 1, 1, 1])
    assert rec.u.tolist() == [0, 1, 2, 3, 4] and rec.w.tolist() == [4, 3, 2, 1, 0]
    assert rec.u_cmd.tolist() == pytest.approx([5, 6, 7, 8, 9]) and rec.period == pytest.approx(0.1)


def test_noise_free_model_is_identified_exactly_despite_the_zero_order_hold():
    """Plain least squares on the sampled derivative would put theta1, theta2 about 1 % high."""
    _, rec = excitation_run(noise=False)
    got = I.identify([rec], limits=Limits())
    assert np.array(got.theta)[[0, 1, 3, 5]] == pytest.approx(np.array(TRUE)[[0, 1, 3, 5]], rel=2e-3)
    assert np.array(got.theta)[[2, 4]] == pytest.approx(np.array(TRUE)[[2, 4]], abs=1e-4)
    assert got.vaf["u"] > 99.99 and got.vaf["w"] > 99.99


def test_periods_on_a_limit_are_left_out():
    """An excitation faster than u_max: the plant clips, the model does not hold there."""
    _, rec = excitation_run(noise=False, excitation_speed=(0.3, 0.9))
    got = I.identify([rec], limits=Limits())
    assert got.periods_on_limit > 0.05 * got.periods_total
    assert np.array(got.theta)[[0, 1, 3, 5]] == pytest.approx(np.array(TRUE)[[0, 1, 3, 5]], rel=1e-2)
    with_limits_ignored = I.identify([rec], limits=Limits(u_max=100.0, w_max=100.0, du_max=100.0, dw_max=100.0))
    assert with_limits_ignored.periods_on_limit == 0
    assert abs(with_limits_ignored.theta[3] - TRUE[3]) > 3 * abs(got.theta[3] - TRUE[3])


def test_round_trip_on_a_simulated_excitation_run_with_noise():
    """180 s at 10 Hz with the reference model's noise: theta1, 2, 4, 6 within 5 %,
    theta3, 5 within 0.02, and errors the reported standard errors account for."""
    _, rec = excitation_run()
    got = I.identify([rec], limits=Limits())
    theta, std = np.array(got.theta), np.array(got.theta_std)
    true = np.array(TRUE)
    for i in (0, 1, 3, 5):
        assert abs(theta[i] / true[i] - 1.0) < 0.05, f"theta{i + 1} = {theta[i]:.5g}, true {true[i]:.5g}"
    for i in (2, 4):
        assert abs(theta[i] - true[i]) < 0.02, f"theta{i + 1} = {theta[i]:.5g}, true {true[i]:.5g}"
    assert np.all(np.abs(theta - true) < 4.0 * std), (theta - true) / std
    assert got.vaf["u"] > 95.0 and got.vaf["w"] > 95.0
    assert got.periods_holdout > 0.2 * len(rec.u)


def test_two_records_identify_together():
    _, a = excitation_run(duration=90.0, seed=1)
    _, b = excitation_run(duration=90.0, seed=2)
    got = I.identify([a, b], limits=Limits())
    assert got.periods_total == len(a.u) - 1 + len(b.u) - 1
    assert abs(got.theta[3] / TRUE[3] - 1.0) < 0.05


def test_too_short_a_record_is_refused():
    _, rec = excitation_run(duration=10.0)
    with pytest.raises(I.IdentificationError, match="too short: 9.9 s"):
        I.identify([rec])


def test_an_offline_record_of_the_physics_base_holds_its_wheel_odometry():
    """robot_sim publishes the light base's encoder odometry (a rolling mean
    that lags its true speed ~45 ms): the offline record holds that, so the
    fit resolves a lag of that order; the true speed follows its command
    within the 0.1 s period (no lag this period resolves)."""
    pytest.importorskip("mujoco", reason="the physics plant needs MuJoCo (pip install mujoco)")
    from unicycle_control.core.physics import preset

    result = simulate(Experiment(case=2, duration=60.0, trajectory=Trajectory(kind="excitation"), physics=preset("light")))
    rec, s = I.record_from_simulation(result), result.series
    assert rec.u.tolist() == s["um"].tolist() and rec.w.tolist() == s["wm"].tolist()
    assert np.abs(rec.u - s["u"]).max() > 0.005  # the odometry, not the true speed
    no_acceleration_limit = Limits(du_max=1e9, dw_max=1e9)
    got = I.identify([rec], limits=no_acceleration_limit)
    assert not got.notes and all(math.isfinite(v) for v in got.theta_std)
    tau = got.theta[0] / got.theta[3], got.theta[1] / got.theta[5]
    assert 0.02 < tau[0] < 0.1 and 0.02 < tau[1] < 0.1, tau
    truth = I.identify([I.Record(rec.period, s["u"], s["w"], rec.u_cmd, rec.w_cmd)], limits=no_acceleration_limit)
    assert math.isnan(truth.theta_std[0]), truth.notes


def test_a_robot_that_does_not_move_is_no_excitation():
    exp = Experiment(case=2, duration=60.0, trajectory=Trajectory(kind="fixed_point", point=(0.2, 0.0)), noise=True)
    with pytest.raises(I.IdentificationError, match="no excitation"):
        I.identify([I.record_from_simulation(simulate(exp))])


def test_a_straight_line_at_constant_speed_is_no_excitation():
    n = 600
    u = np.full(n, 0.3)
    rec = I.Record(0.1, u + 0.02 * np.sin(np.arange(n) * 0.05), np.zeros(n) + 0.05 * np.sin(np.arange(n) * 0.05),
                   u, np.zeros(n))
    with pytest.raises(I.IdentificationError, match="no excitation|do not identify|stable"):
        I.identify([rec])


def test_replay_follows_the_model_with_the_commands_held():
    theta = TRUE
    plant = DynamicPlant(RobotParams(theta=theta), PlantState(0.0, 0.0, 0.0, 0.1, 0.0))
    cmds = [(0.3, 0.2), (0.35, -0.1), (0.2, 0.0)]
    want = [plant.step(uc, wc, 0.1) for uc, wc in cmds]
    rec = I.Record(0.1, np.zeros(4) + 0.1, np.zeros(4), np.array([c[0] for c in cmds] + [0.0]),
                   np.array([c[1] for c in cmds] + [0.0]))
    u, w = I.replay(theta, rec, Limits())
    assert u[1:].tolist() == pytest.approx([s.u for s in want]) and w[1:].tolist() == pytest.approx([s.w for s in want])


def test_a_base_that_follows_within_a_period_has_an_unresolved_lag():
    """u_k+1 = u_cmd_k: no lag this period can resolve; theta1, theta2 = k T / 10, with a note.
    (Such a base has no acceleration limit the model could name: the checks are off.)"""
    rng = np.random.default_rng(3)
    n = 1200
    t = np.arange(n) * 0.1
    u_cmd = 0.35 + 0.2 * np.sin(0.3 * t) + 0.05 * np.sin(1.3 * t)
    w_cmd = 0.6 * np.sin(0.17 * t) + 0.1 * np.sin(0.9 * t)
    u = np.r_[0.35, u_cmd[:-1]] + 0.005 * rng.standard_normal(n)
    w = np.r_[0.0, w_cmd[:-1]] + 0.005 * rng.standard_normal(n)
    got = I.identify([I.Record(0.1, u, w, u_cmd, w_cmd)], limits=Limits(du_max=1e9, dw_max=1e9))
    assert got.theta[3] == pytest.approx(1.0, rel=0.01) and got.theta[5] == pytest.approx(1.0, rel=0.01)
    assert got.theta[0] == pytest.approx(got.theta[3] * 0.1 / I.UNRESOLVED_LAG)
    assert math.isnan(got.theta_std[0]) and math.isnan(got.theta_std[1])
    assert any("theta1: the base's velocity follows its command within one period" in n for n in got.notes)
    assert got.summary()["theta_std"][0] is None


PERIOD = 0.1  # [s]


def lagging(tau_u: float, tau_w: float) -> tuple[float, ...]:
    """A synthetic theta with time constants tau_u = theta1/theta4 and tau_w = theta2/theta6 [s]."""
    return (tau_u * 0.9, tau_w * 1.1, -0.01, 0.9, 0.002, 1.1)


STD = (0.004, 0.004, 0.003, 0.004, 0.01, 0.004)


@pytest.mark.parametrize("tau_u, tau_w, mode", [
    (0.25, 0.25, "fixed"),  # the Pioneer: lags over more than a period
    (0.1, 0.15, "fixed"),  # exactly one period still compensates
    (0.05, 0.05, "fixed"),  # follows within half a period: a short lead
    (0.2, 0.06, "fixed"),  # one axis faster than the period
])
def test_recommendation_compares_the_time_constants_with_the_period(tau_u, tau_w, mode):
    rec = I.recommend(lagging(tau_u, tau_w), STD, PERIOD)
    assert rec.mode == mode and rec.compensate and not rec.adapt
    assert rec.time_constants == pytest.approx((tau_u, tau_w))
    assert f"{1000 * PERIOD:.0f} ms" in rec.reason
    over = min(tau_u, tau_w) >= PERIOD
    assert ("at least the control period" in rec.reason) == over and ("short lag the data are sure of" in rec.reason) != over
    assert rec.params()["compensate"] is rec.compensate


@pytest.mark.parametrize("tau, delay, words", [
    (0.06, 0.045, "plus the measurement delay 45 ms are at least"),  # the lag the controllers see is over a period
    (0.01, 0.05, "its odometry is 50 ms late and that is taken out"),  # a fast servo: no late feedback left to harm it
    (0.01, 0.04, "its odometry is 40 ms late and that is taken out"),  # lag and delay: half the period
])
def test_with_a_delay_taken_out_the_compensator_is_fixed_and_predicts_over_it(tau, delay, words):
    rec = I.recommend(lagging(tau, tau), STD, PERIOD, delay)
    assert rec.mode == "fixed" and words in rec.reason
    assert rec.params()["measurement_delay"] == delay


def test_a_fast_base_with_a_short_delay_taken_out_is_compensated_with_its_short_lead():
    """Lag and delay under half the period, the lags determined: a short lead, the delay predicted
    (on the family of physics bases passing such a base's command through tracked worse)."""
    rec = I.recommend(lagging(0.01, 0.01), STD, PERIOD, 0.01)
    assert rec.mode == "fixed" and rec.measurement_delay == 0.01
    assert "the lead on its linear and angular axis is the short lag the data are sure of" in rec.reason


def test_a_fast_base_whose_lags_the_data_do_not_resolve_is_compensated_for_its_steady_terms():
    """Both lags unresolved (std NaN, held at T/10) and a short delay: no lead to push the base ahead of
    its command, so the compensator runs (fixed) with the gains the data determine."""
    theta = lagging(0.01, 0.01)
    std = (math.nan, math.nan) + STD[2:]
    rec = I.recommend(theta, std, PERIOD, 0.01)
    assert rec.mode == "fixed" and rec.measurement_delay == 0.01
    assert "linear and angular lag is below what the data resolve" in rec.reason
    # one determined lag under half the period: compensated too, for its short lead
    assert I.recommend(theta, (math.nan,) + STD[1:], PERIOD, 0.01).mode == "fixed"


@pytest.mark.parametrize("tau, delay, mode", [(0.25, 0.0, "fixed"), (0.25, 0.05, "fixed"), (0.05, 0.0, "fixed")])
def test_the_compensator_starts_from_the_identified_theta_with_the_couplings_at_zero(tau, delay, mode):
    theta = lagging(tau, tau)
    rec = I.recommend(theta, STD, PERIOD, delay)
    start = rec.params()["theta_hat0"]
    lead = I.LEAD_SHARE
    assert rec.mode == mode and start == [0.0 if i in (2, 4) else lead * v if i < 2 else v for i, v in enumerate(theta)]
    assert all(a <= v <= b for a, v, b in zip(rec.theta_min, start, rec.theta_max))  # a start the compensator accepts
    if rec.compensate:
        assert "theta3, theta5 at zero" in rec.reason


def test_gains_near_one_start_at_one():
    """theta4, theta6 within GAIN_REL of 1, or within GAIN_STDS standard errors, start at 1 (the unit gain
    of a speed loop with integral action, which the kinematic controller assumes), with or without a
    standard error; beyond both, as identified; the twin's theta is not changed."""
    theta = (0.02, 0.02, 0.01, 0.997, 0.1, 0.985)
    std = (math.nan, math.nan, 0.006, 0.0002, 0.09, 0.001)  # 15 standard errors off 1: within GAIN_REL still
    assert I.GAIN_REL == 0.05
    lead = 0.02 * I.LEAD_SHARE
    assert I.compensator_start(theta, std) == (lead, lead, 0.0, 1.0, 0.0, 1.0)
    rec = I.recommend(theta, std, PERIOD, 0.05)
    assert rec.mode == "fixed" and rec.params()["theta_hat0"] == [lead, lead, 0.0, 1.0, 0.0, 1.0]
    assert "theta4 at 1, theta6 at 1" in rec.reason
    assert all(a <= v <= b for a, v, b in zip(rec.theta_min, rec.theta_hat0, rec.theta_max))
    assert I.compensator_start(theta, std[:3] + (math.nan,) + std[4:])[3] == 1.0
    beyond = (0.02, 0.02, 0.01, 0.93, 0.1, 1.08)  # over 5 % off 1 and over 2 standard errors
    assert I.compensator_start(beyond, (math.nan, math.nan, 0.006, 0.01, 0.09, 0.02)) == (lead, lead, 0.0, 0.93, 0.0, 1.08)
    wide = (math.nan, math.nan, 0.006, 0.04, 0.09, 0.05)  # 1.75 and 1.6 standard errors off 1
    assert I.compensator_start(beyond, wide) == (lead, lead, 0.0, 1.0, 0.0, 1.0)
    assert I.compensator_start(beyond, wide[:3] + (math.nan,) + wide[4:])[3] == 0.93


def test_projection_box_holds_theta_with_the_physical_signs():
    theta = lagging(0.2, 0.2)
    lo, hi = I.projection_box(theta, STD)
    for i, (a, v, b) in enumerate(zip(lo, theta, hi)):
        assert a < v < b, i
    # time-constant and gain terms: at least +-50 %, never below zero
    assert lo[0] == pytest.approx(0.5 * theta[0]) and hi[3] == pytest.approx(1.5 * theta[3])
    assert min(lo[i] for i in (0, 1, 3, 5)) >= 0.0
    # the small terms: +-max(4 std, |theta|): theta3 = -0.01 with std 0.003 -> +-0.012
    assert (lo[2], hi[2]) == pytest.approx((-0.022, 0.002))
    # an unresolved lag (std NaN): [0, 2 theta]
    lo, hi = I.projection_box(theta, (math.nan,) + STD[1:])
    assert (lo[0], hi[0]) == pytest.approx((0.0, 2 * theta[0]))


def test_delayed_commands_are_the_means_of_the_held_commands_over_the_shifted_periods():
    c, T = [1.0, 2.0, 4.0, 8.0], 0.1
    # d = (m + f) T: (1 - f) c[k - m] + f c[k - m - 1], the first command held before the record
    assert I.delay_commands(c, 0.05, T).tolist() == pytest.approx([1.0, 1.5, 3.0, 6.0])
    assert I.delay_commands(c, 0.1, T).tolist() == pytest.approx([1.0, 1.0, 2.0, 4.0])
    assert I.delay_commands(c, 0.15, T).tolist() == pytest.approx([1.0, 1.0, 1.5, 3.0])
    # -d c_d / d delay = (c[k - m] - c[k - m - 1]) / T; on a grid point the mean of the two sides
    assert I.delay_slope(c, 0.05, T).tolist() == pytest.approx([0.0, 10.0, 20.0, 40.0])
    assert I.delay_slope(c, 0.0, T).tolist() == pytest.approx([5.0, 15.0, 30.0, 20.0])


def late_measurement(rec: I.Record, delay: float, sub: int = 10, seed: int = 0) -> I.Record:
    """The record of the model driven by rec's held commands, measured ``delay`` late (noise of the reference model)."""
    T, h = rec.period, rec.period / sub
    plant = DynamicPlant(RobotParams(), PlantState(0.0, 0.0, 0.0, float(rec.u[0]), float(rec.w[0])))
    n = len(rec.u)
    u, w = np.empty(n), np.empty(n)
    u[0], w[0] = rec.u[0], rec.w[0]
    for k in range(n - 1):
        for j in range(sub):
            i = max(int(math.floor((k * T + (j + 0.5) * h - delay) / T)), 0)  # the command held delay ago
            s = plant.step(rec.u_cmd[i], rec.w_cmd[i], h)
        u[k + 1], w[k + 1] = s.u, s.w
    noise = np.random.default_rng(seed).normal(0.0, math.sqrt(2e-4), (2, n))
    return I.Record(T, u + noise[0], w + noise[1], rec.u_cmd, rec.w_cmd)


def test_a_measurement_delay_is_estimated_and_taken_out():
    _, rec = excitation_run(duration=120.0, noise=False)
    late = late_measurement(rec, 0.04)
    est = I.estimate_delay([late])
    assert abs(est.delay - 0.04) < 3.0 * est.std and est.std < 0.015, est
    got = I.identify([late], delay=0.04, max_delay=I.MAX_DELAY)
    assert got.delay == 0.04 and got.delay_estimate == pytest.approx(est.delay)
    assert np.all(np.abs(np.array(got.theta)[[0, 1, 3, 5]] / np.array(TRUE)[[0, 1, 3, 5]] - 1.0) < 0.08), got.theta
    # without the delay taken out the lag absorbs it: theta1 comes out longer by about the delay
    assert I.identify([late]).theta[0] > got.theta[0] + 0.02
    on_time = I.estimate_delay([late_measurement(rec, 0.0)])
    assert on_time.delay < 3.0 * on_time.std, on_time


# -- refusals name the cause the data show ---------------------------------------
NO_ACCEL = Limits(du_max=1e9, dw_max=1e9)


def lag_record(tau: float, *, delay: float = 0.0, period: float = 0.1, duration: float = 120.0, noise: float = 0.005,
               gain: float = 1.0, seed: int = 0, amp: float = 1.0) -> I.Record:
    """A base of two first-order lags (time constant ``tau``, unit gain times ``gain``) driven by held
    multisine commands (their variation times ``amp``), its velocities measured ``delay`` late with white noise (20 substeps a period)."""
    rng = np.random.default_rng(seed)
    n, sub = int(round(duration / period)), 20
    t = np.arange(n) * period
    u_cmd = 0.35 + amp * (0.2 * np.sin(0.3 * t) + 0.08 * np.sin(1.3 * t + 1.0) + 0.05 * np.sin(2.9 * t))
    w_cmd = amp * (0.6 * np.sin(0.17 * t) + 0.2 * np.sin(0.9 * t) + 0.1 * np.sin(2.3 * t + 2.0))
    h = period / sub
    a = math.exp(-h / tau)
    u, w = gain * u_cmd[0], gain * w_cmd[0]
    out = np.empty((n, 2))
    for k in range(n):
        out[k] = u, w
        for j in range(sub):
            i = max(int(math.floor((k * period + j * h - delay) / period + 1e-9)), 0)  # the command held delay ago
            u = a * u + (1.0 - a) * gain * u_cmd[i]
            w = a * w + (1.0 - a) * gain * w_cmd[i]
    out += noise * rng.standard_normal(out.shape)
    return I.Record(period, out[:, 0], out[:, 1], u_cmd, w_cmd)


def test_a_delay_taken_out_that_leaves_no_resolvable_lag_is_an_unresolved_lag():
    """A fast servo measured 50 ms late at 50 Hz: with the delay taken out the 15 ms left is
    below what the data resolve; that is noted as an unresolved lag, not refused as no excitation."""
    rec = lag_record(0.015, delay=0.05, period=0.02, duration=60.0, noise=0.04)
    got = I.identify([rec], limits=NO_ACCEL, delay=0.05)
    assert math.isnan(got.theta_std[0]) and math.isnan(got.theta_std[1])
    assert got.theta[0] == pytest.approx(got.theta[3] * 0.02 / I.UNRESOLVED_LAG)
    assert any("with the 50 ms delay taken out, what is left of the base's lag" in n for n in got.notes), got.notes
    assert got.theta[3] == pytest.approx(1.0, rel=0.02) and got.theta[5] == pytest.approx(1.0, rel=0.02)


def test_a_lag_the_data_cannot_tell_from_one_within_a_period_is_unresolved_not_refused():
    """A 300 ms lag under heavy noise, 30 s: theta1 - 2 std reaches below the period; the gains are
    determined, so the lag is noted as unresolved (held at T/10: the recommendation compensates the
    rest of the model, with no lead on that axis)."""
    got = I.identify([lag_record(0.6, duration=30.0, noise=0.1)], limits=NO_ACCEL)
    assert math.isnan(got.theta_std[0]) and got.theta[0] == pytest.approx(got.theta[3] * 0.1 / I.UNRESOLVED_LAG)
    assert any(n.startswith("theta1: the base's lag may be shorter than one period") for n in got.notes), got.notes
    assert I.recommend(got.theta, got.theta_std, 0.1).mode == "fixed"


def test_too_little_data_for_a_lag_is_too_short_with_how_long_to_record():
    rec = lag_record(0.3, duration=30.0, noise=0.05)
    with pytest.raises(I.IdentificationError, match=r"^too short: these data do not determine theta\d .*record about \d+ s"):
        I.identify([rec], limits=NO_ACCEL)
    # twice as long determines it
    got = I.identify([lag_record(0.3, duration=60.0, noise=0.05)], limits=NO_ACCEL)
    assert got.theta[0] == pytest.approx(0.3, rel=0.2)


def test_far_too_little_variation_against_the_noise_is_no_excitation():
    """Commands that vary a twentieth of the excitation's: the gains are not determined, and more data would not."""
    rec = lag_record(0.3, duration=60.0, noise=0.03, amp=0.05)
    with pytest.raises(I.IdentificationError, match=r"^no excitation: these data do not determine theta\d .*hardly varies"):
        I.identify([rec], limits=NO_ACCEL)


def test_a_run_mostly_on_a_limit_is_refused_as_on_a_limit():
    rec = lag_record(0.3, duration=120.0)
    with pytest.raises(I.IdentificationError, match=r"^on a limit: .*slow the excitation down"):
        I.identify([rec], limits=Limits(u_max=0.3, w_max=0.4, du_max=1e9, dw_max=1e9))


def test_a_base_that_moves_against_its_command_does_not_fit_the_model():
    rec = lag_record(0.3, gain=-1.0)
    with pytest.raises(I.IdentificationError, match=r"^the model does not fit: .*check that the commands and the odometry"):
        I.identify([rec], limits=NO_ACCEL)


def test_a_delay_the_held_out_data_refute_is_not_taken_out():
    """A base with no measurement delay, fitted with 100 ms taken out: the held-out replay is clearly
    worse with it, so the fit is the one without, with a note; a true 50 ms delay is kept."""
    rec = lag_record(0.05, period=0.02, noise=0.01)
    got = I.identify([rec], limits=NO_ACCEL, delay=0.1)
    assert got.delay == 0.0 and got.delay_given == 0.1
    assert got.notes[0].startswith("the 100 ms delay was not taken out: the held-out replay is clearly worse")
    assert got.vaf_given_delay["u"] < got.vaf["u"]
    assert got.theta == I.identify([rec], limits=NO_ACCEL).theta
    late = I.identify([lag_record(0.05, delay=0.05, period=0.02, noise=0.01)], limits=NO_ACCEL, delay=0.05)
    assert late.delay == 0.05 and math.isfinite(late.vaf_without_delay["u"])
    assert late.summary()["vaf_without_delay"]["u"] == late.vaf_without_delay["u"]
