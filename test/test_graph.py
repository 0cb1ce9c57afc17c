"""The ROS 2 graph as users run it: real node processes over real DDS."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import os

import pytest

from graphutil import ROOT, assert_same_indexes, processes_mentioning, run_tool, run_tools, start_node, stop
from helpers.live import context_node
from helpers.procs import wait_for

rclpy = pytest.importorskip("rclpy", reason="the graph tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

NODES = ("reference_trajectory", "kinematic_controller", "dynamic_compensator", "robot_sim")


@pytest.fixture
def ros_node():
    with context_node("test_graph_probe") as node:
        yield node


def test_graph_has_the_topics_and_types_of_the_interface(ros_node, tmp_path):
    params = ROOT / "config" / "case3_sinatan.yaml"
    procs = [
        start_node("reference_trajectory", "--params-file", str(params), log=tmp_path / "ref.log"),
        start_node("kinematic_controller", "--params-file", str(params), "-r", "cmd_vel:=cmd_vel_desired", log=tmp_path / "kin.log"),
        start_node("dynamic_compensator", "--params-file", str(params), log=tmp_path / "comp.log"),
        # A plant that waits for more subscribers than exist: the graph stands still.
        start_node("robot_sim", "--params-file", str(params), "-p", "wait_for_subscribers:=100", log=tmp_path / "sim.log"),
    ]
    expected = {
        "/reference": "trajectory_msgs/msg/MultiDOFJointTrajectory",
        "/reference_path": "nav_msgs/msg/Path",
        "/odom": "nav_msgs/msg/Odometry",
        "/ground_truth": "nav_msgs/msg/Odometry",
        "/cmd_vel_desired": "geometry_msgs/msg/TwistStamped",
        "/cmd_vel": "geometry_msgs/msg/TwistStamped",
        "/theta_hat": "std_msgs/msg/Float64MultiArray",
        "/clock": "rosgraph_msgs/msg/Clock",
    }
    try:
        counts = {  # (publishers, subscribers) in the graph of Case III
            "/cmd_vel": (1, 1),  # only the compensator drives the plant
            "/cmd_vel_desired": (1, 1),
            "/odom": (1, 2),  # the kinematic controller and the compensator
            "/reference": (1, 1),
            "/clock": (1, 5),  # every node's use_sim_time clock, and reference_trajectory's own step input
        }

        def graph_complete() -> bool:
            topics = dict(ros_node.get_topic_names_and_types())
            names = set(ros_node.get_node_names())
            return (all(t in topics and expected[t] in topics[t] for t in expected) and set(NODES) <= names
                    and all(ros_node.count_publishers(t) >= pubs and ros_node.count_subscribers(t) >= subs
                            for t, (pubs, subs) in counts.items()))

        wait_for(graph_complete, 30.0, "the four nodes, their topics and every publisher and subscription")
        for topic, (pubs, subs) in counts.items():  # and no more than those
            assert (ros_node.count_publishers(topic), ros_node.count_subscribers(topic)) == (pubs, subs), topic
    finally:
        codes = [stop(p) for p in procs]
    assert codes == [0, 0, 0, 0], [(tmp_path / f).read_text() for f in ("ref.log", "kin.log", "comp.log", "sim.log")]


def test_lockstep_case3_with_noise_reproduces_the_offline_simulation_and_adaptation_helps():
    args = ("--case", "3", "--noise", "--seed", "7", "--json")
    graph, offline = run_tools(("tools.run_graph", *args, "--no-record"), ("tools.simulate", *args))
    assert graph.returncode == 0, graph.stderr
    g, o = json.loads(graph.stdout), json.loads(offline.stdout)
    assert g["steps"] == o["steps"] == 2000
    assert_same_indexes(g, o)
    assert g["iae_after_adaptation"] < 0.5 * g["iae_before_adaptation"]


CASES = [(1, "sinatan"), (2, "tanh"), (3, "tanh")]


@pytest.fixture(scope="module")
def each_case():
    """{(case, saturation): (graph, offline)}: a 30 s lockstep run of each of
    CASES and the offline tool's, the six started at once (each graph on a
    domain of its own). In lockstep the plant is the clock: the load of the
    others changes when a step comes, never what it computes."""
    runs = []
    for case, saturation in CASES:
        args = ("--case", str(case), "--saturation", saturation, "--duration", "30", "--json")
        runs += [("tools.run_graph", *args, "--no-record"), ("tools.simulate", *args)]
    done = run_tools(*runs, own_domains=True)
    return {key: (done[2 * i], done[2 * i + 1]) for i, key in enumerate(CASES)}


@pytest.mark.parametrize("case, saturation", CASES)
def test_lockstep_equals_offline_for_each_case(each_case, case, saturation):
    graph, offline = each_case[case, saturation]
    assert graph.returncode == 0, graph.stderr
    assert_same_indexes(json.loads(graph.stdout), json.loads(offline.stdout))


def test_realtime_run_tracks_the_reference():
    proc = run_tool("tools.run_graph", "--case", "1", "--realtime", "--duration", "6", "--json", "--no-record")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["mode"] == "realtime"
    # At most 10 Hz for 6 s, give or take the start; how many a loaded machine manages is a benchmark's question.
    assert 0 < data["steps"] <= 70
    assert data["iae"] / 6.0 < 1.0  # bounded (the reference may start before the plant)


@pytest.mark.parametrize("executable", NODES)
def test_node_with_bad_params_file_exits_with_one_clear_line(tmp_path, executable):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"{executable}:\n  ros__parameters:\n    period: -1.0\n")
    proc = start_node(executable, "--params-file", str(bad))
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2
    lines = [line for line in out.strip().splitlines() if line]
    assert len(lines) == 1 and "period" in lines[0], out
    assert "Traceback" not in out


def test_node_with_unknown_parameter_names_it(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("kinematic_controller:\n  ros__parameters:\n    kz: 1.0\n")
    proc = start_node("kinematic_controller", "--params-file", str(bad))
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "'kz'" in out, out


def test_sigint_to_the_launcher_stops_every_node_and_leaves_no_orphans(tmp_path):
    log_dir = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "unicycle_control.tools.run_graph", "--case", "3", "--realtime",
                             "--duration", "120", "--no-record", "--log-dir", str(log_dir)],
                            cwd=ROOT, env=os.environ.copy(), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for(lambda: len([p for p in processes_mentioning(str(log_dir)) if p != proc.pid]) == 4, 60.0,
                 "four node processes")
        wait_for(lambda: "trajectory time 0" in (log_dir / "reference_trajectory.log").read_text(), 60.0,
                 "the experiment to start")
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "interrupted" in err
    wait_for(lambda: not processes_mentioning(str(log_dir)), 10.0, "no process of the run left")


def test_each_executable_starts_in_real_time_by_default_and_stops_cleanly_on_sigint(tmp_path):
    procs = {name: start_node(name, log=tmp_path / f"{name}.log") for name in NODES}
    try:
        for name in NODES:
            wait_for(lambda: "real time" in (tmp_path / f"{name}.log").read_text(), 30.0,
                     f"{name} to log that it runs in real time")
    finally:
        codes = {name: stop(p) for name, p in procs.items()}
    assert codes == {name: 0 for name in NODES}
    for name in NODES:
        assert "lockstep" not in (tmp_path / f"{name}.log").read_text(), name


def test_a_node_in_lockstep_says_what_it_waits_for(tmp_path):
    """Lockstep waits for simulated steps: the node says so, and how a real base gets real time."""
    waits = {"reference_trajectory": "/clock", "kinematic_controller": "/odom and /reference",
             "dynamic_compensator": "/cmd_vel_desired and /odom"}
    procs = {name: start_node(name, "-p", "lockstep:=true", "-p", "use_sim_time:=true", log=tmp_path / f"{name}.log")
             for name in waits}
    try:
        for name, what in waits.items():
            wait_for(lambda: "lockstep: waiting for" in (tmp_path / f"{name}.log").read_text(), 30.0,
                     f"{name} to say what it waits for")
            line = next(l for l in (tmp_path / f"{name}.log").read_text().splitlines() if "lockstep: waiting for" in l)
            assert what in line and "set lockstep:=false" in line, line
    finally:
        codes = {name: stop(p) for name, p in procs.items()}
    assert codes == {name: 0 for name in waits}


def test_wildcard_block_may_hold_parameters_of_other_nodes(tmp_path):
    """One `/**:` block serves many nodes (Nav2's too): a parameter another
    node owns is no error there; a misspelt one under the node's name is."""
    shared = tmp_path / "shared.yaml"
    shared.write_text("/**:\n  ros__parameters:\n    enable_stamped_cmd_vel: false\n    use_sim_time: false\n"
                      "    controller_frequency: 20.0\n")
    proc = start_node("reference_trajectory", "--params-file", str(shared), log=tmp_path / "ref.log")
    try:
        wait_for(lambda: "[INFO]" in (tmp_path / "ref.log").read_text(), 30.0, "the node to start")
    finally:
        assert stop(proc) == 0, (tmp_path / "ref.log").read_text()
