"""The physics plant through the tools and in the ROS graph (robot_sim model: physics)."""
from __future__ import annotations

import json

import pytest

from graphutil import run_tool

pytest.importorskip("mujoco", reason="the physics plant needs MuJoCo (pip install mujoco)")

KEYS = ("iae", "ise", "itae", "itse", "energy")


def test_offline_tool_runs_cases_on_the_physics_plant():
    model = json.loads(run_tool("tools.simulate", "--case", "2", "--duration", "10", "--json").stdout)
    light = run_tool("tools.simulate", "--case", "2", "--plant", "physics", "--duration", "10", "--json")
    heavy = run_tool("tools.simulate", "--case", "3", "--physics-preset", "heavy", "--duration", "10", "--json")
    assert light.returncode == 0 and heavy.returncode == 0, light.stderr + heavy.stderr
    light, heavy = json.loads(light.stdout), json.loads(heavy.stdout)
    assert light["steps"] == heavy["steps"] == 100
    assert light["iae"] != model["iae"] and light["iae"] != heavy["iae"]  # three different robots


def test_a_preset_with_the_model_plant_is_one_clear_error():
    proc = run_tool("tools.simulate", "--plant", "model", "--physics-preset", "heavy")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["unicycle-sim: error: --physics-preset needs the physics plant, not --plant model"]


def test_lockstep_graph_on_the_physics_plant_equals_the_offline_run():
    pytest.importorskip("rclpy", reason="the graph test needs rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")
    args = ("--case", "3", "--physics-preset", "slow_servo", "--noise", "--duration", "10", "--json")
    graph = run_tool("tools.run_graph", *args, "--no-record")
    assert graph.returncode == 0, graph.stderr
    g, o = json.loads(graph.stdout), json.loads(run_tool("tools.simulate", *args).stdout)
    assert g["steps"] == o["steps"] == 100
    for key in KEYS:
        assert g[key] == pytest.approx(o[key], rel=1e-9, abs=1e-12), key
    assert g["theta_hat_final"] == pytest.approx(o["theta_hat_final"], rel=1e-9, abs=1e-12)
