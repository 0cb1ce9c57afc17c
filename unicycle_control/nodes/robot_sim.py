"""``robot_sim``: the simulated robot plant of the core.

Subscribes ``cmd_vel`` (geometry_msgs/TwistStamped; Twist with
``enable_stamped_cmd_vel: false``), publishes ``odom`` (measured: with the
reference model's noise when ``noise`` is on), ``ground_truth`` (the true
state) and, in lockstep, ``/clock``. ``model: physics`` simulates a MuJoCo
base (core.physics, ``physics_preset``): wheel servos inside the physics
steps, ``odom`` from its wheel-encoder dead reckoning, ``ground_truth`` from
the physics; in real time set ``period: 0.02`` for the 50 Hz odometry of a
diff_drive_controller.

Lockstep (``lockstep: true``, use with ``use_sim_time``): the plant advances
one period only when the command stamped with the current step time has
arrived; if none comes within ``resend_period`` of wall time the step is
republished unchanged. Step 0 waits for the ``wait_for_*subscribers`` of
``odom``, ``ground_truth`` and ``/clock``, matched on the writers' side
(nodes/gate.py), so every subscriber of the run gets every step. Real
time (``lockstep: false``): a wall-clock timer at ``period`` integrates with
the latest command (zero when none, or when the last one is older than
0.5 s), from the first tick at which ``odom``'s and ``ground_truth``'s
subscribers are matched.
"""
from __future__ import annotations

import time

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

from ..core.geometry import base_from_h, ns_to_seconds, period_ns
from ..core.model import Limits, PlantState, RobotParams, make_plant
from ..core.noise import MeasurementNoise
from ..core.simulation import physics_params
from .common import RELIABLE_DEEP, ConfigError, ParameterizedNode, run
from .conversions import InvalidMessage
from .gate import SubscriberGate, when_open
from .view_cdr import OdometryEncoder, Template, twist_stamped_from_cdr

COMMAND_TIMEOUT = 0.5  # [s] real time: a command older than this counts as zero


class RobotSim(ParameterizedNode):
    TABLE = "robot_sim"
    READ_ONLY = frozenset({"lockstep", "period", "model", "physics_preset", "physics_file", "noise", "noise_seed", "x0", "y0", "psi0", "enable_stamped_cmd_vel"})

    def __init__(self) -> None:
        super().__init__()
        p = self.p
        if p["lockstep"] and not p["enable_stamped_cmd_vel"]:
            raise ConfigError("robot_sim: lockstep needs stamped commands (enable_stamped_cmd_vel: true)")
        self._period_ns = period_ns(p["period"])
        self._build_plant(PlantState(p["x0"], p["y0"], p["psi0"]))
        self._noise = MeasurementNoise(p["noise_seed"], p["noise_std_xy"], p["noise_std_uw"], enabled=p["noise"])
        self._k = 0
        self._steps = int(round(p["duration"] / p["period"])) if p["duration"] > 0 else None
        self._finished = False
        self._cmd = (0.0, 0.0)
        self._cmd_wall = None
        self._pending: tuple[bytes, bytes, bytes] | None = None
        self._odom_bytes = OdometryEncoder()
        self._clock_bytes = Template(Clock(), ["clock.sec", "clock.nanosec"])
        self._last_sent = 0.0
        self.pub_odom = self.create_publisher(Odometry, "odom", RELIABLE_DEEP)
        self.pub_truth = self.create_publisher(Odometry, "ground_truth", RELIABLE_DEEP)
        cmd_type = TwistStamped if p["enable_stamped_cmd_vel"] else Twist
        if p["lockstep"]:  # raw: the command's stamp and numbers read from its bytes
            self.create_subscription(cmd_type, "cmd_vel", self._on_lockstep_cmd, RELIABLE_DEEP, raw=True)
        else:
            self.create_subscription(cmd_type, "cmd_vel", self._on_cmd, RELIABLE_DEEP)
        wants = [(self.pub_odom, p["wait_for_subscribers"]), (self.pub_truth, p["wait_for_truth_subscribers"])]
        if p["lockstep"]:
            self.pub_clock = self.create_publisher(Clock, "/clock", RELIABLE_DEEP)
            wants.append((self.pub_clock, p["wait_for_clock_subscribers"]))
        self._gate = SubscriberGate(self, wants, p["run_nodes"])
        if p["lockstep"]:
            self.create_timer(min(0.05, p["resend_period"] / 2), self._lockstep_watchdog, clock=self._wall_clock())
            self.get_logger().info(
                f"lockstep: {self._steps} steps of {p['period']} s, {p['model']} model; "
                f"waiting for {self._gate.describe()} (matched) before step 0")
            when_open(self, self._gate, self._start)
        else:
            self.create_timer(p["period"], self._realtime_step)
            self.get_logger().info(f"real time: stepping every {p['period']} s, {p['model']} model")

    def _wall_clock(self):
        from rclpy.clock import Clock as RosClock, ClockType

        return RosClock(clock_type=ClockType.STEADY_TIME)

    def _robot(self) -> RobotParams:
        p = self.p
        return RobotParams(theta=tuple(p["theta"]), a=p["a"], limits=Limits.from_params(p))

    def _build_plant(self, state: PlantState) -> None:
        p = self.p
        self._plant = make_plant(p["model"], self._robot(), state, p["substeps"], physics_params(p))

    def check_parameters(self, values) -> None:
        RobotParams(theta=tuple(values["theta"]), a=values["a"],
                    limits=Limits.from_params(values))

    def on_parameters(self, changed) -> None:
        if set(changed) & {"theta", "a", "u_max", "w_max", "du_max", "dw_max", "substeps"}:
            if self.p["model"] == "physics":
                self._plant.robot = self._robot()  # a and the limits apply from the next step; the bodies keep moving
            else:
                self._build_plant(self._plant.state)
        if "duration" in changed:
            self._steps = int(round(self.p["duration"] / self.p["period"])) if self.p["duration"] > 0 else None

    # -- messages of one step ---------------------------------------------------
    def _messages(self, stamp: int) -> tuple[bytes, bytes, bytes]:
        """The step's /clock, odom and ground_truth, as their CDR bytes
        (view_cdr: the messages conversions.odom_to_msg fills, written from
        templates; publishers take serialized messages as they are)."""
        p = self.p
        x, y, psi, u, w = self._plant.measured
        nx, ny, nu, nw = self._noise.draw()
        a = p["a"]
        xb, yb = base_from_h(x + nx, y + ny, psi, a)
        frames = p["odom_frame_id"], p["base_frame_id"]
        odom = self._odom_bytes.encode(stamp, *frames, xb, yb, psi, u + nu, w + nw)
        x, y, psi, u, w = self._plant.state
        xt, yt = base_from_h(x, y, psi, a)
        truth = self._odom_bytes.encode(stamp, *frames, xt, yt, psi, u, w)
        return self._clock_bytes.bytes(*divmod(stamp, 1_000_000_000)), odom, truth

    def _send(self, msgs: tuple[bytes, bytes, bytes]) -> None:
        """odom first: the controllers wait for it (the reference answers
        /clock one step ahead, the ground truth only goes to observers)."""
        clock, odom, truth = msgs
        self.pub_odom.publish(odom)
        if self.p["lockstep"]:
            self.pub_clock.publish(clock)
        self.pub_truth.publish(truth)
        self._last_sent = time.monotonic()

    def _log_start(self) -> None:
        """The start line (it ends in graph.PLANT_STARTED: tracking.launch.py waits for it in real time)."""
        self.get_logger().info(f"all subscribers matched ({self._gate.counts()}): starting step 0")

    # -- lockstep -----------------------------------------------------------------
    def _start(self) -> None:
        """Step 0, once the gate (wait_for_*subscribers, nodes/gate.py) is open."""
        self._log_start()
        self._pending = self._messages(0)
        self._send(self._pending)

    def _lockstep_watchdog(self) -> None:
        if self._finished or self._pending is None:
            return
        if time.monotonic() - self._last_sent > self.p["resend_period"]:
            self.get_logger().debug(f"no command for step {self._k} yet: republishing it")
            self._send(self._pending)

    def _on_lockstep_cmd(self, data: bytes) -> None:
        """The command of a step, as its CDR bytes (view_cdr.twist_stamped_from_cdr)."""
        if self._pending is None or self._finished:
            return
        try:
            stamp, u_ref, w_ref = twist_stamped_from_cdr(data)
        except InvalidMessage as exc:
            self.get_logger().warning(f"command rejected: {exc}", throttle_duration_sec=1.0)
            return
        if stamp != self._k * self._period_ns:
            return  # an answer to an older (resent) step
        self._plant.step(u_ref, w_ref, self.p["period"])
        self._k += 1
        self._pending = self._messages(self._k * self._period_ns)
        self._send(self._pending)
        if self._steps is not None and self._k >= self._steps:
            self._finished = True
            self.get_logger().info(f"experiment finished at t = {ns_to_seconds(self._k * self._period_ns):g} s "
                                   f"({self._k} steps)")

    # -- real time --------------------------------------------------------------
    def _on_cmd(self, msg) -> None:
        tw = msg.twist if isinstance(msg, TwistStamped) else msg
        self._cmd = (tw.linear.x, tw.angular.z)
        self._cmd_wall = time.monotonic()

    def _realtime_step(self) -> None:
        if self._finished:
            return
        if self._k == 0:
            if not self._gate.check():
                return  # not everyone is listening yet: the experiment has not started
            self._log_start()
        fresh = self._cmd_wall is not None and time.monotonic() - self._cmd_wall <= COMMAND_TIMEOUT
        u_ref, w_ref = self._cmd if fresh else (0.0, 0.0)
        stamp = self.get_clock().now().nanoseconds
        if self._k > 0:
            self._plant.step(u_ref, w_ref, self.p["period"])
        self._send(self._messages(stamp))
        self._k += 1
        if self._steps is not None and self._k > self._steps:
            self._finished = True
            self.get_logger().info("experiment finished (duration reached)")


def main(args: list[str] | None = None) -> int:
    return run(RobotSim, args, prog="robot_sim")


if __name__ == "__main__":
    raise SystemExit(main())
