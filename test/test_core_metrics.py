"""Performance indexes on the distance error."""
from __future__ import annotations

import numpy as np
import pytest

from unicycle_control.core.metrics import INDEX_KEYS, performance_indexes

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
