"""The paper's three cases in closed loop: what its claims come to with the
facts-sheet setup, determinism, accuracy of the integration, the batch."""
from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np
import pytest

from unicycle_control import params as P
from unicycle_control.core.compensator import CompensatorGains
from unicycle_control.core.kinematic import KinematicGains
from unicycle_control.core.metrics import INDEX_KEYS
from unicycle_control.core.model import PIONEER_3DX_THETA, PlantState, RobotParams
from unicycle_control.core.simulation import Experiment, SimulationDiverged, simulate, simulate_batch, with_overrides
from unicycle_control.core.trajectory import Trajectory
from unicycle_control.tools.options import apply_case


def experiment(case: int, saturation: str = "sinatan", **changes) -> Experiment:
    exp = Experiment(case=case, kinematic=KinematicGains(saturation=saturation),
                     compensator=CompensatorGains(saturation=saturation))
    return replace(exp, **changes)


@functools.lru_cache(maxsize=None)
def run(case: int, saturation: str = "sinatan", **changes):
    return simulate(experiment(case, saturation, **changes))


def mean_error(result, t0: float, t1: float = math.inf) -> float:
    t, d = result.series["t"], result.series["d"]
    return float(d[(t >= t0) & (t < t1)].mean())


def max_relative_difference(a: dict, b: dict) -> float:
    return max(abs(a[k] - b[k]) / abs(b[k]) for k in INDEX_KEYS)


# --- set-up -----------------------------------------------------------------

def test_default_experiment_is_the_facts_sheet_setup():
    exp = Experiment()
    assert (exp.case, exp.period, exp.duration, exp.adapt_start, exp.steps) == (3, 0.1, 200.0, 100.0, 2000)
    assert exp.initial == PlantState(0.2, 0.0, 0.0, 0.0, 0.0)
    assert exp.theta_hat0 == pytest.approx(tuple(v / 1.5 for v in PIONEER_3DX_THETA))
    assert exp.trajectory == Trajectory() and exp.noise is False
    paper = apply_case(P.all_defaults(), 3)
    assert paper["dynamic_compensator"]["theta_source"] == "paper"
    assert Experiment.from_params(3, paper) == exp, "the default parameters of Case III are this experiment"
    # The table's defaults alone (theta_source: none, no theta of the robot): the command passed through.
    assert Experiment.from_params(3, P.all_defaults()) == replace(exp, compensate=False)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(case=4), "unknown case 4"),
        (dict(case=0), "unknown case"),
        (dict(duration=-1.0), "duration"),
        (dict(duration=math.nan), "duration"),
        (dict(duration=math.inf), "duration"),
        (dict(period=0.0), "period"),
        (dict(period=-0.1), "period"),
    ],
)
def test_bad_experiment_is_refused(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        Experiment(**kwargs)


def test_bad_gains_or_robot_are_refused_before_running():
    with pytest.raises(ValueError, match="kx"):
        with_overrides(Experiment(), kinematic=KinematicGains(kx=-0.1))
    with pytest.raises(ValueError, match="a must be positive"):
        with_overrides(Experiment(), robot=RobotParams(a=0.0))
    with pytest.raises(ValueError, match="unknown case"):
        with_overrides(Experiment(), case=5)


def test_initial_distance_error_is_the_offset_of_the_start():
    for case in (1, 2, 3):
        assert run(case).series["d"][0] == pytest.approx(0.2)


def test_summary_holds_every_index_and_theta_hat_final():
    result = run(2)
    summary = result.summary()
    for key in INDEX_KEYS:
        assert summary[key] == result.indexes[key]
    assert summary["theta_hat_final"] == list(result.experiment.theta_hat0), "Case II adapts nothing"
    assert summary["iae"] == pytest.approx(summary["iae_before_adaptation"] + summary["iae_after_adaptation"])


# --- Case I: kinematic controller on the kinematic model ------------------------

def test_case1_mean_error_after_30s_is_well_below_the_initial_error():
    """Holds: the mean distance error after 30 s is below a fifth of the initial
    0.2 m (about 0.026 m at T = 0.1 s). The paper's 'reaches zero in about 3 s'
    does not hold at the published gains (k = 0.1 /s, see docs/results.md)."""
    for saturation in ("sinatan", "tanh"):
        result = run(1, saturation)
        assert mean_error(result, 30.0) < 0.2 / 5, saturation
        assert np.max(result.series["d"][result.series["t"] >= 30.0]) < 0.06, saturation


def test_case1_residual_error_is_a_sampling_effect_proportional_to_the_period():
    """The command is held over each period (zero-order hold) while the reference
    moves, so the error does not go to zero: it halves when the period halves.
    (The mean after 30 s is about 0.026 m at 0.1 s and 0.013 m at 0.05 s.)"""
    e10 = mean_error(run(1, period=0.1), 30.0)
    e05 = mean_error(run(1, period=0.05), 30.0)
    e025 = mean_error(run(1, period=0.025), 30.0)
    assert 0.02 < e10 < 0.03
    assert e05 / e10 == pytest.approx(0.5, abs=0.05)
    assert e025 / e05 == pytest.approx(0.5, abs=0.05)


# --- Case II: on the kinematic + dynamic model, no compensation ------------------

def test_case2_error_stays_bounded_and_well_above_case1():
    """Holds: with the dynamics the error does not settle (mean about 0.11 m,
    above the paper's 0.05 m) and is several times Case I's."""
    for saturation in ("sinatan", "tanh"):
        e2 = mean_error(run(2, saturation), 30.0)
        assert 3.0 * mean_error(run(1, saturation), 30.0) < e2 < 0.2, saturation
        assert np.max(run(2, saturation).series["d"]) < 0.3


# --- Case III: adaptive dynamic compensation -------------------------------------

@pytest.mark.parametrize("saturation", ["sinatan", "tanh"])
def test_case3_error_after_adaptation_is_well_below_the_error_before(saturation):
    result = run(3, saturation)
    ix = result.indexes
    assert ix["iae_after_adaptation"] < 0.5 * ix["iae_before_adaptation"]
    assert mean_error(result, 150.0) < mean_error(result, 30.0, 100.0) / 3.0


def test_case3_estimate_is_held_before_adapt_start_then_moves():
    result = run(3)
    t, th = result.series["t"], result.series["theta_hat"]
    np.testing.assert_array_equal(th[t < 100.0], np.tile(result.experiment.theta_hat0, (int(np.sum(t < 100.0)), 1)))
    assert np.all(th[-1] != th[0])


def test_case3_dominant_estimates_move_toward_the_true_theta_and_all_stay_bounded():
    """theta_hat starts at theta / 1.5 (relative error 1/3 each). What holds:
    theta2, theta4, theta6 end closer to the truth; theta1, theta3, theta5 do
    not converge (no persistent excitation, and sigma-modification biases), but
    every estimate stays bounded."""
    final = np.array(run(3).theta_hat_final)
    theta = np.array(PIONEER_3DX_THETA)
    rel = np.abs(final - theta) / np.abs(theta)
    for i in (1, 3, 5):
        assert rel[i] < 1.0 / 3.0, f"theta{i + 1}: {final[i]} vs {theta[i]}"
    assert rel[3] < 0.15 and rel[5] < 0.05
    assert np.all(np.isfinite(final)) and np.all(np.abs(final) < 2.0 * np.max(np.abs(theta)))


# --- determinism --------------------------------------------------------------------

def test_a_seed_gives_the_same_run_and_another_seed_another():
    a = simulate(experiment(3, duration=30.0, noise=True, noise_seed=4))
    b = simulate(experiment(3, duration=30.0, noise=True, noise_seed=4))
    c = simulate(experiment(3, duration=30.0, noise=True, noise_seed=5))
    for key, values in a.series.items():
        np.testing.assert_array_equal(values, b.series[key])
    assert a.indexes == b.indexes
    assert a.indexes["iae"] != c.indexes["iae"]


def test_without_noise_the_seed_does_not_matter():
    a = simulate(experiment(3, duration=20.0, noise_seed=1))
    b = simulate(experiment(3, duration=20.0, noise_seed=2))
    assert a.indexes == b.indexes


def test_noise_reaches_the_controllers_but_not_the_indexes_state():
    noisy = simulate(experiment(2, duration=5.0, noise=True, noise_seed=0))
    assert noisy.series["d"][0] == pytest.approx(0.2), "d uses the true position"
    assert noisy.series["ud"][0] != run(2).series["ud"][0], "the controller sees the noise"


# --- accuracy of the integration -------------------------------------------------------

@functools.lru_cache(maxsize=None)
def _fine_indexes(case: int, saturation: str) -> tuple:
    return tuple(run(case, saturation, substeps=100).indexes.items())


def fine_indexes(case: int, saturation: str) -> dict:
    """The indexes at 100 RK4 substeps, computed once per case and
    saturation (the reference of every substep count below)."""
    return dict(_fine_indexes(case, saturation))


@pytest.mark.parametrize(
    "case, saturation, substeps, bound",
    [
        (1, "sinatan", 1, 1e-6),  # measured ~8e-8: the kinematic plant's pieces are polynomial in t
        (2, "sinatan", 1, 2e-3),  # measured ~8e-4: acceleration clipping makes the RHS kinked
        (2, "sinatan", 4, 1e-4),  # measured ~2e-5
        (3, "sinatan", 1, 1e-4),  # measured ~3e-5: the accuracy target
        (3, "tanh", 1, 1e-4),  # measured ~4e-5
    ],
)
def test_indexes_at_few_substeps_are_close_to_100_rk4_substeps(case, saturation, substeps, bound):
    fine = fine_indexes(case, saturation)
    coarse = run(case, saturation, substeps=substeps).indexes
    assert max_relative_difference(coarse, fine) < bound


# --- the batch ---------------------------------------------------------------------------

def assert_batch_equals_scalar(batch, runs):
    for i, result in enumerate(runs):
        for key in INDEX_KEYS:
            assert batch.indexes[key][i] == pytest.approx(result.indexes[key], rel=1e-9, abs=1e-12), (i, key)
        np.testing.assert_allclose(batch.theta_hat_final[i], result.theta_hat_final, rtol=1e-9, atol=1e-15)
        for name, share in result.limited.items():
            assert batch.limited[name][i] == pytest.approx(share, abs=1.5 / result.experiment.steps), (i, name)


@pytest.mark.parametrize("case, saturation, substeps", [(3, "sinatan", 1), (3, "tanh", 2), (2, "sinatan", 1)])
def test_batch_run_i_equals_simulate_with_noise_seed_i(case, saturation, substeps):
    exp = experiment(case, saturation, duration=120.0, noise=True, substeps=substeps)
    seeds = [0, 1, 2, 7]
    batch = simulate_batch(exp, seeds=seeds)
    assert_batch_equals_scalar(batch, [simulate(replace(exp, noise_seed=s)) for s in seeds])


@pytest.mark.parametrize("case", [2, 3])
def test_batch_with_per_run_thetas_equals_simulate_with_those_robots(case):
    exp = experiment(case, duration=120.0, noise=True, noise_seed=3)
    thetas = np.array(PIONEER_3DX_THETA) * np.array([[1.0], [0.7], [1.3], [1.1]])
    batch = simulate_batch(exp, overrides={"theta": thetas})
    runs = [simulate(replace(exp, robot=replace(exp.robot, theta=tuple(th)))) for th in thetas]
    assert_batch_equals_scalar(batch, runs)


def test_batch_with_every_per_run_value_equals_simulate_with_those_values():
    """The API a tuner builds on: each gain, theta, theta_hat0, gamma and
    gamma_sigma one value per run; scalars broadcast."""
    exp = experiment(3, duration=60.0, noise=True, adapt_start=20.0)
    rng = np.random.default_rng(1)
    n = 3
    gains = {name: rng.uniform(0.8, 1.25, n) * getattr(exp.kinematic, name) for name in ("kx", "ky", "lx", "ly")}
    gains.update({name: rng.uniform(0.8, 1.25, n) * getattr(exp.compensator, name) for name in ("ku", "kw", "lu", "lw")})
    six = {"theta": exp.robot.theta, "theta_hat0": exp.theta_hat0, "gamma": exp.compensator.gamma,
           "gamma_sigma": exp.compensator.gamma_sigma}
    six = {name: np.asarray(v) * rng.uniform(0.9, 1.1, (n, 6)) for name, v in six.items()}
    seeds = [4, 5, 6]
    batch = simulate_batch(exp, seeds=seeds, overrides={**gains, **six, "kx": 0.3})
    runs = []
    for i in range(n):
        kin = replace(exp.kinematic, kx=0.3, **{k: gains[k][i] for k in ("ky", "lx", "ly")})
        comp = replace(exp.compensator, gamma=tuple(six["gamma"][i]), gamma_sigma=tuple(six["gamma_sigma"][i]),
                       **{k: gains[k][i] for k in ("ku", "kw", "lu", "lw")})
        runs.append(simulate(replace(exp, kinematic=kin, compensator=comp, theta_hat0=tuple(six["theta_hat0"][i]),
                                     robot=replace(exp.robot, theta=tuple(six["theta"][i])), noise_seed=seeds[i])))
    assert_batch_equals_scalar(batch, runs)


@pytest.mark.parametrize("case, omega, at_limit", [(3, 0.5, ("w",)), (2, 0.5, ("u", "w"))])
def test_batch_equals_simulate_where_the_velocity_limits_are_reached(case, omega, at_limit):
    """Faster figure eights drive the robot into its velocity limits (the
    saturating integrator); the controller's a differs from the robot's."""
    exp = experiment(case, duration=60.0, noise=True, trajectory=Trajectory(omega=omega),
                     kinematic=KinematicGains(a=0.25))
    runs = [simulate(replace(exp, noise_seed=s)) for s in (0, 1)]
    limits = {"u": exp.robot.limits.u_max, "w": exp.robot.limits.w_max}
    for key in at_limit:
        assert np.max(np.abs(runs[0].series[key])) == limits[key], key
        assert runs[0].limited[f"{key}_max"] > 0.0, key
    assert_batch_equals_scalar(simulate_batch(exp, seeds=[0, 1]), runs)


def test_limit_shares_count_the_steps_a_limit_binds_in():
    result = run(3)
    assert set(result.limited) == {"u_max", "w_max", "du_max", "dw_max"}
    # Case III's default run: only the linear acceleration limit binds (135 of 2000 steps).
    assert result.limited == {"u_max": 0.0, "w_max": 0.0, "du_max": 135 / 2000, "dw_max": 0.0}


def test_batch_input_errors():
    with pytest.raises(ValueError, match="Cases II and III"):
        simulate_batch(Experiment(case=1), seeds=[0])
    with pytest.raises(ValueError, match="how many runs"):
        simulate_batch(Experiment())
    with pytest.raises(ValueError, match="same length"):
        simulate_batch(Experiment(), seeds=[0, 1], overrides={"theta": [PIONEER_3DX_THETA]})
    with pytest.raises(ValueError, match="at least one"):
        simulate_batch(Experiment(), seeds=[])
    with pytest.raises(ValueError, match="cannot vary period"):
        simulate_batch(Experiment(), seeds=[0], overrides={"period": [0.1]})
    with pytest.raises(ValueError, match="kx must be a positive"):
        simulate_batch(Experiment(), overrides={"kx": [0.1, -1.0]})


# --- finite runs, or a clear error ----------------------------------------------------------

def test_gains_whose_ratio_overflows_a_float_give_a_finite_run():
    """kx = 100, lx = 1e-308 (both in range, kx/lx beyond the float range): eq. 7 is finite for any gain."""
    result = simulate(experiment(3, kinematic=KinematicGains(kx=100.0, lx=1e-308)))
    assert all(math.isfinite(v) for v in result.indexes.values())


def test_a_run_that_goes_non_finite_raises_instead_of_returning_nan_indexes():
    robot = RobotParams(theta=(5e-324, 0.25, 1.0, 1.0, 0.0, 1.0))  # 1/theta1 overflows: the plant itself goes NaN
    for case in (2, 3):
        with pytest.raises(SimulationDiverged, match="non-finite at t = 0.1 s"):
            simulate(experiment(case, robot=robot))
    with pytest.raises(SimulationDiverged, match=r"1 of 2 runs went non-finite \(runs \[0\]\)"):
        simulate_batch(experiment(2), overrides={"theta": [robot.theta, PIONEER_3DX_THETA]})


# --- parameter projection ----------------------------------------------------------------

def test_projection_is_off_by_default_and_a_box_that_is_never_reached_changes_nothing():
    assert CompensatorGains().theta_min is None and CompensatorGains().theta_max is None
    wide = CompensatorGains(theta_min=(-10.0,) * 6, theta_max=(10.0,) * 6)
    a, b = run(3), simulate(experiment(3, compensator=wide))
    assert a.indexes == b.indexes and a.theta_hat_final == b.theta_hat_final


def test_projection_holds_every_estimate_in_its_box_on_a_long_noisy_run():
    """The physics' signs (theta1, theta2, theta4, theta6 > 0) and a box
    around the truth; 600 s with noise, adaptation from the start."""
    theta = np.array(PIONEER_3DX_THETA)
    lo = tuple(np.where(np.arange(6) % 2 == 0, 0.5, 0.8) * theta - 0.002)
    hi = tuple(np.where(np.arange(6) % 2 == 0, 1.5, 1.2) * theta + 0.002)
    exp = experiment(3, duration=600.0, noise=True, adapt_start=0.0,
                     compensator=CompensatorGains(theta_min=lo, theta_max=hi))
    exp = replace(exp, theta_hat0=tuple(np.clip(exp.theta_hat0, lo, hi)))
    th = simulate(exp).series["theta_hat"]
    assert np.all(th >= np.array(lo)) and np.all(th <= np.array(hi))
    assert np.any(th == np.array(lo)) or np.any(th == np.array(hi)), "the test should reach a bound"


def test_equal_bounds_hold_their_estimate_fixed_and_an_inverted_box_is_refused_naming_the_entry():
    """theta_min_i = theta_max_i: a known theta_i (here theta1 at its initial estimate) that the adaptation
    never moves, while the other entries adapt; theta_min_i > theta_max_i is one error naming i."""
    exp = experiment(3, duration=150.0)
    lo, hi = [-10.0] * 6, [10.0] * 6
    lo[0] = hi[0] = exp.theta_hat0[0]
    th = simulate(replace(exp, compensator=CompensatorGains(theta_min=tuple(lo), theta_max=tuple(hi)))).series["theta_hat"]
    assert np.all(th[:, 0] == exp.theta_hat0[0]) and not np.all(th[:, 1] == exp.theta_hat0[1])
    lo[4], hi[4] = 0.5, 0.25
    with pytest.raises(ValueError, match=r"^theta_min\[4\] = 0.5 must not exceed theta_max\[4\] = 0.25$"):
        CompensatorGains(theta_min=tuple(lo), theta_max=tuple(hi))


def test_case3_with_compensate_false_is_the_kinematic_controller_alone():
    """dynamic_compensator compensate: false (from the parameters) passes vd through: the run is Case II's."""
    params = P.all_defaults()
    params["robot_sim"]["duration"] = 5.0
    params["dynamic_compensator"].update(compensate=False, adapt_start=0.0, theta_source="paper")
    off = simulate(Experiment.from_params(3, params))
    alone = simulate(replace(Experiment.from_params(3, params), case=2))
    for key in ("x", "y", "u_ref", "w_ref", "d"):
        np.testing.assert_array_equal(off.series[key], alone.series[key], err_msg=key)
    assert np.all(off.series["theta_hat"] == off.series["theta_hat"][0]), "the estimate is held"
