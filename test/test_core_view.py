"""The view's math (core/view.py): the outline, the trails, the stretch of
the path ahead and the error; the Path bytes the view writes itself, the
lockstep chain's messages written from templates, and the inputs the view
and the lockstep nodes read from their bytes (nodes/view_cdr.py) against rclpy's own serialization and the conversions'
checks; its lowered priority."""
from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from unicycle_control.core.view import Footprint, PathAhead, Trail, heading_along, point_h, tracking_error


def test_the_outline_is_closed_and_its_nose_points_ahead():
    outline = Footprint(0.4, 0.3, 0.05).outline()
    assert np.array_equal(outline[0], outline[-1])
    assert outline[:, 0].max() == pytest.approx(0.05 + 0.2 + 0.25 * 0.15)
    assert outline[:, 1].min() == pytest.approx(-0.15) and outline[:, 1].max() == pytest.approx(0.15)


def test_a_trail_keeps_a_spaced_bounded_window_oldest_first():
    trail = Trail(length=5, spacing=0.099)
    assert trail.add(0, 0.0, 0.0, 0.0)
    assert not trail.add(1, 0.05, 0.0, 0.0)  # too close to the last one kept
    for k in range(2, 40):
        trail.add(k, 0.1 * k, 0.0, 0.0)
    assert len(trail) == 5
    assert trail.poses[:, 0] == pytest.approx([3.5, 3.6, 3.7, 3.8, 3.9])
    assert list(trail.stamps) == [35, 36, 37, 38, 39]


def test_the_path_ahead_follows_a_figure_eight_through_its_crossing():
    t = np.linspace(0.0, 2 * math.pi, 400, endpoint=False)
    points = np.column_stack([np.sin(t), np.sin(t) * np.cos(t)])  # crosses itself at the origin
    ahead = PathAhead(length=30, search=20)
    ahead.set_path(points)
    seen = []
    for k in range(0, 400, 5):
        ahead.update(*points[k])
        seen.append(ahead.index)
    assert seen == sorted(seen) and seen[-1] == 395  # never jumps back at the crossing
    assert len(ahead.window()) == 5
    ahead.set_path(points[:10])
    assert ahead.index == 0


def test_error_heading_and_point_h():
    assert tracking_error(1.0, 1.0, 4.0, 5.0) == (3.0, 4.0, 5.0)
    assert heading_along(np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 1.0]])) == pytest.approx([math.pi / 2, 0.0, 0.0])
    assert point_h(1.0, 2.0, math.pi / 2, 0.2) == pytest.approx((1.0, 2.2))


@pytest.mark.parametrize("frame", ["odom", "map", "w", "world_frame"])
@pytest.mark.parametrize("count", [0, 1, 2, 7])
def test_path_bytes_deserialize_as_the_path(frame, count):
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message

    from unicycle_control.nodes.view_cdr import PathEncoder

    rng = np.random.default_rng(count)
    poses, stamps = rng.normal(size=(count, 3)), rng.integers(0, 10**12, count)
    msg = deserialize_message(PathEncoder(frame).encode(12_345_678_901, poses, stamps), Path)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id) == (12, 345_678_901, frame)
    assert len(msg.poses) == count
    for ps, (x, y, psi), stamp in zip(msg.poses, poses, stamps):
        q = ps.pose.orientation
        assert ps.header.frame_id == frame
        assert ps.header.stamp.sec * 10**9 + ps.header.stamp.nanosec == stamp
        assert (ps.pose.position.x, ps.pose.position.y, ps.pose.position.z) == (x, y, 0.0)
        assert (q.x, q.y) == (0.0, 0.0) and math.atan2(q.z, q.w) * 2 == pytest.approx(math.atan2(math.sin(psi), math.cos(psi)))


def test_a_template_writes_the_numbers_where_rclpy_reads_them():
    from geometry_msgs.msg import Point
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import Marker, MarkerArray

    from unicycle_control.nodes.view_cdr import Template

    msg = MarkerArray(markers=[Marker(ns="robot", id=i, points=[Point(x=1.0)] * i) for i in range(3)])
    # sec and nanosec, x and y lie side by side (each pair written at once), w apart
    fields = [f"markers[{i}].{f}" for i in range(3) for f in ("header.stamp.sec", "header.stamp.nanosec",
                                                              "pose.position.x", "pose.position.y",
                                                              "pose.orientation.w")]
    template = Template(msg, fields)
    values = [v for i in range(3) for v in (10 + i, 20 + i, 0.5 * i, 7.0 + i, -1.0 - i)]
    for _ in range(2):  # the second message over the first one's bytes
        back = deserialize_message(template.bytes(*values), MarkerArray)
        for i, m in enumerate(back.markers):
            assert (m.header.stamp.sec, m.header.stamp.nanosec, m.pose.position.x, m.pose.position.y,
                    m.pose.orientation.w) == tuple(values[5 * i:5 * i + 5])
            assert (m.ns, m.id, len(m.points)) == ("robot", i, i)
        values = [v + 1 for v in values]


@pytest.mark.parametrize("frames", [("odom", "base_link"), ("o", "b"), ("map_frame", "base_footprint_x")])
@pytest.mark.parametrize("count", [0, 1, 5])
def test_the_path_read_from_its_bytes_is_rclpys(frames, count):
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Path
    from rclpy.serialization import serialize_message

    from unicycle_control.nodes.view_cdr import path_numbers

    msg = Path()
    msg.header.frame_id, msg.header.stamp.sec, msg.header.stamp.nanosec = frames[0], 3, 45
    for i in range(count):  # frame ids of every length, so that every alignment of the poses occurs
        ps = PoseStamped()
        ps.header.frame_id = frames[i % 2] * (i + 1)
        ps.pose.position.x, ps.pose.position.y, ps.pose.orientation.w = 0.5 * i, -1.0 - i, 1.0
        msg.poses.append(ps)
    stamp, points = path_numbers(serialize_message(msg))
    assert stamp == 3_000_000_045
    assert points.shape == (count, 2)
    assert points.tolist() == [[p.pose.position.x, p.pose.position.y] for p in msg.poses]


@pytest.mark.parametrize("frames", [("odom", "base_link"), ("o", "b"), ("map_frame", "base_footprint_x")])
def test_the_inputs_read_from_their_bytes_are_rclpys(frames):
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    from unicycle_control.core.trajectory import RefSample
    from unicycle_control.nodes.conversions import odom_to_msg, reference_from_msg, reference_to_msg, twist_stamped
    from unicycle_control.nodes.view_cdr import odom_numbers, reference_numbers, twist_stamped_numbers

    odom = odom_to_msg(12_000_000_345, *frames, 1.5, -2.25, 0.7, 0.31, -0.12, msg=Odometry())
    odom.pose.covariance[0] = odom.twist.covariance[35] = 9.0  # the covariances lie between pose and twist
    stamp, pose, u, w = odom_numbers(serialize_message(odom))
    o = odom.pose.pose
    assert (stamp, u, w) == (12_000_000_345, 0.31, -0.12)
    assert pose == (o.position.x, o.position.y, 0.0, o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w)
    ref = reference_to_msg(7, frames[0], 0.5, RefSample(3.0, -4.0, 1.0, 2.0, 0.5, -0.25))
    ref.joint_names = ["h", frames[1]]
    assert reference_numbers(serialize_message(ref)) == reference_from_msg(ref) == (7, (3.0, -4.0, 1.0, 2.0, 0.5, -0.25))
    point = ref.points[0]
    for empty in ("accelerations", "velocities", "accelerations"):  # a sample without them reads 0 there
        setattr(point, empty, [])
        assert reference_numbers(serialize_message(ref)) == reference_from_msg(ref)
    point.transforms = []
    with pytest.raises(ValueError):
        reference_numbers(serialize_message(ref))
    ref.points = []
    with pytest.raises(ValueError):
        reference_numbers(serialize_message(ref))
    twist = twist_stamped(12_000_000_345, frames[1], 0.31, -0.12)
    twist.twist.linear.y, twist.twist.angular.x = 5.0, 6.0  # neither is read
    assert twist_stamped_numbers(serialize_message(twist)) == (12_000_000_345, 0.31, -0.12)


def test_the_inputs_read_from_their_bytes_pass_the_checks_of_every_nodes_conversions():
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    from unicycle_control.core.trajectory import RefSample
    from unicycle_control.nodes.conversions import (InvalidMessage, odom_from_msg, odom_to_msg, reference_from_msg,
                                                    reference_to_msg, twist_stamped)
    from unicycle_control.nodes.view_cdr import odom_from_cdr, odom_input_from_cdr, reference_from_cdr, twist_stamped_from_cdr

    odom = odom_to_msg(5, "odom", "base_link", 1.0, 2.0, 0.3, 0.4, -0.5, msg=Odometry())
    assert odom_from_cdr(serialize_message(odom)) == odom_from_msg(odom)
    assert odom_input_from_cdr(serialize_message(odom)) == (odom_from_msg(odom), "base_link")
    odom.child_frame_id = ""
    assert odom_input_from_cdr(serialize_message(odom)) == (odom_from_msg(odom), "")
    ref = reference_to_msg(7, "odom", 0.0, RefSample(3.0, 4.0, 1.0, -1.0, 0.5, 2.0))
    assert reference_from_cdr(serialize_message(ref)) == reference_from_msg(ref)
    with pytest.raises(InvalidMessage):  # cut short
        odom_input_from_cdr(serialize_message(odom)[:60])
    with pytest.raises(InvalidMessage):
        twist_stamped_from_cdr(serialize_message(twist_stamped(5, "base_link", 0.1, 0.2))[:30])
    bad = []
    for field, value in (("x", math.nan), ("u", math.inf), ("qw", 0.5)):
        msg = odom_to_msg(5, "odom", "base_link", 1.0, 2.0, 0.3, 0.4, -0.5, msg=Odometry())
        if field == "x":
            msg.pose.pose.position.x = value
        elif field == "u":
            msg.twist.twist.linear.x = value
        else:
            msg.pose.pose.orientation.w = value
        bad.append(msg)
    for msg in bad:
        for read in (lambda: odom_from_msg(msg), lambda: odom_from_cdr(serialize_message(msg))):
            with pytest.raises(InvalidMessage):
                read()
    with pytest.raises(InvalidMessage):
        reference_from_cdr(serialize_message(reference_to_msg(7, "odom", 0.0, RefSample(math.nan, 4.0, 0, 0, 0, 0))))



@pytest.mark.parametrize("frames", [("odom", "base_link"), ("o", "b"), ("map_frame", "base_footprint_x")])
def test_the_lockstep_messages_written_from_templates_are_the_conversions(frames):
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from unicycle_control.core.trajectory import RefSample
    from unicycle_control.nodes.conversions import odom_to_msg, reference_to_msg, twist_stamped
    from unicycle_control.nodes.dynamic_compensator import theta_msg
    from unicycle_control.nodes.view_cdr import OdometryEncoder, ReferenceEncoder, Template, TwistStampedEncoder

    odom, twist, reference = OdometryEncoder(), TwistStampedEncoder(), ReferenceEncoder()
    for stamp, x, psi in ((0, 0.0, 0.0), (12_345_678_901, -2.5, 2.9), (200_000_000_000, 1e-300, -math.pi)):
        assert deserialize_message(odom.encode(stamp, *frames, x, 0.75, psi, 0.3, -0.7), Odometry) \
            == odom_to_msg(stamp, *frames, x, 0.75, psi, 0.3, -0.7)
        assert deserialize_message(twist.encode(stamp, frames[1], x, -0.2), TwistStamped) \
            == twist_stamped(stamp, frames[1], x, -0.2)
        for tau in (-1.0, 0.0, 123.456789):
            ref = RefSample(x, -2.0, 0.3, 0.4, -0.01, psi)
            assert deserialize_message(reference.encode(stamp, frames[0], tau, ref), MultiDOFJointTrajectory) \
                == reference_to_msg(stamp, frames[0], tau, ref)
    theta = Template(theta_msg([0.0] * 6), [f"data[{i}]" for i in range(6)])
    values = np.array([0.1, 0.2, -3.0, 4e-9, 1e3, 0.5])
    assert deserialize_message(theta.bytes(*values), Float64MultiArray) == theta_msg(values)
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = 7, 100
    assert deserialize_message(Template(Clock(), ["clock.sec", "clock.nanosec"]).bytes(7, 100), Clock) == clock

@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="niceness per thread is Linux's")
def test_lowering_the_priority_reaches_every_thread_and_never_raises_it():
    import subprocess

    # in a process of its own: niceness cannot be lowered back
    code = """if True:
        import os, threading
        from unicycle_control.nodes.view_publisher import lower_priority
        started, stop = threading.Event(), threading.Event()
        def other():
            started.set(); stop.wait()
        t = threading.Thread(target=other); t.start(); started.wait()
        lower_priority(5)
        os.setpriority(os.PRIO_PROCESS, t.native_id, 12)
        lower_priority(7)  # 12 stays 12, 5 becomes 7
        print(os.getpriority(os.PRIO_PROCESS, threading.get_native_id()), os.getpriority(os.PRIO_PROCESS, t.native_id))
        stop.set(); t.join()
    """
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True).stdout
    assert out.split() == ["7", "12"]
