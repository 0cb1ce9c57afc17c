"""Paths of h from waypoints (core/path/): reading, rounding, timing within
the limits, timed points, replacing a path while it is followed."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from graphutil import run_tool
from unicycle_control.core.geometry import base_velocity
from unicycle_control.core.limits import Limits
from unicycle_control.core.path.curve import curvature, round_corners
from unicycle_control.core.path.feasibility import exact_tracking, limit_usage
from unicycle_control.core.path.reference import PathReference, replace_path
from unicycle_control.core.path.timing import (
    START_SLACK, CurveTiming, PathSettings, load_path, time_curve, timed_points,
)
from unicycle_control.core.path.waypoints import PathError, read_waypoints
from unicycle_control.core.simulation import Experiment, simulate
from unicycle_control.core.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "config" / "paths").glob("*"))
LIMITS = Limits()
SETTINGS = PathSettings(LIMITS, margin=0.8, tolerance=0.2, a=0.2)
SQUARE = np.array([[0.0, 0.0], [3.0, 0.0], [3.0, 2.0], [0.0, 2.0]])


def sampled(path, period=0.05):
    t = np.arange(0.0, path.duration + period, period)
    return t, np.array([path.sample(x) for x in t])


def write(tmp_path, name, text):
    f = tmp_path / name
    f.write_text(text)
    return f


def test_csv_with_header_x_y_and_t_x_y_is_read_as_is(tmp_path):
    t, xy = read_waypoints(write(tmp_path, "p.csv", "x,y\n0,0\n1,0\n1,1\n"))
    assert t is None and xy.tolist() == [[0, 0], [1, 0], [1, 1]]
    t, xy = read_waypoints(write(tmp_path, "q.csv", "t,x,y\n0,0,0\n2,1,0\n"))
    assert t.tolist() == [0, 2] and xy.tolist() == [[0, 0], [1, 0]]


def test_yaml_rows_and_mappings_are_read(tmp_path):
    _, xy = read_waypoints(write(tmp_path, "p.yaml", "points:\n  - {x: 0, y: 0}\n  - {x: 2, y: 1}\n"))
    assert xy.tolist() == [[0, 0], [2, 1]]
    t, xy = read_waypoints(write(tmp_path, "q.yml", "- [0, 0, 0]\n- [1, 1, 0]\n"))
    assert t.tolist() == [0, 1] and xy.tolist() == [[0, 0], [1, 0]]


@pytest.mark.parametrize("name, text, words", [
    ("one.csv", "x,y\n1,2\n", "at least two points"),
    ("nan.csv", "x,y\n0,0\nnan,1\n2,2\n", "point 2 is not a finite number"),
    ("dup.csv", "x,y\n0,0\n1,1\n1,1\n", "points 2 and 3 are the same point"),
    ("header.csv", "a,b\n0,0\n1,1\n", "header must be x,y or t,x,y"),
    ("time.csv", "t,x,y\n0,0,0\n0,1,1\n", "times must increase"),
    ("bad.yaml", "points: [[0, 0], [1]]\n", "every point must be"),
    ("text.csv", "x,y\n0,0\n1,a\n", "every point must hold the numbers"),
])
def test_bad_waypoints_are_refused_with_one_line(tmp_path, name, text, words):
    with pytest.raises(PathError) as info:
        read_waypoints(write(tmp_path, name, text))
    assert words in str(info.value) and "\n" not in str(info.value)


def test_unreadable_file_is_refused_with_one_line(tmp_path):
    with pytest.raises(PathError, match="cannot read waypoints file"):
        read_waypoints(tmp_path / "missing.csv")


def test_curve_passes_through_the_ends_and_within_the_tolerance_of_every_corner():
    for tol in (0.05, 0.2):
        curve = round_corners(SQUARE, tol)
        s = np.linspace(curve.s0, curve.s1, 20001)
        pts = curve(s)
        assert np.allclose(pts[0], SQUARE[0], atol=1e-9) and np.allclose(pts[-1], SQUARE[-1], atol=1e-9)
        for corner in SQUARE[1:-1]:
            gap = np.hypot(*(pts - corner).T).min()
            assert tol * 0.9 < gap <= tol * 1.001, (tol, corner, gap)
        speed, _, _ = curvature(curve, s)
        assert np.allclose(speed, 1.0, atol=1e-3), "parameterised by arc length"


def test_curvature_is_continuous():
    curve = round_corners(SQUARE, 0.2)
    s = np.linspace(curve.s0, curve.s1, 40001)
    _, kappa, _ = curvature(curve, s)
    assert np.abs(np.diff(kappa)).max() < 0.01  # steps of 0.2 mm: no jump anywhere
    assert abs(kappa[0]) < 1e-3 and abs(kappa[-1]) < 1e-3


@pytest.mark.parametrize("example", EXAMPLES, ids=lambda p: p.name)
def test_examples_are_timed_from_rest_to_rest_within_the_limits(example):
    path = load_path(example, SETTINGS)
    t, ref = sampled(path, 0.1)
    assert np.hypot(*ref[0, 2:4]) == 0.0 and np.hypot(*ref[-1, 2:4]) == 0.0
    usage = limit_usage(t, *ref[:, 2:].T, LIMITS, 0.2)
    for name in ("u_max", "w_max", "du_max", "dw_max"):
        assert usage[name] <= 1.0, (example.name, name, usage[name])
    assert usage["u_max"] > 0.75, "the timing uses the speed the margin allows"


def test_published_velocity_and_acceleration_are_the_derivatives_of_the_position():
    path = time_curve(round_corners(SQUARE, 0.2), SETTINGS)
    dt = 1e-4
    for tau in np.linspace(0.3, path.duration - 0.3, 37):
        a, b = path.sample(tau - dt), path.sample(tau + dt)
        mid = path.sample(tau)
        assert math.hypot((b.xd - a.xd) / (2 * dt) - mid.vxd, (b.yd - a.yd) / (2 * dt) - mid.vyd) < 1e-4
        assert math.hypot((b.vxd - a.vxd) / (2 * dt) - mid.axd, (b.vyd - a.vyd) / (2 * dt) - mid.ayd) < 0.05


def test_margin_one_is_faster_and_the_margin_slows_by_at_most_its_inverse():
    curve = round_corners(SQUARE, 0.2)
    fast = time_curve(curve, PathSettings(LIMITS, margin=1.0, a=0.2))
    slow = time_curve(curve, SETTINGS)
    assert fast.duration < slow.duration <= fast.duration / 0.8 * 1.001


def test_timed_points_are_followed_as_given():
    t = np.array([0.0, 2.0, 5.0, 7.0])
    xy = np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.0], [3.0, 1.0]])
    path = timed_points(t, xy)
    assert path.duration == 7.0
    for ti, (x, y) in zip(t, xy):
        ref = path.sample(ti)
        assert math.hypot(ref.xd - x, ref.yd - y) < 1e-12
    after = path.sample(9.0)
    assert (after.xd, after.yd, after.vxd, after.vyd) == (3.0, 1.0, 0.0, 0.0)


def test_replacing_a_path_keeps_position_and_velocity_continuous_and_reaches_the_new_end():
    old = time_curve(round_corners(SQUARE, 0.2), SETTINGS)
    tau = 4.0
    before = old.sample(tau)
    assert math.hypot(before.vxd, before.vyd) > 0.3, "replaced while moving"
    new_points = np.array([[4.0, -1.0], [5.0, 1.0], [6.0, 1.0]])
    new = replace_path(old, tau, new_points, SETTINGS)
    start = new.sample(0.0)
    assert math.hypot(start.xd - before.xd, start.yd - before.yd) < 1e-9
    assert math.hypot(start.vxd - before.vxd, start.vyd - before.vyd) < 1e-6
    end = new.sample(new.duration + 1.0)
    assert math.hypot(end.xd - 6.0, end.yd - 1.0) < 1e-9
    t, ref = sampled(new, 0.1)
    usage = limit_usage(t, *ref[:, 2:].T, LIMITS, 0.2)
    assert max(usage[k] for k in ("u_max", "w_max", "du_max", "dw_max")) <= 1.0


def test_an_empty_path_stops_along_the_current_one_without_a_jump():
    old = time_curve(round_corners(SQUARE, 0.2), SETTINGS)
    tau = 4.0
    before = old.sample(tau)
    stop = replace_path(old, tau, np.empty((0, 2)), SETTINGS)
    assert isinstance(stop, CurveTiming)
    start = stop.sample(0.0)
    assert math.hypot(start.xd - before.xd, start.yd - before.yd) < 1e-9
    assert math.hypot(start.vxd - before.vxd, start.vyd - before.vyd) < 1e-6
    speed = math.hypot(before.vxd, before.vyd)
    assert stop.duration <= 1.01 * speed / (0.8 * LIMITS.du_max) + 0.2
    end = stop.sample(stop.duration + 1.0)
    assert end.vxd == end.vyd == 0.0


@pytest.mark.parametrize("name", ["hairpin.csv", "warehouse_loop.csv"])
def test_an_empty_path_stops_along_the_current_one_from_any_moment_even_braking_for_a_corner(name):
    """While the path brakes for a corner ahead, the braking distance is too
    short and the path's speed is on the limit of what its own grid allows."""
    old = load_path(ROOT / "config" / "paths" / name, SETTINGS)
    for tau in np.arange(0.5, old.duration, 0.5):
        before = old.sample(tau)
        stop = replace_path(old, tau, np.empty((0, 2)), SETTINGS)
        start, end = stop.sample(0.0), stop.sample(stop.duration)
        speed = math.hypot(before.vxd, before.vyd)
        assert math.hypot(start.xd - before.xd, start.yd - before.yd) < 1e-9, tau
        assert math.hypot(start.vxd - before.vxd, start.vyd - before.vyd) <= START_SLACK * speed + 1e-6, tau
        assert (end.vxd, end.vyd) == (0.0, 0.0) and stop.curve.spline is old.curve.spline, tau


def test_offline_simulation_follows_an_example_path_closely():
    path = load_path(ROOT / "config" / "paths" / "warehouse_loop.csv", SETTINGS)
    exp = Experiment(case=1, trajectory=Trajectory(kind="waypoints", path=path), duration=round(path.duration, 1))
    series = simulate(exp).series
    after = series["t"] >= 10.0
    assert series["d"][after].mean() < 0.03


def test_unicycle_sim_runs_a_waypoints_file_and_refuses_a_bad_one(tmp_path):
    ok = run_tool("tools.simulate", "--case", "1", "--duration", "5", "--waypoints",
                  ROOT / "config" / "paths" / "hairpin.csv", "--json", timeout=120)
    assert ok.returncode == 0, ok.stderr
    bad = run_tool("tools.simulate", "--waypoints", write(tmp_path, "one.csv", "x,y\n0,0\n"), timeout=120)
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "at least two points" in bad.stderr


def test_at_rest_a_plan_starting_at_the_base_behind_h_is_joined_forwards():
    from unicycle_control.core.path.timing import HeldPoint

    h = HeldPoint(1.2, 0.0)  # stopped; the base is 0.2 m behind, where a planner's path starts
    plan = np.array([[1.0 + 0.05 * i, 0.0] for i in range(9)] + [[1.4, 0.5], [1.4, 1.5]])
    new = replace_path(h, 0.0, plan, SETTINGS)
    t, ref = sampled(new, 0.05)
    assert math.hypot(ref[0, 0] - 1.2, ref[0, 1]) < 1e-9
    assert ref[:, 0].min() >= 1.2 - 1e-6, "never back towards the base"
    assert math.hypot(ref[-1, 0] - 1.4, ref[-1, 1] - 1.5) < 1e-9


def test_a_replacement_turning_sharply_right_away_gets_a_lead_in_long_enough_to_slow_down():
    old = time_curve(round_corners(np.array([[0.0, 0.0], [10.0, 0.0]]), 0.2), SETTINGS)
    tau = 6.0
    before = old.sample(tau)
    assert math.hypot(before.vxd, before.vyd) > 0.55
    ahead = before.xd + 0.5
    new = replace_path(old, tau, np.array([[ahead, 0.0], [ahead + 0.1, -2.0]]), SETTINGS)  # a 93 deg turn 0.5 m ahead
    t, ref = sampled(new, 0.1)
    usage = limit_usage(t, *ref[:, 2:].T, LIMITS, 0.2)
    assert max(usage[k] for k in ("u_max", "w_max", "du_max", "dw_max")) <= 1.0
    assert math.hypot(ref[-1, 0] - ahead - 0.1, ref[-1, 1] + 2.0) < 1e-9


# --- PathReference: the paths of a topic, one after another ---------------------------------

def test_path_reference_has_none_before_a_path_and_follows_the_first_from_its_first_point_at_rest():
    refs = PathReference()
    assert refs.sample(0.0) is None and refs.take(0.0) is None
    assert refs.replace(np.empty((0, 2)), SETTINGS) is None and refs.path is None, "an empty first path is ignored"
    refs.tick(2.0)
    path = refs.replace(SQUARE[:2], SETTINGS)
    assert refs.t0 == 2.0, "the path starts at the newest time reached"
    start = refs.sample(2.0)
    assert (start.xd, start.yd, start.vxd, start.vyd) == (0.0, 0.0, 0.0, 0.0)
    end = refs.sample(2.0 + path.duration + 1.0)
    assert math.hypot(end.xd - 3.0, end.yd) < 1e-9


def test_path_reference_replaces_from_the_last_reference_given_out_without_a_jump():
    refs = PathReference()
    refs.replace(SQUARE, SETTINGS)
    refs.take(3.0)
    refs.tick(9.0)  # a clock while a path is followed does not move where the next one starts
    before = refs.take(4.0)
    new = refs.replace(np.array([[4.0, -1.0], [5.0, 1.0]]), SETTINGS)
    assert refs.t0 == 4.0 and refs.sample(4.0 + new.duration).xd == pytest.approx(5.0)
    start = refs.sample(4.0)
    assert math.hypot(start.xd - before.xd, start.yd - before.yd) < 1e-9
    assert math.hypot(start.vxd - before.vxd, start.vyd - before.vyd) < 1e-6


@pytest.mark.parametrize("points, words", [
    ([(2.0, 0.0)], "need at least two points"),
    ([(0.0, 0.0), (math.nan, 1.0)], "not a finite number"),
    ([(1.0, 0.0), (1.0, 0.0), (2.0, 0.0)], "are the same point"),
])
def test_path_reference_refuses_a_bad_path_unchanged_and_after_stop_restarts_at_rest_where_it_was(points, words):
    refs = PathReference()
    old = refs.replace(SQUARE, SETTINGS)
    moving = refs.take(4.0)
    with pytest.raises(PathError, match=words):
        refs.replace(np.array(points), SETTINGS)
    assert refs.path is old and refs.t0 == 0.0, "refused: the state unchanged"
    refs.stop()
    assert refs.sample(4.0) is None and refs.take(5.0) is None
    refs.tick(6.0)
    refs.replace(np.array([[moving.xd, 2.0], [0.0, 2.0]]), SETTINGS)
    start = refs.sample(6.0)
    assert refs.t0 == 6.0 and (start.xd, start.yd, start.vxd, start.vyd) == (moving.xd, moving.yd, 0.0, 0.0)


def test_path_reference_stops_along_the_path_on_an_empty_one():
    refs = PathReference()
    old = refs.replace(SQUARE, SETTINGS)
    before = refs.take(4.0)
    stop = refs.replace(np.empty((0, 2)), SETTINGS)
    assert isinstance(stop, CurveTiming) and stop.duration < old.duration - 4.0
    start, end = refs.sample(4.0), refs.sample(4.0 + stop.duration + 1.0)
    assert math.hypot(start.vxd - before.vxd, start.vyd - before.vyd) < 1e-6
    assert end.vxd == end.vyd == 0.0
def test_base_velocity_inverts_the_kinematics_of_h():
    """eq. 1: h' = (u c - a w s, u s + a w c); base_velocity gives (u, w) back."""
    u, w, a, psi = 0.3, -0.7, 0.2, 0.9
    c, s = math.cos(psi), math.sin(psi)
    back = base_velocity(c, s, u * c - a * w * s, u * s + a * w * c, a)
    assert back == pytest.approx((u, w), abs=1e-12)


def test_exact_tracking_of_a_circle_turns_at_its_rate_with_no_acceleration():
    """A circle of radius r at rate W, the base already on its tangent: h follows with
    u = r W (the a w part is along the radius), w = W, u' = w' = 0 (after the heading settles)."""
    traj = Trajectory(kind="circle", radius=1.0, omega=0.25)
    run = exact_tracking(traj.sample, 0.2, 0.0, 60.0)
    late = run["t"] > 40.0
    assert run["w"][late] == pytest.approx(0.25, abs=1e-6)
    assert np.hypot(run["u"], 0.2 * run["w"])[late] == pytest.approx(0.25, abs=1e-6)  # |h'| = r W
    assert run["du"][late] == pytest.approx(0.0, abs=1e-5) and run["dw"][late] == pytest.approx(0.0, abs=1e-5)
