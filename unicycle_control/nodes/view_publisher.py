"""``view_publisher``: what a viewer (Foxglove, RViz) draws of a run, on topics.

Subscribes ``ground_truth``, ``odom``, ``reference`` and ``reference_path``
(latched); publishes, all in ``frame_id`` (the odom frame):

* ``view/markers`` (visualization_msgs/MarkerArray): the footprint of the
  base at the true pose (``robot/0``) and at the odometry's (``robot/1``),
  point h (``robot/2``) and its reference (``robot/3``);
* ``view/reference_ahead`` (nav_msgs/Path): ``ahead_length`` points of
  ``reference_path`` from the one nearest the present reference on;
* ``view/trail_truth``, ``view/trail_odom`` (nav_msgs/Path): the last
  ``trail_length`` positions of h, true and measured;
* ``view/error`` (geometry_msgs/Vector3Stamped): x, y = h_d - h, z = the
  distance |h_d - h|;
* ``view/limits`` (geometry_msgs/TwistStamped): ``u_max``, ``w_max``, so
  that a plot draws them beside u and w;
* ``/tf`` (tf2_msgs/TFMessage, odom -> base_link from ``odom``) when
  tf2_msgs is installed (a ROS install; no PyPI wheel has it) and
  ``publish_tf`` is on.

The markers, the error and /tf go with every view; the three paths and the
limits every ``path_period`` (by the stamps): a path is hundreds of poses
(sent with every step they made a 200 s bag thirty times its size), the
limits are constants, and every message of a view costs CPU in this node
and in each reader (the recorder), beside the control loop's processes.

Lockstep: a view of the first step of each ``lockstep_view_period`` of
the stamps (simulated time), made when the step's three stamped inputs have come (and, from the
first step on, reference_path), stamped with the step; until each view
topic has ``wait_for_subscribers`` matched, the views are queued, so a
recorder gets every one. A lockstep run goes tens of times faster than
real time: a view of every step would be hundreds a second of wall time,
more than a viewer shows, and each costs CPU the run's processes share.
The inputs of a step that gets no view are dropped by their stamp, read
from their bytes, undecoded, and the node takes its inputs in batches
(every input queued on the three subscriptions in one callback, then a
pause of TAKE_PAUSE), as the recorder does: a wake-up per message would
cost more than the view. Real time: every ``view_period`` of wall time, from the latest
inputs, from the first tick at which those subscribers are matched. The
node is an observer: nothing of the control loop waits for it, and a run
without it computes the same.

The math (outline, trails, the stretch ahead, the error) is core/view.py's;
the inputs are read from their CDR bytes and the messages go out as CDR
bytes written from arrays and templates (nodes/view_cdr.py).
"""
from __future__ import annotations

import os
import time
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import Point, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry, Path
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import Marker, MarkerArray

from ..core.geometry import yaw_to_quaternion
from ..core.view import Footprint, PathAhead, Trail, heading_along, point_h, tracking_error
from .common import LATCHED, RELIABLE_DEEP, ParameterizedNode, run
from .conversions import InvalidMessage
from .gate import SubscriberGate, when_open
from .lockstep import StampJoin
from .view_cdr import PathEncoder, Template, odom_from_cdr, path_from_cdr, reference_from_cdr, stamp_of_cdr

try:  # a ROS install has it; the PyPI message wheels do not
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the install
    TFMessage = None

TAKE_PAUSE = 0.03  # [s] lockstep: the pause after each callback (a viewer's 30 Hz); what arrives meanwhile is taken at once

#: (r, g, b, a) of the markers: true footprint, measured footprint, h, reference
COLOURS = ((0.1, 0.4, 0.9, 1.0), (0.9, 0.5, 0.1, 0.8), (0.1, 0.4, 0.9, 1.0), (0.9, 0.1, 0.1, 1.0))


class ViewPublisher(ParameterizedNode):
    TABLE = "view_publisher"
    READ_ONLY = frozenset({"lockstep", "frame_id", "base_frame_id", "trail_length", "ahead_length", "publish_tf",
                           "nice"})

    def __init__(self) -> None:
        super().__init__()
        p = self.p
        self._paths = PathEncoder(p["frame_id"])
        self._trails = (Trail(p["trail_length"], p["trail_spacing"]), Trail(p["trail_length"], p["trail_spacing"]))
        self._ahead = PathAhead(p["ahead_length"])
        self._have_path = False
        self._view_ns = round(p["lockstep_view_period"] * 1e9)  # [ns] lockstep: a view per this long of the stamps
        self._before: list[int | None] = [None, None, None]  # lockstep: each topic's previous stamp [ns]
        self._last_paths: int | None = None  # [ns] stamp of the last paths sent
        self.last_input = time.monotonic()  # [s] monotonic time of the last input (lockstep)
        self._ahead_records = self._paths.records(np.zeros((0, 3)), 0)
        # each marker's stamp and position, and the heading of the footprints and h (h_d has none: w = 1)
        self._marker_bytes = Template(self._make_markers(), [
            f"markers[{i}].{field}" for i in range(len(COLOURS)) for field in (
                "header.stamp.sec", "header.stamp.nanosec", "pose.position.x", "pose.position.y",
                "pose.orientation.z", "pose.orientation.w")[:4 if i == 3 else 6]])
        error, limits = Vector3Stamped(), TwistStamped()
        error.header.frame_id = limits.header.frame_id = p["frame_id"]
        self._error_bytes = Template(error, ["header.stamp.sec", "header.stamp.nanosec", "vector.x", "vector.y",
                                             "vector.z"])
        self._limit_bytes = Template(limits, ["header.stamp.sec", "header.stamp.nanosec", "twist.linear.x",
                                              "twist.angular.z"])
        self.pub_markers = self.create_publisher(MarkerArray, "view/markers", RELIABLE_DEEP)
        self.pub_ahead = self.create_publisher(Path, "view/reference_ahead", RELIABLE_DEEP)
        self.pub_trail_truth = self.create_publisher(Path, "view/trail_truth", RELIABLE_DEEP)
        self.pub_trail_odom = self.create_publisher(Path, "view/trail_odom", RELIABLE_DEEP)
        self.pub_error = self.create_publisher(Vector3Stamped, "view/error", RELIABLE_DEEP)
        self.pub_limits = self.create_publisher(TwistStamped, "view/limits", RELIABLE_DEEP)
        pubs = [self.pub_markers, self.pub_ahead, self.pub_trail_truth, self.pub_trail_odom, self.pub_error,
                self.pub_limits]
        self.pub_tf = None
        if TFMessage is not None and p["publish_tf"]:
            self.pub_tf = self.create_publisher(TFMessage, "/tf", RELIABLE_DEEP)
        self._gate = SubscriberGate(self, [(pub, p["wait_for_subscribers"]) for pub in pubs], p["run_nodes"])
        self._queue: list[tuple[Any, bytes]] = []  # lockstep: (publisher, CDR) held until the gate opens
        self._waiting: list[tuple[int, Any, Any, Any]] = []  # lockstep: steps before reference_path came
        self._latest: list[Any] = [None, None, None]  # real time: ground truth, odometry, reference
        self.create_subscription(Path, "reference_path", self._on_path, LATCHED, raw=True)
        if p["lockstep"]:
            self._join = StampJoin(self._on_step, lambda: None, inputs=3)
            self._subs = [self.create_subscription(kind, topic, lambda m, i=i: self._take(i, m), RELIABLE_DEEP, raw=True)
                          for i, (kind, topic) in enumerate(((Odometry, "ground_truth"), (Odometry, "odom"),
                                                             (MultiDOFJointTrajectory, "reference")))]
            when_open(self, self._gate, self._flush)
            every = p["lockstep_view_period"]
            self.get_logger().info(f"lockstep: a view every {every:g} s by the stamps" if every > 0 else
                                   "lockstep: a view of every step")
            self.get_logger().info(f"lockstep: the views held until {self._gate.describe()} (matched)")
        else:
            self.create_subscription(Odometry, "ground_truth", lambda m: self._keep(0, m), RELIABLE_DEEP, raw=True)
            self.create_subscription(Odometry, "odom", lambda m: self._keep(1, m), RELIABLE_DEEP, raw=True)
            self.create_subscription(MultiDOFJointTrajectory, "reference", lambda m: self._keep(2, m), RELIABLE_DEEP,
                                     raw=True)
            self.create_timer(p["view_period"], self._on_timer)
            self.get_logger().info(f"real time: a view every {p['view_period']:g} s")
        self.views = 0  # views made so far
        lower_priority(p["nice"])  # every thread there is now; the ones started later inherit it

    # -- inputs -------------------------------------------------------------------------
    @staticmethod
    def _decode(which: int, data: bytes):
        """(stamp, RefSample) of a reference or the OdomState of an odometry,
        from its CDR (raw subscriptions); InvalidMessage for what every node's
        conversions reject (non-finite numbers, a quaternion that is not unit)."""
        return reference_from_cdr(data) if which == 2 else odom_from_cdr(data)

    def _take(self, which: int, data: bytes) -> None:
        """Lockstep: offer ``data`` and every input already queued on the
        three subscriptions (the module docstring: taken in batches; a step's
        view needs all three, so one wake-up takes them all)."""
        self._offer(which, data)
        for i, sub in enumerate(self._subs):
            take, kind = sub.handle.take_message, sub.msg_type
            while (item := take(kind, True)) is not None:
                self._offer(i, item[0])

    def _offer(self, which: int, msg: bytes) -> None:
        self.last_input = time.monotonic()
        value = None
        try:
            stamp = stamp_of_cdr(msg)  # a step that gets no view needs no decoding
            if stamp is None:
                value = self._decode(which, msg)
                stamp = value[0] if which == 2 else value.stamp_ns
            if not self._due(which, stamp):
                return
            if value is None:
                value = self._decode(which, msg)
        except InvalidMessage as exc:
            self.get_logger().warning(f"input rejected: {exc}", throttle_duration_sec=1.0)
            return
        self._join.offer(which, stamp, value)

    def _due(self, which: int, stamp: int) -> bool:
        """Lockstep: whether the step stamped ``stamp`` [ns] gets a view: the
        first step of each ``lockstep_view_period`` by the stamps (the first
        input, and each whose stamp is in a later period than the one before
        on its topic). A function of the stamps alone: the three topics carry
        the same steps, so they choose the same ones, and a step missing on
        one topic shifts only the view of that period."""
        period = self._view_ns
        if period <= 0:
            return True
        before, self._before[which] = self._before[which], stamp
        return before is None or stamp // period != before // period

    def _keep(self, which: int, msg: Any) -> None:
        try:
            self._latest[which] = self._decode(which, msg)
        except InvalidMessage as exc:
            self.get_logger().warning(f"input rejected: {exc}", throttle_duration_sec=1.0)

    def _on_path(self, data: bytes) -> None:
        stamp, points = path_from_cdr(data)
        self._ahead.set_path(points)
        self._ahead_records = self._paths.records(np.column_stack([points, heading_along(points)]), stamp)
        self._have_path = True
        waiting, self._waiting = self._waiting, []
        for step in waiting:
            self._view(*step)

    def _on_step(self, stamp: int, truth, odom, reference) -> None:
        if not self._have_path:
            self._waiting.append((stamp, truth, odom, reference))  # the first steps wait for reference_path
            return
        self._view(stamp, truth, odom, reference)

    def _on_timer(self) -> None:
        truth, odom, reference = self._latest
        if truth is None or odom is None or reference is None:
            return
        self._view(self.get_clock().now().nanoseconds, truth, odom, reference)

    # -- the view of one step ---------------------------------------------------------
    def _view(self, stamp: int, truth, odom, reference) -> None:
        p = self.p
        self.views += 1
        a = p["a"]
        ref = reference[1]
        xh, yh = point_h(truth.xb, truth.yb, truth.psi, a)
        xo, yo = point_h(odom.xb, odom.yb, odom.psi, a)
        self._trails[0].add(stamp, xh, yh, truth.psi)
        self._trails[1].add(stamp, xo, yo, odom.psi)
        self._ahead.update(ref.xd, ref.yd)
        sec, nsec = divmod(stamp, 1_000_000_000)
        _, _, tz, tw = yaw_to_quaternion(truth.psi)
        _, _, oz, ow = yaw_to_quaternion(odom.psi)
        ex, ey, dist = tracking_error(xh, yh, ref.xd, ref.yd)
        out = [(self.pub_markers, self._marker_bytes.bytes(sec, nsec, truth.xb, truth.yb, tz, tw,
                                                           sec, nsec, odom.xb, odom.yb, oz, ow,
                                                           sec, nsec, xh, yh, tz, tw,
                                                           sec, nsec, ref.xd, ref.yd)),
               (self.pub_error, self._error_bytes.bytes(sec, nsec, ex, ey, dist))]
        if self._last_paths is None or stamp - self._last_paths >= round(p["path_period"] * 1e9):
            self._last_paths = stamp
            start = self._ahead.index
            paths = self._paths
            out += [(self.pub_limits, self._limit_bytes.bytes(sec, nsec, p["u_max"], p["w_max"])),
                    (self.pub_ahead, paths.message(stamp, self._ahead_records[start:start + p["ahead_length"]]))]
            out += [(pub, paths.message(stamp, paths.records(trail.poses, trail.stamps)))
                    for pub, trail in zip((self.pub_trail_truth, self.pub_trail_odom), self._trails)]
        if self.pub_tf is not None:
            from rclpy.serialization import serialize_message

            out.append((self.pub_tf, serialize_message(self._transform(stamp, odom))))
        if self._gate.is_open or (not p["lockstep"] and self._gate.check()):
            for pub, data in out:
                pub.publish(data)
        elif p["lockstep"]:  # before the gate opens: held, sent when it opens
            self._queue.extend(out)
        # (real time, before the gate opens: not sent, as the controllers' commands)

    @property
    def held(self) -> int:
        """Lockstep: the messages held until the gate opens (0 once it has)."""
        return len(self._queue)

    def describe_gate(self) -> str:
        return self._gate.describe()

    def _flush(self) -> None:
        queue, self._queue = self._queue, []
        for pub, data in queue:
            pub.publish(data)

    def _transform(self, stamp: int, odom):
        from geometry_msgs.msg import TransformStamped

        tf = TransformStamped()
        tf.header.stamp.sec, tf.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        tf.header.frame_id, tf.child_frame_id = self.p["frame_id"], self.p["base_frame_id"]
        tf.transform.translation.x, tf.transform.translation.y = odom.xb, odom.yb
        r = tf.transform.rotation
        r.x, r.y, r.z, r.w = yaw_to_quaternion(odom.psi)
        return TFMessage(transforms=[tf])

    def _make_markers(self) -> MarkerArray:
        p = self.p
        outline = Footprint(p["footprint_length"], p["footprint_width"], p["footprint_offset"]).outline()
        markers = []
        for i, colour in enumerate(COLOURS):
            m = Marker()
            m.header.frame_id = p["frame_id"]
            m.ns, m.id, m.action = "robot", i, Marker.ADD
            m.color.r, m.color.g, m.color.b, m.color.a = colour
            m.pose.orientation.w = 1.0
            if i < 2:  # the footprints: the outline in base_link, placed at the pose of B
                m.type = Marker.LINE_STRIP
                m.scale.x = 0.02
                m.points = [Point(x=float(x), y=float(y)) for x, y in outline]
            else:  # h and its reference
                m.type = Marker.SPHERE
                m.scale.x = m.scale.y = m.scale.z = 0.06
            markers.append(m)
        return MarkerArray(markers=markers)


def lower_priority(nice: int) -> None:
    """Make every thread of this process at least ``nice`` (Linux: niceness
    is per thread, and a thread starts with its creator's; elsewhere the
    process's); a niceness already higher stays."""
    if nice <= 0:
        return
    try:
        threads = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:  # not Linux
        threads = [0]
    for tid in threads:
        try:
            if os.getpriority(os.PRIO_PROCESS, tid) < nice:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
        except OSError:  # a thread that has ended, or not permitted
            pass


DRAIN_QUIET = 0.2  # [s] on stop: the inputs still queued are taken until none came for this long
DRAIN_LIMIT = 5.0  # [s] on stop: at most this long


def spin_then_drain(node: ViewPublisher, stopping) -> int:
    """Spin until stopped, then take what is still queued: in lockstep the
    view may be some steps behind the plant when the run ends, and the nodes
    upstream stop first (graph.stop_order), so everything it is missing is
    already in its readers' queues. Views held for the start gate are held
    until it opens (at most DRAIN_LIMIT in all): a short run can be over
    before this node's writers have matched the observers' readers, and
    those readers, stopped after this node, are still there."""
    from .common import SIGNAL_POLL, make_executor

    lockstep = node.p["lockstep"]
    # lockstep: each callback takes its subscription's queue, the pause lets the next batch gather
    executor = make_executor()
    executor.add_node(node)
    while rclpy.ok() and not stopping():
        executor.spin_once(timeout_sec=SIGNAL_POLL)
        if lockstep:
            time.sleep(TAKE_PAUSE)
    before = node.views
    end = time.monotonic() + DRAIN_LIMIT
    while rclpy.ok() and time.monotonic() < end and (time.monotonic() - node.last_input < DRAIN_QUIET or node.held):
        executor.spin_once(timeout_sec=0.01)
    # how far behind the view was when the run stopped (0 or a few: it kept up)
    node.get_logger().info(f"stop: {node.views} views made, {node.views - before} of them after the stop request"
                           + (f"; {node.held} messages not sent: {node.describe_gate()} not matched" if node.held else ""))
    return 0


def main(args: list[str] | None = None) -> int:
    return run(ViewPublisher, args, prog="view_publisher", body=spin_then_drain)


if __name__ == "__main__":
    raise SystemExit(main())
