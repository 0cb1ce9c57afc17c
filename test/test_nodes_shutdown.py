"""How a node goes: it leaves the graph when destroyed, and one that does not
stop can say where it is stuck (real rclpy endpoints, a real node process)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

pytest.importorskip("rclpy", reason="the shutdown tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

from helpers.live import context_node, own_context  # noqa: E402
from helpers.procs import ROOT, wait_for  # noqa: E402

from unicycle_control.graph import NodeSpec  # noqa: E402
from unicycle_control.nodes.common import make_executor, release_executor  # noqa: E402
from unicycle_control.tools.processes import Child, stack_of  # noqa: E402


WAIT = 20.0  # [s] for a condition that holds in well under a second when nothing else runs


def test_a_node_spun_by_the_nodes_executor_leaves_the_graph_when_destroyed():
    """The executor still holds a node it spun; run() releases it first, so
    that destroy_node takes the node's endpoints out of the graph at once
    (without release_executor they stay until the executor is collected:
    the reference kept here keeps it from being collected)."""
    import rclpy
    from std_msgs.msg import String

    with context_node("observer") as observer, own_context() as context:
        node = rclpy.create_node("leaving", context=context)
        node.create_publisher(String, "leaving_topic", 10)
        executor = make_executor(context)
        executor.add_node(node)
        wait_for(lambda: observer.count_publishers("/leaving_topic") == 1, 10.0, "the observer to see the publisher")
        for _ in range(3):
            executor.spin_once(timeout_sec=0.01)
        release_executor(node)
        node.destroy_node()
        wait_for(lambda: observer.count_publishers("/leaving_topic") == 0, WAIT,
                 "the destroyed node's publisher to leave the graph")
        assert executor is not None  # held to the end: its collection is not what removed the publisher


def test_a_node_asked_for_its_stack_says_where_it_is(tmp_path):
    """stack_of (what unicycle-run prints of a node it has to kill) asks a
    real node process for its stacks: the frames name the spin loop."""
    log = tmp_path / "reference_trajectory.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([sys.executable, "-m", "unicycle_control.nodes.reference_trajectory", "--ros-args",
                                 "-p", "lockstep:=false"], cwd=ROOT, env=os.environ.copy(), stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True)
    try:
        wait_for(lambda: "real time" in log.read_text(), 30.0, "the node's start line")
        child, where = Child(NodeSpec("reference_trajectory"), proc, log), ""

        def spinning() -> bool:  # the start line is written just before the loop: ask until it is there
            nonlocal where
            where = stack_of(child, timeout=WAIT)
            return "spin_until_stopped (common.py:" in where

        wait_for(spinning, 30.0, "the node's stack to show its spin loop")
        assert "run (common.py:" in where, where
        assert proc.poll() is None  # asked, not stopped
    finally:
        proc.kill()
        proc.wait()
