"""What a controller holds in real time (wall clock): the loop object
:class:`RealtimeLoop` -- odometry intake, the output stage
(:class:`~unicycle_control.nodes.output.RealtimeOutput`), the loop-timing
report, stopping -- and QoS from parameters.

None of this runs in lockstep: there every topic is reliable and deep, the
plant applies its own limits, and the controllers answer each step exactly as
the offline simulation does (:mod:`unicycle_control.nodes.lockstep`).
"""
from __future__ import annotations

import math
import os
import time
from typing import Any, Callable, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..core.limits import Limits
from ..core.timing import LoopStats
from .conversions import InvalidMessage, OdomState, odom_from_msg
from .gate import SubscriberGate
from .output import RealtimeOutput

RELIABILITY = {"reliable": ReliabilityPolicy.RELIABLE, "best_effort": ReliabilityPolicy.BEST_EFFORT}
DIAGNOSTICS_TOPIC = "/diagnostics"  # as diagnostic_updater publishes it


def qos_from(reliability: str, depth: int) -> QoSProfile:
    """A keep-last, volatile QoS profile from the ``*_qos_reliability`` and
    ``*_qos_depth`` parameters."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=int(depth), reliability=RELIABILITY[reliability],
                      durability=DurabilityPolicy.VOLATILE)


def limits_from(p: dict[str, Any]) -> Limits:
    return Limits.from_params(p)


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


class RealtimeLoop:
    """The real-time loop a controller node holds (one per node, made in its
    ``__init__`` when ``lockstep`` is false).

    It subscribes ``odom`` (decoding it, rejecting invalid messages with a
    stop), owns the cmd_vel output stage and the loop report, and stops the
    robot (one zero command, then quiet; the state on the report). The node
    decides when to step and calls :meth:`send` with the law's command.

    Attributes:
        output: the output stage (limits, faults, one zero then quiet).
        report: the loop-timing report (log and /diagnostics).
        odom: the latest valid odometry (None before the first, or after an invalid one).
        odom_arrival: its arrival [ns, monotonic].
        odom_frame: its header.frame_id.
        child_frame: the base frame of the odometry (the commands' frame unless base_frame_id is set).
    """

    def __init__(self, node, *, running: str, on_odom: Callable[[int], None] | None = None,
                 on_stop: Callable[[], None] | None = None, gated: Sequence[tuple[Any, int]] = ()) -> None:
        """``gated``: the node's other (publisher, wait_for_* count) pairs of
        the start gate (nodes/gate.py), besides cmd_vel's ``wait_for_subscribers``."""
        p = node.p
        self._node = node
        self._p = p  # the node's live parameter values
        self._running = running  # state name while commands go out ("tracking", "compensating")
        self._on_odom = on_odom
        self._on_stop = on_stop
        stamped = p["enable_stamped_cmd_vel"]
        self.output = RealtimeOutput(node, make_cmd_publisher(node, stamped, p), stamped=stamped,
                                     limits=limits_from(p), period=p["period"])
        self.gate = SubscriberGate(node, [(self.output.cmd.publisher, p["wait_for_subscribers"]), *gated],
                                   p["run_nodes"])
        self.report = LoopReport(node, p["report_period"])
        self.odom: OdomState | None = None
        self.odom_arrival = 0
        self.odom_frame = ""
        self.child_frame = "base_link"
        node.create_subscription(Odometry, "odom", self._take_odom, qos_from(p["odom_qos_reliability"], p["odom_qos_depth"]))
        apply_thread_priority(node, p["thread_priority"])

    @property
    def topic_name(self) -> str:
        return self.output.cmd.topic_name

    def describe(self) -> str:
        p = self._p
        return (f"odom {p['odom_qos_reliability']}, cmd_vel {p['cmd_vel_qos_reliability']}; limits u {p['u_max']:g} m/s, "
                f"w {p['w_max']:g} rad/s, du {p['du_max']:g} m/s^2, dw {p['dw_max']:g} rad/s^2"
                + ("" if self.gate.is_open else f"; no command before {self.gate.describe()} (matched)"))

    def frame(self) -> str:
        """header.frame_id of the commands: base_frame_id, else the odometry's child frame."""
        return self._p["base_frame_id"] or self.child_frame

    def _take_odom(self, msg) -> None:
        arrival = monotonic_ns()
        try:
            odom = odom_from_msg(msg)
        except InvalidMessage as exc:
            self.odom = None
            self._node.get_logger().warning(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            self.stop(f"invalid odometry: {exc}", fault=True)
            return
        self.odom, self.odom_arrival, self.odom_frame = odom, arrival, msg.header.frame_id
        self.child_frame = msg.child_frame_id or self.child_frame
        if self._on_odom is not None:
            self._on_odom(arrival)

    def odom_problem(self, now: int) -> tuple[str, bool] | None:
        """Why the odometry does not allow a step at ``now`` [ns, monotonic]
        (reason, is it a fault), or None."""
        if self.odom is None:
            return "no valid odometry yet", True
        age = (now - self.odom_arrival) / 1e9
        if age > self._p["odom_timeout"]:
            return f"odometry stale: none for {age:.2f} s > odom_timeout {self._p['odom_timeout']:g} s", True
        return None

    def send(self, u: float, w: float, arrival: int, inputs: Callable[[], str]) -> bool:
        """Publish the law's command (u, w) for the input that arrived at
        ``arrival`` [ns, monotonic]; ``inputs()`` describes that input (for a
        fault). False when it was a fault (nothing but a zero published), or
        before the start gate opened (nothing published: the run's
        subscribers, the base among them, are not all listening yet)."""
        if not self.gate.check():
            return False
        was_active = self.output.active
        out = self.output.send(u, w, self.frame(), arrival, (self.odom.u, self.odom.w), inputs)
        if out is None:
            self._stopped(f"fault: {self.output.fault.cause}", True)
            return False
        self.report.stats.record(arrival, monotonic_ns(), bool(self.output.last_bound))
        if not was_active:
            self.report.set_state(self._running)
            self._node.get_logger().info(self._running)
        return True

    def fault(self, cause: str) -> None:
        """A non-finite intermediate the node found before the output stage."""
        self.output.report_fault(cause, self.frame())
        self._stopped(f"fault: {cause}", True)

    def stop(self, reason: str, fault: bool) -> None:
        """Stop the robot: one zero command if it was moving, then quiet."""
        sent = self.output.stop(reason, warn=fault)
        self._stopped(f"stopped: {reason}", fault)
        if fault and not sent:
            self._node.get_logger().warning(f"robot stopped: {reason}", throttle_duration_sec=STALE_LOG_PERIOD)

    def _stopped(self, state: str, fault: bool) -> None:
        self.report.set_state(state, fault)
        self.report.stats.break_sequence()
        if self._on_stop is not None:
            self._on_stop()

    def apply(self, p: dict[str, Any]) -> None:
        """Parameters changed: the limits hold from the next command."""
        self.output.limits = limits_from(p)

    def shutdown(self) -> None:
        self.output.stop_at_shutdown()
