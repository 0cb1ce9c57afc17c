"""The lockstep stage of the controllers (nodes/lockstep.py, nodes/output.py)
through live node processes over real DDS: inputs joined by stamp in any
order, a resent step answered again with the same command, inputs at the
ends of the float range answered with finite commands, and a non-finite
input to the compensator a fault (one zero, then quiet), never NaN."""
from __future__ import annotations

import math

import pytest

rclpy = pytest.importorskip("rclpy", reason="the lockstep tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

from geometry_msgs.msg import TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from helpers.live import NodeProcess, probe_fixture, wait_for  # noqa: E402
from unicycle_control.core.geometry import h_from_base  # noqa: E402
from unicycle_control.core.kinematic import KinematicGains, kinematic_control  # noqa: E402
from unicycle_control.core.trajectory import RefSample  # noqa: E402
from unicycle_control.nodes.conversions import odom_to_msg, reference_to_msg, stamp_ns, twist_stamped  # noqa: E402

WAIT = 30.0  # [s]
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
REF = RefSample(0.5, 0.1, 0.05, 0.0, 0.0, 0.0)
STEP = 100_000_000  # [ns]


def law() -> tuple[float, float]:
    gains = KinematicGains()
    xh, yh = h_from_base(0.0, 0.0, 0.0, gains.a)
    return kinematic_control(gains, REF.xd, REF.yd, REF.vxd, REF.vyd, xh, yh, 0.0)


probe = probe_fixture("lockstep_probe")


def test_kinematic_controller_joins_by_stamp_resends_and_never_answers_nan(probe, tmp_path):
    odom_pub = probe.node.create_publisher(Odometry, "odom", RELIABLE)
    ref_pub = probe.node.create_publisher(MultiDOFJointTrajectory, "reference", RELIABLE)
    cmd = probe.record(TwistStamped, "cmd_vel", RELIABLE)
    node = NodeProcess("kinematic_controller", tmp_path / "kinematic_controller.log",
                       {"lockstep": True, "use_sim_time": True})

    def send(k: int, odom_x: float = 0.0, ref_x: float = REF.xd, reference_first: bool = False) -> None:
        odom = odom_to_msg(k * STEP, "odom", "base_link", odom_x, 0.0, 0.0, 0.0, 0.0)
        ref = reference_to_msg(k * STEP, "odom", 0.0, REF._replace(xd=ref_x))
        for pub, msg in ((ref_pub, ref), (odom_pub, odom)) if reference_first else ((odom_pub, odom), (ref_pub, ref)):
            pub.publish(msg)

    def answers(k: int) -> list[tuple[float, float]]:
        return [(m.twist.linear.x, m.twist.angular.z) for m in cmd.since(0.0) if stamp_ns(m.header.stamp) == k * STEP]

    try:
        wait_for(lambda: odom_pub.get_subscription_count() >= 1 and ref_pub.get_subscription_count() >= 1
                 and probe.node.count_publishers("cmd_vel") >= 1, WAIT, "the controller to connect")
        send(1, reference_first=True)
        wait_for(lambda: len(answers(1)) == 1, WAIT, "the answer to step 1")
        assert answers(1) == [pytest.approx(law(), abs=1e-15)]
        odom_pub.publish(odom_to_msg(1 * STEP, "odom", "base_link", 0.0, 0.0, 0.0, 0.0, 0.0))  # step 1 resent
        wait_for(lambda: len(answers(1)) == 2, WAIT, "the answer to the resent step 1")
        assert answers(1)[1] == answers(1)[0]
        send(2, odom_x=-1e308, ref_x=1e308)  # the tracking error overflows to inf
        wait_for(lambda: len(answers(2)) == 1, WAIT, "the answer to step 2")
        assert all(math.isfinite(v) for v in answers(2)[0]) and answers(2)[0] != (0.0, 0.0), answers(2)
        send(3)
        wait_for(lambda: len(answers(3)) == 1, WAIT, "the answer to step 3")
        assert answers(3) == [pytest.approx(law(), abs=1e-15)]
    finally:
        assert node.stop() == 0, node.text()
    assert "fault" not in node.text()


def test_pure_pursuit_holds_a_step_until_its_path_arrives(probe, tmp_path):
    """The plant waits for each step's command, so a step that comes before
    the latched reference_path is answered when the path comes, with the
    path's command (never a zero the offline run does not have)."""
    from nav_msgs.msg import Path
    from geometry_msgs.msg import PoseStamped

    from unicycle_control.core.laws import PurePursuitGains, PurePursuitTracker
    from unicycle_control.nodes.common import LATCHED

    odom_pub = probe.node.create_publisher(Odometry, "odom", RELIABLE)
    ref_pub = probe.node.create_publisher(MultiDOFJointTrajectory, "reference", RELIABLE)
    cmd = probe.record(TwistStamped, "cmd_vel", RELIABLE)
    node = NodeProcess("kinematic_controller", tmp_path / "kinematic_controller.log",
                       {"lockstep": True, "use_sim_time": True, "law": "pure_pursuit"})
    points = [(0.1 * i, 0.02 * i * i) for i in range(20)]
    try:
        wait_for(lambda: odom_pub.get_subscription_count() >= 1 and ref_pub.get_subscription_count() >= 1
                 and probe.node.count_publishers("cmd_vel") >= 1, WAIT, "the controller to connect")
        odom_pub.publish(odom_to_msg(STEP, "odom", "base_link", 0.0, 0.0, 0.0, 0.0, 0.0))
        ref_pub.publish(reference_to_msg(STEP, "odom", 0.0, REF))
        wait_for(lambda: "held until reference_path" in node.text(), WAIT, "the step to be held")
        assert cmd.since(0.0) == []
        path = Path()
        path.header.frame_id = "odom"
        for x, y in points:
            pose = PoseStamped()
            pose.header.frame_id = "odom"
            pose.pose.position.x, pose.pose.position.y = x, y
            path.poses.append(pose)
        path_pub = probe.node.create_publisher(Path, "reference_path", LATCHED)
        path_pub.publish(path)
        wait_for(lambda: len(cmd.since(0.0)) == 1, WAIT, "the held step's answer")
        m = cmd.since(0.0)[0]
        expected = PurePursuitTracker(PurePursuitGains(), points).command(
            STEP / 1e9, REF.xd, REF.yd, REF.vxd, REF.vyd, 0.0, 0.0, 0.0, 0.0)
        assert stamp_ns(m.header.stamp) == STEP
        assert (m.twist.linear.x, m.twist.angular.z) == pytest.approx(expected, abs=1e-15)
        assert expected[0] > 0.0
    finally:
        assert node.stop() == 0, node.text()


def test_compensator_answers_a_nan_desired_velocity_with_one_zero_then_nothing(probe, tmp_path):
    desired_pub = probe.node.create_publisher(TwistStamped, "cmd_vel_desired", RELIABLE)
    odom_pub = probe.node.create_publisher(Odometry, "odom", RELIABLE)
    cmd = probe.record(TwistStamped, "cmd_vel", RELIABLE)
    theta = probe.record(Float64MultiArray, "theta_hat", RELIABLE)
    node = NodeProcess("dynamic_compensator", tmp_path / "dynamic_compensator.log",
                       {"lockstep": True, "use_sim_time": True, "theta_source": "paper"})

    def send(k: int, ud: float, wd: float) -> None:
        desired_pub.publish(twist_stamped(k * STEP, "base_link", ud, wd))
        odom_pub.publish(odom_to_msg(k * STEP, "odom", "base_link", 0.0, 0.0, 0.0, 0.1, 0.05))

    def answers(k: int) -> list[tuple[float, float]]:
        return [(m.twist.linear.x, m.twist.angular.z) for m in cmd.since(0.0) if stamp_ns(m.header.stamp) == k * STEP]

    try:
        wait_for(lambda: desired_pub.get_subscription_count() >= 1 and odom_pub.get_subscription_count() >= 1
                 and probe.node.count_publishers("cmd_vel") >= 1, WAIT, "the compensator to connect")
        send(1, 0.3, 0.2)
        wait_for(lambda: len(answers(1)) == 1, WAIT, "the answer to step 1")
        send(2, math.nan, 0.2)  # a non-finite input: the core refuses it, the node faults
        wait_for(lambda: len(answers(2)) == 1, WAIT, "the answer to step 2")
        assert answers(2) == [(0.0, 0.0)]
        send(3, math.nan, 0.2)  # still faulty: quiet (the plant would wait)
        send(4, 0.3, 0.2)
        wait_for(lambda: len(answers(4)) == 1, WAIT, "the answer to step 4")
        assert answers(3) == [] and all(math.isfinite(v) for v in answers(4)[0])
        assert all(all(math.isfinite(v) for v in m.data) for m in theta.since(0.0))
    finally:
        assert node.stop() == 0, node.text()
    log = node.text()
    assert "fault:" in log and "nan" in log.lower() and "fault cleared: 2 non-finite command(s) withheld" in log


@pytest.mark.parametrize("plant, reference", [(3.0, 10.0), (10.0, 3.0)])
def test_hand_started_nodes_with_different_durations_say_so_at_step_0(tmp_path, plant, reference):
    """robot_sim and reference_trajectory started by hand with durations
    that differ: one line from the reference as soon as the first step
    comes, instead of a run that waits or runs on in silence."""
    lockstep = {"lockstep": True, "use_sim_time": True}
    sim = NodeProcess("robot_sim", tmp_path / "robot_sim.log", {**lockstep, "duration": plant, "model": "kinematic"})
    ref = NodeProcess("reference_trajectory", tmp_path / "reference.log", {**lockstep, "duration": reference})
    line = (f"robot_sim.duration ({plant:g} s) and reference_trajectory.duration ({reference:g} s) differ: "
            + (f"the plant stops at {plant:g} s" if plant < reference else f"the reference holds its last point from {reference:g} s"))
    try:
        wait_for(lambda: line in ref.text(), WAIT, "the reference to name the two durations")
    finally:
        assert ref.stop() == 0, ref.text()
        assert sim.stop() == 0, sim.text()
    assert [x for x in ref.text().splitlines() if "differ" in x][0].endswith(line + "; give both the same value")
