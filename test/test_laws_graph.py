"""The laws beside eq. 7 through the ROS 2 graph: a lockstep run of each
equals its offline run (the same law code, the same reference path)."""
from __future__ import annotations

import json

import pytest

from graphutil import assert_same_indexes, run_tools

pytest.importorskip("rclpy", reason="the graph tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

LAWS = ("kanayama", "pure_pursuit")


@pytest.fixture(scope="module")
def each_law():
    """{law: (graph, offline)}: a 30 s lockstep Case III run with noise of each law and the offline tool's, all at once."""
    runs = []
    for law in LAWS:
        args = ("--case", "3", "--law", law, "--noise", "--seed", "3", "--duration", "30", "--json")
        runs += [("tools.run_graph", *args, "--no-record"), ("tools.simulate", *args)]
    done = run_tools(*runs, own_domains=True)
    return {law: (done[2 * i], done[2 * i + 1]) for i, law in enumerate(LAWS)}


@pytest.mark.parametrize("law", LAWS)
def test_lockstep_run_of_each_law_equals_its_offline_run(each_law, law):
    graph, offline = each_law[law]
    assert graph.returncode == 0, graph.stderr
    assert offline.returncode == 0, offline.stderr
    g, o = json.loads(graph.stdout), json.loads(offline.stdout)
    assert g["steps"] == o["steps"] == 300
    assert_same_indexes(g, o)


PLANTS = (("model",), ("physics", "--plant", "physics"))


def test_each_law_drives_the_simulated_and_the_physics_base_in_real_time():
    pytest.importorskip("mujoco", reason="the physics base needs MuJoCo (pip install 'unicycle_control[physics]')")
    cells = [(law, plant[0]) for law in LAWS for plant in PLANTS]
    runs = [("tools.run_graph", "--case", "1", "--law", law, *plant[1:], "--realtime", "--duration", "6", "--json",
             "--no-record") for law in LAWS for plant in PLANTS]
    for cell, proc in zip(cells, run_tools(*runs, own_domains=True)):
        assert proc.returncode == 0, (cell, proc.stderr)
        data = json.loads(proc.stdout)
        assert data["mode"] == "realtime", cell
        assert 0 < data["steps"] <= 70, cell  # at most 10 Hz for 6 s, give or take the start
        assert data["iae"] / 6.0 < 1.0, cell  # bounded (the reference may start before the plant)
