"""The view of a run (nodes/view_publisher.py) in the graph: one lockstep
run with the view on, recorded, shared by the tests of this module; its bag
holds every view topic, one message per step in step order, and the run
computes what it computes without the view (the offline loop's indexes)."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from graphutil import assert_same_indexes, run_tools
from unicycle_control.graph import VIEW_TOPICS

DURATION = 4.0
PERIOD = 0.1
STEPS = int(round(DURATION / PERIOD))
ARGS = ("--case", "3", "--duration", str(DURATION), "--json")


@pytest.fixture(scope="module")
def view_run(tmp_path_factory):
    """(the run's --json, the offline run's --json, the bag's path)."""
    bag = tmp_path_factory.mktemp("view") / "bag"
    graph, offline = run_tools(("tools.run_graph", *ARGS, "--view", "--bag", bag), ("tools.simulate", *ARGS))
    assert graph.returncode == 0, graph.stderr
    assert offline.returncode == 0, offline.stderr
    return json.loads(graph.stdout), json.loads(offline.stdout), bag


def bag_messages(bag: Path, topics) -> dict[str, list]:
    """topic -> [(log time, message)] of ``topics`` in the bag, decoded (mcap's reader)."""
    from mcap_ros2.reader import read_ros2_messages

    out: dict[str, list] = {t: [] for t in topics}
    for m in read_ros2_messages(str(next(bag.glob("*.mcap"))), topics=list(topics)):
        out[m.channel.topic].append((m.log_time_ns, m.ros_msg))
    return out


def test_the_view_changes_nothing_of_the_run(view_run):
    graph, offline, _ = view_run
    assert_same_indexes(graph, offline)


def test_the_bag_holds_every_view_topic_once_a_step_in_step_order(view_run):
    _, _, bag = view_run
    topics = [f"/{name}" for name in VIEW_TOPICS]
    messages = bag_messages(bag, topics)
    for topic in topics:
        stamps = []
        for _, msg in messages[topic]:
            header = msg.markers[0].header if topic == "/view/markers" else msg.header
            assert header.frame_id == "odom", topic
            stamps.append(header.stamp.sec * 10**9 + header.stamp.nanosec)
        assert stamps == [round(k * PERIOD * 1e9) for k in range(STEPS + 1)], topic
    markers = messages["/view/markers"][-1][1].markers
    assert [(m.ns, m.id) for m in markers] == [("robot", i) for i in range(4)]
    trail = messages["/view/trail_truth"][-1][1].poses
    assert 2 <= len(trail) <= 500
    ahead = messages["/view/reference_ahead"][-1][1].poses
    assert 1 <= len(ahead) <= 100
    error = messages["/view/error"][-1][1].vector
    assert error.z == pytest.approx((error.x ** 2 + error.y ** 2) ** 0.5)
