"""The saturation functions S(x) of eq. 7 and of T(): tanh ([16]) and
sin(arctan(x)) (the seed paper)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_control.core.saturation import SATURATIONS, get_saturation, sinatan, tanh

X = np.concatenate([-np.logspace(8, -8, 49), [0.0], np.logspace(-8, 8, 49)])  # increasing


@pytest.mark.parametrize(
    "name, x, expected",
    [
        # tanh(ln 2) = (2 - 1/2) / (2 + 1/2), tanh(ln 3) = (3 - 1/3) / (3 + 1/3)
        ("tanh", math.log(2.0), 0.6),
        ("tanh", math.log(3.0), 0.8),
        ("tanh", -math.log(2.0), -0.6),
        # sin(arctan x) = x / sqrt(1 + x^2): 3/4 -> 3/5 and 4/3 -> 4/5 (3-4-5 triangle)
        ("sinatan", 0.75, 0.6),
        ("sinatan", 4.0 / 3.0, 0.8),
        ("sinatan", 1.0, 1.0 / math.sqrt(2.0)),
        ("sinatan", -0.75, -0.6),
        ("tanh", 0.0, 0.0),
        ("sinatan", 0.0, 0.0),
    ],
)
def test_values_match_hand_computed_ones(name, x, expected):
    assert get_saturation(name)(x) == pytest.approx(expected, rel=1e-14, abs=1e-15)


@pytest.mark.parametrize("name", SATURATIONS)
def test_slope_at_zero_is_one(name):
    sat = get_saturation(name)
    for h in (1e-3, 1e-5):
        assert (sat(h) - sat(-h)) / (2.0 * h) == pytest.approx(1.0, abs=h)


@pytest.mark.parametrize("name", SATURATIONS)
def test_bounded_by_one_odd_and_increasing(name):
    sat = get_saturation(name)
    y = sat(X)
    assert np.all(np.abs(y) <= 1.0)
    assert np.all(np.abs(y[np.abs(X) <= 10.0]) < 1.0), "strictly below 1 while |x| is moderate"
    np.testing.assert_array_equal(sat(-X), -y)
    assert np.all(np.diff(y) >= 0.0)
    assert sat(1e8) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("name", SATURATIONS)
def test_floats_and_arrays_give_the_same_values(name):
    sat = get_saturation(name)
    xs = [-3.0, -0.2, 0.0, 0.05, 1.0, 7.5]
    np.testing.assert_allclose(sat(np.array(xs)), [sat(x) for x in xs], rtol=1e-15, atol=0.0)
    assert isinstance(sat(0.3), float)


def test_tanh_and_sinatan_differ_only_for_large_arguments():
    # tanh x = x - x^3/3 + ..., sin(arctan x) = x - x^3/2 + ...: they part as x^3/6.
    small = np.linspace(-0.01, 0.01, 201)
    assert np.max(np.abs(tanh(small) - sinatan(small))) < 2e-7
    assert tanh(1.0) - sinatan(1.0) > 0.05
    assert tanh(3.0) - sinatan(3.0) > 0.04
    x = 0.1
    assert tanh(x) - sinatan(x) == pytest.approx(x**3 / 6.0, rel=0.02)


def test_sinatan_is_below_tanh_for_positive_arguments():
    """sin(arctan) saturates more slowly: for the same gain it always asks for
    less correction than tanh (the seed paper's controller is the gentler one)."""
    x = np.logspace(-4, 4, 200)
    assert np.all(sinatan(x) <= tanh(x))


def test_unknown_name_is_a_value_error_naming_the_choices():
    with pytest.raises(ValueError, match="atan") as info:
        get_saturation("atan")
    assert "tanh" in str(info.value) and "sinatan" in str(info.value)
