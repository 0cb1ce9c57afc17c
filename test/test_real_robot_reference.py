"""reference_trajectory in real time (live node processes): t = 0 at the
given node-clock time ``time_origin`` (the first point held before it), or,
gated as robot.launch.py gates it, once the kinematic controller holds
odometry; and the end of the trajectory: the last point once more, then
silence."""
from __future__ import annotations

import time

import pytest

pytest.importorskip("rclpy", reason="the real-robot tests need rclpy")

from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from helpers.live import NodeProcess, Probe, Recorder, Ticker, wait_for  # noqa: E402
from unicycle_control.nodes.conversions import odom_to_msg, reference_from_msg, stamp_ns  # noqa: E402
from unicycle_control.tools.launch_plan import robot_plan  # noqa: E402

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


def test_gated_reference_starts_once_the_controller_holds_odometry(tmp_path):
    """robot.launch.py's reference and kinematic controller, with no
    odometry: the controller does not subscribe ``reference``, so the gate
    stays closed though a foreign reader (the probe, as a bag_recorder) is
    matched; once odometry flows, t = 0 comes after its first message."""
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    probe = Probe("real_robot_reference_gate_probe")
    refs = Recorder()
    reader = probe.node.create_subscription(MultiDOFJointTrajectory, "/reference_gated", refs, reliable)
    odom_pub = probe.node.create_publisher(Odometry, "/odom_gated", reliable)
    first_odom_ns: list[int] = []

    def publish_odom() -> None:
        now = time.time_ns()
        odom_pub.publish(odom_to_msg(probe.node.get_clock().now().nanoseconds, "odom", "base_link", 0.0, 0.0, 0.0,
                                     0.0, 0.0))
        first_odom_ns[:] = first_odom_ns or [now]

    real_time = {"lockstep": False, "use_sim_time": False, "period": 0.05}
    start = robot_plan({}).node_parameters["reference_trajectory"]
    remap = [("reference", "/reference_gated"), ("odom", "/odom_gated"), ("cmd_vel", "/cmd_vel_gated")]
    reference = NodeProcess("reference_trajectory", tmp_path / "reference.log", {**real_time, **start,
                            "duration": 1.0}, remap=remap)
    controller = NodeProcess("kinematic_controller", tmp_path / "controller.log", real_time, remap=remap)
    ticker = None
    try:
        wait_for(lambda: "t = 0 once 1 subscriber(s) of /reference_gated" in reference.text() or not reference.alive(),
                 60.0, "the reference's start line")
        wait_for(lambda: "no valid odometry yet" in controller.text() or not controller.alive(), 60.0,
                 "the controller running without odometry")
        wait_for(lambda: reader.get_publisher_count() >= 1, 60.0, "the probe's reader matched with the reference")
        wait_for(lambda: odom_pub.get_subscription_count() >= 1, 60.0, "the controller's odometry reader matched")
        assert reference.alive() and controller.alive(), reference.text() + controller.text()
        # The controller is up and discovered, without a reader of reference: only the probe's is in the graph.
        assert probe.node.count_subscribers("/reference_gated") == 1
        assert "trajectory time 0" not in reference.text() and len(refs) == 0, "t = 0 without odometry"
        ticker = Ticker(0.02, publish_odom)
        wait_for(lambda: "trajectory time 0" in reference.text() or not reference.alive(), 60.0, "t = 0")
        wait_for(lambda: len(refs) > 0, 30.0, "the first reference at the foreign reader")
    finally:
        if ticker is not None:
            ticker.stop()
        codes = [reference.stop(), controller.stop()]
        probe.close()
    assert codes == [0, 0], reference.text() + controller.text()
    assert "odometry in: subscribed to /reference_gated" in controller.text()
    # t = 0 from any reference: its stamp less its trajectory time (start_time 0). Whether the probe gets
    # the very first one depends on when the reference discovered the probe's reader (nodes/gate.py).
    first = refs.items[0][1]
    origin = stamp_ns(first.header.stamp) - round(tau(first) * 1e9)
    assert origin > first_odom_ns[0], "t = 0 before the first odometry was sent"
