"""The physics plant through the tools and in the ROS graph (robot_sim model: physics)."""
from __future__ import annotations

import json

import pytest

from graphutil import assert_same_indexes, run_tool, run_tools

pytest.importorskip("mujoco", reason="the physics plant needs MuJoCo (pip install mujoco)")

KEYS = ("iae", "ise", "itae", "itse", "energy")


def test_offline_tool_runs_cases_on_the_physics_plant():
    model, light, heavy = run_tools(("tools.simulate", "--case", "2", "--duration", "10", "--json"),
                                    ("tools.simulate", "--case", "2", "--plant", "physics", "--duration", "10", "--json"),
                                    ("tools.simulate", "--case", "3", "--physics-preset", "heavy", "--duration", "10",
                                     "--json"))
    model = json.loads(model.stdout)
    assert light.returncode == 0 and heavy.returncode == 0, light.stderr + heavy.stderr
    light, heavy = json.loads(light.stdout), json.loads(heavy.stdout)
    assert light["steps"] == heavy["steps"] == 100
    assert light["iae"] != model["iae"] and light["iae"] != heavy["iae"]  # three different robots


def test_a_preset_with_the_model_plant_is_one_clear_error():
    proc = run_tool("tools.simulate", "--plant", "model", "--physics-preset", "heavy")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["unicycle-sim: error: --physics-preset needs the physics plant, not --plant model"]


def test_lockstep_graph_on_the_physics_plant_equals_the_offline_run(tmp_path):
    """The indexes, and the identification record of the bag (cmd_vel, odom's
    twist: the wheel odometry plus noise) against the offline run's."""
    pytest.importorskip("rclpy", reason="the graph test needs rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")
    from unicycle_control import params as P
    from unicycle_control.core import identification as I
    from unicycle_control.core.simulation import Experiment, simulate
    from unicycle_control.tools.identify import read_record

    # A theta given for the base (here the paper's start, as if identified): the compensator's law runs on it.
    theta = tmp_path / "theta.yaml"
    theta.write_text("dynamic_compensator:\n  ros__parameters:\n    theta_source: identified\n    adapt_start: 0.0\n")
    args = ("--case", "3", "--physics-preset", "slow_servo", "--noise", "--duration", "10", "--params", str(theta), "--json")
    bag = tmp_path / "run"
    graph, offline = run_tools(("tools.run_graph", *args, "--bag", str(bag)), ("tools.simulate", *args))
    assert graph.returncode == 0, graph.stderr
    g, o = json.loads(graph.stdout), json.loads(offline.stdout)
    assert g["steps"] == o["steps"] == 100
    assert_same_indexes(g, o, keys=KEYS)
    assert o["theta_hat_final"] != P.defaults("dynamic_compensator")["theta_hat0"]  # it compensated and adapted
    rec = read_record(bag)
    want = I.record_from_simulation(simulate(Experiment.from_params(3, P.load_params_file(bag / "params.yaml"))))
    n = len(want.u)
    for name in ("u", "w", "u_cmd", "w_cmd"):
        assert getattr(rec, name)[:n] == pytest.approx(getattr(want, name), rel=1e-9, abs=1e-12), name


def test_robot_sim_physics_in_real_time_follows_commands_and_publishes_odometry(tmp_path):
    pytest.importorskip("rclpy", reason="the real-time test needs rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from helpers.live import NodeProcess, Probe, Ticker, wait_for

    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    probe = Probe("physics_probe")
    odom = probe.record(Odometry, "odom", reliable)
    truth = probe.record(Odometry, "ground_truth", reliable)
    cmd_pub = probe.node.create_publisher(TwistStamped, "cmd_vel", reliable)

    def command() -> None:
        msg = TwistStamped()
        msg.header.stamp = probe.node.get_clock().now().to_msg()
        msg.twist.linear.x, msg.twist.angular.z = 0.2, 0.3
        cmd_pub.publish(msg)

    sim = NodeProcess("robot_sim", tmp_path / "sim.log",
                      {"model": "physics", "physics_preset": "light", "lockstep": False, "period": 0.02})
    ticker = Ticker(0.05, command)
    try:
        # The base speeds up to the command (u at B, w) and the odometry says so.
        wait_for(lambda: odom.last() is not None and odom.last().twist.twist.linear.x > 0.19
                 and odom.last().twist.twist.angular.z > 0.28, 30.0, "the odometry of the commanded motion")
        last = truth.last()
        assert last.twist.twist.linear.x == pytest.approx(0.2, rel=0.05)
        assert odom.last().child_frame_id == "base_link" and odom.last().header.frame_id == "odom"
    finally:
        ticker.stop()
        code = sim.stop()
        probe.close()
    assert code == 0, sim.text()


def test_the_launch_file_takes_the_physics_plant(tmp_path):
    from graphutil import ROOT
    from unicycle_control.tools import launch_plan as L

    sim = L.plan({"physics_preset": "slow_servo", "record": "false"}, ROOT, tmp_path).params["robot_sim"]
    assert (sim["model"], sim["physics_preset"]) == ("physics", "slow_servo")
    assert L.plan({"record": "false"}, ROOT, tmp_path).params["robot_sim"]["model"] == "dynamic"  # the paper's by default


@pytest.mark.parametrize("preset", ["light", "heavy", "slow_servo"])
def test_without_a_theta_of_the_base_case_3_on_the_physics_plant_is_the_kinematic_controller_alone(preset):
    """The paper's theta is not a physics base's: with none given the
    compensator passes the command through, so Case III tracks exactly as
    Case II (the kinematic controller alone) and does no harm."""
    import numpy as np

    from unicycle_control import params as P
    from unicycle_control.core.simulation import Experiment, simulate
    from unicycle_control.tools.options import apply_case

    runs = {case: simulate(Experiment.from_params(case, apply_case(P.all_defaults(), case, physics_preset=preset,
                                                                    duration=5.0, noise=True)))
            for case in (2, 3)}
    for key in ("x", "y", "u_ref", "w_ref", "d"):
        np.testing.assert_array_equal(runs[3].series[key], runs[2].series[key], err_msg=f"{preset}: {key}")
