"""Message conversions between the ROS interfaces (docs/interfaces.md) and the
core's plain floats. No control math here."""
from __future__ import annotations

import math
from typing import NamedTuple

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Transform, Twist, TwistStamped
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from ..core.geometry import quaternion_is_unit, quaternion_to_yaw, seconds_to_ns, yaw_to_quaternion
from ..core.trajectory import RefSample


def stamp_ns(stamp: Time) -> int:
    """Integer nanoseconds of a header stamp."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_stamp(ns: int) -> Time:
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


class OdomState(NamedTuple):
    """Pose of base_link (point B) and body twist from an Odometry message."""

    stamp_ns: int
    xb: float  # [m]
    yb: float  # [m]
    psi: float  # [rad]
    u: float  # [m/s]
    w: float  # [rad/s]


class InvalidMessage(ValueError):
    """A message with NaN/inf or an invalid quaternion."""


def odom_state(stamp: int, x: float, y: float, qx: float, qy: float, qz: float, qw: float, u: float,
               w: float) -> OdomState:
    """The OdomState of an odometry's numbers (stamp [ns], pose position x y,
    orientation, twist linear.x and angular.z), however they were read
    (:func:`odom_from_msg`, or from the CDR bytes, nodes/view_cdr.py); raise
    InvalidMessage for non-finite values or a quaternion that is not unit."""
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(u) and math.isfinite(w)):
        raise InvalidMessage("odometry holds NaN or inf")
    if not quaternion_is_unit(qx, qy, qz, qw):
        raise InvalidMessage(f"odometry orientation is not a unit quaternion ({qx}, {qy}, {qz}, {qw})")
    return OdomState(stamp, x, y, quaternion_to_yaw(qx, qy, qz, qw), u, w)


def odom_from_msg(msg: Odometry) -> OdomState:
    """Decode odometry; raise InvalidMessage for non-finite values or a
    quaternion that is not unit (:func:`odom_state`)."""
    p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
    return odom_state(stamp_ns(msg.header.stamp), p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.angular.z)


def odom_to_msg(stamp: int, frame_id: str, child_frame_id: str, xb: float, yb: float, psi: float, u: float, w: float,
                msg: Odometry | None = None) -> Odometry:
    """The Odometry of a base pose and twist; ``msg``: a message to fill in
    place (a publisher's own, reused each step: an Odometry costs as much to
    build as to publish)."""
    msg = Odometry() if msg is None else msg
    stamp_msg = msg.header.stamp
    stamp_msg.sec, stamp_msg.nanosec = divmod(stamp, 1_000_000_000)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = xb
    msg.pose.pose.position.y = yb
    qx, qy, qz, qw = yaw_to_quaternion(psi)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    msg.twist.twist.linear.x = u
    msg.twist.twist.angular.z = w
    return msg


def reference_to_msg(stamp: int, frame_id: str, tau: float, ref: RefSample) -> MultiDOFJointTrajectory:
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.joint_names = ["h"]
    point = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x, tf.translation.y = ref.xd, ref.yd
    tf.rotation.w = 1.0
    vel, acc = Twist(), Twist()
    vel.linear.x, vel.linear.y = ref.vxd, ref.vyd
    acc.linear.x, acc.linear.y = ref.axd, ref.ayd
    point.transforms, point.velocities, point.accelerations = [tf], [vel], [acc]
    tau_ns = max(0, seconds_to_ns(tau))
    point.time_from_start = Duration(sec=tau_ns // 1_000_000_000, nanosec=tau_ns % 1_000_000_000)
    msg.points = [point]
    return msg


def reference_sample(stamp: int, ref: RefSample) -> tuple[int, RefSample]:
    """(stamp [ns], ref) of a reference's numbers, however they were read
    (:func:`reference_from_msg`, or from the CDR bytes, nodes/view_cdr.py);
    InvalidMessage if any is NaN or inf."""
    if not all(math.isfinite(v) for v in ref):
        raise InvalidMessage("reference holds NaN or inf")
    return stamp, ref


def reference_from_msg(msg: MultiDOFJointTrajectory) -> tuple[int, RefSample]:
    """(stamp [ns], reference sample); InvalidMessage if it has no usable point (:func:`reference_sample`)."""
    if not msg.points or not msg.points[0].transforms:
        raise InvalidMessage("reference has no point with a transform")
    point = msg.points[0]
    tr = point.transforms[0].translation
    vel = point.velocities[0].linear if point.velocities else None
    acc = point.accelerations[0].linear if point.accelerations else None
    ref = RefSample(tr.x, tr.y, vel.x if vel else 0.0, vel.y if vel else 0.0, acc.x if acc else 0.0, acc.y if acc else 0.0)
    return reference_sample(stamp_ns(msg.header.stamp), ref)


def twist_stamped(stamp: int, frame_id: str, u: float, w: float) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = ns_stamp(stamp)
    msg.header.frame_id = frame_id
    msg.twist.linear.x = u
    msg.twist.angular.z = w
    return msg


def twist(u: float, w: float) -> Twist:
    msg = Twist()
    msg.linear.x = u
    msg.angular.z = w
    return msg
