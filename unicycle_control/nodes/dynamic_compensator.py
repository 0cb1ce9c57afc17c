"""``dynamic_compensator``: the adaptive dynamic compensation of eq. 10/11
with the robust adaptive law of eq. 13.

Subscribes the kinematic controller's desired velocities
(``cmd_vel_desired``) and ``odom`` (measured u, w: the twist in the
odometry's ``child_frame_id``), publishes the compensated command ``cmd_vel``
(u_ref, w_ref) and the estimate in use, ``theta_hat``
(std_msgs/Float64MultiArray, 6 values), once per step.

Lockstep: computes once it holds a desired command and odom with the same
stamp (docs/interfaces.md); nothing else below applies.

Real time (``lockstep: false``): computes on each desired command with the
latest odometry; t is the desired command's stamp (the node clock's time for
an unstamped Twist) counted from ``time_origin`` (0: from the first command),
so ``adapt_start`` is relative to it. The command is limited after the
control law (``u_max``, ``w_max``, ``du_max``, ``dw_max``) and stamped with
the node clock and the base frame. The robot is stopped -- one zero command,
then nothing -- when odometry is older than ``odom_timeout``, desired
commands are older than ``desired_timeout``, a message is rejected (NaN/inf,
quaternion not unit), or the desired command is exactly zero (the upstream
controller stopped: a zero is passed on, not compensated). While stopped the
estimate is frozen (no step runs) and the numerical derivative of the
desired velocities is reset, so on resuming no stale derivative is used; the
estimate also holds in any step that follows a command the velocity limits
clipped (anti-windup: the velocity error is then the limiter's, not a
parameter error).
"""
from __future__ import annotations

import math

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..core.compensator import CompensatorGains, DynamicCompensator
from ..core.geometry import seconds_to_ns
from .common import RELIABLE_DEEP, ConfigError, ParameterizedNode, announce_lockstep, run
from .conversions import InvalidMessage, odom_from_msg, stamp_ns, twist, twist_stamped
from .realtime import (CommandOutput, LoopReport, RealtimeCommander, apply_thread_priority, limits_from,
                       make_cmd_publisher, monotonic_ns, qos_from)

DESIRED_QOS_DEPTH = 10
WATCHDOG_RATE = 20.0  # [Hz] most frequent check for stale inputs


def gains_from(p) -> CompensatorGains:
    return CompensatorGains(ku=p["ku"], kw=p["kw"], lu=p["lu"], lw=p["lw"], saturation=p["saturation"],
                            gamma=tuple(p["gamma"]), gamma_sigma=tuple(p["gamma_sigma"]))


def theta_msg(theta) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="theta_hat", size=6, stride=6)]
    msg.data = [float(v) for v in theta]
    return msg


class DynamicCompensatorNode(RealtimeCommander, ParameterizedNode):
    TABLE = "dynamic_compensator"
    READ_ONLY = frozenset({"lockstep", "period", "enable_stamped_cmd_vel", "theta_hat0", "odom_qos_reliability",
                           "odom_qos_depth", "cmd_vel_qos_reliability", "cmd_vel_qos_depth",
                           "cmd_vel_desired_qos_reliability", "report_period", "thread_priority"})

    def __init__(self) -> None:
        super().__init__("dynamic_compensator")
        p = self.p
        stamped = p["enable_stamped_cmd_vel"]
        if p["lockstep"] and not stamped:
            raise ConfigError("dynamic_compensator: lockstep needs stamped commands (enable_stamped_cmd_vel: true)")
        self._comp = DynamicCompensator(gains_from(p), tuple(p["theta_hat0"]), p["adapt"], p["adapt_start"])
        msg_type = TwistStamped if stamped else Twist
        self._child_frame = "base_link"
        self._origin_ns: int | None = None
        if p["lockstep"]:
            self.pub = self.create_publisher(msg_type, "cmd_vel", RELIABLE_DEEP)
            self.pub_theta = self.create_publisher(Float64MultiArray, "theta_hat", RELIABLE_DEEP)
            self.create_subscription(msg_type, "cmd_vel_desired", self._on_desired, RELIABLE_DEEP)
            self.create_subscription(Odometry, "odom", self._on_odom, RELIABLE_DEEP)
            self._desired: dict[int, tuple[float, float]] = {}
            self._odom: dict[int, object] = {}
            self._last_stamp = -1
            self._last_out = None
            mode = "lockstep"
            announce_lockstep(self, f"{self.resolve_topic_name('cmd_vel_desired')} and {self.resolve_topic_name('odom')} "
                                    "stamped with the same simulated step (from kinematic_controller and robot_sim)")
        else:
            mode = self._setup_realtime(stamped, msg_type)
        self.get_logger().info(
            f"compensating {self.resolve_topic_name('cmd_vel_desired')} -> {self.pub.topic_name} "
            f"({'geometry_msgs/TwistStamped' if stamped else 'geometry_msgs/Twist'}); "
            f"adaptation {'on from t = %g s' % p['adapt_start'] if p['adapt'] else 'off'}; {mode}")

    def check_parameters(self, values) -> None:
        gains_from(values)
        limits_from(values)

    def on_parameters(self, changed) -> None:
        self._comp.gains = gains_from(self.p)
        self._comp.adapt = self.p["adapt"]
        self._comp.adapt_start = self.p["adapt_start"]
        if not self.p["lockstep"]:
            self._out.limits = limits_from(self.p)
            if "time_origin" in changed:
                self._origin_ns = seconds_to_ns(self.p["time_origin"]) if self.p["time_origin"] > 0 else None
                self._comp.reset_derivative()  # t jumps: no derivative or Euler step across the jump

    def _frame(self) -> str:
        return self.p["base_frame_id"] or self._child_frame

    # -- lockstep -----------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        try:
            odom = odom_from_msg(msg)
        except InvalidMessage as exc:
            self.get_logger().warning(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            return
        self._child_frame = msg.child_frame_id or self._child_frame
        self._offer(odom.stamp_ns, self._odom, odom)

    def _on_desired(self, msg) -> None:
        tw = msg.twist
        self._offer(stamp_ns(msg.header.stamp), self._desired, (tw.linear.x, tw.angular.z))

    def _offer(self, stamp: int, store: dict, value) -> None:
        if stamp == self._last_stamp:
            self._publish(*self._last_out)  # a resent step: same answer again
            return
        if stamp < self._last_stamp:
            return
        store[stamp] = value
        if stamp in self._desired and stamp in self._odom:
            out = self._compute(stamp, self._desired.pop(stamp), self._odom.pop(stamp))
            for buf in (self._desired, self._odom):
                for old in [s for s in buf if s < stamp]:
                    del buf[old]
            self._last_stamp, self._last_out = stamp, out
            self._publish(*out)

    def _compute(self, stamp: int, vd: tuple[float, float], odom):
        if self._origin_ns is None:
            self._origin_ns = stamp
        t = (stamp - self._origin_ns) / 1e9
        out = self._comp.step(t, vd[0], vd[1], odom.u, odom.w)
        if self.p["enable_stamped_cmd_vel"]:
            cmd = twist_stamped(stamp, self._frame(), out.u_ref, out.w_ref)
        else:
            cmd = twist(out.u_ref, out.w_ref)
        return cmd, theta_msg(out.theta_hat)

    def _publish(self, cmd, theta) -> None:
        self.pub.publish(cmd)
        self.pub_theta.publish(theta)

    # -- real time ----------------------------------------------------------------
    def _setup_realtime(self, stamped: bool, msg_type) -> str:
        p = self.p
        self.pub = make_cmd_publisher(self, stamped, p)
        self.pub_theta = self.create_publisher(Float64MultiArray, "theta_hat", qos_from("reliable", DESIRED_QOS_DEPTH))
        self._out = CommandOutput(self, self.pub, stamped=stamped, limits=limits_from(p), period=p["period"])
        self._report = LoopReport(self, p["report_period"])
        if p["time_origin"] > 0:
            self._origin_ns = seconds_to_ns(p["time_origin"])
        self._latest_odom = None
        self._odom_arrival = 0  # [ns, monotonic]
        self._desired_arrival: int | None = None
        self._last_t: float | None = None  # [s] t of the last step
        self._stopped_reason: str | None = "waiting for input"
        self.create_subscription(msg_type, "cmd_vel_desired", self._rt_on_desired,
                                 qos_from(p["cmd_vel_desired_qos_reliability"], DESIRED_QOS_DEPTH))
        self.create_subscription(Odometry, "odom", self._rt_on_odom,
                                 qos_from(p["odom_qos_reliability"], p["odom_qos_depth"]))
        self.create_timer(max(p["period"], 1.0 / WATCHDOG_RATE), self._rt_watchdog)
        apply_thread_priority(self, p["thread_priority"])
        return (f"real time; odom {p['odom_qos_reliability']}, cmd_vel {p['cmd_vel_qos_reliability']}; limits "
                f"u {p['u_max']:g} m/s, w {p['w_max']:g} rad/s, du {p['du_max']:g} m/s^2, dw {p['dw_max']:g} rad/s^2")

    def _rt_on_odom(self, msg: Odometry) -> None:
        self._accept_odom(msg)

    def _rt_on_desired(self, msg) -> None:
        arrival = monotonic_ns()
        self._desired_arrival = arrival
        stamped = isinstance(msg, TwistStamped)
        tw = msg.twist if stamped else msg
        ud, wd = tw.linear.x, tw.angular.z
        if not (math.isfinite(ud) and math.isfinite(wd)):
            self.get_logger().warning("desired velocity rejected: NaN or inf", throttle_duration_sec=1.0)
            self._stop("invalid desired velocity", fault=True)
            return
        if ud == 0.0 and wd == 0.0:
            self._stop("the desired velocity is zero (upstream stopped)", fault=False)
            return
        blocked = self._blocked(arrival)
        if blocked is not None:
            self._stop(*blocked)
            return
        stamp = stamp_ns(msg.header.stamp) if stamped else 0
        if stamp <= 0:
            stamp = self.get_clock().now().nanoseconds
        if self._origin_ns is None:
            self._origin_ns = stamp
        t = (stamp - self._origin_ns) / 1e9
        if self._last_t is not None and not 0.0 < t - self._last_t <= self.p["desired_timeout"]:
            # Stamps out of order or far apart (an upstream clock jump): no derivative, no Euler step across it.
            self._comp.reset_derivative()
        self._last_t = t
        odom = self._latest_odom
        # Anti-windup: after a command the velocity limits clipped, the velocity error is the limiter's,
        # not a parameter error (acceleration-limit steps adapt: noise alone makes them bind often).
        saturated = "u_max" in self._out.last_bound or "w_max" in self._out.last_bound
        out = self._comp.step(t, ud, wd, odom.u, odom.w, adapt_enabled=not saturated)
        was_active = self._out.active
        self._out.send(out.u_ref, out.w_ref, self._frame(), arrival, (odom.u, odom.w))
        self.pub_theta.publish(theta_msg(out.theta_hat))
        self._report.stats.record(arrival, monotonic_ns(), bool(self._out.last_bound))
        if not was_active:
            self._stopped_reason = None
            self._report.set_state("compensating")
            self.get_logger().info("compensating")

    def _blocked(self, now: int) -> tuple[str, bool] | None:
        if self._latest_odom is None:
            return "no valid odometry yet", True
        age = (now - self._odom_arrival) / 1e9
        if age > self.p["odom_timeout"]:
            return f"odometry stale: none for {age:.2f} s > odom_timeout {self.p['odom_timeout']:g} s", True
        return None

    def _rt_watchdog(self) -> None:
        now = monotonic_ns()
        if self._desired_arrival is None:
            return  # nothing to compensate yet
        blocked = self._blocked(now)
        if blocked is not None:
            self._stop(*blocked)
            return
        age = (now - self._desired_arrival) / 1e9
        if age > self.p["desired_timeout"]:
            self._stop(f"no desired velocity for {age:.2f} s > desired_timeout {self.p['desired_timeout']:g} s", False)

    def _stop(self, reason: str, fault: bool) -> None:
        """One zero command (if active), the estimate frozen, the derivative forgotten."""
        if self._stopped_reason is None:
            self._comp.reset_derivative()
        self._stopped_reason = reason
        self._stop_output(reason, fault)


def main(args: list[str] | None = None) -> int:
    return run(DynamicCompensatorNode, args, prog="dynamic_compensator")


if __name__ == "__main__":
    raise SystemExit(main())
