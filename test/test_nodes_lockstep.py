"""The lockstep stage of the controllers (nodes/lockstep.py, nodes/output.py)
through a live kinematic_controller process over real DDS: inputs joined by
stamp in any order, a resent step answered again with the same command,
and a step whose inputs make the law non-finite answered with a finite
command (a zero: the fault), never NaN."""
from __future__ import annotations

import math

import pytest

rclpy = pytest.importorskip("rclpy", reason="the lockstep tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

from geometry_msgs.msg import TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from helpers.live import NodeProcess, Probe, wait_for  # noqa: E402
from unicycle_control.core.geometry import h_from_base  # noqa: E402
from unicycle_control.core.kinematic import KinematicGains, kinematic_control  # noqa: E402
from unicycle_control.core.trajectory import RefSample  # noqa: E402
from unicycle_control.nodes.conversions import odom_to_msg, reference_to_msg, stamp_ns  # noqa: E402

WAIT = 30.0  # [s]
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
REF = RefSample(0.5, 0.1, 0.05, 0.0, 0.0, 0.0)
STEP = 100_000_000  # [ns]


def law() -> tuple[float, float]:
    gains = KinematicGains()
    xh, yh = h_from_base(0.0, 0.0, 0.0, gains.a)
    return kinematic_control(gains, REF.xd, REF.yd, REF.vxd, REF.vyd, xh, yh, 0.0)


@pytest.fixture
def probe():
    p = Probe("lockstep_probe")
    yield p
    p.close()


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
        send(2, odom_x=-1e308, ref_x=1e308)  # eq. 7 overflows unless the core bounds it
        wait_for(lambda: len(answers(2)) == 1, WAIT, "the answer to step 2")
        assert all(math.isfinite(v) for v in answers(2)[0]), answers(2)
        send(3)
        wait_for(lambda: len(answers(3)) == 1, WAIT, "the answer to step 3")
        assert answers(3) == [pytest.approx(law(), abs=1e-15)]
    finally:
        assert node.stop() == 0, node.text()
    if answers(2)[0] == (0.0, 0.0):
        assert "fault:" in node.text() and "fault cleared" in node.text()
