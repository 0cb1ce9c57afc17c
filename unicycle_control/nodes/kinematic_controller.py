"""``kinematic_controller``: the trajectory tracker of eq. 7, or another law.

``law`` picks the tracking law (core/laws.py): ``point_h``, the paper's eq.
7 (default); ``kanayama`` (Kanayama et al. 1990, toward the reference
unicycle whose point h follows the reference); or ``pure_pursuit`` (Nav2's
Regulated Pure Pursuit along the path the reference traces, which it takes
from ``reference_path``, nav_msgs/Path, latched, as reference_trajectory
publishes it; in lockstep a step that comes before the path waits for it).
Everything below applies to every law alike.

Subscribes ``reference`` (trajectory_msgs/MultiDOFJointTrajectory) and
``odom`` (nav_msgs/Odometry: pose of the base frame in ``header.frame_id``,
twist in ``child_frame_id``; point h is ``a`` ahead of the base) and
publishes the desired velocities (ud, wd) as ``cmd_vel``
(geometry_msgs/TwistStamped, or Twist with ``enable_stamped_cmd_vel: false``).
Alone it tracks a trajectory with any differential-drive base; in Case III
its output is remapped to ``cmd_vel_desired`` for the dynamic compensator.

The node picks its mode once, at start-up: :class:`LockstepTracking`
(computes once it holds odom and reference with the same stamp, and stamps
the command with it; docs/interfaces.md; nothing else below applies) or
:class:`RealtimeTracking`. In both, a non-finite command is never published
(a fault: one zero command, the cause logged, then quiet; nodes/output.py),
and the core computes eq. 7 finite for every valid gain (kx = 100, lx =
1e-308 included).

Real time (``lockstep: false``), on the wall clock:

* ``reference`` is subscribed once the first valid odometry is in: a
  reference_trajectory that waits for its subscriber (``wait_for_subscribers``,
  as the launchers set it) then starts its t = 0 when the controller can
  act on it, not when DDS discovery happens to deliver the first odometry
  (0-3 s after start-up), so the robot does not start behind the reference;
* a step runs when odometry arrives (``trigger: odom``, at most once per
  ``period``) or on a timer at ``period`` (``trigger: timer``), with the
  latest odometry and reference, the reference's sample moved on to the
  step's time (``reference_advance``: along its velocity and acceleration,
  by at most the interval between its last two samples, so a 20 Hz
  reference is not up to 50 ms late in a 50 Hz loop); the command is limited (``u_max``, ``w_max``,
  ``du_max``, ``dw_max``, after the control law) and stamped with the node
  clock and the base frame;
* the robot is stopped -- one zero command, then nothing, so a twist_mux can
  hand over -- when tracking is disabled (``~/enable``, std_srvs/SetBool),
  odometry is older than ``odom_timeout``, the reference is older than
  ``reference_timeout`` (ended or lost: never extrapolated), or a message is
  rejected (NaN/inf, quaternion not unit). It resumes by itself when the
  cause is gone, ramping from the measured velocity;
* the loop reports its own timing (log and /diagnostics every ``report_period``).
"""
from __future__ import annotations

from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Path
from std_srvs.srv import SetBool
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core.geometry import ns_to_seconds, period_ns
from ..core.kinematic import KinematicGains, kinematic_control_from_base
from ..core.laws import (KanayamaGains, KanayamaTracker, PurePursuitGains, PurePursuitTracker, law_gains,
                         make_tracker)
from ..core.timing import RateGate
from ..core.trajectory import sample_at
from .common import LATCHED, RELIABLE_DEEP, ParameterizedNode, run
from .conversions import InvalidMessage, OdomState, reference_from_msg
from .lockstep import LockstepMode
from .output import LockstepOutput
from .realtime import RealtimeLoop, limits_from, monotonic_ns, qos_from
from .view_cdr import reference_from_cdr

REFERENCE_QOS_DEPTH = 10
WATCHDOG_RATE = 20.0  # [Hz] most frequent check for stale inputs (trigger: odom)


def law(gains: KinematicGains, odom: OdomState, ref, tracker=None, stamp: int = 0) -> tuple[float, float]:
    """(ud, wd) of the law for the odometry (base pose) and the reference
    sample of time ``stamp`` [ns]: eq. 7 without a tracker, else the tracker's."""
    if tracker is None:
        return kinematic_control_from_base(gains, ref.xd, ref.yd, ref.vxd, ref.vyd, odom.xb, odom.yb, odom.psi)
    return tracker.command(ns_to_seconds(stamp), ref.xd, ref.yd, ref.vxd, ref.vyd, odom.xb, odom.yb, odom.psi, odom.u)


def inputs_text(odom: OdomState, ref) -> str:
    return (f"odometry (x {odom.xb!r}, y {odom.yb!r}, psi {odom.psi!r}) and reference (x {ref.xd!r}, y {ref.yd!r}, "
            f"vx {ref.vxd!r}, vy {ref.vyd!r})")


class KinematicController(ParameterizedNode):
    TABLE = "kinematic_controller"
    READ_ONLY = frozenset({"lockstep", "period", "law", "enable_stamped_cmd_vel", "trigger", "odom_qos_reliability",
                           "odom_qos_depth", "cmd_vel_qos_reliability", "cmd_vel_qos_depth", "report_period", "thread_priority"})

    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (e.g. ``context``, ``parameter_overrides``)."""
        super().__init__(**kwargs)
        self.gains = KinematicGains.from_params(self.p)
        self.tracker = make_tracker(self.p["law"], law_gains(self.p["law"], self.p))
        if self.p["law"] == "pure_pursuit":
            self.create_subscription(Path, "reference_path", self._take_path, LATCHED)
        self.mode = LockstepTracking(self) if self.p["lockstep"] else RealtimeTracking(self)
        stamped = self.p["enable_stamped_cmd_vel"]
        law_text = f"saturation {self.p['saturation']}" if self.tracker is None else f"law {self.p['law']}"
        self.get_logger().info(
            f"publishing {'geometry_msgs/TwistStamped' if stamped else 'geometry_msgs/Twist'} on "
            f"{self.mode.topic_name}; {law_text}, {self.mode.describe()}")

    def check_parameters(self, values) -> None:
        KinematicGains.from_params(values)  # eq. 7 is finite for every gain the core accepts (core/kinematic.py)
        KanayamaGains.from_params(values)
        PurePursuitGains.from_params(values)  # also min_lookahead <= max_lookahead
        limits_from(values)

    def on_parameters(self, changed) -> None:
        self.gains = KinematicGains.from_params(self.p)
        if self.tracker is not None:
            self.tracker.gains = law_gains(self.p["law"], self.p)
        self.mode.apply(self.p, changed)

    def _take_path(self, msg: Path) -> None:
        """A new reference_path: pure pursuit follows it from its start."""
        if not msg.poses:
            self.get_logger().warning("reference_path is empty: pure pursuit holds the robot")
            self.tracker.set_path(None)
            return
        self.tracker.set_path([(pose.pose.position.x, pose.pose.position.y) for pose in msg.poses])
        if isinstance(self.mode, LockstepTracking):
            self.mode.release_held()

    def on_shutdown(self) -> None:
        self.mode.shutdown()


class LockstepTracking(LockstepMode):
    """Lockstep: one command per step, once odometry and reference of the step are in."""

    def __init__(self, node: KinematicController) -> None:
        msg_type = TwistStamped if node.p["enable_stamped_cmd_vel"] else Twist
        output = LockstepOutput(node, node.create_publisher(msg_type, "cmd_vel", RELIABLE_DEEP),
                                stamped=node.p["enable_stamped_cmd_vel"])
        super().__init__(node, output, [(output.cmd.publisher, node.p["wait_for_subscribers"])], odom_input=0)
        self._held = None  # (stamp, odom, ref) of a pure pursuit step waiting for its path
        node.create_subscription(MultiDOFJointTrajectory, "reference", self._take_reference, RELIABLE_DEEP, raw=True)
        self.announce(f"{node.resolve_topic_name('odom')} and {node.resolve_topic_name('reference')} "
                      "stamped with the same simulated step (from robot_sim and reference_trajectory)")

    def _take_reference(self, data: bytes) -> None:
        """A reference, as its CDR bytes (raw: read by view_cdr.reference_from_cdr)."""
        try:
            stamp, ref = reference_from_cdr(data)
        except InvalidMessage as exc:
            self._node.get_logger().warning(f"reference rejected: {exc}", throttle_duration_sec=1.0)
            return
        self.join.offer(1, stamp, ref)

    def release_held(self) -> None:
        """Answer the step held for want of a path, now that one has come."""
        if self._held is not None:
            self._step(*self._held)

    def _step(self, stamp: int, odom: OdomState, ref) -> None:
        node = self._node
        if node.p["law"] == "pure_pursuit" and node.tracker.path is None:
            # The plant waits for this step's command, so the step waits for
            # the (latched) path: the run is the offline one whatever the
            # order in which the path and the first step arrive.
            if self._held is None:
                node.get_logger().info("pure pursuit: step held until reference_path arrives")
            self._held = (stamp, odom, ref)
            return
        self._held = None
        ud, wd = law(node.gains, odom, ref, node.tracker, stamp)
        self.output.answer(stamp, self._node.p["base_frame_id"] or self.odom.child_frame, ud, wd,
                           inputs=lambda: inputs_text(odom, ref))


class RealtimeTracking:
    """Real time: steps on odometry (at most once per period) or on a timer,
    with the latest odometry and reference; stops on disable, stale or
    invalid inputs and on faults."""

    def __init__(self, node: KinematicController) -> None:
        p = node.p
        self._node = node
        self._p = p
        self.gate = RateGate(period_ns(p["period"]))
        self.loop = RealtimeLoop(node, running="tracking", on_odom=self._on_odom, on_stop=self._on_stop)
        self.enabled = p["autostart"]
        self.ref = None  # the latest valid reference sample
        self.ref_arrival = 0  # [ns, monotonic]
        self.ref_stamp = 0  # [ns] header stamp of the latest reference (the sample's time)
        self.ref_interval = 0  # [ns] between the stamps of the last two references (0: not known yet)
        self.ref_frame = ""
        self._frames_warned = False
        self._reference_sub = None  # made at the first valid odometry (module docstring)
        node.create_service(SetBool, "~/enable", self._on_enable)
        # The timer steps (trigger: timer) or only watches for stale inputs (trigger: odom; then at most
        # at WATCHDOG_RATE, so that it does not compete with the steps at high rates).
        node.create_timer(p["period"] if p["trigger"] == "timer" else max(p["period"], 1.0 / WATCHDOG_RATE),
                          self._on_timer)
        if not self.enabled:
            self.loop.report.set_state("disabled (call ~/enable)")

    @property
    def topic_name(self) -> str:
        return self.loop.topic_name

    def describe(self) -> str:
        p = self._p
        return (f"real time at {1.0 / p['period']:g} Hz on {p['trigger']}; {self.loop.describe()}; "
                f"tracking {'enabled' if self.enabled else 'disabled until ~/enable'}")

    def _on_odom(self, arrival: int) -> None:
        if self._reference_sub is None:
            node = self._node
            self._reference_sub = node.create_subscription(MultiDOFJointTrajectory, "reference", self._take_reference,
                                                           qos_from("reliable", REFERENCE_QOS_DEPTH))
            node.get_logger().info(f"odometry in: subscribed to {node.resolve_topic_name('reference')}")
        if self._p["trigger"] == "odom" and self.gate.due(arrival):
            self._step(arrival)

    def _take_reference(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            stamp, ref = reference_from_msg(msg)
        except InvalidMessage as exc:
            self.ref = None
            self._node.get_logger().warning(f"reference rejected: {exc}", throttle_duration_sec=1.0)
            self.loop.stop(f"invalid reference: {exc}", fault=True)
            return
        self.ref_interval = stamp - self.ref_stamp if self.ref is not None and stamp > self.ref_stamp else 0
        self.ref, self.ref_arrival, self.ref_frame = ref, monotonic_ns(), msg.header.frame_id
        self.ref_stamp = stamp

    def _on_stop(self) -> None:
        """A stop: the gate restarts; Kanayama's reference heading starts afresh on resuming."""
        self.gate.reset()
        if isinstance(self._node.tracker, KanayamaTracker):
            self._node.tracker.reset()

    def _on_timer(self) -> None:
        now = monotonic_ns()
        if self._p["trigger"] == "timer":
            self._step(now)
            return
        blocked = self._blocked(now)
        if blocked is not None:
            self.loop.stop(*blocked)

    def _blocked(self, now: int) -> tuple[str, bool] | None:
        """Why the robot must not move now (reason, is it a fault), or None."""
        if not self.enabled:
            return "tracking disabled", False
        problem = self.loop.odom_problem(now)
        if problem is not None:
            return problem
        if self.ref is None:
            return "no valid reference yet", True
        tracker = self._node.tracker
        if isinstance(tracker, PurePursuitTracker) and tracker.path is None:
            return "pure pursuit: no reference_path yet", True
        age = (now - self.ref_arrival) / 1e9
        if age > self._p["reference_timeout"]:
            return (f"reference ended or lost: none for {age:.2f} s > reference_timeout "
                    f"{self._p['reference_timeout']:g} s (holding the last point, no extrapolation)"), False
        return None

    def _step(self, arrival: int) -> None:
        blocked = self._blocked(arrival)
        if blocked is not None:
            self.loop.stop(*blocked)
            return
        odom, ref = self.loop.odom, self.ref
        if not self._frames_warned and self.ref_frame and self.loop.odom_frame and self.ref_frame != self.loop.odom_frame:
            self._frames_warned = True
            self._node.get_logger().warning(
                f"the reference is in frame {self.ref_frame!r} but odometry in {self.loop.odom_frame!r}: without tf2 "
                "the reference is used as if it were in the odometry frame (set reference_trajectory frame_id)")
        stamp = self.ref_stamp
        if self._p["reference_advance"]:  # the sample at the step's time, within its interval (parameter table)
            ref, stamp = sample_at(ref, stamp, self.ref_interval, self._node.get_clock().now().nanoseconds)
        ud, wd = law(self._node.gains, odom, ref, self._node.tracker, stamp)
        self.loop.send(ud, wd, arrival, lambda: inputs_text(odom, ref))

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.enabled = bool(request.data)
        if self.enabled:
            self.loop.report.set_state("enabled: waiting for input")
            response.message = "tracking enabled"
        else:
            self.loop.stop("tracking disabled", fault=False)
            response.message = "tracking disabled: one zero command sent, now quiet"
        self._node.get_logger().info(response.message)
        response.success = True
        return response

    def apply(self, p: dict[str, Any], changed) -> None:
        self.loop.apply(p)

    def shutdown(self) -> None:
        self.loop.shutdown()


def main(args: list[str] | None = None) -> int:
    return run(KinematicController, args, prog="kinematic_controller")


if __name__ == "__main__":
    raise SystemExit(main())
