"""The lags fitted at the odometry's own rate (core.identification.lag, no ROS):
a first-order base behind a diff_drive_controller rolling mean, simulated
exactly, whose lag the control period's regression cannot resolve and the
odometry-rate output-error fit recovers."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from unicycle_control.core import identification as I
from unicycle_control.core.identification.lag import LEAD_STDS, fit_lags, refine_lags

PERIOD = 0.1  # [s] control period: the command is held over it
RATE = 100.0  # [Hz] odometry
WINDOW = 10  # [updates] rolling mean of the twist: N / (2 f) = 50 ms late
TAU = (0.04, 0.05)  # [s] the base's first-order lags (linear, angular), gains 1, no couplings
DURATION = 120.0  # [s]
NOISE = 0.01  # [m/s, rad/s] per odometry sample


def _commands(rng: np.random.Generator, n: int, mean: float, spread: float) -> np.ndarray:
    """A held command per control period: slow sines plus a random step each period."""
    t = PERIOD * np.arange(n)
    slow = spread * (np.sin(2 * math.pi * 0.05 * t) + 0.5 * np.sin(2 * math.pi * 0.13 * t + 1.0))
    return mean + slow + 0.5 * spread * rng.standard_normal(n)


def _base(seed: int = 0, lags: tuple[float, float] = TAU) -> tuple[I.Record, I.Record]:
    """(the record at the control period, the record at the odometry's rate) of one run of a base
    with these first-order ``lags`` [s]."""
    rng = np.random.default_rng(seed)
    periods = int(round(DURATION / PERIOD))
    per = int(round(RATE * PERIOD))
    ts = 1.0 / RATE
    cmds = [_commands(rng, periods, 0.25, 0.1), _commands(rng, periods, 0.0, 0.5)]
    twist = []
    for c_axis, tau in zip(cmds, lags):
        held = np.repeat(c_axis, per)  # the command over each odometry update
        a = math.exp(-ts / tau)
        v = lfilter([0.0, 1.0 - a], [1.0, -a], held)  # the velocity at each update's start, from rest
        travel = held + (v - held) * tau * (1.0 - a) / ts  # exact: the mean velocity over each update
        rolled = np.convolve(travel, np.ones(WINDOW) / WINDOW)[: len(travel)]  # the last WINDOW updates
        twist.append(rolled + NOISE * rng.standard_normal(len(rolled)))
    t_odom = ts * np.arange(1, len(twist[0]) + 1)  # the update at the end of each interval
    t_cmd = PERIOD * np.arange(periods)
    fine = I.resample(t_odom, twist[0], twist[1], t_cmd, cmds[0], cmds[1], period=ts)
    coarse = I.resample(t_odom, twist[0], twist[1], t_cmd, cmds[0], cmds[1], period=PERIOD)
    return coarse, fine


@pytest.fixture(scope="module")
def base():
    return _base()


def test_the_control_period_fit_does_not_resolve_the_lag_behind_the_rolling_mean(base):
    coarse, _ = base
    fit = I.identify([coarse], delay=WINDOW / (2.0 * RATE))
    for i in (0, 1):  # held at T/10 (unresolved): the 40-50 ms lags are not in the period means
        assert math.isnan(fit.theta_std[i]) and fit.theta[i] == pytest.approx(PERIOD / I.UNRESOLVED_LAG, rel=0.05)


def test_the_odometry_rate_fit_recovers_both_lags_and_gains(base):
    _, fine = base
    lags = fit_lags(fine, window=WINDOW, max_delay=0.0)  # the search of a dead time: refine_lags's test
    for fit, tau in ((lags.linear, TAU[0]), (lags.angular, TAU[1])):
        assert fit.tau == pytest.approx(tau, rel=0.1)
        assert fit.tau_std < 0.2 * fit.tau
        assert fit.gain == pytest.approx(1.0, abs=0.02)


def test_refine_lags_puts_the_odometry_rate_lags_into_the_identification(base):
    coarse, fine = base
    delay = WINDOW / (2.0 * RATE)
    refined = refine_lags(I.identify([coarse], delay=delay), [fine])
    lags = fit_lags(fine, window=WINDOW)
    for i, (fit, tau) in enumerate(((lags.linear, TAU[0]), (lags.angular, TAU[1]))):
        assert fit.tau == pytest.approx(tau, rel=0.1)
        lead = refined.theta[i] / refined.theta[3 + 2 * i]  # the lag's lower bound: under the true lag, not zero
        assert lead == pytest.approx(fit.tau - LEAD_STDS * fit.tau_std, rel=1e-9) and 0.5 * tau < lead < tau
    assert all(math.isfinite(s) for s in refined.theta_std[:2])
    assert refined.delay == delay  # the rolling mean is modelled: no dead time is found beyond it
    assert any("odometry's period (10 ms)" in n for n in refined.notes)
    assert not any("T/10" in n for n in refined.notes)  # the unresolved-lag notes are replaced
    assert any(n.startswith("theta1 and theta2: a measurement delay beyond the 50 ms") and "--delay" in n
               for n in refined.notes)  # no delay found: the lags taken may hold one, and the owner is told
    again = refine_lags(refined, [fine])  # lags the fit already resolves stand
    assert again.theta == refined.theta and sum("resolves it and it stands" in n for n in again.notes) == 2


def test_a_lag_whose_lower_bound_is_no_longer_than_t_over_10_leaves_the_regressions():
    coarse, fine = _base(lags=(0.005, 0.005))  # well under T/10 = 10 ms
    fit = I.identify([coarse], delay=WINDOW / (2.0 * RATE))
    refined = refine_lags(fit, [fine])
    assert refined.theta == fit.theta and refined.delay == fit.delay
    assert sum("no longer than the regression's T/10" in n for n in refined.notes) == 2


def test_the_physics_plant_keeps_its_odometry_at_its_own_rate():
    from unicycle_control import params as P
    from unicycle_control.core.simulation import Experiment, simulate
    from unicycle_control.tools.options import apply_case

    params = apply_case(P.all_defaults(), 2, noise=False, duration=3.0, physics_preset="light")
    result = simulate(Experiment.from_params(2, params), odometry=True)
    odom, s = result.odometry, result.series
    assert len(odom) == 300 and np.diff(odom[:, 0]) == pytest.approx(0.01)  # 100 Hz for 3 s
    at = np.round(odom[:, 0] / 0.01).astype(int) % 10 == 0  # the updates at the control instants 0.1 s, 0.2 s, ...
    assert odom[at, 1][:-1] == pytest.approx(s["um"][1:], abs=1e-12)  # what the controllers read next
    rec = I.record_at_odometry_rate(result)
    assert rec.period == pytest.approx(0.01) and rec.u == pytest.approx(odom[:, 1])
    assert rec.u_cmd[:-1] == pytest.approx(s["u_ref"][np.floor((rec.t0 + rec.period * np.arange(len(rec.u) - 1))
                                                                / 0.1 + 1e-9).astype(int)], abs=1e-12)
    with pytest.raises(ValueError, match="no odometry of its own rate"):
        simulate(Experiment(case=2, duration=1.0), odometry=True)
