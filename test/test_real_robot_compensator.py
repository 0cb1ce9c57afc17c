"""dynamic_compensator in real time against a fake upstream and base in the
test process (real DDS, live node processes): stale odometry freezes the
estimate and resets the derivative (checked step by step against the core
compensator), zero or missing desired velocities, invalid messages, runtime
parameters. "Quiet" is checked over an observation window after the zero
command; every synchronisation is a wait on a condition with a timeout.
"""
from __future__ import annotations

import copy
import math
import time

import pytest

rclpy = pytest.importorskip("rclpy", reason="the real-robot tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

from geometry_msgs.msg import TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from helpers.commands import BIG_LIMITS, WAIT, assert_quiet_after, is_zero, uw, wait_zero_after  # noqa: E402
from helpers.live import NodeProcess, Probe, probe_fixture, Ticker, wait_for  # noqa: E402
from unicycle_control import params as P  # noqa: E402
from unicycle_control.core.compensator import CompensatorGains, DynamicCompensator  # noqa: E402
from unicycle_control.nodes.conversions import odom_to_msg, twist_stamped  # noqa: E402

PERIOD = 0.05  # [s]
TIMEOUT = 0.3  # [s] odom_timeout, desired_timeout
U, W = 0.1, 0.05  # measured velocities of the fake base
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)
NODE_PARAMS = {"lockstep": False, "use_sim_time": False, "period": PERIOD, "odom_timeout": TIMEOUT,
               "desired_timeout": TIMEOUT, "adapt_start": 0.0, "report_period": 1.0, "theta_source": "paper", **BIG_LIMITS}


class Base:
    """Odometry of a robot moving at (U, W) at 20 Hz ('valid', 'paused', 'nan'),
    and optionally a stream of desired velocities ('valid', 'paused', 'zero', 'nan')."""

    def __init__(self, probe: Probe, stream_desired: bool) -> None:
        node = probe.node
        self.node = node
        self.odom_pub = node.create_publisher(Odometry, "odom", RELIABLE)
        self.desired_pub = node.create_publisher(TwistStamped, "cmd_vel_desired", RELIABLE)
        self.cmd = probe.record(TwistStamped, "cmd_vel", RELIABLE)
        self.theta = probe.record(Float64MultiArray, "theta_hat", RELIABLE)
        self.odom_mode = "valid"
        self.desired_mode = "valid" if stream_desired else "paused"
        self.odom_sent = 0
        self._ticker = Ticker(PERIOD, self._tick)

    def _tick(self) -> None:
        now = self.node.get_clock().now().nanoseconds
        if self.odom_mode != "paused":
            msg = odom_to_msg(now, "odom", "base_footprint", 0.0, 0.0, 0.0, U, W)
            if self.odom_mode == "nan":
                msg.twist.twist.linear.x = math.nan
            self.odom_pub.publish(msg)
            self.odom_sent += 1
        if self.desired_mode != "paused":
            ud, wd = {"valid": (0.2, 0.1), "zero": (0.0, 0.0), "nan": (math.nan, 0.1)}[self.desired_mode]
            self.desired_pub.publish(twist_stamped(now, "base_footprint", ud, wd))

    def close(self) -> None:
        self._ticker.stop()


probe = probe_fixture("real_robot_compensator_probe", scope="module")


def test_stale_odometry_freezes_the_estimate_and_resets_the_derivative(probe, tmp_path):
    """Step by step equal to the core compensator that stops stepping while
    odometry is stale and forgets the previous desired velocity."""
    base = Base(probe, stream_desired=False)
    # desired_timeout long: a slow handshake must not stop the compensator (that would reset the derivative).
    node = NodeProcess("dynamic_compensator", tmp_path / "compensator.log", {**NODE_PARAMS, "desired_timeout": 10.0})
    gains = CompensatorGains()
    replica = DynamicCompensator(gains, tuple(P.defaults("dynamic_compensator")["theta_hat0"]), True, 0.0)
    s0 = base.node.get_clock().now().nanoseconds
    origin = s0

    def handshake(k: int, ud: float, wd: float):
        n_cmd, n_theta = len(base.cmd), len(base.theta)
        stamp = s0 + k * 50_000_000
        base.desired_pub.publish(twist_stamped(stamp, "base_footprint", ud, wd))
        wait_for(lambda: len(base.cmd) > n_cmd and len(base.theta) > n_theta, WAIT, f"the compensator's answer to step {k}")
        return uw(base.cmd.items[n_cmd][1]), tuple(base.theta.items[n_theta][1].data), (stamp - origin) / 1e9

    try:
        wait_for(lambda: base.odom_pub.get_subscription_count() >= 1 and base.desired_pub.get_subscription_count() >= 1,
                 60.0, "the compensator to connect")
        first = base.odom_sent
        wait_for(lambda: base.odom_sent >= first + 10, WAIT, "odometry flowing to the compensator")
        desired = [(0.2 + 0.01 * k, 0.1 - 0.005 * k) for k in range(20)]
        for k in range(8):  # phase A: tracking
            cmd, theta, t = handshake(k, *desired[k])
            ref = replica.step(t, *desired[k], U, W)
            assert cmd == pytest.approx((ref.u_ref, ref.w_ref), abs=1e-12), f"step {k}"
            assert theta == pytest.approx(ref.theta_hat, abs=1e-12), f"step {k}"
        assert replica.theta_hat != tuple(P.defaults("dynamic_compensator")["theta_hat0"])  # it adapted
        # Phase B: odometry stale -> one zero command; desired commands meanwhile change nothing.
        t0 = time.monotonic()
        base.odom_mode = "paused"
        t_zero = wait_zero_after(base.cmd, t0, "odometry stale")
        # The zero comes with the estimate held (every command has its theta_hat).
        wait_for(lambda: len(base.theta) == len(base.cmd), WAIT, "the zero command's theta_hat")
        assert tuple(base.theta.last().data) == pytest.approx(replica.theta_hat, abs=1e-12)
        n_theta = len(base.theta)
        for k in range(8, 11):
            base.desired_pub.publish(twist_stamped(s0 + k * 50_000_000, "base_footprint", *desired[k]))
        assert_quiet_after(base.cmd, t_zero, "odometry stale")
        assert len(base.theta) == n_theta, "no step (no estimate) while odometry is stale"
        assert "odometry stale" in node.text()
        frozen = replica.theta_hat
        stale_derivative = copy.deepcopy(replica)  # what a node that did not reset would do
        replica.reset_derivative()
        # Phase C: odometry back; the first step has no derivative and no update, then adaptation resumes.
        resumed = base.odom_sent
        base.odom_mode = "valid"
        wait_for(lambda: base.odom_sent >= resumed + 10, WAIT, "odometry flowing again")
        for k in range(11, 16):
            cmd, theta, t = handshake(k, *desired[k])
            ref = replica.step(t, *desired[k], U, W)
            if k == 11:
                assert theta == pytest.approx(frozen, abs=1e-15), "the estimate was frozen while odometry was stale"
                wrong = stale_derivative.step(t, *desired[k], U, W)
                assert abs(wrong.u_ref - ref.u_ref) > 1e-6  # the test can tell the two apart
            assert cmd == pytest.approx((ref.u_ref, ref.w_ref), abs=1e-12), f"step {k}"
            assert theta == pytest.approx(ref.theta_hat, abs=1e-12), f"step {k}"
        assert replica.theta_hat != frozen  # adapting again
    finally:
        base.close()
        assert node.stop() == 0, node.text()


@pytest.fixture(scope="module")
def streaming(probe, tmp_path_factory):
    base = Base(probe, stream_desired=True)
    # Gated on this test's readers: every command and estimate the node sends reaches them.
    node = NodeProcess("dynamic_compensator", tmp_path_factory.mktemp("comp") / "compensator.log",
                       {**NODE_PARAMS, "wait_for_subscribers": 1, "wait_for_theta_subscribers": 1})
    try:
        wait_for(lambda: len(base.cmd) > 0 or not node.alive(), 60.0, "the first compensated command")
        assert node.alive(), node.text()
        yield base, node
    finally:
        base.close()
        assert node.stop() == 0, node.text()


@pytest.fixture
def flowing(streaming):
    base, node = streaming
    base.odom_mode = base.desired_mode = "valid"
    t0 = time.monotonic()
    wait_for(lambda: any(not is_zero(m) for m in base.cmd.since(t0)), WAIT, "compensated commands")
    return base, node


def test_commands_carry_the_node_time_and_the_odometry_child_frame(flowing):
    base, node = flowing
    msg = base.cmd.last()
    assert msg.header.frame_id == "base_footprint"
    assert abs(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9 - time.time()) < 30.0
    assert "geometry_msgs/TwistStamped" in node.text()


@pytest.mark.parametrize("mode, what", [("zero", "the desired velocity is zero"), ("paused", "no desired velocity for")])
def test_zero_or_missing_desired_velocity_gives_one_zero_then_quiet(flowing, mode, what):
    base, node = flowing
    t0 = time.monotonic()
    base.desired_mode = mode
    t_zero = wait_zero_after(base.cmd, t0, f"desired {mode}")
    assert_quiet_after(base.cmd, t_zero, f"desired {mode}")
    assert what in node.text()
    # Each command, the zero included, is followed by its theta_hat: a bag's analysis pairs them by count.
    assert len(base.theta) == len(base.cmd)


@pytest.mark.parametrize("which", ["odometry", "desired"])
def test_nan_input_is_rejected_robot_stopped_node_stays_up(flowing, which):
    base, node = flowing
    t0 = time.monotonic()
    if which == "odometry":
        base.odom_mode = "nan"
    else:
        base.desired_mode = "nan"
    t_zero = wait_zero_after(base.cmd, t0, f"{which} with NaN")
    assert_quiet_after(base.cmd, t_zero, f"{which} with NaN")
    assert node.alive() and "rejected" in node.text()
    t1 = time.monotonic()
    base.odom_mode = base.desired_mode = "valid"
    wait_for(lambda: any(not is_zero(m) for m in base.cmd.since(t1)), WAIT, "commands after valid input")


@pytest.mark.parametrize("name, value", [("ku", -1.0), ("lw", 0.0), ("gamma", [1.0, 1.0, -1.0, 1.0, 1.0, 1.0]),
                                         ("gamma_sigma", [0.0] * 5), ("u_max", 0.0), ("dw_max", -2.0),
                                         ("saturation", "atan"), ("desired_timeout", -1.0)])
def test_invalid_parameter_change_is_refused_and_the_old_value_kept(flowing, probe, name, value):
    from rclpy.parameter import Parameter, parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(probe.node, "dynamic_compensator")
    assert client.wait_for_services(timeout_sec=WAIT)
    before = client.get_parameters([name])
    wait_for(before.done, WAIT, "get_parameters")
    future = client.set_parameters([Parameter(name, value=value)])
    wait_for(future.done, WAIT, "set_parameters")
    (result,) = future.result().results
    assert not result.successful and result.reason
    after = client.get_parameters([name])
    wait_for(after.done, WAIT, "get_parameters")
    old, new = (parameter_value_to_python(f.result().values[0]) for f in (before, after))
    if not isinstance(old, (str, float, int, bool)):
        old, new = list(old), list(new)  # arrays
    assert new == old


def test_valid_limit_change_takes_effect_on_the_next_step(flowing, probe):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    base, node = flowing
    client = AsyncParameterClient(probe.node, "dynamic_compensator")
    assert client.wait_for_services(timeout_sec=WAIT)
    try:
        future = client.set_parameters([Parameter("w_max", value=0.01)])
        wait_for(future.done, WAIT, "set_parameters")
        assert future.result().results[0].successful
        t0 = time.monotonic()
        wait_for(lambda: len(base.cmd.since(t0)) >= 3, WAIT, "commands after the change")
        assert all(abs(m.twist.angular.z) <= 0.01 + 1e-12 for m in base.cmd.since(t0)[1:])
        wait_for(lambda: "output limited by w_max" in node.text(), WAIT, "the report that w_max binds")
    finally:
        future = client.set_parameters([Parameter("w_max", value=BIG_LIMITS["w_max"])])
        wait_for(future.done, WAIT, "set_parameters")


def test_compensate_false_passes_the_desired_velocity_through_and_true_compensates_again(flowing, probe):
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    base, node = flowing
    client = AsyncParameterClient(probe.node, "dynamic_compensator")
    assert client.wait_for_services(timeout_sec=WAIT)
    try:
        future = client.set_parameters([Parameter("compensate", value=False)])
        wait_for(future.done, WAIT, "set_parameters")
        assert future.result().results[0].successful
        t0 = time.monotonic()
        wait_for(lambda: len(base.cmd.since(t0)) >= 3, WAIT, "commands after the change")
        assert all(uw(m) == (0.2, 0.1) for m in base.cmd.since(t0)[1:]), "the desired (0.2, 0.1) passed through"
    finally:
        future = client.set_parameters([Parameter("compensate", value=True)])
        wait_for(future.done, WAIT, "set_parameters")
    t1 = time.monotonic()
    wait_for(lambda: any(uw(m) != (0.2, 0.1) and not is_zero(m) for m in base.cmd.since(t1)), WAIT,
             "compensated commands again")


def test_desired_velocities_at_the_float_limit_never_give_a_non_finite_command(probe, tmp_path):
    """Desired (1e308, 1e308), then (0.3, 0.2): no NaN is ever published
    (commands within the default limits, estimates finite) and the later
    output settles on the compensator's steady answer to (0.3, 0.2)."""
    ns = "/extreme"
    odom_pub = probe.node.create_publisher(Odometry, f"{ns}/odom", RELIABLE)
    desired_pub = probe.node.create_publisher(TwistStamped, f"{ns}/cmd_vel_desired", RELIABLE)
    cmd = probe.record(TwistStamped, f"{ns}/cmd_vel", RELIABLE)
    theta = probe.record(Float64MultiArray, f"{ns}/theta_hat", RELIABLE)
    desired = [(1e308, 1e308)]
    ticks = [0]

    def tick() -> None:
        ticks[0] += 1
        now = probe.node.get_clock().now().nanoseconds
        odom_pub.publish(odom_to_msg(now, "odom", "base_footprint", 0.0, 0.0, 0.0, U, W))
        desired_pub.publish(twist_stamped(now, "base_footprint", *desired[0]))

    node = NodeProcess("dynamic_compensator", tmp_path / "compensator.log",
                       {"period": PERIOD, "odom_timeout": 5.0, "desired_timeout": 5.0, "theta_source": "paper"},
                       remap=[("__ns", ns)])
    ticker = Ticker(PERIOD, tick)
    # What the compensator answers to a steady (0.3, 0.2) with the derivative settled (no adaptation before 100 s).
    replica = DynamicCompensator(CompensatorGains(), tuple(P.defaults("dynamic_compensator")["theta_hat0"]), True, 100.0)
    replica.step(0.0, 0.3, 0.2, U, W)
    steady = replica.step(PERIOD, 0.3, 0.2, U, W)
    try:
        wait_for(lambda: len(cmd) >= 10 or not node.alive(), 60.0, "ten commands from (1e308, 1e308)")
        n = ticks[0]
        wait_for(lambda: ticks[0] >= n + 10, WAIT, "ten more desired velocities of (1e308, 1e308)")
        assert node.alive(), node.text()
        t1 = time.monotonic()
        desired[0] = (0.3, 0.2)
        wait_for(lambda: any(uw(m) == pytest.approx((steady.u_ref, steady.w_ref), abs=1e-12) for m in cmd.since(t1)),
                 WAIT, f"the compensated command {steady.u_ref, steady.w_ref} for (0.3, 0.2)")
        for m in cmd.since(0.0):
            u, w = uw(m)
            assert math.isfinite(u) and math.isfinite(w) and abs(u) <= 0.75 and abs(w) <= 1.745, (u, w)
        assert all(all(math.isfinite(v) for v in m.data) for m in theta.since(0.0))
        assert tuple(theta.last().data) == pytest.approx(steady.theta_hat, abs=1e-15)
    finally:
        ticker.stop()
        assert node.stop() == 0, node.text()
