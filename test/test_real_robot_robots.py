"""A different robot than the controller assumes: the controller and
compensator tuned for the Pioneer 3-DX (the defaults) against plants with
other parameters -- a heavier robot, wheelchair-like inertia, every
parameter 30 % off either way -- with and without measurement noise.

The sets are illustrative scalings of the Pioneer's theta (what more mass,
more inertia or a different drive does to theta1..theta6 by the formulas of
theta_from_physical), not identified robots.

* The parameter sweep runs the core closed loop (Case III, 200 s, adaptation
  from 100 s): the error stays bounded and the adaptation brings it down.
* One live run in real time: the graph's four node processes, the
  wheelchair-like plant with noise, the output limits on: every command that
  crosses cmd_vel is within the limits and the error stays bounded.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from unicycle_control.core.model import PIONEER_3DX_THETA as T
from unicycle_control.core.model import RobotParams
from unicycle_control.core.simulation import Experiment, simulate

ROBOTS = {
    "pioneer_3dx": T,
    "heavier": (T[0] * 2.5, T[1] * 1.8, T[2] * 2.5, T[3], T[4] * 2.5, T[5]),  # mass (theta1, 3, 5) and inertia up
    "wheelchair_like": (T[0] * 3.0, T[1] * 4.0, T[2] * 3.0, T[3] * 1.1, T[4] * 3.0, T[5] * 1.1),
    "theta_plus_30pct": tuple(v * 1.3 for v in T),
    "theta_minus_30pct": tuple(v * 0.7 for v in T),
}
ERROR_BOUND = 0.6  # [m] largest distance error after the first 20 s (start: 0.2 m)
ADAPTED_ERROR = 0.1  # [m] mean distance error over the last 50 s, after adaptation


@pytest.mark.parametrize("noise", [False, True], ids=["no_noise", "noise"])
def test_pioneer_tuned_adaptive_controller_keeps_the_error_bounded_on_other_robots(noise):
    for name, theta in ROBOTS.items():
        result = simulate(Experiment(case=3, robot=RobotParams(theta=theta), noise=noise, noise_seed=11))
        t, d = result.series["t"], result.series["d"]
        case = f"robot {name}, noise {noise}"
        assert np.all(np.isfinite(d)) and np.all(np.isfinite(result.theta_hat_final)), case
        assert d[t >= 20.0].max() < ERROR_BOUND, case
        before, after = d[(t >= 20.0) & (t < 100.0)].mean(), d[t >= 150.0].mean()
        assert after < ADAPTED_ERROR, f"{case}: mean error after adaptation {after:.3f} m"
        assert after < before, f"{case}: adaptation did not help ({before:.3f} -> {after:.3f} m)"
        assert np.abs(result.theta_hat_final).max() < 10.0, case



def test_live_realtime_graph_on_a_wheelchair_like_robot_with_noise_stays_within_limits_and_bounded(tmp_path):
    pytest.importorskip("rclpy", reason="the live run needs rclpy")
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from helpers.live import NodeProcess, Probe, wait_for
    from unicycle_control.core.geometry import h_from_base
    from unicycle_control.core.limits import Limits
    from unicycle_control.nodes.conversions import odom_from_msg, reference_from_msg, stamp_ns

    period, run_for, lead = 0.05, 10.0, 6.0  # [s]
    limits = Limits()  # the defaults: the facts sheet's
    origin = time.time() + lead  # t = 0 for the reference and the compensator
    rt = {"lockstep": False, "use_sim_time": False, "period": period}
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    probe = Probe("real_robot_robots_probe")
    truth = probe.record(Odometry, "ground_truth", qos)
    refs = probe.record(MultiDOFJointTrajectory, "reference", qos)
    cmds = probe.record(TwistStamped, "cmd_vel", qos)
    thetas = probe.record(Float64MultiArray, "theta_hat", qos)
    nodes = [
        NodeProcess("reference_trajectory", tmp_path / "reference.log", {**rt, "duration": 0.0, "time_origin": origin}),
        NodeProcess("kinematic_controller", tmp_path / "kinematic.log", rt, remap=[("cmd_vel", "cmd_vel_desired")]),
        NodeProcess("dynamic_compensator", tmp_path / "compensator.log",
                    {**rt, "time_origin": origin, "adapt_start": 0.0, "theta_source": "paper"}),
        NodeProcess("robot_sim", tmp_path / "robot_sim.log",
                    {**rt, "duration": 0.0, "theta": list(ROBOTS["wheelchair_like"]), "noise": True, "noise_seed": 5}),
    ]
    try:
        end = origin + run_for
        wait_for(lambda: time.time() > end or not all(n.alive() for n in nodes), lead + run_for + 60.0,
                 "the end of the live run")
        assert all(n.alive() for n in nodes), [n.text() for n in nodes]
    finally:
        codes = [n.stop() for n in nodes]
        probe.close()
    assert codes == [0, 0, 0, 0], [n.text() for n in nodes]

    commands = [m for _, m in cmds.items]
    assert len(commands) > 50, "the compensator drove the plant"
    for prev, cur in zip(commands, commands[1:]):
        u, w = cur.twist.linear.x, cur.twist.angular.z
        assert abs(u) <= limits.u_max + 1e-12 and abs(w) <= limits.w_max + 1e-12, (u, w)
        if (u, w) == (0.0, 0.0) or (prev.twist.linear.x, prev.twist.angular.z) == (0.0, 0.0):
            continue  # a stop and the restart after it (ramps from the measured velocity)
        dt = (stamp_ns(cur.header.stamp) - stamp_ns(prev.header.stamp)) / 1e9
        assert abs(u - prev.twist.linear.x) <= limits.du_max * (1.2 * dt + 0.01) + 1e-9
        assert abs(w - prev.twist.angular.z) <= limits.dw_max * (1.2 * dt + 0.01) + 1e-9
    assert all(math.isfinite(v) for _, m in thetas.items for v in m.data)

    references = sorted((s, r.xd, r.yd) for s, r in (reference_from_msg(m) for _, m in refs.items))
    ref_stamps = [s for s, _, _ in references]
    errors = []
    for _, msg in truth.items:
        o = odom_from_msg(msg)
        if not origin * 1e9 <= o.stamp_ns <= end * 1e9:
            continue
        i = int(np.searchsorted(ref_stamps, o.stamp_ns, side="right")) - 1
        if i < 0:
            continue
        x, y = h_from_base(o.xb, o.yb, o.psi, 0.2)
        errors.append(math.hypot(references[i][1] - x, references[i][2] - y))
    assert len(errors) > 50
    assert max(errors) < ERROR_BOUND, f"largest distance error {max(errors):.3f} m"
