"""A lockstep run of the graph (the four nodes started by hand, as in
docs/interfaces.md) recorded by bag_recorder: every step is in the bag, and
the bag's indexes equal the offline run's."""
from __future__ import annotations

import importlib.util
import signal
from pathlib import Path

import pytest

from helpers.live import context_node
from helpers.procs import wait_for
from unicycle_control.core.metrics import INDEX_KEYS
from unicycle_control import params as P
from unicycle_control.analysis import bag as B
from unicycle_control.tools.options import apply_case
from unicycle_control.core.simulation import Experiment, simulate

if importlib.util.find_spec("unicycle_control.nodes.robot_sim") is None:
    pytest.skip("the graph nodes are not there yet", allow_module_level=True)

DURATION = 5.0
STEPS = 50


def stamps(bag: Path) -> tuple[dict[str, list[int]], dict[str, list[int]]]:
    """Per topic: the stamps (header or Clock) and the log times, in bag order."""
    from rosbags.highlevel import AnyReader

    st: dict[str, list[int]] = {}
    logs: dict[str, list[int]] = {}
    with AnyReader([bag]) as reader:
        for c, t, raw in reader.messages():
            logs.setdefault(c.topic, []).append(t)
            if c.topic in ("/theta_hat", "/reference_path"):
                continue
            m = reader.deserialize(raw, c.msgtype)
            s = m.clock if c.topic == "/clock" else m.header.stamp
            st.setdefault(c.topic, []).append(s.sec * 1_000_000_000 + s.nanosec)
    return st, logs


@pytest.fixture
def probe():
    """An rclpy node in the test process: its odom subscription is the last
    one robot_sim waits for, so the test decides when step 0 goes out."""
    with context_node("test_bag_probe") as node:
        yield node


def wait_matched(rec, *topics: str) -> None:
    """Until the recorder logged a matched publisher on each topic."""
    for topic in topics:
        wait_for(lambda: any(f"matched 1 publisher(s) on {topic} " in line for line in rec.err), 30,
                 f"the recorder to match {topic}")


def test_every_step_of_a_lockstep_run_is_in_the_bag(procs, tmp_path, probe):
    """Lockstep with the recommended recorder setup: sim time, log time = header stamp."""
    from nav_msgs.msg import Odometry

    log_time = "header"
    params = apply_case(P.all_defaults(), 3, duration=DURATION)
    P.set_lockstep(params, True)
    # kinematic_controller, dynamic_compensator, the recorder, and the probe of this test
    params["robot_sim"]["wait_for_subscribers"] = 4
    params_file = tmp_path / "params.yaml"
    params_file.write_text(P.render_params_yaml(params))
    bag = tmp_path / "bag"
    pf = ("--params-file", str(params_file))
    rec = procs.node("bag_recorder", *pf, "-p", f"bag:={bag}", "-p", f"log_time:={log_time}")
    rec.wait_line("[INFO]", stream="err")
    graph = [procs.node("reference_trajectory", *pf),
             procs.node("kinematic_controller", *pf, "-r", "cmd_vel:=cmd_vel_desired"),
             procs.node("dynamic_compensator", *pf)]
    wait_matched(rec, "/reference", "/cmd_vel_desired", "/cmd_vel", "/theta_hat")
    sim = procs.node("robot_sim", *pf)
    graph.append(sim)
    wait_matched(rec, "/clock", "/ground_truth", "/odom")
    probe.create_subscription(Odometry, "odom", lambda msg: None, 10)  # now step 0 may go out
    wait_for(lambda: any("finished" in line for line in sim.err), 60, "the end of the experiment")
    for node in graph:
        node.signal(signal.SIGINT)
    for node in graph:
        node.wait(20)
    rec.signal(signal.SIGINT)
    assert rec.wait() == 0, rec.stderr_text()
    (bag / B.PARAMS_FILE).write_text(params_file.read_text())

    st, logs = stamps(bag)
    steps = [k * 100_000_000 for k in range(STEPS)]
    for topic in ("/clock", "/ground_truth", "/odom"):  # steps 0..N, the final state included
        assert sorted(set(st[topic])) == steps + [STEPS * 100_000_000], topic
    for topic in ("/reference", "/cmd_vel_desired", "/cmd_vel"):
        assert set(steps) <= set(st[topic]), topic
    assert len(logs["/theta_hat"]) == len(st["/cmd_vel"])
    assert len(logs["/reference_path"]) == 1  # latched, subscribed when it appeared
    for topic, values in st.items():  # log time = header stamp: the bag reads back step by step
        assert logs[topic] == values, topic
    assert max(logs["/theta_hat"]) < (DURATION + 1.0) * 1e9  # receive time, in sim time

    offline = simulate(Experiment.from_params(3, params)).summary()
    got = B.analyze(bag).summary
    for key in (*INDEX_KEYS, "steps", "duration"):
        assert got[key] == pytest.approx(offline[key], rel=1e-9, abs=1e-12), key
    assert got["theta_hat_final"] == pytest.approx(offline["theta_hat_final"], rel=1e-9, abs=1e-12)


def test_a_controller_rerun_against_a_replayed_bag_repeats_its_commands(procs, tmp_path):
    """Replay reference, odom and /clock of a run into a live kinematic_controller
    and record what it publishes: the commands of the run, step for step."""
    from rosbags.highlevel import AnyReader

    params = apply_case(P.all_defaults(), 3, duration=DURATION)
    result = simulate(Experiment.from_params(3, params))
    run = B.write_simulation_bag(tmp_path / "run", result, params)
    P.set_lockstep(params, True)
    params_file = tmp_path / "rerun.yaml"
    params_file.write_text(P.render_params_yaml(params))
    rerun = tmp_path / "rerun"
    rec = procs.node("bag_recorder", "-p", f"bag:={rerun}", "-p", "topics:=cmd_vel_replayed:geometry_msgs/msg/TwistStamped")
    rec.wait_line("[INFO]", stream="err")
    kin = procs.node("kinematic_controller", "--params-file", str(params_file), "-r", "cmd_vel:=cmd_vel_replayed")
    wait_matched(rec, "/cmd_vel_replayed")
    player = procs.node("bag_player", "-p", f"bag:={run}", "-p", "topics:=reference odom /clock", "-p", "rate:=20.0",
                        "-p", "wait_for_subscribers:=1")
    assert player.wait(60) == 0, player.stderr_text()
    kin.signal(signal.SIGINT)
    kin.wait(20)  # the controller's last answers are out before the recorder stops
    rec.signal(signal.SIGINT)
    assert rec.wait() == 0, rec.stderr_text()

    got = {}
    with AnyReader([rerun]) as reader:
        for c, _, raw in reader.messages():
            m = reader.deserialize(raw, c.msgtype)
            got.setdefault(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, (m.twist.linear.x, m.twist.angular.z))
    assert sorted(got) == [k * 100_000_000 for k in range(STEPS)]
    for k, stamp in enumerate(sorted(got)):
        assert got[stamp] == pytest.approx((result.series["ud"][k], result.series["wd"][k]), rel=1e-12, abs=1e-15), k
