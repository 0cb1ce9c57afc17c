"""Real-time (wall-clock) pieces the two controller nodes share: QoS from
parameters, the command output (limits after the control law, stamping,
"one zero command, then quiet"), and the loop-timing report.

None of this runs in lockstep: there every topic is reliable and deep, the
plant applies its own limits, and the controllers answer each step exactly as
the offline simulation does.
"""
from __future__ import annotations

import math
import os
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.limits import Limits, clip_velocity, limit_command
from ..core.timing import LoopStats
from .conversions import InvalidMessage, odom_from_msg, twist, twist_stamped

RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}
STOP_ACK_TIMEOUT = 0.5  # [s] at shutdown: wait this long for the zero command to be acknowledged
LIMIT_LOG_PERIOD = 5.0  # [s] throttle of the "limits bind" report
DIAGNOSTICS_TOPIC = "/diagnostics"  # as diagnostic_updater publishes it


def qos_from(reliability: str, depth: int) -> QoSProfile:
    """A keep-last, volatile QoS profile from the ``*_qos_reliability`` and
    ``*_qos_depth`` parameters."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth), reliability=RELIABILITY[reliability],
                      durability=DurabilityPolicy.VOLATILE)


def limits_from(p: dict[str, Any]) -> Limits:
    return Limits(u_max=p["u_max"], w_max=p["w_max"], du_max=p["du_max"], dw_max=p["dw_max"])


def monotonic_ns() -> int:
    return time.monotonic_ns()


def set_thread_priority(priority: int) -> str | None:
    """Put every thread of this process (the executor's and the middleware's;
    threads started later inherit it) under SCHED_FIFO at ``priority``.
    Returns None when done (or ``priority`` is 0), else why it was refused."""
    if priority <= 0:
        return None
    try:
        param = os.sched_param(priority)
        for tid in os.listdir("/proc/self/task"):
            os.sched_setscheduler(int(tid), os.SCHED_FIFO, param)
    except (OSError, AttributeError) as exc:
        return f"{exc} (needs root, CAP_SYS_NICE or an rtprio limit)"
    return None


def apply_thread_priority(node, priority: int) -> None:
    """:func:`set_thread_priority` with the outcome in the node's log."""
    problem = set_thread_priority(priority)
    if priority <= 0:
        return
    if problem is None:
        node.get_logger().info(f"threads run at SCHED_FIFO priority {priority}")
    else:
        node.get_logger().warning(f"thread_priority {priority} refused: {problem}; normal scheduling")


class CommandOutput:
    """The cmd_vel output of a node in real time.

    :meth:`send` limits a command of the control law (velocity, then
    acceleration from the previous output; :mod:`unicycle_control.core.limits`),
    stamps it with the node clock and the base frame, and publishes it.
    :meth:`stop` publishes one zero command if the output was active and then
    nothing until the next :meth:`send` (so a twist_mux below can hand over).
    After a stop the acceleration limit ramps from the measured velocity given
    to :meth:`send`, over one period.
    """

    def __init__(self, node, publisher, *, stamped: bool, limits: Limits, period: float) -> None:
        self._node = node
        self._pub = publisher
        self._stamped = stamped
        self.limits = limits
        self.period = period
        self.active = False
        self.last_bound: tuple[str, ...] = ()
        self._prev = (0.0, 0.0)
        self._prev_ns = 0
        self._frame = ""
        self._limit_logged_ns = -(1 << 62)
        self.limited_since_log = 0

    def send(self, u: float, w: float, frame: str, now_ns: int, measured: tuple[float, float]) -> tuple[float, float]:
        """Limit, stamp and publish (u, w); ``now_ns`` is a monotonic time
        (for the acceleration limit), ``measured`` the robot's (u, w). Returns
        the command published."""
        if self.active:
            prev, dt = self._prev, max((now_ns - self._prev_ns) / 1e9, 1e-6)
        else:
            prev, dt = clip_velocity(self.limits, *measured), self.period
        out = limit_command(self.limits, u, w, prev[0], prev[1], dt)
        self._publish(out.u, out.w, frame)
        self._prev, self._prev_ns, self._frame = (out.u, out.w), now_ns, frame
        self.active = True
        self.last_bound = out.bound
        if out.bound:
            self.limited_since_log += 1
            if now_ns - self._limit_logged_ns >= LIMIT_LOG_PERIOD * 1e9:  # throttled here: rclpy's throttle inspects the stack
                self._node.get_logger().info(
                    f"output limited by {', '.join(out.bound)}: ({u:.3f} m/s, {w:.3f} rad/s) -> "
                    f"({out.u:.3f} m/s, {out.w:.3f} rad/s); {self.limited_since_log} limited command(s) "
                    f"since the last report")
                self._limit_logged_ns, self.limited_since_log = now_ns, 0
        return out.u, out.w

    def stop(self, reason: str, *, warn: bool = False) -> bool:
        """One zero command if the output was active; True if one was sent."""
        if not self.active:
            return False
        self._publish(0.0, 0.0, self._frame)
        self.active = False
        self.last_bound = ()
        self._prev = (0.0, 0.0)
        # Two call sites: rclpy refuses one call site with two severities.
        if warn:
            self._node.get_logger().warning(f"stopped ({reason}): sent one zero command, now quiet")
        else:
            self._node.get_logger().info(f"stopped ({reason}): sent one zero command, now quiet")
        return True

    def stop_at_shutdown(self) -> None:
        """At shutdown: the zero command, acknowledged before the node goes (reliable publishers)."""
        if self.stop("node shutting down"):
            try:
                self._pub.wait_for_all_acked(Duration(seconds=STOP_ACK_TIMEOUT))
            except Exception:  # best-effort publisher or context going down: nothing to wait for
                pass

    def _publish(self, u: float, w: float, frame: str) -> None:
        if self._stamped:
            self._pub.publish(twist_stamped(self._node.get_clock().now().nanoseconds, frame, u, w))
        else:
            self._pub.publish(twist(u, w))


class LoopReport:
    """The loop's own timing: every ``report_period`` an info log line and a
    diagnostic_msgs/DiagnosticArray on /diagnostics (rate, period, compute
    time p50/p99/max from the input's arrival in the node to the command's
    publication, steps whose output was limited, state)."""

    def __init__(self, node, report_period: float) -> None:
        self._node = node
        self.stats = LoopStats(monotonic_ns())
        self.state = "waiting for input"
        self.level = DiagnosticStatus.OK
        self._pub = None
        self._timer = None
        if report_period > 0.0:
            self._pub = node.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
            self._timer = node.create_timer(report_period, self.report)

    def set_state(self, text: str, fault: bool = False) -> None:
        self.state = text
        self.level = DiagnosticStatus.WARN if fault else DiagnosticStatus.OK

    def report(self) -> None:
        s = self.stats.summary(monotonic_ns())
        name = self._node.get_fully_qualified_name()

        def ms(v: float) -> str:
            return "-" if math.isnan(v) else f"{v:.3f}"

        self._node.get_logger().info(
            f"loop: {s.steps} steps ({s.rate_hz:.1f} Hz), period mean {ms(s.period_mean_ms)} ms max "
            f"{ms(s.period_max_ms)} ms, compute p50 {ms(s.compute_p50_ms)} ms p99 {ms(s.compute_p99_ms)} ms "
            f"max {ms(s.compute_max_ms)} ms, limited {s.limited}; {self.state}")
        if self._pub is None:
            return
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        status = DiagnosticStatus(level=self.level, name=f"{name}: control loop", message=self.state,
                                  hardware_id=name)
        status.values = [KeyValue(key=k, value=v) for k, v in (
            ("steps", str(s.steps)), ("rate_hz", f"{s.rate_hz:.3f}"),
            ("period_mean_ms", ms(s.period_mean_ms)), ("period_max_ms", ms(s.period_max_ms)),
            ("compute_p50_ms", ms(s.compute_p50_ms)), ("compute_p99_ms", ms(s.compute_p99_ms)),
            ("compute_max_ms", ms(s.compute_max_ms)), ("limited_steps", str(s.limited)),
        )]
        msg.status = [status]
        self._pub.publish(msg)


def make_cmd_publisher(node, stamped: bool, p: dict[str, Any]):
    """The real-time cmd_vel publisher with the QoS parameters."""
    return node.create_publisher(TwistStamped if stamped else Twist, "cmd_vel",
                                 qos_from(p["cmd_vel_qos_reliability"], p["cmd_vel_qos_depth"]))


STALE_LOG_PERIOD = 2.0  # [s] throttle of the warnings while stopped by a fault


class RealtimeCommander:
    """What the two controllers share in real time (a mixin for their
    ParameterizedNode): taking odometry (rejecting invalid messages with a
    stop), stopping the output (one zero command, then quiet; state on the
    loop report), and the zero command at shutdown. A node using it has
    ``_out`` (CommandOutput), ``_report`` (LoopReport) and a ``_stop(reason,
    fault)`` that calls :meth:`_stop_output`."""

    _latest_odom = None
    _odom_arrival = 0
    _child_frame = ""

    def _accept_odom(self, msg):
        """The decoded odometry, or None after rejecting it (robot stopped)."""
        arrival = monotonic_ns()
        try:
            odom = odom_from_msg(msg)
        except InvalidMessage as exc:
            self._latest_odom = None
            self.get_logger().warning(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            self._stop(f"invalid odometry: {exc}", fault=True)
            return None
        self._latest_odom, self._odom_arrival = odom, arrival
        self._child_frame = msg.child_frame_id or self._child_frame
        return odom

    def _stop_output(self, reason: str, fault: bool) -> None:
        sent = self._out.stop(reason, warn=fault)
        self._report.set_state(f"stopped: {reason}", fault)
        self._report.stats.break_sequence()
        if fault and not sent:
            self.get_logger().warning(f"robot stopped: {reason}", throttle_duration_sec=STALE_LOG_PERIOD)

    def on_shutdown(self) -> None:
        if not self.p["lockstep"]:
            self._out.stop_at_shutdown()
