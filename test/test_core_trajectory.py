"""Reference trajectories of point h: values, analytic derivatives, holds."""
from __future__ import annotations

import math

import pytest

from unicycle_control.core.trajectory import BUILT_IN, Trajectory

# Times inside one piece of every trajectory (the circle's radius steps at 60 s, 120 s, ...).
TIMES = (0.7, 3.3, 17.0, 41.2, 75.5, 119.0)


def numeric_derivatives(traj: Trajectory, t: float, h: float = 1e-4):
    """Central differences of position (velocity) and of velocity (acceleration)."""
    a, b = traj.sample(t - h), traj.sample(t + h)
    vel = ((b.xd - a.xd) / (2 * h), (b.yd - a.yd) / (2 * h))
    acc = ((b.vxd - a.vxd) / (2 * h), (b.vyd - a.vyd) / (2 * h))
    return vel, acc


@pytest.mark.parametrize("kind", BUILT_IN)
@pytest.mark.parametrize("t", TIMES)
def test_analytic_velocity_and_acceleration_match_numerical_derivatives(kind, t):
    traj = Trajectory(kind=kind)
    s = traj.sample(t)
    vel, acc = numeric_derivatives(traj, t)
    assert (s.vxd, s.vyd) == pytest.approx(vel, abs=1e-7), f"{kind} velocity at t={t}"
    assert (s.axd, s.ayd) == pytest.approx(acc, abs=1e-7), f"{kind} acceleration at t={t}"


def test_figure_eight_is_the_published_one():
    traj = Trajectory()
    r, W = 1.0, 0.25
    for t in (0.0, 1.0, 10.0, 33.3):
        s = traj.sample(t)
        assert s.xd == pytest.approx(r * math.sin(2 * W * t))
        assert s.yd == pytest.approx(r * (math.cos(W * t) - 1.0))
        assert s.vxd == pytest.approx(2 * r * W * math.cos(2 * W * t))
        assert s.vyd == pytest.approx(-r * W * math.sin(W * t))
        assert s.axd == pytest.approx(-4 * r * W * W * math.sin(2 * W * t))
        assert s.ayd == pytest.approx(-r * W * W * math.cos(W * t))
    assert tuple(traj.sample(0.0)[:2]) == (0.0, 0.0), "starts at the origin"
    period = 2 * math.pi / W  # 8 pi s
    assert traj.sample(period)[:2] == pytest.approx((0.0, 0.0), abs=1e-12)
    # Its widest points: x = +-1 at 2 W t = pi/2, and y = -2 at W t = pi.
    assert traj.sample(math.pi / (4 * W)).xd == pytest.approx(1.0)
    assert traj.sample(math.pi / W).yd == pytest.approx(-2.0)


def test_circle_radius_steps_by_minus_a_tenth_every_minute():
    """xd = r sin(W t), yd = r (1 - cos(W t)): a circle of radius r about (0, r)."""
    traj = Trajectory(kind="circle")
    for t, radius in ((10.0, 1.0), (59.9, 1.0), (60.1, 0.9), (130.0, 0.8)):
        s = traj.sample(t)
        assert math.hypot(s.xd, s.yd - radius) == pytest.approx(radius), t
        assert math.hypot(s.vxd, s.vyd) == pytest.approx(radius * 0.25), t


def test_line_and_fixed_point():
    line = Trajectory(kind="line")
    assert tuple(line.sample(4.0)) == pytest.approx((1.0, 1.0, 0.0, 0.25, 0.0, 0.0))
    point = Trajectory(kind="fixed_point")
    assert tuple(point.sample(12.0)) == (1.0, -2.0, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("kind", BUILT_IN)
def test_before_start_time_the_reference_holds_its_first_point_at_rest(kind):
    traj = Trajectory(kind=kind, start_time=5.0)
    first = Trajectory(kind=kind).sample(0.0)
    for t in (0.0, 2.0, 4.999):
        s = traj.sample(t)
        assert (s.xd, s.yd) == pytest.approx((first.xd, first.yd))
        assert (s.vxd, s.vyd, s.axd, s.ayd) == (0.0, 0.0, 0.0, 0.0)
    assert tuple(traj.sample(5.0 + 3.0)) == pytest.approx(tuple(Trajectory(kind=kind).sample(3.0)))


@pytest.mark.parametrize("kind", ["figure_eight", "circle", "line"])
def test_after_end_time_the_reference_holds_its_last_point_with_zero_velocity(kind):
    traj = Trajectory(kind=kind, start_time=2.0, end_time=12.0)
    last = Trajectory(kind=kind).sample(10.0)
    for t in (12.001, 20.0, 1e4):
        s = traj.sample(t)
        assert (s.xd, s.yd) == pytest.approx((last.xd, last.yd))
        assert (s.vxd, s.vyd, s.axd, s.ayd) == (0.0, 0.0, 0.0, 0.0)
    assert traj.sample(12.0).vxd == pytest.approx(Trajectory(kind=kind).sample(10.0).vxd), "moving up to end_time"


@pytest.mark.parametrize("kind", BUILT_IN)
def test_offset_shifts_the_position_only(kind):
    plain, shifted = Trajectory(kind=kind), Trajectory(kind=kind, offset=(0.5, -1.5))
    for t in TIMES:
        a, b = plain.sample(t), shifted.sample(t)
        assert (b.xd - a.xd, b.yd - a.yd) == pytest.approx((0.5, -1.5))
        assert tuple(b[2:]) == tuple(a[2:])


def test_the_excitation_is_centred_on_the_offset_where_it_starts():
    traj = Trajectory(kind="excitation", offset=(2.0, -1.0))
    assert tuple(traj.sample(0.0)[:2]) == pytest.approx((2.0, -1.0))
    xs, ys = zip(*(tuple(traj.sample(0.5 * k)[:2]) for k in range(2000)))
    assert (max(xs) + min(xs)) / 2 == pytest.approx(2.0, abs=0.01) and (max(ys) + min(ys)) / 2 == pytest.approx(-1.0, abs=0.01)


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        (dict(kind="spiral"), "unknown trajectory 'spiral'"),
        (dict(radius=0.0), "radius"),
        (dict(radius=-1.0), "radius"),
        (dict(omega=math.inf), "omega"),
        (dict(radius_step_period=0.0), "radius_step_period"),
        (dict(start_time=10.0, end_time=5.0), "end_time"),
    ],
)
def test_bad_trajectory_parameters_are_refused(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        Trajectory(**kwargs)


def test_a_sample_moved_on_follows_the_trajectory_to_second_order_and_never_past_its_interval():
    from unicycle_control.core.trajectory import advance_span, advanced

    traj = Trajectory()
    for t, dt in ((3.0, 0.05), (17.0, 0.02)):
        moved, exact = advanced(traj.sample(t), dt), traj.sample(t + dt)
        assert moved.xd == pytest.approx(exact.xd, abs=1e-4) and moved.vyd == pytest.approx(exact.vyd, abs=1e-3)
    assert advanced(traj.sample(3.0), 0.0) == traj.sample(3.0)
    at_rest = Trajectory(end_time=5.0).sample(6.0)  # an ended reference: held, so moving it on keeps it
    assert advanced(at_rest, 0.05) == at_rest
    huge = traj.sample(3.0)._replace(xd=1.7e308, vxd=1e308)
    assert advanced(huge, 0.5) == huge  # moving it on would overflow: as it came
    assert advance_span(1_000, 50, 1_020) == 20  # its age within the interval
    assert advance_span(1_000, 50, 9_000) == 50  # never more than the interval
    assert advance_span(1_000, 50, 900) == 0  # a step before the stamp: as it came
    assert advance_span(1_000, 0, 1_020) == 0  # interval not known yet (the first sample)
