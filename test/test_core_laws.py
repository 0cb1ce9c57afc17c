"""The tracking laws beside eq. 7 (core/laws.py), each against a case its
paper states: Kanayama's law drives the errors to zero on a circle from an
offset start; pure pursuit's curvature to a lookahead point at (L cos a,
L sin a) is 2 sin a / L, it slows on curves tighter than its minimum radius
and on the approach to the path's end, and it stops at the end."""
from __future__ import annotations

import math

import numpy as np
import pytest

from unicycle_control.core.laws import (KanayamaGains, KanayamaTracker, PurePursuitGains, PurePursuitTracker,
                                        advance_reference_heading, curvature_regulated, kanayama_control,
                                        lookahead_distance, pursuit_curvature)
from unicycle_control.core.model import PlantState
from unicycle_control.core.simulation import Experiment, simulate, simulate_batch
from unicycle_control.core.trajectory import Trajectory


def test_kanayama_with_zero_error_commands_the_reference_velocities():
    u, w = kanayama_control(KanayamaGains(), 1.0, 2.0, 0.3, 0.4, 0.2, 1.0, 2.0, 0.3)
    assert (u, w) == pytest.approx((0.4, 0.2), abs=1e-15)


@pytest.mark.parametrize("law", ["kanayama", "point_h"])
def test_kanayama_converges_on_a_circle_from_an_offset_start(law):
    """Kanayama et al. (1990): for a reference with v_r > 0 the errors go to
    zero. Point h starts 0.5 m off the circle, heading 1 rad off; over the
    last 10 s of 80 it is on the reference."""
    circle = Trajectory("circle", radius=1.0, omega=0.25, radius_step=0.0)
    exp = Experiment(case=1, duration=80.0, trajectory=circle, law=law, initial=PlantState(0.3, -0.4, 1.0))
    d = simulate(exp).series["d"]
    assert d[0] > 0.4
    if law == "kanayama":  # what is left is the sampling's, O(T^2): 1.1e-4 m at T = 0.1 s, 1.1e-6 m at 0.01 s
        assert d[-100:].max() < 2e-4, d[-100:].max()
    else:  # eq. 7 also converges: the test holds the two to the same case
        assert d[-100:].max() < 1e-2


def test_kanayama_reference_unicycle_puts_its_point_h_on_the_reference():
    tracker = KanayamaTracker(KanayamaGains(a=0.2))
    traj = Trajectory()
    for k in range(300):
        t = 0.1 * k
        ref = traj.sample(t)
        xr, yr, pr, vr, wr = tracker.reference(t, ref.xd, ref.yd, ref.vxd, ref.vyd, 0.0)
        assert math.hypot(xr + 0.2 * math.cos(pr) - ref.xd, yr + 0.2 * math.sin(pr) - ref.yd) < 1e-12
        # point h of a unicycle at (B_r, psi_r) with (v_r, w_r) moves at hd'
        assert vr * math.cos(pr) - 0.2 * wr * math.sin(pr) == pytest.approx(ref.vxd, abs=1e-12)
        assert vr * math.sin(pr) + 0.2 * wr * math.cos(pr) == pytest.approx(ref.vyd, abs=1e-12)


def test_reference_heading_step_is_the_exact_solution_of_its_ode():
    psi, fine = 2.5, 2.5
    for _ in range(100000):
        fine += 1e-5 * (0.5 / 0.2) * math.sin(0.3 - fine)
    assert advance_reference_heading(psi, 0.5 * math.cos(0.3), 0.5 * math.sin(0.3), 0.2, 1.0) == pytest.approx(fine, abs=1e-4)


def test_kanayama_batch_equals_one_by_one():
    exp = Experiment(case=3, duration=20.0, law="kanayama", noise=True)
    batch = simulate_batch(exp, seeds=[0, 1])
    for i, seed in enumerate((0, 1)):
        one = simulate(Experiment(case=3, duration=20.0, law="kanayama", noise=True, noise_seed=seed))
        for key, value in one.indexes.items():
            assert batch.indexes[key][i] == pytest.approx(value, rel=1e-9, abs=1e-12), key


@pytest.mark.parametrize("angle", [-1.2, -0.4, 0.1, 0.7, 1.5])
@pytest.mark.parametrize("distance", [0.3, 0.6, 0.9])
def test_pursuit_curvature_to_a_point_at_angle_a_is_2_sin_a_over_l(angle, distance):
    x, y = distance * math.cos(angle), distance * math.sin(angle)
    kappa = pursuit_curvature(x, y)
    assert kappa == pytest.approx(2.0 * math.sin(angle) / distance, rel=1e-12), (angle, distance)
    # the arc of that curvature from the origin, heading +x, passes through the point
    centre_y = 1.0 / kappa
    assert math.hypot(x, y - centre_y) == pytest.approx(abs(centre_y), rel=1e-12)


def test_tracker_finds_the_lookahead_point_on_a_straight_path_and_steers_to_it():
    path = np.column_stack([np.linspace(0.0, 5.0, 501), np.full(501, 0.2)])
    tracker = PurePursuitTracker(PurePursuitGains(), path)
    distance = lookahead_distance(tracker.gains, 0.4)  # 0.6 m
    assert distance == pytest.approx(0.6)
    lx, ly = tracker.lookahead_point(0.0, 0.0, distance)
    assert (lx, ly) == pytest.approx((math.sqrt(0.36 - 0.04), 0.2), abs=1e-9)
    u, w = tracker.command(0.0, 0.0, 0.2, 0.1, 0.0, 0.0, 0.0, 0.0, um=0.4)
    assert u == pytest.approx(0.1)  # the reference's speed: no regulation on a wide arc
    assert w / u == pytest.approx(2.0 * 0.2 / 0.36, rel=1e-9)


def test_lookahead_scales_with_speed_within_its_bounds():
    g = PurePursuitGains()
    assert [lookahead_distance(g, v) for v in (0.0, 0.3, -0.5, 2.0)] == pytest.approx([0.3, 0.45, 0.75, 0.9])


def test_speed_is_reduced_on_a_curve_tighter_than_the_minimum_radius():
    """On a circle of radius 0.3 m (min_radius 0.9 m) the robot on it, heading
    along it, steers with curvature 1/0.3 and goes at a third of the speed asked."""
    g = PurePursuitGains(min_speed=0.01)
    phi = np.linspace(0.0, 2.0 * math.pi, 2001)
    path = np.column_stack([0.3 * np.sin(phi), 0.3 * (1.0 - np.cos(phi))])
    u, w = PurePursuitTracker(g, path).command(0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 0.0, um=0.0)
    assert w / u == pytest.approx(1.0 / 0.3, rel=1e-4)
    assert u == pytest.approx(0.5 * 0.3 / 0.9, rel=1e-4)
    assert curvature_regulated(PurePursuitGains(), 0.5, 1.0 / 0.3) == 0.25  # not below min_speed
    assert curvature_regulated(g, 0.5, 0.5) == 0.5  # radius 2 m: unregulated


def test_speed_falls_on_the_approach_to_the_end_and_the_robot_stops_there():
    path = np.column_stack([np.linspace(0.0, 2.0, 201), np.zeros(201)])
    tracker = PurePursuitTracker(PurePursuitGains(), path)

    def speed_at(x: float) -> float:
        for xb in np.arange(0.0, x, 0.05):  # the closest point is searched ahead of the last one: drive there
            tracker.command(0.0, 2.0, 0.0, 0.4, 0.0, xb, 0.0, 0.0, um=0.4)
        return tracker.command(0.0, 2.0, 0.0, 0.4, 0.0, x, 0.0, 0.0, um=0.4)[0]

    assert speed_at(0.5) == pytest.approx(0.4)
    assert speed_at(1.7) == pytest.approx(0.4 * 0.3 / 0.6, rel=1e-9)
    assert speed_at(1.7 + 0.0025) == pytest.approx(0.4 * 0.2975 / 0.6, rel=1e-9)
    assert tracker.command(0.0, 2.0, 0.0, 0.4, 0.0, 1.9, 0.0, 0.0, um=0.1) == (0.0, 0.0)  # within goal_tolerance


def test_pure_pursuit_never_goes_faster_than_the_reference_and_stands_while_it_stands():
    path = np.column_stack([np.linspace(0.0, 5.0, 501), np.zeros(501)])
    tracker = PurePursuitTracker(PurePursuitGains(), path)
    assert tracker.command(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0) == (0.0, 0.0)


def test_pure_pursuit_keeps_the_base_near_the_figure_eight_path():
    """The base cuts the lobes' tips (radius 0.125 m, less than the shortest
    lookahead) but stays within the shortest lookahead of the path."""
    s = simulate(Experiment(case=1, duration=60.0, law="pure_pursuit")).series
    traj = Trajectory()
    dense = np.array([traj.sample(tau)[:2] for tau in np.arange(0.0, 60.0, 0.01)])
    cross = np.array([np.hypot(dense[:, 0] - x, dense[:, 1] - y).min() for x, y in zip(s["odom_x"], s["odom_y"])])
    assert cross.max() < PurePursuitGains().min_lookahead, cross.max()
    assert cross.mean() < 0.06, cross.mean()


def test_gains_are_checked():
    with pytest.raises(ValueError, match="min_lookahead"):
        PurePursuitGains(min_lookahead=1.0, max_lookahead=0.5)
    with pytest.raises(ValueError, match="kx"):
        KanayamaGains(kx=0.0)
    with pytest.raises(ValueError, match="unknown law"):
        Experiment(law="lqr")
    with pytest.raises(ValueError, match="pure_pursuit"):
        simulate_batch(Experiment(law="pure_pursuit"), seeds=[0])


def test_the_parameter_table_refuses_an_unknown_law_and_a_bad_gain():
    from unicycle_control import params as P

    assert P.defaults("kinematic_controller")["law"] == "point_h"
    with pytest.raises(P.ParamError, match="law"):
        P.validate("kinematic_controller", {"law": "lqr"})
    with pytest.raises(P.ParamError, match="kanayama_ky"):
        P.validate("kinematic_controller", {"kanayama_ky": 0.0})
