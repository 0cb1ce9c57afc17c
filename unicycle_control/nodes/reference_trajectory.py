"""``reference_trajectory``: publishes the desired position, velocity and
acceleration of point h (``reference``, trajectory_msgs/MultiDOFJointTrajectory
with one point) and the whole path (``reference_path``, nav_msgs/Path,
latched) for RViz or Foxglove.

Lockstep: answers each ``/clock`` message with the reference at that time
(stamped with it). Real time: a timer at ``period``; t = 0 is the first tick,
or the node-clock time ``time_origin`` when set (so several nodes agree on
t = 0); the trajectory starts at t = ``start_time`` (before it: the first
point, held). With ``duration`` > 0 the reference ends at t = start_time +
duration: the last point is published once more (held, zero velocity) and
then nothing, so a controller stops at the last point (it never extrapolates).
"""
from __future__ import annotations

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core.geometry import ns_to_seconds, period_ns, seconds_to_ns
from ..core.trajectory import Trajectory
from .common import LATCHED, RELIABLE_DEEP, ParameterizedNode, announce_lockstep, run
from .conversions import reference_to_msg, stamp_ns

PATH_POINTS_MAX = 5000


def trajectory_from(p) -> Trajectory:
    end = p["start_time"] + p["duration"] if p["duration"] > 0 else float("inf")
    return Trajectory(
        kind=p["trajectory"], radius=p["radius"], omega=p["omega"], start_time=p["start_time"], end_time=end,
        offset=tuple(p["offset"]), radius_step=p["radius_step"], radius_step_period=p["radius_step_period"],
        line_start=tuple(p["line_start"]), line_velocity=tuple(p["line_velocity"]), point=tuple(p["point"]),
        excitation_center=tuple(p["excitation_center"]), excitation_size=tuple(p["excitation_size"]),
        excitation_speed=tuple(p["excitation_speed"]), excitation_sweep_period=p["excitation_sweep_period"],
    )


class ReferenceTrajectory(ParameterizedNode):
    TABLE = "reference_trajectory"
    READ_ONLY = frozenset({"lockstep", "period"})

    def __init__(self) -> None:
        super().__init__()
        self._traj = trajectory_from(self.p)
        self.pub = self.create_publisher(MultiDOFJointTrajectory, "reference", RELIABLE_DEEP)
        self.pub_path = self.create_publisher(Path, "reference_path", LATCHED)
        self._origin_ns: int | None = self._time_origin_ns()
        self._ended = False
        self._last_ns = -1  # newest /clock seen
        self._published_ns = -1  # newest reference stamp published
        self._period_ns = period_ns(self.p["period"])
        if self.p["lockstep"]:
            self.create_subscription(Clock, "/clock", self._on_clock, RELIABLE_DEEP)
            announce_lockstep(self, "/clock from robot_sim (one reference per simulated step)")
        else:
            self.create_timer(self.p["period"], self._on_timer)
        self._publish_path()
        self.get_logger().info(f"{self.p['trajectory']} reference, {'lockstep on /clock' if self.p['lockstep'] else 'real time'}")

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
        span = p["duration"] if p["duration"] > 0 else 8.0 * 3.141592653589793 / max(abs(p["omega"]), 1e-3)
        count = min(PATH_POINTS_MAX, max(2, int(span / p["period"]) + 1))
        path = Path()
        path.header.frame_id = p["frame_id"]
        path.header.stamp = self.get_clock().now().to_msg()
        for i in range(count):
            ref = self._traj.sample(p["start_time"] + span * i / (count - 1))
            pose = PoseStamped()
            pose.header.frame_id = p["frame_id"]
            pose.pose.position.x, pose.pose.position.y = ref.xd, ref.yd
            pose.pose.orientation.w = 1.0
            path.poses.append(pose)
        self.pub_path.publish(path)

    def _publish(self, stamp: int, t: float) -> None:
        ref = self._traj.sample(t)
        self.pub.publish(reference_to_msg(stamp, self.p["frame_id"], t - self.p["start_time"], ref))

    def _on_clock(self, msg: Clock) -> None:
        # The reference of step k and, one step ahead, of step k + 1: the
        # controller then never waits for this node (it is off the critical
        # path of the lockstep loop). A repeated clock (a resent step) sends both again.
        stamp = stamp_ns(msg.clock)
        resent = stamp <= self._last_ns
        if resent or stamp > self._published_ns:
            self._publish(stamp, ns_to_seconds(stamp))
        ahead = stamp + self._period_ns
        if resent or ahead > self._published_ns:
            self._publish(ahead, ns_to_seconds(ahead))
            self._published_ns = max(self._published_ns, ahead)
        self._last_ns = max(self._last_ns, stamp)

    def _on_timer(self) -> None:
        if self._ended:
            return
        now = self.get_clock().now().nanoseconds
        if self._origin_ns is None:
            if self.pub.get_subscription_count() < self.p["wait_for_subscribers"]:
                return  # t = 0 is when the controller listens (see wait_for_subscribers)
            self._origin_ns = now
            self.get_logger().info("trajectory time 0: publishing the reference")
        t = ns_to_seconds(now - self._origin_ns)
        self._publish(now, t)
        if self.p["duration"] > 0 and t > self._traj.end_time:
            self._ended = True
            self.get_logger().info(f"trajectory ended at t = {t:.2f} s: last point published, now quiet")


def main(args: list[str] | None = None) -> int:
    return run(ReferenceTrajectory, args, prog="reference_trajectory")


if __name__ == "__main__":
    raise SystemExit(main())
