"""reference_trajectory in real time (a live node process): t = 0 at the
given node-clock time ``time_origin`` (the first point held before it), and
the end of the trajectory: the last point once more, then silence."""
from __future__ import annotations

import time

import pytest

pytest.importorskip("rclpy", reason="the real-robot tests need rclpy")

from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from helpers.live import NodeProcess, Probe, wait_for  # noqa: E402
from unicycle_control.nodes.conversions import reference_from_msg, stamp_ns  # noqa: E402

QUIET_WINDOW = 0.6  # [s] observation window after the end


def tau(msg) -> float:
    d = msg.points[0].time_from_start
    return d.sec + d.nanosec * 1e-9


def test_time_origin_sets_t0_and_the_reference_ends_with_its_last_point(tmp_path):
    probe = Probe("real_robot_reference_probe")
    refs = probe.record(MultiDOFJointTrajectory, "/reference_rt", QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    origin = time.time() + 4.0
    duration = 1.0
    node = NodeProcess("reference_trajectory", tmp_path / "reference.log", {
        "lockstep": False, "use_sim_time": False, "period": 0.05, "duration": duration, "time_origin": origin},
        remap=[("reference", "/reference_rt")])
    try:
        wait_for(lambda: "trajectory ended" in node.text() or not node.alive(), 60.0, "the end of the trajectory")
        assert node.alive(), node.text()
        t_end = time.monotonic()
        time.sleep(QUIET_WINDOW)  # an observation window, not a synchronisation
        assert not refs.since(t_end + 0.2), "nothing after the end"
    finally:
        code = node.stop()
        probe.close()
    assert code == 0, node.text()
    msgs = [m for _, m in refs.items]
    before = [m for m in msgs if stamp_ns(m.header.stamp) < origin * 1e9]
    after = [m for m in msgs if stamp_ns(m.header.stamp) >= origin * 1e9]
    assert before and after, "the node started before time_origin (4 s ahead)"
    first = reference_from_msg(before[0])[1]
    for m in before:  # the first point, held, with zero velocity
        _, ref = reference_from_msg(m)
        assert tau(m) == 0.0 and (ref.xd, ref.yd, ref.vxd, ref.vyd) == (first.xd, first.yd, 0.0, 0.0)
    for m in after:  # the trajectory's time counts from time_origin
        assert tau(m) == pytest.approx((stamp_ns(m.header.stamp) - origin * 1e9) / 1e9, abs=1e-6)
    last = reference_from_msg(after[-1])[1]
    assert (last.vxd, last.vyd) == (0.0, 0.0), "the last message is the last point, held"
    assert tau(after[-1]) > duration and all(tau(m) <= duration for m in after[:-1])
