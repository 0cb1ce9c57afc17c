"""The view of a run in the graph (nodes/view_publisher.py, served live by
nodes/foxglove_server.py): one lockstep run with the view and the Foxglove
server on, recorded, shared by the tests of this module. A WebSocket client
speaking the Foxglove protocol gets every view's markers and paths and
every step's odometry while the run runs, in step order; the bag holds every
view topic, one message per view in step order; and the run computes what
it computes without the view (the offline loop's indexes)."""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from graphutil import assert_same_indexes
from helpers.foxglove_client import collect
from helpers.procs import ROOT
from unicycle_control.graph import VIEW_TOPICS

DURATION = 4.0
PERIOD = 0.1
STEPS = int(round(DURATION / PERIOD))
ARGS = ("--case", "3", "--duration", str(DURATION), "--json")


VIEW_PERIOD = 1.0  # view_publisher's default lockstep_view_period
PATH_PERIOD = 1.0  # its default path_period
PATHS = ("/view/reference_ahead", "/view/trail_truth", "/view/trail_odom", "/view/limits")  # sent every path_period


def expected_stamps(topic: str) -> list[int]:
    """The stamps [ns] of a topic's messages in a run: the odometry every step, the view's markers and error
    every VIEW_PERIOD, its paths and limits every PATH_PERIOD."""
    period = PATH_PERIOD if topic in PATHS else VIEW_PERIOD if topic.startswith("/view/") else PERIOD
    every = round(period / PERIOD)
    return [round(k * PERIOD * 1e9) for k in range(0, STEPS + 1, every)]


LIVE = ("/view/markers", "/view/trail_truth", "/view/trail_odom", "/view/reference_ahead", "/odom", "/ground_truth")


def _tool(*args, own_domain: bool = False) -> subprocess.Popen:
    """``python -m`` a tool; ``own_domain``: it reserves a ROS domain of its own (a second graph beside the
    module's lockstep run, which would refuse its publishers)."""
    env = os.environ.copy()
    if own_domain:
        env.pop("ROS_DOMAIN_ID", None)
    return subprocess.Popen([sys.executable, "-m", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _server_url(log: Path, proc: subprocess.Popen, timeout: float = 60.0) -> str:
    """The URL the run's Foxglove server says it serves at (port 0: a free one)."""
    deadline = time.monotonic() + timeout
    while True:
        found = log.is_file() and re.search(r" at (ws://[^\s;]+)", log.read_text())
        if found:
            return found.group(1)
        assert proc.poll() is None, proc.communicate()[1]
        assert time.monotonic() < deadline, f"no URL in {log}"
        time.sleep(0.02)


@pytest.fixture(scope="module")
def view_run(tmp_path_factory):
    """(the run's --json, the offline run's --json, the bag's path, what the
    Foxglove client received: [(topic, log time, CDR)], the channels advertised
    by topic, the bag of a real-time run with the view, made meanwhile)."""
    tmp = tmp_path_factory.mktemp("view")
    bag, logs, realtime_bag = tmp / "bag", tmp / "logs", tmp / "realtime_bag"
    # A real-time run goes at the wall clock's pace: beside the others it costs little.
    realtime = _tool("unicycle_control.tools.run_graph", "--case", "1", "--realtime", "--duration", "2", "--view",
                     "--bag", realtime_bag, "--json", own_domain=True)
    offline = _tool("unicycle_control.tools.simulate", *ARGS)
    graph = _tool("unicycle_control.tools.run_graph", *ARGS, "--view", "--foxglove", "127.0.0.1:0",
                  "--foxglove-wait", "--bag", bag, "--log-dir", logs)
    try:
        url = _server_url(logs / "foxglove_server.log", graph)
        # The run waits for this client (--foxglove-wait): every message reaches it, the last step's included.
        channels, received = collect(url, lambda got: all(
            sum(t == topic for t, _, _ in got) >= len(expected_stamps(topic)) for topic in LIVE), timeout=90.0)
        out, err = graph.communicate(timeout=90)
        assert graph.returncode == 0, err
        off_out, off_err = offline.communicate(timeout=90)
        assert offline.returncode == 0, off_err
        _, rt_err = realtime.communicate(timeout=90)
        assert realtime.returncode == 0, rt_err
    finally:
        for proc in (graph, offline, realtime):
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    return json.loads(out), json.loads(off_out), bag, received, channels, realtime_bag


def test_a_foxglove_client_gets_markers_paths_and_odometry_of_every_step_in_order(view_run):
    from rclpy.serialization import deserialize_message

    from unicycle_control.nodes.bag_types import message_class

    *_, received, channels, _ = view_run
    assert channels["/view/markers"]["encoding"] == "cdr"
    assert channels["/odom"]["schemaEncoding"] == "ros2msg"
    for topic in LIVE:
        kind = message_class(channels[topic]["schemaName"])
        stamps = []
        for t, log_time, data in received:
            if t != topic:
                continue
            msg = deserialize_message(data, kind)
            header = msg.markers[0].header if topic == "/view/markers" else msg.header
            stamps.append(header.stamp.sec * 10**9 + header.stamp.nanosec)
            if topic != "/view/markers":  # a MarkerArray has no header: it goes at the last stamp seen
                assert log_time == stamps[-1], topic
        assert stamps[:len(expected_stamps(topic))] == expected_stamps(topic), topic


def bag_messages(bag: Path, topics) -> dict[str, list]:
    """topic -> [(log time, message)] of ``topics`` in the bag, decoded (mcap's reader)."""
    from mcap_ros2.reader import read_ros2_messages

    out: dict[str, list] = {t: [] for t in topics}
    for m in read_ros2_messages(str(next(bag.glob("*.mcap"))), topics=list(topics)):
        out[m.channel.topic].append((m.log_time_ns, m.ros_msg))
    return out


def test_the_view_changes_nothing_of_the_run(view_run):
    graph, offline, *_ = view_run
    assert_same_indexes(graph, offline)


def test_the_bag_holds_every_view_topic_in_step_order_at_its_period(view_run):
    _, _, bag, *_ = view_run
    topics = [f"/{name}" for name in VIEW_TOPICS]
    messages = bag_messages(bag, topics)
    for topic in topics:
        stamps = []
        for _, msg in messages[topic]:
            header = msg.markers[0].header if topic == "/view/markers" else msg.header
            assert header.frame_id == "odom", topic
            stamps.append(header.stamp.sec * 10**9 + header.stamp.nanosec)
        assert stamps == expected_stamps(topic), topic
    markers = messages["/view/markers"][-1][1].markers
    assert [(m.ns, m.id) for m in markers] == [("robot", i) for i in range(4)]
    trail = messages["/view/trail_truth"][-1][1].poses
    assert 2 <= len(trail) <= 200
    ahead = messages["/view/reference_ahead"][-1][1].poses
    assert 1 <= len(ahead) <= 50
    error = messages["/view/error"][-1][1].vector
    assert error.z == pytest.approx((error.x ** 2 + error.y ** 2) ** 0.5)


def _layout_names(node, topics: set, paths: list) -> None:
    """The topics (3D panel settings) and message paths (plot series) a Foxglove layout names."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key == "topics" and isinstance(value, dict):
                topics.update(value)
            elif key == "value" and isinstance(value, str) and "timestampMethod" in node:
                paths.append(value)
            else:
                _layout_names(value, topics, paths)
    elif isinstance(node, list):
        for value in node:
            _layout_names(value, topics, paths)


def _resolve(msg, fields: str):
    """The value at ``fields`` (``a.b[2].c``; Foxglove's ``.@modifier`` suffixes left out) of a message."""
    value = msg
    for part in fields.split("."):
        if part.startswith("@"):
            continue
        name, _, index = part.partition("[")
        value = getattr(value, name)
        if index:
            value = value[int(index.rstrip("]"))]
    return value


def test_the_layout_is_the_generated_one_and_serves_what_the_server_serves():
    from unicycle_control import params as P
    from unicycle_control.nodes.bag_types import parse_topics
    from unicycle_control.tools.foxglove_layout import LAYOUT, render

    assert LAYOUT.read_text() == render(), "regenerate: python -m unicycle_control.tools.foxglove_layout"
    topics, paths = set(), []
    _layout_names(json.loads(LAYOUT.read_text()), topics, paths)
    named = topics | {p.split(".", 1)[0] for p in paths}
    served = {f"/{name}" for name, _ in parse_topics(P.defaults("foxglove_server")["topics"])}
    assert named == served  # so that the app with this layout subscribes every channel (--foxglove-wait)


def test_every_topic_and_message_path_of_the_layout_is_in_the_recorded_bag(view_run):
    from unicycle_control.tools.foxglove_layout import LAYOUT

    _, _, bag, *_ = view_run
    topics, paths = set(), []
    _layout_names(json.loads(LAYOUT.read_text()), topics, paths)
    assert paths and topics
    wanted = topics | {p.split(".", 1)[0] for p in paths}
    messages = bag_messages(bag, wanted)
    for topic in sorted(wanted):
        assert messages[topic], f"{topic} is not in the bag"
    for path in paths:
        topic, fields = path.split(".", 1)
        value = _resolve(messages[topic][-1][1], fields)
        assert isinstance(value, float), path


def test_every_topic_of_the_rviz_config_is_in_the_recorded_bag(view_run):
    import yaml

    _, _, bag, *_ = view_run
    config = yaml.safe_load((ROOT / "config" / "rviz" / "unicycle_view.rviz").read_text())
    manager = config["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "odom"
    topics = {d["Topic"]["Value"] for d in manager["Displays"] if "Topic" in d}
    assert {"/view/markers", "/view/trail_truth", "/view/reference_ahead"} <= topics
    messages = bag_messages(bag, topics)
    assert all(messages[t] for t in topics), {t for t in topics if not messages[t]}


def test_a_real_time_run_records_the_view_at_its_rate(view_run):
    bag = view_run[-1]
    messages = bag_messages(bag, [f"/{name}" for name in VIEW_TOPICS])
    for topic in ("/view/markers", "/view/error", "/view/limits", "/view/trail_truth"):
        assert messages[topic], topic
        stamps = [(m.markers[0] if topic == "/view/markers" else m).header.stamp for _, m in messages[topic]]
        stamps = [s.sec * 10**9 + s.nanosec for s in stamps]
        assert stamps == sorted(set(stamps)), topic  # one view per tick of view_period, in order
    assert len(messages["/view/markers"]) >= 2
