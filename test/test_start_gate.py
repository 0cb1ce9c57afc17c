"""The lockstep start gate (nodes/gate.py): each publisher sends nothing
before its own writers have matched the run's subscribers, so that with no
margin and no launcher gate every message of a run is in its bag, and a
foreign subscriber neither holds the gate nor opens it early."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import pytest

from graphutil import ROOT, missing_steps, run_tools
from helpers.procs import wait_for

pytest.importorskip("rclpy", reason="the graph tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

#: Every topic a Case III run publishes, as the foreign process subscribes them.
RUN_TOPICS = ("odom:nav_msgs/msg/Odometry", "ground_truth:nav_msgs/msg/Odometry", "/clock:rosgraph_msgs/msg/Clock",
              "reference:trajectory_msgs/msg/MultiDOFJointTrajectory", "cmd_vel:geometry_msgs/msg/TwistStamped",
              "cmd_vel_desired:geometry_msgs/msg/TwistStamped", "theta_hat:std_msgs/msg/Float64MultiArray")
#: Foreign readers per topic: more than any start gate counts, so that counts alone would open every gate at once.
FOREIGN_PER_TOPIC = 5
#: Runs of the foreign-subscriber test at most, until the foreign process has matched one.
FOREIGN_RUNS = 3


def test_foreign_readers_neither_open_nor_hold_a_gate(rclpy_context, tmp_path):
    """SubscriberGate with the run's node names: three foreign readers (two
    that match the writer, one that cannot: transient local against a
    volatile writer) leave it closed while the run's reader is missing,
    though the writer-side count is above what the gate needs; the run's
    reader opens it."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from unicycle_control.nodes.common import LATCHED, RELIABLE_DEEP
    from unicycle_control.nodes.gate import SubscriberGate

    plant, ours, foreign = (rclpy.create_node(n, context=rclpy_context) for n in ("plant", "controller", "someone"))
    pub = plant.create_publisher(Odometry, "odom", RELIABLE_DEEP)
    foreign.create_subscription(Odometry, "odom", lambda m: None, RELIABLE_DEEP)
    foreign.create_subscription(Odometry, "odom", lambda m: None, QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT))
    foreign.create_subscription(Odometry, "odom", lambda m: None, LATCHED)  # never matched
    gate = SubscriberGate(plant, [(pub, 1)], "plant controller")
    wait_for(lambda: pub.get_subscription_count() == 2, 10.0, "the foreign readers to match")
    assert not gate.check()  # 2 >= 1 matched, but none of the run's
    ours.create_subscription(Odometry, "odom", lambda m: None, RELIABLE_DEEP)
    wait_for(gate.check, 10.0, "the gate to open once the run's reader matched")
    assert pub.get_subscription_count() == 3
    assert SubscriberGate(plant, [(pub, 0)], "plant controller").is_open  # nothing to wait for


def test_a_gated_lockstep_node_says_what_it_waits_for(tmp_path):
    from helpers.live import NodeProcess, wait_for

    node = NodeProcess("dynamic_compensator", tmp_path / "dynamic_compensator.log",
                       {"lockstep": True, "wait_for_subscribers": 3, "wait_for_theta_subscribers": 2})
    try:
        wait_for(lambda: "lockstep: waiting for" in node.text(), 30.0, "the start-up line")
    finally:
        assert node.stop() == 0, node.text()
    assert "nothing published before 3 subscriber(s) of /cmd_vel, 2 subscriber(s) of /theta_hat (matched)" in node.text()


def test_a_foreign_subscriber_neither_stalls_a_lockstep_run_nor_takes_its_messages(procs, tmp_path):
    """Another process with more readers on every topic of the run than any
    gate counts, up before the run on its domain: the run ends, every step
    is in the bag and the indexes are the offline run's.

    The foreign process must have matched the run's writers for this to
    test anything, and a lockstep run of 3 s is over in about a second,
    within what discovering a new participant can take (bench/
    bench_discovery.py): a run it did not match (nothing in its file) is
    run again, up to FOREIGN_RUNS times, each run held to all of the above."""
    foreign = procs.helper("echo_subscriber.py", str(tmp_path / "foreign.txt"),
                           *[t for t in RUN_TOPICS for _ in range(FOREIGN_PER_TOPIC)])
    foreign.wait_line("subscribed")
    received = (tmp_path / "foreign.txt").stat
    for attempt in range(FOREIGN_RUNS):
        bag = tmp_path / f"bag{attempt}"
        run, sim = run_tools(("tools.run_graph", "--case", "3", "--duration", "3", "--json", "--bag", bag),
                             ("tools.simulate", "--case", "3", "--duration", "3", "--json"), timeout=120)
        assert run.returncode == 0, run.stderr
        assert missing_steps(bag, 30) == {}
        assert sim.returncode == 0, sim.stderr
        got, want = json.loads(run.stdout), json.loads(sim.stdout)
        for key in ("iae", "ise", "itae", "energy"):
            assert got[key] == pytest.approx(want[key], rel=1e-9), key
        # Matched, the run's writers served it too (what they sent before
        # they went; the foreign process takes it whenever it gets the core).
        deadline = time.monotonic() + 10.0
        while received().st_size == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        if received().st_size > 0:
            return
    pytest.fail(f"the foreign subscriber matched the writers of none of {FOREIGN_RUNS} runs: nothing was tested")


def test_quick_lockstep_runs_without_a_margin_each_have_every_message_in_their_bag(tmp_path):
    """Five short Case III runs at once (each on a domain of its own; the
    load is part of the test): step 0 and every answer go out the moment the
    gates open, and every message of every run is in its bag."""
    env = {k: v for k, v in os.environ.items() if k != "ROS_DOMAIN_ID"}  # each run reserves its own domain
    failures, runs = {}, []
    for i in range(5):
        bag = tmp_path / f"bag{i}"
        cmd = [sys.executable, "-m", "unicycle_control.tools.run_graph", "--case", "3", "--duration", "1",
               "--json", "--bag", str(bag)]
        runs.append((bag, subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                           stderr=subprocess.PIPE, text=True)))
    for bag, proc in runs:
        out, err = proc.communicate(timeout=120)
        assert proc.returncode == 0, err
        missing = missing_steps(bag, 10)
        if missing:
            failures[bag.name] = missing
    assert failures == {}
