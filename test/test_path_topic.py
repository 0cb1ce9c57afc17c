"""``trajectory: path`` over real nodes in real time: a nav_msgs/Path on
/plan is followed, a path replaced mid-run continues without a jump and is
followed to its end, and a path in another frame stops the robot."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="the live graph needs rclpy")

from geometry_msgs.msg import PoseStamped, TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry, Path  # noqa: E402
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from helpers.live import NodeProcess, Probe, wait_for  # noqa: E402
from unicycle_control.core.geometry import h_from_base  # noqa: E402
from unicycle_control.nodes.conversions import odom_from_msg, reference_from_msg  # noqa: E402

PERIOD = 0.1  # [s]
FIRST = [(0.2, 0.0), (6.2, 0.0)]
SECOND = [(2.0, 0.0), (5.0, 0.0), (5.0, 1.5)]  # turns left while the robot is moving along FIRST
QUIET_WINDOW = 0.8  # [s] observation window after the bad path


def path_msg(points, frame="odom") -> Path:
    msg = Path()
    msg.header.frame_id = frame
    for x, y in points:
        pose = PoseStamped()
        pose.header.frame_id = frame
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        pose.pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


def test_a_path_replaced_mid_run_is_followed_without_a_jump_and_a_path_in_another_frame_stops(tmp_path):
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    probe = Probe("path_topic_probe")
    refs = probe.record(MultiDOFJointTrajectory, "reference", qos)
    truth = probe.record(Odometry, "ground_truth", qos)
    cmds = probe.record(TwistStamped, "cmd_vel", qos)
    shown = probe.record(Path, "reference_path", latched)
    plan = probe.node.create_publisher(Path, "/plan", qos)
    rt = {"lockstep": False, "use_sim_time": False, "period": PERIOD}
    nodes = [
        NodeProcess("reference_trajectory", tmp_path / "reference.log",
                    {**rt, "trajectory": "path", "duration": 0.0, "wait_for_subscribers": 2}, remap=[("path", "/plan")]),
        NodeProcess("kinematic_controller", tmp_path / "kinematic.log", rt),
        NodeProcess("robot_sim", tmp_path / "robot_sim.log", {**rt, "model": "kinematic", "duration": 0.0}),
    ]

    def h_now():
        last = truth.last()
        o = odom_from_msg(last)
        return h_from_base(o.xb, o.yb, o.psi, 0.2)

    try:
        # wait_for_subscribers 2: the reference starts once the controller and this probe listen.
        wait_for(lambda: plan.get_subscription_count() > 0 and len(truth) > 0, 60.0, "the graph")
        plan.publish(path_msg(FIRST))
        # As soon as the reference moves: the second path must arrive before the robot passes its corner
        # at x = 5 (4.7 m, 7.8 s at 0.6 m/s), however late this process sees the reference under load.
        wait_for(lambda: refs.last() is not None and reference_from_msg(refs.last())[1].xd > 0.3, 60.0,
                 "the reference moving along the first path")
        plan.publish(path_msg(SECOND))
        wait_for(lambda: math.dist(h_now(), SECOND[-1]) < 0.05, 90.0, "the robot at the end of the second path")
        shown_end = shown.last().poses[-1].pose.position
        assert math.dist((shown_end.x, shown_end.y), SECOND[-1]) < 1e-6, "reference_path shows the new path"
        plan.publish(path_msg([(5.0, 1.5), (6.0, 1.5)], frame="map"))
        wait_for(lambda: "path in frame 'map'" in nodes[0].text(), 30.0, "the refusal of the path in frame map")
        t_bad = time.monotonic()
        wait_for(lambda: "stopped" in nodes[1].text(), 30.0, "the controller stopping")
        time.sleep(QUIET_WINDOW)  # an observation window, not a synchronisation
        assert not refs.since(t_bad + 0.2), "no reference after the refused path"
        assert all(n.alive() for n in nodes), [n.text() for n in nodes]
    finally:
        codes = [n.stop() for n in nodes]
        probe.close()
    assert codes == [0, 0, 0], [n.text() for n in nodes]
    assert nodes[0].text().count("path in frame 'map'") == 1, "one line"
    last_cmd = cmds.last().twist
    assert (last_cmd.linear.x, last_cmd.angular.z) == (0.0, 0.0), "the robot is left stopped"

    samples = sorted(reference_from_msg(m) for _, m in refs.items)
    stamps = np.array([s for s, _ in samples]) / 1e9
    ref = np.array([[r.xd, r.yd, r.vxd, r.vyd] for _, r in samples])
    dt = np.diff(stamps)
    assert (dt > 0).all()
    step = np.hypot(*np.diff(ref[:, :2], axis=0).T)
    dv = np.hypot(*np.diff(ref[:, 2:], axis=0).T)
    # Within the limits (0.6 m/s, |dv/dt| <= sqrt(0.24^2 + (1.4 * 0.6)^2) ~ 0.9 m/s^2), nothing more:
    # a jump onto the new path would move the velocity by ~0.6 m/s in one step.
    assert (step <= 0.75 * dt * 1.05 + 1e-3).all(), step.max()
    assert (dv <= 0.95 * dt * 1.5 + 1e-3).all(), dv.max()
    assert ref[:, 1].max() > 1.4 and ref[:, 0].max() < 5.3, "the reference turned onto the new path"


def test_a_bad_waypoints_file_ends_the_node_with_one_line_and_status_2(tmp_path):
    bad = tmp_path / "one.csv"
    bad.write_text("x,y\n0,0\n")
    node = NodeProcess("reference_trajectory", tmp_path / "reference.log",
                       {"trajectory": "waypoints", "waypoints": str(bad)})
    wait_for(lambda: not node.alive(), 60.0, "the node to refuse the file")
    assert node.stop() == 2
    lines = [line for line in node.text().splitlines() if line.strip()]
    assert lines == [f"reference_trajectory: error: {bad}: need at least two points, got 1"], lines
