"""bag_player as a real process, replaying into a real subscriber process."""
from __future__ import annotations

import signal
from pathlib import Path

import pytest

from helpers.procs import Processes
from unicycle_control import params as P
from unicycle_control.analysis.bag import write_simulation_bag
from unicycle_control.tools.options import apply_case
from unicycle_control.core.simulation import Experiment, simulate

TYPES = {"/odom": "nav_msgs/msg/Odometry", "/reference": "trajectory_msgs/msg/MultiDOFJointTrajectory",
         "/clock": "rosgraph_msgs/msg/Clock", "/cmd_vel": "geometry_msgs/msg/TwistStamped",
         "/theta_hat": "std_msgs/msg/Float64MultiArray"}


@pytest.fixture(scope="module")
def run_bag(tmp_path_factory) -> Path:
    """A 10 s Case III run, as the graph would have recorded it."""
    params = apply_case(P.all_defaults(), 3, duration=10.0)
    path = tmp_path_factory.mktemp("bags") / "case3"
    return write_simulation_bag(path, simulate(Experiment.from_params(3, params)), params)


def bag_messages(bag: Path, topics) -> list[tuple[str, int, bytes]]:
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        return [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages(connections=conns)]


def received(path: Path) -> list[tuple[str, float, bytes]]:
    out = []
    for line in path.read_text().splitlines():
        topic, t, data = line.split(" ")
        out.append((topic, float(t), bytes.fromhex(data)))
    return out


def echo(procs: Processes, out: Path, *topics: str):
    sub = procs.helper("echo_subscriber.py", str(out), *(f"{t}:{TYPES.get(t, TYPES.get('/' + t.split('/')[-1]))}" for t in topics))
    sub.wait_line("subscribed")
    return sub


def test_replays_every_message_byte_for_byte_with_the_recorded_timing(procs, tmp_path, run_bag):
    out = tmp_path / "echo.txt"
    sub = echo(procs, out, "/odom", "/reference", "/clock", "/cmd_vel", "/theta_hat")
    player = procs.node("bag_player", "-p", f"bag:={run_bag}", "-p", "rate:=10.0", "-p", "wait_for_subscribers:=1",
                        "-p", "topics:=odom reference /clock cmd_vel theta_hat")
    assert player.wait(60) == 0, player.stderr_text()
    assert "played 500 messages" in player.stderr_text()
    sub.signal(signal.SIGINT)
    sub.wait()
    got = received(out)
    want = bag_messages(run_bag, set(TYPES))
    for topic in TYPES:  # per topic: all of them, in order, the stored bytes
        assert [d for t, _, d in got if t == topic] == [d for t, _, d in want if t == topic], topic
    # timing: 10 s of sim time at rate 10 is about 1 s of wall time, spread evenly
    times = [t for topic, t, _ in got if topic == "/odom"]
    span = times[-1] - times[0]
    assert 0.8 < span < 2.5, span
    assert times[50] - times[0] == pytest.approx(0.5, abs=0.3)


def test_topics_selection_clock_switch_and_remapping(procs, tmp_path, run_bag):
    out = tmp_path / "echo.txt"
    sub = echo(procs, out, "/replayed/odom", "/clock", "/reference")
    player = procs.node("bag_player", "-p", f"bag:={run_bag}", "-p", "rate:=50.0", "-p", "topics:=odom clock",
                        "-p", "clock:=false", "-r", "/odom:=/replayed/odom", "-p", "wait_for_subscribers:=1")
    # topics names /clock but clock:=false wins: nothing to wait for on /clock
    assert player.wait(60) == 0, player.stderr_text()
    sub.signal(signal.SIGINT)
    sub.wait()
    got = received(out)
    assert {t for t, _, _ in got} == {"/replayed/odom"}
    assert [d for _, _, d in got] == [d for _, _, d in bag_messages(run_bag, {"/odom"})]


@pytest.mark.parametrize(
    "args, needle",
    [((), "'bag' is required"), (("-p", "bag:=/no/such/bag"), "no such bag"),
     (("-p", "topics:=scan"), "no topic /scan"), (("-p", "rate:=0.0"), "rate")],
)
def test_bad_configuration_is_one_line(procs, run_bag, args, needle):
    if needle == "no topic /scan" or needle == "rate":
        args = ("-p", f"bag:={run_bag}", *args)
    player = procs.node("bag_player", *args)
    assert player.wait(30) == 2
    lines = [line for line in player.err if line.strip()]
    assert len(lines) == 1 and needle in lines[0], lines
