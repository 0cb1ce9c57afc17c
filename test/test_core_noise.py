"""Seeded measurement noise of the reference model."""
from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_control.core.noise import DEFAULT_STD_UW, DEFAULT_STD_XY, MeasurementNoise, MeasurementNoiseBatch


def draws(noise: MeasurementNoise, n: int) -> np.ndarray:
    return np.array([noise.draw() for _ in range(n)])


def test_defaults_are_the_reference_models_noise_powers():
    # Band-limited white noise of power P sampled at Ts has variance P / Ts.
    assert DEFAULT_STD_XY == pytest.approx(math.sqrt(1e-5 / 0.1))
    assert DEFAULT_STD_UW == pytest.approx(math.sqrt(2e-5 / 0.1))


def test_same_seed_same_sequence_other_seed_other_sequence():
    a, b, c = draws(MeasurementNoise(7), 50), draws(MeasurementNoise(7), 50), draws(MeasurementNoise(8), 50)
    np.testing.assert_array_equal(a, b)
    assert not np.any(a == c)


def test_standard_deviations_and_means_match():
    rows = draws(MeasurementNoise(123), 20000)
    std = rows.std(axis=0)
    assert std[:2] == pytest.approx([DEFAULT_STD_XY] * 2, rel=0.03)
    assert std[2:] == pytest.approx([DEFAULT_STD_UW] * 2, rel=0.03)
    assert np.all(np.abs(rows.mean(axis=0)) < 4 * std / math.sqrt(len(rows)))
    rows = draws(MeasurementNoise(5, std_xy=0.5, std_uw=0.0), 4000)
    assert rows[:, 0].std() == pytest.approx(0.5, rel=0.05)
    assert np.all(rows[:, 2:] == 0.0)


def test_columns_are_uncorrelated():
    rows = draws(MeasurementNoise(11), 20000)
    corr = np.corrcoef(rows.T)
    assert np.all(np.abs(corr - np.eye(4)) < 0.05)


def test_disabled_noise_is_zeros():
    noise = MeasurementNoise(3, enabled=False)
    assert all(noise.draw() == (0.0, 0.0, 0.0, 0.0) for _ in range(5))


def test_block_boundaries_do_not_change_the_sequence():
    """Rows come from blocks of 1024 draws: the sequence across 1024 and 2048
    is the one a generator gives row by row."""
    seed = 42
    got = draws(MeasurementNoise(seed), 2100)
    rng = np.random.default_rng(seed)
    scale = np.array([DEFAULT_STD_XY, DEFAULT_STD_XY, DEFAULT_STD_UW, DEFAULT_STD_UW])
    want = np.array([rng.standard_normal(4) * scale for _ in range(2100)])
    np.testing.assert_array_equal(got, want)
    assert MeasurementNoise._BLOCK < 2100 // 2, "the test must cross at least two block boundaries"


def test_negative_standard_deviation_is_refused():
    with pytest.raises(ValueError, match="must not be negative"):
        MeasurementNoise(0, std_xy=-0.01)


@pytest.mark.parametrize("values_per_block", [4 * 3 * 7, 4 * 3 * 64, 10**6])
def test_batch_noise_hands_out_the_rows_of_measurement_noise_seed_by_seed(values_per_block, monkeypatch):
    """simulate_batch's noise for seed s equals MeasurementNoise(s), whatever its block size."""
    monkeypatch.setattr(MeasurementNoiseBatch, "VALUES_PER_BLOCK", values_per_block)
    seeds, steps = [0, 5, 99], 1100
    blocks = MeasurementNoiseBatch(seeds)
    got = np.array([np.array(blocks.draw()) for k in range(steps)])  # (steps, 4, N)
    for i, seed in enumerate(seeds):
        np.testing.assert_array_equal(got[:, :, i], draws(MeasurementNoise(seed), steps))
