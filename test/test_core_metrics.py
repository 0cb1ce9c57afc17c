"""Performance indexes on the distance error."""
from __future__ import annotations

import numpy as np
import pytest

from unicycle_control.core.metrics import INDEX_KEYS, performance_indexes, path_distance, path_lag

T = [0.0, 1.0, 2.0, 3.0]
D = [1.0, -2.0, 3.0, 0.0]  # the sign is dropped: |d|
U = [1.0, 0.0, 0.0, 0.0]
W = [0.0, 1.0, 1.0, 0.0]


def test_indexes_of_a_small_hand_computed_example():
    ix = performance_indexes(T, D, U, W, period=1.0, t_adapt=2.0)
    assert set(ix) == set(INDEX_KEYS)
    assert ix["iae"] == 6.0  # 1 + 2 + 3 + 0
    assert ix["ise"] == 14.0  # 1 + 4 + 9
    assert ix["itae"] == 8.0  # 0*1 + 1*2 + 2*3 + 3*0
    assert ix["itse"] == 22.0  # 0*1 + 1*4 + 2*9
    assert ix["energy"] == 3.0  # (1 + 0) + (0 + 1) + (0 + 1) + 0
    assert ix["iae_before_adaptation"] == 3.0  # t < 2: 1 + 2
    assert ix["iae_after_adaptation"] == 3.0  # t >= 2: 3 + 0


def test_indexes_scale_with_the_period_as_rectangle_sums():
    ix = performance_indexes(T, D, U, W, period=0.5, t_adapt=2.0)
    assert ix["iae"] == 3.0 and ix["ise"] == 7.0 and ix["energy"] == 1.5


@pytest.mark.parametrize("t_adapt", [-1.0, 0.0, 0.5, 2.0, 2.5, 10.0])
def test_before_plus_after_is_the_total(t_adapt):
    rng = np.random.default_rng(0)
    t = np.arange(100) * 0.1
    ix = performance_indexes(t, rng.normal(size=100), rng.normal(size=100), rng.normal(size=100), 0.1, t_adapt)
    assert ix["iae_before_adaptation"] + ix["iae_after_adaptation"] == pytest.approx(ix["iae"], rel=1e-14)
    assert ix["iae_before_adaptation"] >= 0.0 and ix["iae_after_adaptation"] >= 0.0


def test_adaptation_start_beyond_the_run_puts_everything_before():
    ix = performance_indexes(T, D, U, W, 1.0, t_adapt=100.0)
    assert ix["iae_before_adaptation"] == 6.0 and ix["iae_after_adaptation"] == 0.0


def test_empty_series_give_zeros():
    ix = performance_indexes([], [], [], [], 0.1, 1.0)
    assert all(v == 0.0 for v in ix.values())


def test_series_of_different_lengths_are_refused():
    with pytest.raises(ValueError, match="same length"):
        performance_indexes(T, D[:3], U, W, 1.0, 2.0)


def test_path_distance_is_the_distance_to_the_polyline_not_to_its_vertices():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    d = path_distance(np.array([0.5, 2.0, 1.2, -1.0]), np.array([0.3, 0.5, 0.5, 0.0]), path)
    assert d == pytest.approx([0.3, 1.0, 0.2, 1.0])


def _eight(tau, r=1.0, w=0.25):
    """The default figure eight (core.trajectory): it crosses itself at the origin every half period."""
    return np.column_stack([r * np.sin(2 * w * tau), r * (np.cos(w * tau) - 1.0)])


@pytest.mark.parametrize("delay", [0.0, 1.5, -0.7])
def test_path_lag_is_the_delay_of_a_robot_on_the_path_through_the_crossings(delay):
    tau = np.arange(-5.0, 105.0, 0.01)
    t = np.arange(0.0, 100.0, 0.1)
    h = _eight(np.maximum(t - delay, -5.0))
    lag = path_lag(t, h[:, 0], h[:, 1], tau, _eight(tau))
    assert lag[t >= 5.0] == pytest.approx(delay, abs=0.011)  # the path's resolution


def test_path_lag_follows_a_robot_that_cuts_the_lobes_instead_of_the_nearer_incoming_branch():
    tau = np.arange(0.0, 60.0, 0.01)
    t = np.arange(0.0, 50.0, 0.1)
    h = _eight(t) * 0.8 + np.array([0.0, -0.2])  # inside the lobes, on time
    lag = path_lag(t, h[:, 0], h[:, 1], tau, _eight(tau))
    assert np.abs(lag).max() < 2.0
