"""The output stage's velocity and acceleration limits (core/limits.py)."""
from __future__ import annotations

import itertools
import math

import pytest

from unicycle_control.core.limits import Limits, clip_velocity, limit_command, transient_floor

L = Limits()  # the facts sheet's: 0.75 m/s, 1.745 rad/s, 0.3 m/s^2, 1.745 rad/s^2


def test_defaults_are_the_facts_sheet_limits():
    assert (L.u_max, L.w_max, L.du_max, L.dw_max) == (0.75, 1.745, 0.3, 1.745)


@pytest.mark.parametrize("name, value", [("u_max", 0.0), ("w_max", -1.0), ("du_max", math.inf), ("dw_max", math.nan),
                                         ("u_max", True)])
def test_a_limit_must_be_positive_and_finite(name, value):
    with pytest.raises(ValueError, match=name):
        Limits(**{name: value})


def test_a_command_within_the_limits_passes_unchanged():
    out = limit_command(L, 0.1, -0.2, 0.09, -0.19, 0.1)
    assert out == (0.1, -0.2, ())


def test_velocity_is_clipped_then_the_acceleration_from_the_previous_output():
    out = limit_command(L, 2.0, -3.0, 0.74, -1.74, 0.1)
    assert out.u == pytest.approx(0.75) and out.w == pytest.approx(-1.745)
    assert set(out.bound) == {"u_max", "w_max"}
    out = limit_command(L, 0.75, 0.0, 0.0, 0.0, 0.1)
    assert out.u == pytest.approx(0.03) and out.bound == ("du_max",)
    out = limit_command(L, 0.0, -1.0, 0.0, 0.0, 0.1)
    assert out.w == pytest.approx(-0.1745) and out.bound == ("dw_max",)


def test_zero_dt_is_refused():
    with pytest.raises(ValueError, match="dt"):
        limit_command(L, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_the_output_is_always_within_both_limits():
    grid = itertools.product((-5.0, -0.5, 0.0, 0.2, 5.0), (-9.0, -0.3, 0.0, 1.0, 9.0), (-0.75, 0.0, 0.5),
                             (-1.745, 0.0, 1.0), (0.01, 0.1, 1.0))
    for u, w, u_prev, w_prev, dt in grid:
        out = limit_command(L, u, w, u_prev, w_prev, dt)
        case = f"u={u} w={w} prev=({u_prev}, {w_prev}) dt={dt}"
        assert abs(out.u) <= L.u_max + 1e-12 and abs(out.w) <= L.w_max + 1e-12, case
        assert abs(out.u - u_prev) <= L.du_max * dt + 1e-12, case
        assert abs(out.w - w_prev) <= L.dw_max * dt + 1e-12, case
        assert bool(out.bound) == ((out.u, out.w) != (u, w)), case


def test_clip_velocity_only_clips():
    assert clip_velocity(L, 1.0, -2.0) == (0.75, -1.745)
    assert clip_velocity(L, 0.1, 0.2) == (0.1, 0.2)


def test_transient_floor_is_zero_for_a_reference_held_at_the_start_and_the_ramp_gap_otherwise():
    assert transient_floor(L, 0.2, (1.0, 2.0), lambda t: (1.0, 2.0)) == 0.0
    # A reference held d = 0.5 m away: |h(t) - h(0)| <= k t^2 / 2 (k = sqrt(du_max^2 + a^2 dw_max^2)) until the
    # velocity bound; the floor is the integral of d - k t^2 / 2 up to t1 = sqrt(2 d / k) (below the bound here).
    d, k = 0.5, math.hypot(L.du_max, 0.2 * L.dw_max)
    t1 = math.sqrt(2.0 * d / k)
    assert k * t1 < math.hypot(L.u_max, 0.2 * L.w_max)
    floor = transient_floor(L, 0.2, (0.0, 0.0), lambda t: (d, 0.0))
    assert floor == pytest.approx(d * t1 - k * t1 ** 3 / 6.0, rel=1e-3)
