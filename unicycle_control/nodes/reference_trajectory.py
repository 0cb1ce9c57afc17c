"""``reference_trajectory``: publishes the desired position, velocity and
acceleration of point h (``reference``, trajectory_msgs/MultiDOFJointTrajectory
with one point) and the whole path (``reference_path``, nav_msgs/Path,
latched) for RViz or Foxglove.

Lockstep: answers each ``/clock`` message with the reference at that time
(stamped with it); nothing before ``reference`` has ``wait_for_subscribers``
subscribers matched on the writer's side (nodes/gate.py): a clock that comes
earlier is answered then. Real time: a timer at ``period``; t = 0 is the
first tick once ``reference`` has ``wait_for_subscribers`` subscribers
matched (the launchers set it; the kinematic controller subscribes once it
holds odometry, so t = 0 is when the robot can follow), or the node-clock
time ``time_origin`` when set (so several nodes agree on t = 0); the
trajectory starts at t = ``start_time`` (before it: the first point, held).
With ``duration`` > 0 the reference ends at t = start_time + duration: the
last point is published once more (held, zero velocity) and then nothing,
so a controller stops at the last point (the held point is at rest: moving
it on keeps it there).

Paths (core/path/): ``trajectory: waypoints`` follows the file
``waypoints`` (untimed points timed within ``limit_margin`` x the limits
``u_max`` .. ``dw_max``, corners cut by at most ``corner_tolerance``);
``trajectory: path`` follows the nav_msgs/Path messages on ``path``
(remap it to /plan for Nav2's planner; poses in ``frame_id``): the first
one from its first point at rest, each later one from the present
reference (position and velocity continuous; core.path.reference.PathReference);
an empty path brings the reference to rest along the current one. Before
the first path, and after a path it cannot follow (fewer than two poses,
NaN, two consecutive poses equal, another frame, more than the timing
may cost: core.path.waypoints.check_waypoints), the node publishes no reference (one
line says why), so the controller stops the robot (one zero
command) and it stays stopped until a good path arrives. In lockstep the
loop waits for a path. ``reference_path`` shows the timed path.
"""
from __future__ import annotations

from nav_msgs.msg import Path
from rcl_interfaces.srv import GetParameters
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import MultiDOFJointTrajectory

import functools
import os
import sys

import numpy as np

from .. import params as P
from ..core.geometry import ns_to_seconds, period_ns, seconds_to_ns
from ..core.laws import REFERENCE_PATH_POINTS, reference_path_points, reference_path_window
from ..core.path.reference import PathReference
from ..core.path.timing import PathSettings, TimedPath, load_path, settings_from_params
from ..core.path.waypoints import MAX_POINTS, PathError
from ..core.trajectory import Trajectory
from .common import LATCHED, RELIABLE_DEEP, ConfigError, ParameterizedNode, announce_lockstep, own_parameter_names, run
from .conversions import stamp_ns
from .gate import SubscriberGate, when_open
from .view_cdr import PathEncoder, ReferenceEncoder

PATH_POINTS_MAX = REFERENCE_PATH_POINTS


@functools.lru_cache(maxsize=4)
def _timed_file(file: str, mtime: float, settings: PathSettings) -> TimedPath:
    """The timed path of a file (cached: parameters are checked, then applied)."""
    return load_path(file, settings)


def trajectory_from(p) -> Trajectory | None:
    """The reference of the parameters; None for ``trajectory: path`` (the topic decides)."""
    if p["trajectory"] == "path":
        return None
    path = None
    if p["trajectory"] == "waypoints":
        if not p["waypoints"]:
            raise PathError("trajectory 'waypoints' needs a waypoints file (parameter waypoints)")
        try:
            mtime = os.stat(p["waypoints"]).st_mtime
        except OSError as exc:
            raise PathError(f"cannot read waypoints file {p['waypoints']!r}: {exc.strerror}") from None
        path = _timed_file(p["waypoints"], mtime, settings_from_params(p))
    end = p["start_time"] + p["duration"] if p["duration"] > 0 else float("inf")
    return Trajectory.from_params(p, path=path, end_time=end)


def points_from_msg(msg: Path, frame_id: str) -> np.ndarray:
    """(N, 2) positions of a nav_msgs/Path in ``frame_id``; raises PathError
    for more than MAX_POINTS poses (before copying them) or another frame
    (the points are checked by PathReference.replace)."""
    if len(msg.poses) > MAX_POINTS:
        raise PathError(f"path: {len(msg.poses):,} poses, more than {MAX_POINTS:,}")
    frames = {msg.header.frame_id} | {pose.header.frame_id for pose in msg.poses if pose.header.frame_id}
    if frames != {frame_id}:
        other = sorted(frames - {frame_id}) or [""]
        raise PathError(f"path in frame {other[0]!r}, the reference is in {frame_id!r} (not transformed)")
    return np.array([[pose.pose.position.x, pose.pose.position.y] for pose in msg.poses], dtype=float).reshape(-1, 2)


class ReferenceTrajectory(ParameterizedNode):
    TABLE = "reference_trajectory"
    READ_ONLY = frozenset({"lockstep", "period", "trajectory"})

    def __init__(self, **kwargs) -> None:
        """``kwargs`` go to rclpy's Node (e.g. ``context``, ``parameter_overrides``)."""
        try:
            super().__init__(**kwargs)
        except ConfigError:
            self._refuse_legacy_names()
            raise
        self._traj = trajectory_from(self.p)
        self.pub = self.create_publisher(MultiDOFJointTrajectory, "reference", RELIABLE_DEEP)
        self._reference_bytes = ReferenceEncoder()  # what reference_to_msg builds, as CDR from a template
        self.pub_path = self.create_publisher(Path, "reference_path", LATCHED)
        self._origin_ns: int | None = self._time_origin_ns()
        self._ended = False
        self._last_ns = -1  # newest /clock seen
        self._published_ns = -1  # newest reference stamp published
        self._period_ns = period_ns(self.p["period"])
        self._paths = PathReference()  # trajectory 'path': the paths received
        if self.p["trajectory"] == "path":
            self.create_subscription(Path, "path", self._on_path, RELIABLE_DEEP)
        self._gate = SubscriberGate(self, [(self.pub, self.p["wait_for_subscribers"])], self.p["run_nodes"])
        self._plant_params = None  # lockstep: robot_sim's get_parameters, asked once at step 0
        if self.p["lockstep"]:
            self._plant_params = self.create_client(GetParameters, "robot_sim/get_parameters")
            self.create_subscription(Clock, "/clock", self._on_clock, RELIABLE_DEEP)
            announce_lockstep(self, "/clock from robot_sim (one reference per simulated step)"
                              + ("" if self._gate.is_open else f"; no reference before {self._gate.describe()} (matched)"))
            when_open(self, self._gate, self._on_gate_open)
        else:
            self.create_timer(self.p["period"], self._on_timer)
        self._publish_path()
        mode = "lockstep on /clock" if self.p["lockstep"] else "real time"
        if not (self.p["lockstep"] or self._origin_ns is not None or self._gate.is_open):
            mode += f"; t = 0 once {self._gate.describe()} (matched)"
        self.get_logger().info(f"{self.p['trajectory']} reference, {mode}")

    def _refuse_legacy_names(self) -> None:
        """Raise ConfigError saying what to write instead when the node is
        given an old name it does not read (params.LEGACY, e.g.
        excitation_center in an old parameters file), rather than only
        calling it unknown."""
        given = own_parameter_names(sys.argv, self.get_name(), self.get_namespace())
        for name, instead in P.LEGACY[self.TABLE].items():
            if name in given:
                raise ConfigError(f"parameter {name!r} is no longer read: {instead}")

    def check_parameters(self, values) -> None:
        trajectory_from(values)

    def _time_origin_ns(self) -> int | None:
        return seconds_to_ns(self.p["time_origin"]) if self.p["time_origin"] > 0 else None

    def on_parameters(self, changed) -> None:
        self._traj = trajectory_from(self.p)
        self._publish_path()
        if not self.p["lockstep"] and set(changed) & {"time_origin", "start_time", "duration"}:
            if self.p["time_origin"] > 0:
                self._origin_ns = self._time_origin_ns()
            self._ended = False  # re-evaluated at the next tick

    def _publish_path(self) -> None:
        p = self.p
        if self._traj is None:  # trajectory 'path': the path followed, from now on
            if self._paths.path is None:
                return
            start, span, sample = 0.0, self._paths.path.duration, self._paths.path.sample
        else:
            sample = self._traj.sample
            start, span = reference_path_window(p["trajectory"], p["start_time"], p["duration"], p["omega"],
                                                self._traj.path.duration if p["trajectory"] == "waypoints" else None)
        # The Path's CDR bytes from the arrays (view_cdr.PathEncoder): each pose
        # in frame_id, unstamped, its orientation the identity; as Python
        # messages its thousands of poses cost tens of milliseconds at start-up.
        xy = reference_path_points(sample, start, span, p["period"], PATH_POINTS_MAX)
        poses = np.column_stack([xy, np.zeros(len(xy))])
        self.pub_path.publish(PathEncoder(p["frame_id"]).encode(self.get_clock().now().nanoseconds, poses, stamps=0))

    def _on_path(self, msg: Path) -> None:
        """A new path replaces the current one from the present reference (module docstring)."""
        p = self.p
        try:
            xy = points_from_msg(msg, p["frame_id"])
            path = self._paths.replace(xy, settings_from_params(p))
        except PathError as exc:
            self._paths.stop()
            self.get_logger().error(f"{exc}: no reference until a path that can be followed arrives (the robot stops)")
            return
        if path is None:
            return  # an empty first path
        self._ended = False
        what = "empty path: stopping" if len(xy) == 0 else f"new path of {len(xy)} poses"
        self.get_logger().info(f"{what} ({path.duration:.1f} s from t = {self._paths.t0:.2f} s)")
        self._publish_path()
        if p["lockstep"] and self._last_ns >= 0 and self._published_ns < self._last_ns + self._period_ns:
            self._answer_clock(self._last_ns, resent=False)

    def _publish(self, stamp: int, t: float) -> bool:
        """Publish the reference of time t (stamped ``stamp``); False when there is none."""
        if self._traj is not None:
            ref, tau = self._traj.sample(t), t - self.p["start_time"]
        else:
            ref, tau = self._paths.take(t), t - self._paths.t0
        if ref is None:
            return False
        self.pub.publish(self._reference_bytes.encode(stamp, self.p["frame_id"], tau, ref))
        return True

    def _on_clock(self, msg: Clock) -> None:
        stamp = stamp_ns(msg.clock)
        if self._plant_params is not None:
            self._plant_params.call_async(GetParameters.Request(names=["duration"])).add_done_callback(
                self._check_plant_duration)
            self._plant_params = None
        resent = stamp <= self._last_ns
        self._last_ns = max(self._last_ns, stamp)
        if self._traj is None:
            self._paths.tick(ns_to_seconds(stamp))
        self._answer_clock(stamp, resent)

    def _on_gate_open(self) -> None:
        """Lockstep: the reference's subscribers are matched: answer the newest clock, if one came."""
        if self._gate.counts():
            self.get_logger().info(f"subscribers matched ({self._gate.counts()}): answering /clock")
        if self._last_ns >= 0:
            self._answer_clock(self._last_ns, resent=False)

    def _check_plant_duration(self, future) -> None:
        """Lockstep: robot_sim's duration must be this reference's
        (:func:`~unicycle_control.params.duration_mismatch`): one line at step 0."""
        try:
            plant = future.result().values[0].double_value
        except Exception:  # no answer (robot_sim under another name, shutting down): nothing to say
            return
        mine = self.p["duration"]
        problem = P.duration_mismatch(plant, mine)
        if problem:
            what = f"the plant stops at {plant:g} s" if plant < mine else f"the reference holds its last point from {mine:g} s"
            self.get_logger().error(f"{problem}: {what}; give both the same value")

    def _answer_clock(self, stamp: int, resent: bool) -> None:
        if not self._gate.is_open:
            return  # answered once the gate opens (_on_gate_open)
        # The reference of step k and, one step ahead, of step k + 1: the
        # controller then never waits for this node (it is off the critical
        # path of the lockstep loop). A repeated clock (a resent step) sends both again.
        if resent or stamp > self._published_ns:
            if not self._publish(stamp, ns_to_seconds(stamp)):
                return
        ahead = stamp + self._period_ns
        if resent or ahead > self._published_ns:
            if self._publish(ahead, ns_to_seconds(ahead)):
                self._published_ns = max(self._published_ns, ahead)

    def _on_timer(self) -> None:
        if self._ended:
            return
        now = self.get_clock().now().nanoseconds
        if self._origin_ns is None:
            if not self._gate.check():
                return  # t = 0 is when the controller listens (see wait_for_subscribers)
            self._origin_ns = now
            self.get_logger().info("trajectory time 0: publishing the reference")
        t = ns_to_seconds(now - self._origin_ns)
        if not self._publish(now, t):
            self._paths.tick(t)  # no path: one arriving now starts at t
            return
        end = self._traj.end_time if self._traj is not None else self.p["start_time"] + self.p["duration"]
        if self.p["duration"] > 0 and t > end:
            self._ended = True
            self.get_logger().info(f"trajectory ended at t = {t:.2f} s: last point published, now quiet")


def main(args: list[str] | None = None) -> int:
    return run(ReferenceTrajectory, args, prog="reference_trajectory")


if __name__ == "__main__":
    raise SystemExit(main())
