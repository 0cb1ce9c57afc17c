"""The output stage of the two controllers: every command they publish
passes here, in lockstep and in real time.

Whatever the control law computed:

* nothing non-finite is ever published. A non-finite command (or a
  non-finite intermediate the node reports) is a **fault**: one zero command
  (unless the last command already was a zero), one error line naming the
  cause, then nothing until a finite command comes (the line "fault cleared"
  then says how many commands were withheld);
* real time (:class:`RealtimeOutput`): within ``u_max``/``w_max`` -- a
  lowered limit holds from the next command -- and within ``du_max``/``dw_max``
  of the previous output (:func:`unicycle_control.core.limits.limit_command`);
* lockstep (:class:`LockstepOutput`): the command as computed, stamped with
  the step (the simulated plant limits itself, so the graph reproduces the
  offline simulation); a resent step gets the same answer again.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

from rclpy.duration import Duration

from ..core.limits import clip_velocity, limit_command
from ..core.numeric import all_finite
from .conversions import twist, twist_stamped
from .gate import when_open
from .view_cdr import TwistStampedEncoder

STOP_ACK_TIMEOUT = 0.5  # [s] at shutdown: wait this long for the zero command to be acknowledged
LIMIT_LOG_PERIOD = 5.0  # [s] throttle of the "limits bind" report


class CommandPublisher:
    """Builds and publishes one cmd_vel message: TwistStamped (stamp [ns] and
    frame id) or Twist, as ``enable_stamped_cmd_vel`` chose; keeps the last
    one, and whether it was a zero. ``after_publish()``, if set, runs right
    after each message is published (a node's companion message: the
    compensator's estimate goes with every command, zeros included)."""

    def __init__(self, publisher, stamped: bool) -> None:
        self.publisher = publisher
        self.stamped = stamped
        self.last = None  # the last message published
        self.last_was_zero = False
        self.after_publish: Callable[[], None] | None = None
        self._encoder: TwistStampedEncoder | None = None  # build_cdr's, made at its first call

    @property
    def topic_name(self) -> str:
        return self.publisher.topic_name

    def build(self, stamp: int, frame: str, u: float, w: float):
        """The message of (u, w), kept as the last one (not published)."""
        msg = twist_stamped(stamp, frame, u, w) if self.stamped else twist(u, w)
        self.last, self.last_was_zero = msg, (u == 0.0 and w == 0.0)
        return msg

    def build_cdr(self, stamp: int, frame: str, u: float, w: float):
        """:meth:`build` as the TwistStamped's CDR bytes, written from a
        template (view_cdr.TwistStampedEncoder: the same bytes, a fifth of
        the cost; a Twist is built as a message)."""
        if not self.stamped:
            return self.build(stamp, frame, u, w)
        if self._encoder is None:
            self._encoder = TwistStampedEncoder()
        data = self._encoder.encode(stamp, frame, u, w)
        self.last, self.last_was_zero = data, (u == 0.0 and w == 0.0)
        return data

    def publish(self, stamp: int, frame: str, u: float, w: float) -> None:
        self.publisher.publish(self.build(stamp, frame, u, w))
        if self.after_publish is not None:
            self.after_publish()


class FaultLatch:
    """The fault state of an output: a non-finite command opens an episode
    (logged once, with its cause), a finite one closes it."""

    def __init__(self, logger) -> None:
        self._logger = logger
        self.cause: str | None = None  # the open episode's cause, None when healthy
        self.withheld = 0  # commands withheld in the open episode

    def open(self, cause: str) -> bool:
        """Record a non-finite command; True when it opens a new episode."""
        self.withheld += 1
        if self.cause is not None:
            return False
        self.cause = cause
        self._logger.error(f"fault: {cause}; not published: one zero command, then quiet until a finite command")
        return True

    def close(self) -> None:
        if self.cause is not None:
            self._logger.warning(f"fault cleared: {self.withheld} non-finite command(s) withheld ({self.cause})")
        self.cause, self.withheld = None, 0


class RealtimeOutput:
    """The cmd_vel output of a controller in real time.

    :meth:`send` publishes a command of the control law limited in velocity,
    then in acceleration from the previous output (:mod:`unicycle_control.core.limits`),
    stamped with the node clock and the base frame; a non-finite one is a
    fault (module docstring). :meth:`stop` publishes one zero command if the
    output was active and then nothing until the next :meth:`send` (so a
    twist_mux below can hand over). After a stop the acceleration limit ramps
    from the measured velocity given to :meth:`send`, over one period.
    """

    def __init__(self, node, publisher, *, stamped: bool, limits, period: float) -> None:
        self._node = node
        self.cmd = CommandPublisher(publisher, stamped)
        self.limits = limits  # core.limits limits; replaced at runtime by the node
        self.period = period  # [s]
        self.fault = FaultLatch(node.get_logger())
        self.active = False  # a non-zero command is out
        self.last_bound: tuple[str, ...] = ()  # limits that changed the last command
        self.last_sent = (0.0, 0.0)  # [m/s, rad/s] the last command published by send (after the limits)
        self.limited_since_log = 0
        self._prev = (0.0, 0.0)  # [m/s, rad/s] last output
        self._prev_ns = 0  # [ns, monotonic] its time
        self._frame = ""
        self._limit_logged_ns = -(1 << 62)

    def send(self, u: float, w: float, frame: str, now_ns: int, measured: tuple[float, float],
             inputs: Callable[[], str] = lambda: "") -> tuple[float, float] | None:
        """Limit, stamp and publish (u, w); ``now_ns`` is a monotonic time
        (for the acceleration limit), ``measured`` the robot's (u, w),
        ``inputs()`` describes what the command came from (for a fault).
        Returns the command published, or None (a fault)."""
        if not all_finite(u, w):
            self.report_fault(f"the control law gave ({u!r}, {w!r}) from {inputs()}", frame)
            return None
        if self.active:
            # The previous output clipped to the current velocity limits: a lowered limit holds at once.
            prev, dt = clip_velocity(self.limits, *self._prev), max((now_ns - self._prev_ns) / 1e9, 1e-6)
        else:
            prev, dt = clip_velocity(self.limits, *measured), self.period
        out = limit_command(self.limits, u, w, prev[0], prev[1], dt)
        if not all_finite(out.u, out.w):  # cannot happen for finite inputs; never publish it if it does
            self.report_fault(f"the output limits gave ({out.u!r}, {out.w!r}) from ({u!r}, {w!r})", frame)
            return None
        self.fault.close()
        self.cmd.publish(self._node.get_clock().now().nanoseconds, frame, out.u, out.w)
        self._prev, self._prev_ns, self._frame = (out.u, out.w), now_ns, frame
        self.last_sent = (out.u, out.w)
        self.active = True
        self.last_bound = out.bound
        if out.bound:
            self._log_bound(u, w, out, now_ns)
        return out.u, out.w

    def report_fault(self, cause: str, frame: str | None = None) -> None:
        """A non-finite command or intermediate: one zero (unless the last
        command was one), logged once with ``cause``, then quiet."""
        self.fault.open(cause)
        if not self.cmd.last_was_zero:
            self.cmd.publish(self._node.get_clock().now().nanoseconds, frame or self._frame, 0.0, 0.0)
        self._go_quiet()

    def stop(self, reason: str, *, warn: bool = False) -> bool:
        """One zero command if the output was active; True if one was sent."""
        if not self.active:
            return False
        self.cmd.publish(self._node.get_clock().now().nanoseconds, self._frame, 0.0, 0.0)
        self._go_quiet()
        # Two call sites: rclpy refuses one call site with two severities.
        if warn:
            self._node.get_logger().warning(f"stopped ({reason}): sent one zero command, now quiet")
        else:
            self._node.get_logger().info(f"stopped ({reason}): sent one zero command, now quiet")
        return True

    def _go_quiet(self) -> None:
        """After the zero: nothing active, no limit bound, the next command ramps from rest."""
        self.active = False
        self.last_bound = ()
        self._prev = (0.0, 0.0)

    def stop_at_shutdown(self) -> None:
        """At shutdown: the zero command, acknowledged before the node goes (reliable publishers)."""
        if self.stop("node shutting down"):
            try:
                self.cmd.publisher.wait_for_all_acked(Duration(seconds=STOP_ACK_TIMEOUT))
            except Exception:  # best-effort publisher or context going down: nothing to wait for
                pass

    def _log_bound(self, u: float, w: float, out, now_ns: int) -> None:
        self.limited_since_log += 1
        if now_ns - self._limit_logged_ns >= LIMIT_LOG_PERIOD * 1e9:  # throttled here: rclpy's throttle inspects the stack
            self._node.get_logger().info(
                f"output limited by {', '.join(out.bound)}: ({u:.3f} m/s, {w:.3f} rad/s) -> "
                f"({out.u:.3f} m/s, {out.w:.3f} rad/s); {self.limited_since_log} limited command(s) "
                f"since the last report")
            self._limit_logged_ns, self.limited_since_log = now_ns, 0


class LockstepOutput:
    """The cmd_vel output of a controller in lockstep: one answer per step,
    stamped with the step; the same answer again for a resent step.

    :meth:`answer` publishes (u, w) (as the message's CDR bytes,
    :meth:`CommandPublisher.build_cdr`) and the node's other messages of the
    step (``extra``: (publisher, message or its bytes) pairs, e.g. the
    estimate); a non-finite
    command is a fault: the first one of an episode answers with a zero
    command (and ``extra``), later ones with nothing (the plant then waits:
    the run stalls and says so rather than compute on with a wrong command).
    With :meth:`hold_until`, nothing goes out before a start gate is open
    (nodes/gate.py): an answer computed before is held, resends of its step
    change nothing, and it goes out when the gate opens.
    """

    def __init__(self, node, publisher, *, stamped: bool) -> None:
        self._node = node
        self.cmd = CommandPublisher(publisher, stamped)
        self.fault = FaultLatch(node.get_logger())
        self._answer: tuple[Any, Sequence[tuple[Any, Any]]] | None = None  # the answer to the last step
        self._gate = None

    def hold_until(self, gate) -> None:
        """Publish nothing before ``gate`` (a SubscriberGate) is open."""
        self._gate = gate
        when_open(self._node, gate, self._on_gate_open)

    def _on_gate_open(self) -> None:
        if self._answer is not None:
            self._node.get_logger().info(f"subscribers matched ({self._gate.counts()}): sending the held answer")
            self._publish_answer()

    def answer(self, stamp: int, frame: str, u: float, w: float, extra: Sequence[tuple[Any, Any]] = (),
               inputs: Callable[[], str] = lambda: "") -> None:
        """The step's answer (u, w) stamped ``stamp`` [ns]; ``inputs()``
        describes what it came from (for a fault)."""
        if not all_finite(u, w):
            self.report_fault(stamp, frame, f"the control law gave ({u!r}, {w!r}) from {inputs()}", extra)
            return
        self.fault.close()
        self._send(stamp, frame, u, w, extra)

    def report_fault(self, stamp: int, frame: str, cause: str, extra: Sequence[tuple[Any, Any]] = ()) -> None:
        """A non-finite command or intermediate: the first of an episode is
        answered with a zero command, later ones with nothing."""
        if self.fault.open(f"step at {stamp} ns: {cause}"):
            self._send(stamp, frame, 0.0, 0.0, extra)
        else:
            self._answer = None  # quiet

    def _send(self, stamp: int, frame: str, u: float, w: float, extra: Sequence[tuple[Any, Any]]) -> None:
        self._answer = (self.cmd.build_cdr(stamp, frame, u, w), extra)
        if self._gate is None or self._gate.is_open:
            self._publish_answer()

    def _publish_answer(self) -> None:
        msg, extra = self._answer
        self.cmd.publisher.publish(msg)
        for pub, m in extra:
            pub.publish(m)

    def resend(self) -> None:
        """The step was sent again (lost messages, discovery): the same answer
        (a held one goes out when the gate opens)."""
        if self._answer is not None and (self._gate is None or self._gate.is_open):
            self._publish_answer()
