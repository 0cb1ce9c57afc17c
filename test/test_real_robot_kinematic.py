"""kinematic_controller in real time against a fake base in the test process
(real DDS, a live node process): stamping and frames, QoS, stale and invalid
odometry, invalid and ended references, the enable service, output limits,
runtime parameter changes, the loop-timing report.

The fake base holds the robot still at the origin and publishes a reference
whose position is fixed but whose velocity is not zero: with
``reference_advance: false`` every command of the control law is then the
same value K (eq. 7), and a controller that extrapolated the reference
while it is missing would change its command; with it (the default) each
command is the law at the sample moved on by its age, by at most its
interval (test_the_reference_is_moved_on_to_the_step_by_at_most_its_interval).

"Quiet" is checked over an observation window (QUIET_WINDOW, several
periods) after the zero command; synchronisation is always a wait on a
condition with a timeout.
"""
from __future__ import annotations

import math
import time

import pytest

rclpy = pytest.importorskip("rclpy", reason="the real-robot tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

from geometry_msgs.msg import TwistStamped  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from helpers.commands import BIG_LIMITS, WAIT, assert_quiet_after, is_zero, uw, wait_zero_after  # noqa: E402
from helpers.live import NodeProcess, Probe, probe_fixture, Ticker, wait_for  # noqa: E402
from unicycle_control.core.geometry import h_from_base  # noqa: E402
from unicycle_control.core.kinematic import KinematicGains, kinematic_control  # noqa: E402
from unicycle_control.core.trajectory import RefSample  # noqa: E402
from unicycle_control.nodes.conversions import odom_to_msg, reference_to_msg  # noqa: E402

PERIOD = 0.05  # [s] 20 Hz
TIMEOUT = 0.3  # [s] odom_timeout and reference_timeout
REF = RefSample(0.5, 0.1, 0.05, 0.0, 0.0, 0.0)  # fixed position, non-zero velocity
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)


def law(kx=0.1, ky=0.1, lx=0.1, ly=0.1, a=0.2, saturation="sinatan", ref: RefSample = REF) -> tuple[float, float]:
    """Eq. 7 for the fake base's robot (base at the origin, heading 0) and ``ref``."""
    gains = KinematicGains(kx=kx, ky=ky, lx=lx, ly=ly, a=a, saturation=saturation)
    xh, yh = h_from_base(0.0, 0.0, 0.0, a)
    return kinematic_control(gains, ref.xd, ref.yd, ref.vxd, ref.vyd, xh, yh, 0.0)


class FakeBase:
    """Odometry (robot still at the origin) and the reference at 20 Hz; modes
    switch what is sent: 'valid', 'paused', 'nan', 'quaternion'."""

    def __init__(self, probe: Probe, period: float = PERIOD, ns: str = "") -> None:
        node = probe.node
        self.node = node
        self.odom_pub = node.create_publisher(Odometry, f"{ns}/odom" if ns else "odom", RELIABLE)
        self.odom_pub_be = None
        self.ref_pub = node.create_publisher(MultiDOFJointTrajectory, f"{ns}/reference" if ns else "reference", RELIABLE)
        self.cmd = probe.record(TwistStamped, f"{ns}/cmd_vel" if ns else "cmd_vel", RELIABLE)
        self.odom_mode = "valid"
        self.ref_mode = "valid"
        self.best_effort = False
        self.odom_sent = 0
        self._ticker = Ticker(period, self._tick)

    def _tick(self) -> None:
        now = self.node.get_clock().now().nanoseconds
        if self.odom_mode != "paused":
            msg = odom_to_msg(now, "odom", "base_footprint", 0.0, 0.0, 0.0, 0.0, 0.0)
            if self.odom_mode == "nan":
                msg.pose.pose.position.x = math.nan
            elif self.odom_mode == "quaternion":
                msg.pose.pose.orientation.w = 2.0
            (self.odom_pub_be if self.best_effort else self.odom_pub).publish(msg)
            self.odom_sent += 1
        if self.ref_mode != "paused":
            ref = REF if self.ref_mode == "valid" else REF._replace(xd=math.inf)
            self.ref_pub.publish(reference_to_msg(now, "odom", 0.0, ref))

    def use_best_effort_odometry(self) -> None:
        self.odom_pub_be = self.node.create_publisher(Odometry, "odom", BEST_EFFORT)
        self.best_effort = True

    def close(self) -> None:
        self._ticker.stop()


probe = probe_fixture("real_robot_kinematic_probe", scope="module")


@pytest.fixture(scope="module")
def base(probe):
    b = FakeBase(probe)
    yield b
    b.close()


@pytest.fixture(scope="module")
def controller(base, tmp_path_factory):
    log = tmp_path_factory.mktemp("kin") / "kinematic_controller.log"
    node = NodeProcess("kinematic_controller", log, {
        "lockstep": False, "use_sim_time": False, "period": PERIOD, "odom_timeout": TIMEOUT,
        "reference_timeout": TIMEOUT, "reference_advance": False, "report_period": 1.0, **BIG_LIMITS})
    try:
        wait_for(lambda: len(base.cmd) > 0 or not node.alive(), 60.0, "the first command of the controller")
        assert node.alive(), node.text()
        yield node
    finally:
        code = node.stop()
        assert code == 0, node.text()


@pytest.fixture
def tracking(controller, base, probe):
    """Each test starts with the fake base healthy and commands flowing."""
    base.odom_mode = base.ref_mode = "valid"
    t0 = time.monotonic()
    wait_for(lambda: any(not is_zero(m) for m in base.cmd.since(t0)), WAIT, "commands while tracking")
    return controller


def param_client(probe):
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(probe.node, "kinematic_controller")
    assert client.wait_for_services(timeout_sec=WAIT)
    return client


def set_params(probe, client, **values):
    from rclpy.parameter import Parameter

    future = client.set_parameters([Parameter(k, value=v) for k, v in values.items()])
    wait_for(future.done, WAIT, f"set_parameters {values}")
    return future.result().results


def get_param(client, name):
    from rclpy.parameter import parameter_value_to_python

    future = client.get_parameters([name])
    wait_for(future.done, WAIT, f"get_parameters {name}")
    return parameter_value_to_python(future.result().values[0])


def test_start_up_logs_the_command_type_and_commands_follow_the_law_with_node_time_and_base_frame(tracking, base):
    assert "publishing geometry_msgs/TwistStamped on /cmd_vel" in tracking.text()
    msg = base.cmd.last()
    assert uw(msg) == pytest.approx(law(), abs=1e-12)
    assert msg.header.frame_id == "base_footprint"  # the odometry's child_frame_id (REP-105)
    stamp = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
    assert abs(stamp - time.time()) < 30.0  # the node clock (wall time), not zero, not sim time


def test_best_effort_odometry_publisher_is_accepted(tracking, base):
    base.use_best_effort_odometry()
    t0 = time.monotonic()
    wait_for(lambda: len([m for m in base.cmd.since(t0) if not is_zero(m)]) >= 5, WAIT,
             "commands driven by a best-effort odometry publisher")
    assert not any(is_zero(m) for m in base.cmd.since(t0))


def test_stale_odometry_stops_with_one_zero_then_quiet_and_resumes(tracking, base):
    t0 = time.monotonic()
    base.odom_mode = "paused"
    t_zero = wait_zero_after(base.cmd, t0, "odometry stale")
    assert_quiet_after(base.cmd, t_zero, "odometry stale")
    assert "odometry stale" in tracking.text()
    t1 = time.monotonic()
    base.odom_mode = "valid"
    wait_for(lambda: len(base.cmd.since(t1)) >= 3, WAIT, "commands after odometry returned")
    assert all(uw(m) == pytest.approx(law(), abs=1e-12) for m in base.cmd.since(t1))


@pytest.mark.parametrize("stream, mode, texts", [
    ("odom", "nan", ("odometry rejected", "NaN or inf")),
    ("odom", "quaternion", ("odometry rejected", "not a unit quaternion")),
    ("ref", "nan", ("reference rejected",)),
])
def test_invalid_input_is_rejected_robot_stopped_node_stays_up(tracking, base, stream, mode, texts):
    t0 = time.monotonic()
    setattr(base, f"{stream}_mode", mode)
    t_zero = wait_zero_after(base.cmd, t0, f"{stream} {mode}")
    assert_quiet_after(base.cmd, t_zero, f"{stream} {mode}")
    assert tracking.alive() and all(text in tracking.text() for text in texts)
    t1 = time.monotonic()
    setattr(base, f"{stream}_mode", "valid")
    wait_for(lambda: any(not is_zero(m) for m in base.cmd.since(t1)), WAIT, f"commands after valid {stream}")


def test_missing_reference_stops_at_the_last_point_without_extrapolation(tracking, base):
    t0 = time.monotonic()
    base.ref_mode = "paused"
    t_zero = wait_zero_after(base.cmd, t0, "reference ended")
    before_zero = [m for ta, m in base.cmd.timed_since(t0) if ta < t_zero]
    # reference_advance false: until the timeout the last point is used as it came (its velocity too).
    assert all(uw(m) == pytest.approx(law(), abs=1e-12) for m in before_zero)
    assert_quiet_after(base.cmd, t_zero, "reference ended")
    assert "reference ended or lost" in tracking.text()


def test_enable_service_stops_with_one_zero_and_restarts(tracking, base, probe):
    from std_srvs.srv import SetBool

    client = probe.node.create_client(SetBool, "/kinematic_controller/enable")
    t0 = time.monotonic()
    answer = probe.call(client, SetBool.Request(data=False))
    assert answer.success and "disabled" in answer.message
    t_zero = wait_zero_after(base.cmd, t0, "disabled")
    assert_quiet_after(base.cmd, t_zero, "disabled")
    t1 = time.monotonic()
    answer = probe.call(client, SetBool.Request(data=True))
    assert answer.success
    wait_for(lambda: any(not is_zero(m) for m in base.cmd.since(t1)), WAIT, "commands after enable")


def test_output_limits_bind_are_reported_and_ramp_from_the_measured_velocity(tracking, base, probe):
    client = param_client(probe)
    u_max, du_max = 0.05, 0.3
    try:
        results = set_params(probe, client, u_max=u_max, du_max=du_max)
        assert all(r.successful for r in results), [r.reason for r in results]
        # Stop and restart, so that the ramp starts again from the measured velocity (0).
        t0 = time.monotonic()
        base.odom_mode = "paused"
        wait_zero_after(base.cmd, t0, "odometry stale")
        t1 = time.monotonic()
        base.odom_mode = "valid"
        wait_for(lambda: len(base.cmd.since(t1)) >= 8, WAIT, "limited commands")
        cmds = base.cmd.since(t1)
        assert all(abs(m.twist.linear.x) <= u_max + 1e-12 for m in cmds)
        # The first command after the restart moves at most du_max over one period from rest...
        assert 0.0 < cmds[0].twist.linear.x <= du_max * PERIOD + 1e-12
        # ... and each next one at most du_max over the time between them (node-clock stamps; 20 % slack
        # for the difference between the node's monotonic step times and its stamps).
        for prev, cur in zip(cmds, cmds[1:]):
            dt = (cur.header.stamp.sec - prev.header.stamp.sec) + (cur.header.stamp.nanosec - prev.header.stamp.nanosec) * 1e-9
            assert abs(cur.twist.linear.x - prev.twist.linear.x) <= du_max * (dt * 1.2 + 0.005) + 1e-9
        assert cmds[-1].twist.linear.x == pytest.approx(u_max)  # the velocity limit binds (law gives more)
        assert law()[0] > u_max
        wait_for(lambda: "output limited by" in tracking.text(), WAIT, "the report that the limits bind")
    finally:
        results = set_params(probe, client, u_max=BIG_LIMITS["u_max"], du_max=BIG_LIMITS["du_max"])
        assert all(r.successful for r in results)


def test_a_lowered_velocity_limit_holds_from_the_next_command(tracking, base, probe):
    """Lowering u_max below the current speed: the command obeys it at once
    (the velocity limit wins over the acceleration limit's ramp)."""
    client = param_client(probe)
    u_now = law()[0]
    try:
        results = set_params(probe, client, du_max=0.01)  # a ramp from u_now down to u_max would take seconds
        assert all(r.successful for r in results)
        (result,) = set_params(probe, client, u_max=0.05)
        assert result.successful and u_now > 0.05
        t0 = time.monotonic()
        wait_for(lambda: len(base.cmd.since(t0)) >= 4, WAIT, "commands after the change")
        # [1:]: the first may have been computed before the change and delivered after its answer.
        assert all(abs(m.twist.linear.x) <= 0.05 for m in base.cmd.since(t0)[1:]), [uw(m) for m in base.cmd.since(t0)]
    finally:
        results = set_params(probe, client, u_max=BIG_LIMITS["u_max"], du_max=BIG_LIMITS["du_max"])
        assert all(r.successful for r in results)


def test_gains_whose_ratio_overflows_a_float_give_finite_commands(tracking, base, probe):
    """kx = 100, lx = 1e-308 (each within its range; kx/lx beyond the float
    range): accepted, since the core computes eq. 7 without overflow, and
    every command is finite and within the limits."""
    client = param_client(probe)
    try:
        (first,) = set_params(probe, client, kx=100.0)
        (second,) = set_params(probe, client, lx=1e-308)
        assert first.successful and second.successful, (first.reason, second.reason)
        t0 = time.monotonic()
        wait_for(lambda: len(base.cmd.since(t0)) >= 5, WAIT, "commands with the new gains")
        for m in base.cmd.since(t0):
            u, w = uw(m)
            assert math.isfinite(u) and math.isfinite(w) and abs(u) <= 10.0 and abs(w) <= 10.0, (u, w)
        assert "fault" not in tracking.text()
    finally:
        assert all(r.successful for r in set_params(probe, client, lx=0.1, kx=0.1))


def test_odometry_and_reference_at_opposite_ends_of_the_float_range_never_give_a_non_finite_command(probe, tmp_path):
    """Odometry at x = -1e308, reference at x = 1e308 (both finite; the
    error overflows to inf): every command finite and within the default
    limits; with sane inputs again the command is the law's."""
    ns = "/extreme"
    huge = FakeBase(probe, ns=ns)
    odom_x, ref_x = [-1e308], [1e308]
    ticks = [0]

    def tick() -> None:
        ticks[0] += 1
        now = huge.node.get_clock().now().nanoseconds
        huge.odom_pub.publish(odom_to_msg(now, "odom", "base_footprint", odom_x[0], 0.0, 0.0, 0.0, 0.0))
        huge.ref_pub.publish(reference_to_msg(now, "odom", 0.0, REF._replace(xd=ref_x[0])))

    huge.odom_mode = huge.ref_mode = "paused"  # this test's own ticker publishes
    ticker = Ticker(PERIOD, tick)
    node = NodeProcess("kinematic_controller", tmp_path / "kinematic_controller.log",
                       {"period": PERIOD, "odom_timeout": 5.0, "reference_timeout": 5.0, "reference_advance": False},
                       remap=[("__ns", ns)])
    try:
        wait_for(lambda: len(huge.cmd) >= 10 or not node.alive(), 60.0, "ten commands from the extreme inputs")
        n = ticks[0]
        wait_for(lambda: ticks[0] >= n + 10, WAIT, "ten more extreme inputs")
        assert node.alive(), node.text()
        t1 = time.monotonic()
        odom_x[0], ref_x[0] = 0.0, REF.xd
        wait_for(lambda: any(uw(m) == pytest.approx(law(), abs=1e-12) for m in huge.cmd.since(t1)), WAIT,
                 "the law's command once the inputs are sane")
        for m in huge.cmd.since(0.0):
            u, w = uw(m)
            assert math.isfinite(u) and math.isfinite(w) and abs(u) <= 0.75 and abs(w) <= 1.745, (u, w)
    finally:
        ticker.stop()
        huge.close()
        assert node.stop() == 0, node.text()


@pytest.mark.parametrize("name, value", [
    ("a", 0.0), ("a", -0.2), ("kx", -0.1), ("ly", 0.0), ("u_max", 0.0), ("du_max", -1.0), ("w_max", math.inf),
    ("saturation", "cubic"), ("odom_timeout", 0.0), ("kx", "fast"),
])
def test_invalid_parameter_change_is_refused_with_a_reason_and_the_old_value_kept(tracking, probe, name, value):
    client = param_client(probe)
    old = get_param(client, name)
    (result,) = set_params(probe, client, **{name: value})
    assert not result.successful
    assert result.reason, "a refusal must say why"
    assert get_param(client, name) == old


def test_valid_parameter_change_takes_effect_on_the_next_step(tracking, base, probe):
    client = param_client(probe)
    try:
        (result,) = set_params(probe, client, kx=0.3)
        assert result.successful
        t0 = time.monotonic()
        expected = law(kx=0.3)
        assert expected[0] != pytest.approx(law()[0])
        wait_for(lambda: any(uw(m) == pytest.approx(expected, abs=1e-12) for m in base.cmd.since(t0)), WAIT,
                 "a command with the new gain")
        first_new = next(i for i, m in enumerate(base.cmd.since(t0)) if uw(m) == pytest.approx(expected, abs=1e-12))
        assert all(uw(m) == pytest.approx(expected, abs=1e-12) for m in base.cmd.since(t0)[first_new:])
    finally:
        set_params(probe, client, kx=0.1)


def test_the_loop_reports_its_timing_in_the_log_and_on_diagnostics(tracking, base, probe):
    """The report's figures agree with what the fake base sent (odometry at
    20 Hz, each message one step at period 0.05 s), with each other, and with
    the log line of the same report."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    diag = probe.record(DiagnosticArray, "/diagnostics", RELIABLE)
    t0 = time.monotonic()
    sent0 = base.odom_sent

    def ours():
        return [{**{kv.key: kv.value for kv in s.values}, "_level": s.level, "_message": s.message}
                for m in diag.since(t0) for s in m.status if "kinematic_controller" in s.name]

    # The second report after t0 covers a whole window of tracking.
    wait_for(lambda: len(ours()) >= 2, WAIT, "two loop reports on /diagnostics")
    report = ours()[1]
    steps, rate = int(report["steps"]), float(report["rate_hz"])
    assert 0 < steps <= base.odom_sent - sent0, "each step is one odometry message the base sent"
    assert steps / rate == pytest.approx(1.0, rel=0.5), "rate = steps over the report window (report_period 1 s)"
    assert 1000.0 / float(report["period_mean_ms"]) == pytest.approx(1.0 / PERIOD, rel=0.5), "steps at the odometry's 20 Hz"
    assert float(report["period_mean_ms"]) <= float(report["period_max_ms"])
    assert float(report["compute_p50_ms"]) <= float(report["compute_p99_ms"]) <= float(report["compute_max_ms"])
    assert int(report["limited_steps"]) == 0  # the law's command is well inside BIG_LIMITS
    assert (report["_level"], report["_message"]) == (DiagnosticStatus.OK, "tracking")
    assert f"loop: {steps} steps ({rate:.1f} Hz)" in tracking.text()


def test_remappings_alone_drive_a_base_in_real_time(probe, tmp_path):
    """`kinematic_controller --ros-args -r odom:=... -r cmd_vel:=...` with no
    parameters (and a plain reference_trajectory): real time is the default."""
    ns = "/plain"  # the two nodes' own namespace, away from the module's controller and fake base
    base = FakeBase(probe, ns="/plain_base")
    base.ref_mode = "paused"  # the reference comes from reference_trajectory
    ref = NodeProcess("reference_trajectory", tmp_path / "reference_trajectory.log", remap=[("__ns", ns)])
    node = NodeProcess("kinematic_controller", tmp_path / "kinematic_controller.log",
                       remap=[("__ns", ns), ("odom", "/plain_base/odom"), ("cmd_vel", "/plain_base/cmd_vel")])
    try:
        wait_for(lambda: len([m for m in base.cmd.since(0.0) if not is_zero(m)]) >= 10 or not node.alive(), 60.0,
                 "ten commands on the base's cmd_vel")
        assert node.alive(), node.text()
        cmds = [uw(m) for m in base.cmd.since(0.0)]
        assert all(math.isfinite(u) and math.isfinite(w) and abs(u) <= 0.75 and abs(w) <= 1.745 for u, w in cmds), cmds
        stamp = base.cmd.last().header.stamp
        assert abs(stamp.sec + stamp.nanosec * 1e-9 - time.time()) < 30.0  # wall time, not sim time
        assert "real time at 10 Hz" in node.text() and "real time" in ref.text()
    finally:
        base.close()
        codes = node.stop(), ref.stop()
    assert codes == (0, 0), node.text() + ref.text()


@pytest.mark.parametrize("trigger", ["odom", "timer"])
def test_the_real_time_loop_runs_at_100_hz(probe, tmp_path, trigger):
    ns = f"/fast_{trigger}"  # its own topics, away from the module's controller
    fast = FakeBase(probe, period=0.01, ns=ns)
    node = NodeProcess("kinematic_controller", tmp_path / "kinematic_controller.log", {
        "lockstep": False, "use_sim_time": False, "period": 0.01, "trigger": trigger, "report_period": 1.0,
        "reference_advance": False, **BIG_LIMITS}, remap=[("__ns", ns)])
    try:
        wait_for(lambda: len(fast.cmd) >= 300 or not node.alive(), 60.0, "300 commands at 100 Hz")
        assert node.alive(), node.text()
        assert all(uw(m) == pytest.approx(law(), abs=1e-12) for m in fast.cmd.since(0.0))  # never stopped
        wait_for(lambda: "loop:" in node.text(), WAIT, "a loop report")
        assert f"real time at 100 Hz on {trigger}" in node.text()
    finally:
        fast.close()
        assert node.stop() == 0, node.text()


def test_the_reference_is_moved_on_to_the_step_by_at_most_its_interval(probe, tmp_path):
    """reference_advance (the default): each command is eq. 7 at the last sample moved on along its
    velocity by its age; once the reference stops coming, by no more than the interval between its
    last two samples (PERIOD; bounded here by 4 PERIOD for a loaded machine's ticks), not up to the
    timeout (6 PERIOD), and then one zero command."""
    from unicycle_control.core.trajectory import advanced

    ns = "/advance"
    moving = FakeBase(probe, ns=ns)
    node = NodeProcess("kinematic_controller", tmp_path / "kinematic_controller.log", {
        "lockstep": False, "use_sim_time": False, "period": PERIOD, "odom_timeout": TIMEOUT,
        "reference_timeout": TIMEOUT, "report_period": 1.0, **BIG_LIMITS}, remap=[("__ns", ns)])
    spans = [4.0 * PERIOD * k / 400 for k in range(401)]
    envelope = [law(ref=advanced(REF, dt)) for dt in spans]
    low = [min(v[i] for v in envelope) - 1e-9 for i in (0, 1)]
    high = [max(v[i] for v in envelope) + 1e-9 for i in (0, 1)]
    try:
        wait_for(lambda: len(moving.cmd) >= 20 or not node.alive(), 60.0, "20 commands")
        assert node.alive(), node.text()
        flowing = [uw(m) for m in moving.cmd.since(0.0) if not is_zero(m)]
        assert all(low[i] <= c[i] <= high[i] for c in flowing for i in (0, 1)), (flowing, low, high)
        assert any(c != pytest.approx(law(), abs=1e-12) for c in flowing)  # moved on, not as it came
        t0 = time.monotonic()
        moving.ref_mode = "paused"
        t_zero = wait_zero_after(moving.cmd, t0, "reference ended")
        held = [uw(m) for ta, m in moving.cmd.timed_since(t0) if ta < t_zero]
        assert all(low[i] <= c[i] <= high[i] for c in held for i in (0, 1)), (held, low, high)
        assert "reference ended or lost" in node.text()
    finally:
        moving.close()
        assert node.stop() == 0, node.text()
