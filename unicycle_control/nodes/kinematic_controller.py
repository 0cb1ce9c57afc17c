"""``kinematic_controller``: the trajectory tracker of eq. 7.

Subscribes ``reference`` (trajectory_msgs/MultiDOFJointTrajectory) and
``odom`` (nav_msgs/Odometry: pose of the base frame in ``header.frame_id``,
twist in ``child_frame_id``; point h is ``a`` ahead of the base) and
publishes the desired velocities (ud, wd) as ``cmd_vel``
(geometry_msgs/TwistStamped, or Twist with ``enable_stamped_cmd_vel: false``).
Alone it tracks a trajectory with any differential-drive base; in Case III
its output is remapped to ``cmd_vel_desired`` for the dynamic compensator.

Lockstep: computes once it holds odom and reference with the same stamp, and
stamps the command with it (docs/interfaces.md); nothing else below applies.

Real time (``lockstep: false``), on the wall clock:

* a step runs when odometry arrives (``trigger: odom``, at most once per
  ``period``) or on a timer at ``period`` (``trigger: timer``), with the
  latest odometry and reference; the command is limited (``u_max``, ``w_max``,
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

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from std_srvs.srv import SetBool
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core.geometry import h_from_base, period_ns
from ..core.kinematic import KinematicGains, kinematic_control
from ..core.timing import RateGate
from .common import RELIABLE_DEEP, ParameterizedNode, announce_lockstep, run
from .conversions import InvalidMessage, odom_from_msg, reference_from_msg, twist, twist_stamped
from .realtime import (CommandOutput, LoopReport, RealtimeCommander, apply_thread_priority, limits_from,
                       make_cmd_publisher, monotonic_ns, qos_from)

REFERENCE_QOS_DEPTH = 10
WATCHDOG_RATE = 20.0  # [Hz] most frequent check for stale inputs (trigger: odom)


def gains_from(p) -> KinematicGains:
    return KinematicGains(kx=p["kx"], ky=p["ky"], lx=p["lx"], ly=p["ly"], a=p["a"], saturation=p["saturation"])


class KinematicController(RealtimeCommander, ParameterizedNode):
    TABLE = "kinematic_controller"
    READ_ONLY = frozenset({"lockstep", "period", "enable_stamped_cmd_vel", "trigger", "odom_qos_reliability",
                           "odom_qos_depth", "cmd_vel_qos_reliability", "cmd_vel_qos_depth", "report_period", "thread_priority"})

    def __init__(self) -> None:
        super().__init__()
        self._gains = gains_from(self.p)
        stamped = self.p["enable_stamped_cmd_vel"]
        self._child_frame = "base_link"
        if self.p["lockstep"]:
            self.pub = self.create_publisher(TwistStamped if stamped else Twist, "cmd_vel", RELIABLE_DEEP)
            self.create_subscription(Odometry, "odom", self._on_odom, RELIABLE_DEEP)
            self.create_subscription(MultiDOFJointTrajectory, "reference", self._on_reference, RELIABLE_DEEP)
            self._odom: dict[int, object] = {}
            self._ref: dict[int, object] = {}
            self._last_stamp = -1
            self._last_msg = None
            mode = "lockstep"
            announce_lockstep(self, f"{self.resolve_topic_name('odom')} and {self.resolve_topic_name('reference')} "
                                    "stamped with the same simulated step (from robot_sim and reference_trajectory)")
        else:
            mode = self._setup_realtime(stamped)
        self.get_logger().info(
            f"publishing {'geometry_msgs/TwistStamped' if stamped else 'geometry_msgs/Twist'} on "
            f"{self.pub.topic_name}; saturation {self.p['saturation']}, {mode}")

    def check_parameters(self, values) -> None:
        gains_from(values)
        limits_from(values)

    def on_parameters(self, changed) -> None:
        self._gains = gains_from(self.p)
        if not self.p["lockstep"]:
            self._out.limits = limits_from(self.p)

    def _frame(self) -> str:
        return self.p["base_frame_id"] or self._child_frame

    def _command(self, stamp: int, odom, ref):
        xh, yh = h_from_base(odom.xb, odom.yb, odom.psi, self._gains.a)
        ud, wd = kinematic_control(self._gains, ref.xd, ref.yd, ref.vxd, ref.vyd, xh, yh, odom.psi)
        if self.p["enable_stamped_cmd_vel"]:
            return twist_stamped(stamp, self._frame(), ud, wd)
        return twist(ud, wd)

    # -- lockstep -----------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        try:
            odom = odom_from_msg(msg)
        except InvalidMessage as exc:
            self.get_logger().warning(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            return
        self._child_frame = msg.child_frame_id or self._child_frame
        self._offer(odom.stamp_ns, self._odom, odom)

    def _on_reference(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            stamp, ref = reference_from_msg(msg)
        except InvalidMessage as exc:
            self.get_logger().warning(f"reference rejected: {exc}", throttle_duration_sec=1.0)
            return
        self._offer(stamp, self._ref, ref)

    def _offer(self, stamp: int, store: dict, value) -> None:
        if stamp == self._last_stamp:
            self.pub.publish(self._last_msg)  # a resent step: same answer again
            return
        if stamp < self._last_stamp:
            return
        store[stamp] = value
        if stamp in self._odom and stamp in self._ref:
            msg = self._command(stamp, self._odom.pop(stamp), self._ref.pop(stamp))
            self._last_stamp, self._last_msg = stamp, msg
            for buf in (self._odom, self._ref):
                for old in [s for s in buf if s < stamp]:
                    del buf[old]
            self.pub.publish(msg)

    # -- real time ----------------------------------------------------------------
    def _setup_realtime(self, stamped: bool) -> str:
        p = self.p
        self.pub = make_cmd_publisher(self, stamped, p)
        self._out = CommandOutput(self, self.pub, stamped=stamped, limits=limits_from(p), period=p["period"])
        self._report = LoopReport(self, p["report_period"])
        self._enabled = p["autostart"]
        self._latest_odom = None
        self._odom_arrival = 0  # [ns, monotonic]
        self._odom_frame = ""
        self._latest_ref = None
        self._ref_arrival = 0
        self._ref_frame = ""
        self._frames_warned = False
        self._gate = RateGate(period_ns(p["period"]))
        self.create_subscription(Odometry, "odom", self._rt_on_odom,
                                 qos_from(p["odom_qos_reliability"], p["odom_qos_depth"]))
        self.create_subscription(MultiDOFJointTrajectory, "reference", self._rt_on_reference,
                                 qos_from("reliable", REFERENCE_QOS_DEPTH))
        self.create_service(SetBool, "~/enable", self._on_enable)
        # The timer steps (trigger: timer) or only watches for stale inputs (trigger: odom; then at most
        # at WATCHDOG_RATE, so that it does not compete with the steps at high rates).
        self.create_timer(p["period"] if p["trigger"] == "timer" else max(p["period"], 1.0 / WATCHDOG_RATE),
                          self._rt_on_timer)
        if not self._enabled:
            self._report.set_state("disabled (call ~/enable)")
        apply_thread_priority(self, p["thread_priority"])
        return (f"real time at {1.0 / p['period']:g} Hz on {p['trigger']}; odom {p['odom_qos_reliability']}, "
                f"cmd_vel {p['cmd_vel_qos_reliability']}; limits u {p['u_max']:g} m/s, w {p['w_max']:g} rad/s, "
                f"du {p['du_max']:g} m/s^2, dw {p['dw_max']:g} rad/s^2; "
                f"tracking {'enabled' if self._enabled else 'disabled until ~/enable'}")

    def _rt_on_odom(self, msg: Odometry) -> None:
        if self._accept_odom(msg) is None:
            return
        self._odom_frame = msg.header.frame_id
        if self.p["trigger"] == "odom" and self._gate.due(self._odom_arrival):
            self._step(self._odom_arrival)

    def _rt_on_reference(self, msg: MultiDOFJointTrajectory) -> None:
        try:
            _, ref = reference_from_msg(msg)
        except InvalidMessage as exc:
            self._latest_ref = None
            self.get_logger().warning(f"reference rejected: {exc}", throttle_duration_sec=1.0)
            self._stop(f"invalid reference: {exc}", fault=True)
            return
        self._latest_ref, self._ref_arrival, self._ref_frame = ref, monotonic_ns(), msg.header.frame_id

    def _rt_on_timer(self) -> None:
        now = monotonic_ns()
        if self.p["trigger"] == "timer":
            self._step(now)
            return
        blocked = self._blocked(now)
        if blocked is not None:
            self._stop(*blocked)

    def _blocked(self, now: int) -> tuple[str, bool] | None:
        """Why the robot must not move now (reason, is it a fault), or None."""
        if not self._enabled:
            return "tracking disabled", False
        if self._latest_odom is None:
            return "no valid odometry yet", True
        age = (now - self._odom_arrival) / 1e9
        if age > self.p["odom_timeout"]:
            return f"odometry stale: none for {age:.2f} s > odom_timeout {self.p['odom_timeout']:g} s", True
        if self._latest_ref is None:
            return "no valid reference yet", True
        age = (now - self._ref_arrival) / 1e9
        if age > self.p["reference_timeout"]:
            return (f"reference ended or lost: none for {age:.2f} s > reference_timeout "
                    f"{self.p['reference_timeout']:g} s (holding the last point, no extrapolation)"), False
        return None

    def _stop(self, reason: str, fault: bool) -> None:
        self._gate.reset()
        self._stop_output(reason, fault)

    def _step(self, arrival: int) -> None:
        blocked = self._blocked(arrival)
        if blocked is not None:
            self._stop(*blocked)
            return
        odom, ref = self._latest_odom, self._latest_ref
        if not self._frames_warned and self._ref_frame and self._odom_frame and self._ref_frame != self._odom_frame:
            self._frames_warned = True
            self.get_logger().warning(
                f"the reference is in frame {self._ref_frame!r} but odometry in {self._odom_frame!r}: without tf2 "
                "the reference is used as if it were in the odometry frame (set reference_trajectory frame_id)")
        xh, yh = h_from_base(odom.xb, odom.yb, odom.psi, self._gains.a)
        ud, wd = kinematic_control(self._gains, ref.xd, ref.yd, ref.vxd, ref.vyd, xh, yh, odom.psi)
        was_active = self._out.active
        self._out.send(ud, wd, self._frame(), arrival, (odom.u, odom.w))
        self._report.stats.record(arrival, monotonic_ns(), bool(self._out.last_bound))
        if not was_active:
            self._report.set_state("tracking")
            self.get_logger().info("tracking")

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self._enabled = bool(request.data)
        if self._enabled:
            self._report.set_state("enabled: waiting for input")
            response.message = "tracking enabled"
        else:
            self._stop("tracking disabled", fault=False)
            response.message = "tracking disabled: one zero command sent, now quiet"
        self.get_logger().info(response.message)
        response.success = True
        return response


def main(args: list[str] | None = None) -> int:
    return run(KinematicController, args, prog="kinematic_controller")


if __name__ == "__main__":
    raise SystemExit(main())
