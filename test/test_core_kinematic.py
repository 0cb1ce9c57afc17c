"""The kinematic controller of point h, paper eq. 7."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from unicycle_control.core.kinematic import KinematicGains, kinematic_control
from unicycle_control.core.saturation import SATURATIONS

# Hand example: psi with cos = 0.8, sin = 0.6; gains with k/l = 3/4 on x and 4/3 on y.
PSI = math.atan2(0.6, 0.8)
GAINS = dict(kx=0.3, lx=0.4, ky=0.2, ly=0.15, a=0.2)
# Errors for which S(k/l e) is 0.6 on x and 0.8 on y:
#   sin(arctan(3/4)) = 3/5, sin(arctan(4/3)) = 4/5;  tanh(ln 2) = 3/5, tanh(ln 3) = 4/5.
ERRORS = {"sinatan": (1.0, 1.0), "tanh": (math.log(2.0) / 0.75, math.log(3.0) * 0.75)}


@pytest.mark.parametrize("saturation", SATURATIONS)
def test_eq7_at_a_chosen_state_matches_the_hand_computed_command(saturation):
    # vx = xd' + lx S = 0.1 + 0.4*0.6 = 0.34,  vy = yd' + ly S = -0.05 + 0.15*0.8 = 0.07
    # ud = cos psi vx + sin psi vy = 0.8*0.34 + 0.6*0.07 = 0.314
    # wd = (-sin psi vx + cos psi vy) / a = (-0.204 + 0.056) / 0.2 = -0.74
    gains = KinematicGains(saturation=saturation, **GAINS)
    ex, ey = ERRORS[saturation]
    x, y = 0.5, -0.25
    ud, wd = kinematic_control(gains, x + ex, y + ey, 0.1, -0.05, x, y, PSI)
    assert ud == pytest.approx(0.314, rel=1e-13)
    assert wd == pytest.approx(-0.74, rel=1e-13)


def test_the_published_gains_have_unit_slope_so_both_saturations_agree_for_small_errors():
    """kx = lx = 0.1: the correction is kx e for small e, whichever S."""
    tanh_g, sinatan_g = KinematicGains(saturation="tanh"), KinematicGains(saturation="sinatan")
    for e in (1e-4, 1e-3, 0.01):
        a = kinematic_control(tanh_g, e, e, 0.0, 0.0, 0.0, 0.0, 0.0)
        b = kinematic_control(sinatan_g, e, e, 0.0, 0.0, 0.0, 0.0, 0.0)
        assert a == pytest.approx(b, rel=(e / 0.1) ** 2), e  # they part as (k/l e)^3 / 6
        assert a[0] == pytest.approx(0.1 * e, rel=(e / 0.1) ** 2)
    # ...and saturate at lx for large errors, tanh sooner:
    big_t = kinematic_control(tanh_g, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[0]
    big_s = kinematic_control(sinatan_g, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[0]
    assert 0.099 < big_s < big_t <= 0.1


@pytest.mark.parametrize("saturation, psi", list(itertools.product(SATURATIONS, (0.0, 0.3, 2.0, -2.5, 7.0))))
def test_the_command_makes_h_move_at_the_corrected_reference_velocity(saturation, psi):
    """eq. 5 applied to eq. 7: A(psi) (ud, wd) = hd' + l S(k/l (hd - h)), the
    closed loop of eq. 8 (A^-1 really is the inverse)."""
    gains = KinematicGains(saturation=saturation, **GAINS)
    sat, a = gains.sat, gains.a
    xd, yd, vxd, vyd, x, y = 0.7, -0.2, 0.3, 0.1, 0.2, 0.4
    ud, wd = kinematic_control(gains, xd, yd, vxd, vyd, x, y, psi)
    hx = ud * math.cos(psi) - a * wd * math.sin(psi)
    hy = ud * math.sin(psi) + a * wd * math.cos(psi)
    assert hx == pytest.approx(vxd + 0.4 * sat(0.75 * (xd - x)), rel=1e-13)
    assert hy == pytest.approx(vyd + 0.15 * sat(4.0 / 3.0 * (yd - y)), rel=1e-13)


def test_on_the_reference_the_command_is_pure_feedforward():
    gains = KinematicGains()
    ud, wd = kinematic_control(gains, 1.0, 2.0, 0.0, 0.5, 1.0, 2.0, math.pi / 2)
    assert ud == pytest.approx(0.5) and wd == pytest.approx(0.0, abs=1e-15)
    ud, wd = kinematic_control(gains, 1.0, 2.0, 0.0, 0.5, 1.0, 2.0, 0.0)
    assert ud == 0.0 and wd == pytest.approx(0.5 / 0.2), "sideways: turn, since h is a ahead of B"


def test_arrays_give_the_same_commands_as_floats():
    rng = np.random.default_rng(1)
    gains = KinematicGains(saturation="tanh", **GAINS)
    args = rng.uniform(-2, 2, (7, 20))
    ud, wd = kinematic_control(gains, *args)
    for i in range(20):
        one = kinematic_control(gains, *(float(v) for v in args[:, i]))
        assert (ud[i], wd[i]) == pytest.approx(one, rel=1e-14, abs=1e-15)
    with_cs = kinematic_control(gains, *args[:6], args[6], cos_sin=(np.cos(args[6]), np.sin(args[6])))
    np.testing.assert_array_equal(with_cs[0], ud)


@pytest.mark.parametrize("name", ["kx", "ky", "lx", "ly", "a"])
@pytest.mark.parametrize("value", [-0.1, 0.0, math.nan, math.inf])
def test_non_positive_or_non_finite_gains_are_refused(name, value):
    with pytest.raises(ValueError, match=name):
        KinematicGains(**{name: value})


def test_unknown_saturation_is_refused():
    with pytest.raises(ValueError, match="unknown saturation 'atan'"):
        KinematicGains(saturation="atan")


def test_defaults_are_the_published_gains_and_the_papers_saturation():
    g = KinematicGains()
    assert (g.kx, g.ky, g.lx, g.ly, g.a, g.saturation) == (0.1, 0.1, 0.1, 0.1, 0.2, "sinatan")
