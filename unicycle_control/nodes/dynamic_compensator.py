"""``dynamic_compensator``: the adaptive dynamic compensation of eq. 10/11
with the robust adaptive law of eq. 13.

Subscribes the kinematic controller's desired velocities
(``cmd_vel_desired``) and ``odom`` (measured u, w: the twist in the
odometry's ``child_frame_id``), publishes the compensated command ``cmd_vel``
(u_ref, w_ref) and the estimate in use, ``theta_hat``
(std_msgs/Float64MultiArray, 6 values), once per step.

The node picks its mode once, at start-up: :class:`LockstepCompensation`
(computes once it holds a desired command and odom with the same stamp;
docs/interfaces.md; nothing else below applies) or
:class:`RealtimeCompensation`. In both, a non-finite input, command or
estimate is never published: the core's step refuses it, its state as
before that step (core.compensator.DynamicCompensator.step); it is a fault,
handled as a stop (one zero command, the cause logged, then quiet;
nodes/output.py; the derivative forgotten once), so the next finite input
is compensated as after a stop with the estimate of before the fault. Gains
the core cannot keep finite (core.compensator.finite_problem) are refused
when set.

With ``compensate: false`` the desired velocities pass through (the
estimate held, theta_hat still published): the kinematic controller alone,
for a base that follows its command within a control period
(``unicycle-identify`` says which; everything below applies unchanged). So
they do with ``theta_source: none`` (the default: no theta of the robot
given), whatever ``compensate`` says, and the start-up log says so in one
line and how to identify the robot, or, when theta_hat0 is not the paper's
start (a theta file without theta_source), to add ``theta_source:
identified`` to the file that sets it (core.compensator.compensates);
``theta_source: identified`` (what ``unicycle-identify --out`` writes) or
``paper`` (the paper's Case III) lets the compensation run from theta_hat0.

With ``measurement_delay`` > 0 the law's u, w are the odometry's predicted
over that delay from the commands this node sent (core.predictor; in real
time the commands after the output limits).

The estimate is projected onto the box [``theta_min``, ``theta_max``] after
every update of eq. 13 (default +-1e100: no bound beyond the core's
envelope; theta_min_i = theta_max_i holds theta_hat_i fixed); theta_hat0
must lie in it.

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
import sys
from typing import Any

from geometry_msgs.msg import Twist, TwistStamped
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from ..core.compensator import (DEFAULT_THETA_HAT0, CompensatorGains, CompensatorOutput, DynamicCompensator,
                                 compensates, mode)
from ..core.geometry import seconds_to_ns
from ..core.numeric import NonFiniteError
from .common import RELIABLE_DEEP, ConfigError, ParameterizedNode, params_file_of, run
from .conversions import InvalidMessage, OdomState, stamp_ns
from .lockstep import LockstepMode
from .output import LockstepOutput
from .realtime import RealtimeLoop, limits_from, monotonic_ns, qos_from
from .view_cdr import Template, twist_stamped_from_cdr

DESIRED_QOS_DEPTH = 10
#: The start-up line of a compensator asked to compensate without a theta of the robot.
NO_THETA = ("no identified theta (theta_source: none): passing the kinematic command through; drive an excitation "
            "run, run unicycle-identify BAG --out robot_theta.yaml and pass that file (--params-file "
            "robot_theta.yaml; robot.launch.py theta_file:=robot_theta.yaml), or set theta_source: paper for the "
            "paper's Pioneer estimate")
#: The start-up line instead, when theta_hat0 is not the paper's start (a theta file of
#: unicycle-identify without theta_source): what to add, and where (the file that sets it).
THETA_NOT_NAMED = ("theta_hat0 is set but theta_source is none: add theta_source: identified to {where} if it is "
                   "your robot's identified theta (until then the kinematic command passes through)")
WATCHDOG_RATE = 20.0  # [Hz] most frequent check for stale inputs


def theta_msg(theta) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label="theta_hat", size=6, stride=6)]
    msg.data = [float(v) for v in theta]
    return msg


class DynamicCompensatorNode(ParameterizedNode):
    TABLE = "dynamic_compensator"
    READ_ONLY = frozenset({"lockstep", "period", "enable_stamped_cmd_vel", "theta_hat0", "theta_source", "measurement_delay",
                           "odom_qos_reliability", "odom_qos_depth", "cmd_vel_qos_reliability", "cmd_vel_qos_depth",
                           "cmd_vel_desired_qos_reliability", "report_period", "thread_priority"})

    def __init__(self, **kwargs: Any) -> None:
        """``kwargs`` go to rclpy's Node (e.g. ``context``, ``parameter_overrides``)."""
        super().__init__("dynamic_compensator", **kwargs)
        p = self.p
        if p["lockstep"] and not p["enable_stamped_cmd_vel"]:
            raise ConfigError("dynamic_compensator: lockstep needs stamped commands (enable_stamped_cmd_vel: true)")
        self.comp = DynamicCompensator(CompensatorGains.from_params(p), tuple(p["theta_hat0"]), p["adapt"], p["adapt_start"],
                                       compensates(p["compensate"], p["theta_source"]), p["measurement_delay"])
        self.mode = LockstepCompensation(self) if p["lockstep"] else RealtimeCompensation(self)
        self.get_logger().info(
            f"compensating {self.resolve_topic_name('cmd_vel_desired')} -> {self.mode.topic_name} "
            f"({'geometry_msgs/TwistStamped' if p['enable_stamped_cmd_vel'] else 'geometry_msgs/Twist'}); "
            f"{self._mode_text()}; {self.mode.describe()}")
        if p["compensate"] and p["theta_source"] == "none":
            self.get_logger().warning(self._no_theta_text())

    def _no_theta_text(self) -> str:
        """What to do about compensate without theta_source: with a
        theta_hat0 of its own, name theta_source (and the file to add it
        to); else how to identify the robot. Either way the command passes
        through: theta_hat0 alone does not say whose theta it is."""
        if all(math.isclose(v, d, rel_tol=1e-12, abs_tol=0.0) for v, d in zip(self.p["theta_hat0"], DEFAULT_THETA_HAT0)):
            return NO_THETA
        where = params_file_of(sys.argv, self.get_name(), "theta_hat0", self.get_namespace())
        return THETA_NOT_NAMED.format(where=where or "its parameters")

    def _mode_text(self) -> str:
        p = self.p
        if not p["compensate"]:
            return "compensation off (compensate: false): desired velocities passed through"
        if p["theta_source"] == "none":
            return "compensation off (theta_source: none): desired velocities passed through"
        delay = f"; velocities predicted over a measurement delay of {p['measurement_delay']:g} s" if p["measurement_delay"] > 0 else ""
        return (f"compensation {mode(True, p['adapt'])} from the {p['theta_source']} theta_hat0, adaptation "
                f"{'on from t = %g s' % p['adapt_start'] if p['adapt'] else 'off'}{delay}")

    def check_parameters(self, values) -> None:
        # The core's own checks: gains and box (CompensatorGains), theta_hat0 finite-safe and in the box.
        DynamicCompensator(CompensatorGains.from_params(values), tuple(values["theta_hat0"]))
        limits_from(values)

    def on_parameters(self, changed) -> None:
        self.comp.gains = CompensatorGains.from_params(self.p)
        self.comp.adapt = self.p["adapt"]
        self.comp.compensate = compensates(self.p["compensate"], self.p["theta_source"])
        self.comp.adapt_start = self.p["adapt_start"]
        self.mode.apply(self.p, changed)

    def on_shutdown(self) -> None:
        self.mode.shutdown()

    def compensate(self, t: float, ud: float, wd: float, odom: OdomState, adapt_enabled: bool = True
                   ) -> tuple[CompensatorOutput | None, str | None]:
        """One step of the compensator at ``t`` [s]: its output and None, or
        None and the fault's cause (a non-finite input, command or estimate:
        the core kept its state as before the step; the caller stops, which
        resets the derivative)."""
        try:
            return self.comp.step(t, ud, wd, odom.u, odom.w, adapt_enabled=adapt_enabled), None
        except NonFiniteError as exc:
            return None, f"{exc}; estimate kept, derivative reset"


class LockstepCompensation(LockstepMode):
    """Lockstep: one command (and estimate) per step, once the desired
    command and the odometry of the step are in; t counts from the first
    step's stamp."""

    def __init__(self, node: DynamicCompensatorNode) -> None:
        output = LockstepOutput(node, node.create_publisher(TwistStamped, "cmd_vel", RELIABLE_DEEP), stamped=True)
        self.pub_theta = node.create_publisher(Float64MultiArray, "theta_hat", RELIABLE_DEEP)
        super().__init__(node, output, [(output.cmd.publisher, node.p["wait_for_subscribers"]),
                                        (self.pub_theta, node.p["wait_for_theta_subscribers"])], odom_input=1)
        self.origin_ns: int | None = None  # stamp of t = 0
        # The estimate's CDR bytes from a template (theta_msg's message; view_cdr.Template).
        self._theta_bytes = Template(theta_msg([0.0] * 6), [f"data[{i}]" for i in range(6)])
        node.create_subscription(TwistStamped, "cmd_vel_desired", self._take_desired, RELIABLE_DEEP, raw=True)
        self.announce(f"{node.resolve_topic_name('cmd_vel_desired')} and {node.resolve_topic_name('odom')} "
                      "stamped with the same simulated step (from kinematic_controller and robot_sim)")

    def _take_desired(self, data: bytes) -> None:
        """A desired command, as its CDR bytes (raw: read by view_cdr.twist_stamped_from_cdr)."""
        try:
            stamp, ud, wd = twist_stamped_from_cdr(data)
        except InvalidMessage as exc:
            self._node.get_logger().warning(f"desired command rejected: {exc}", throttle_duration_sec=1.0)
            return
        self.join.offer(0, stamp, (ud, wd))

    def _step(self, stamp: int, vd: tuple[float, float], odom: OdomState) -> None:
        if self.origin_ns is None:
            self.origin_ns = stamp
        out, fault = self._node.compensate((stamp - self.origin_ns) / 1e9, vd[0], vd[1], odom)
        frame = self._node.p["base_frame_id"] or self.odom.child_frame
        if fault is not None:
            self._node.comp.reset_derivative()  # a stop (real time: the loop's on_stop)
            self.output.report_fault(stamp, frame, fault,
                                     ((self.pub_theta, self._theta_bytes.bytes(*self._node.comp.theta_hat)),))
            return
        self.output.answer(stamp, frame, out.u_ref, out.w_ref, ((self.pub_theta, self._theta_bytes.bytes(*out.theta_hat)),))


class RealtimeCompensation:
    """Real time: compensates each desired command with the latest odometry;
    t is the desired command's stamp (the node clock's time for an unstamped
    Twist) counted from ``time_origin`` (0: from the first command)."""

    def __init__(self, node: DynamicCompensatorNode) -> None:
        p = node.p
        self._node = node
        self._p = p
        self.pub_theta = node.create_publisher(Float64MultiArray, "theta_hat", qos_from("reliable", DESIRED_QOS_DEPTH))
        self.loop = RealtimeLoop(node, running="compensating", on_stop=node.comp.reset_derivative,
                                 gated=[(self.pub_theta, p["wait_for_theta_subscribers"])])
        # Every cmd_vel, zeros of a stop or fault included, is followed by its theta_hat (the
        # estimate the command used; for a zero, the one held), so the i-th of each pair up.
        self._theta_used: tuple[float, ...] | None = None
        self.loop.output.cmd.after_publish = self._publish_theta
        self.origin_ns: int | None = self._time_origin_ns()  # node-clock time of t = 0
        self.desired_arrival: int | None = None  # [ns, monotonic] of the latest desired command
        self.last_t: float | None = None  # [s] t of the last step
        msg_type = TwistStamped if p["enable_stamped_cmd_vel"] else Twist
        node.create_subscription(msg_type, "cmd_vel_desired", self._take_desired,
                                 qos_from(p["cmd_vel_desired_qos_reliability"], DESIRED_QOS_DEPTH))
        node.create_timer(max(p["period"], 1.0 / WATCHDOG_RATE), self._watchdog)

    @property
    def topic_name(self) -> str:
        return self.loop.topic_name

    def describe(self) -> str:
        return f"real time; {self.loop.describe()}"

    def _time_origin_ns(self) -> int | None:
        return seconds_to_ns(self._p["time_origin"]) if self._p["time_origin"] > 0 else None

    def _take_desired(self, msg) -> None:
        arrival = monotonic_ns()
        self.desired_arrival = arrival
        stamped = isinstance(msg, TwistStamped)
        tw = msg.twist if stamped else msg
        ud, wd = tw.linear.x, tw.angular.z
        if not (math.isfinite(ud) and math.isfinite(wd)):
            self._node.get_logger().warning("desired velocity rejected: NaN or inf", throttle_duration_sec=1.0)
            self.loop.stop("invalid desired velocity", fault=True)
            return
        if ud == 0.0 and wd == 0.0:
            self.loop.stop("the desired velocity is zero (upstream stopped)", fault=False)
            return
        problem = self.loop.odom_problem(arrival)
        if problem is not None:
            self.loop.stop(*problem)
            return
        stamp = stamp_ns(msg.header.stamp) if stamped else 0
        if stamp <= 0:
            stamp = self._node.get_clock().now().nanoseconds
        if self.origin_ns is None:
            self.origin_ns = stamp
        t = (stamp - self.origin_ns) / 1e9
        if self.last_t is not None and not 0.0 < t - self.last_t <= self._p["desired_timeout"]:
            # Stamps out of order or far apart (an upstream clock jump): no derivative, no Euler step across it.
            self._node.comp.reset_derivative()
        self.last_t = t
        odom = self.loop.odom
        # Anti-windup: after a command the velocity limits clipped, the velocity error is the limiter's,
        # not a parameter error (acceleration-limit steps adapt: noise alone makes them bind often).
        bound = self.loop.output.last_bound
        out, fault = self._node.compensate(t, ud, wd, odom, adapt_enabled=not ("u_max" in bound or "w_max" in bound))
        if fault is not None:
            self.loop.fault(fault)  # a stop: on_stop resets the derivative
            return
        self._theta_used = out.theta_hat
        try:
            sent = self.loop.send(out.u_ref, out.w_ref, arrival,
                                  lambda: f"desired ({ud!r}, {wd!r}), measured ({odom.u!r}, {odom.w!r})")
        finally:
            self._theta_used = None
        if sent:
            self._node.comp.command_sent(t, *self.loop.output.last_sent)  # after the output limits, for the predictor

    def _publish_theta(self) -> None:
        self.pub_theta.publish(theta_msg(self._theta_used if self._theta_used is not None else self._node.comp.theta_hat))

    def _watchdog(self) -> None:
        now = monotonic_ns()
        if self.desired_arrival is None:
            return  # nothing to compensate yet
        problem = self.loop.odom_problem(now)
        if problem is not None:
            self.loop.stop(*problem)
            return
        age = (now - self.desired_arrival) / 1e9
        if age > self._p["desired_timeout"]:
            self.loop.stop(f"no desired velocity for {age:.2f} s > desired_timeout {self._p['desired_timeout']:g} s", False)

    def apply(self, p: dict[str, Any], changed) -> None:
        self.loop.apply(p)
        if "time_origin" in changed:
            self.origin_ns = self._time_origin_ns()
            self._node.comp.reset_derivative()  # t jumps: no derivative or Euler step across the jump

    def shutdown(self) -> None:
        self.loop.shutdown()


def main(args: list[str] | None = None) -> int:
    return run(DynamicCompensatorNode, args, prog="dynamic_compensator")


if __name__ == "__main__":
    raise SystemExit(main())
