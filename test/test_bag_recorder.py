"""bag_recorder as a real process, fed by a real publisher process; its bags
read back with rosbags and with the mcap reader + mcap_ros2 decoder."""
from __future__ import annotations

import signal
import struct
from pathlib import Path

import pytest
import yaml

from helpers.procs import Processes, wait_for

ODOM = "nav_msgs/msg/Odometry"


def read_rosbags(bag: Path):
    """[(topic, msgtype, log time, message)] in bag order, via the rosbags AnyReader."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:
        return [(c.topic, c.msgtype, t, reader.deserialize(raw, c.msgtype)) for c, t, raw in reader.messages()]


def read_mcap(bag: Path):
    """[(topic, schema name, log time, message)] via mcap + mcap_ros2 (a second reader and decoder)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    (mcap_file,) = bag.glob("*.mcap")
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(ch.topic, schema.name, m.log_time, dec)
                for schema, ch, m, dec in reader.iter_decoded_messages(log_time_order=False)]


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def start_recorder(procs: Processes, bag: Path, *extra: str):
    rec = procs.node("bag_recorder", "-p", f"bag:={bag}", *extra)
    rec.wait_line("[INFO]", stream="err")  # "recording to ...": the bag is open, typed topics subscribed
    return rec


def check_metadata(bag: Path, counts: dict[str, int]) -> None:
    """metadata.yaml as rosbag2 Jazzy writes it, and `ros2 bag info` reads it."""
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9
    assert info["storage_identifier"] == "mcap"
    assert info["ros_distro"] == "jazzy"
    assert info["compression_format"] == "" and info["compression_mode"] == ""
    assert [Path(p).name for p in info["relative_file_paths"]] == [f.name for f in bag.glob("*.mcap")]
    assert info["message_count"] == sum(counts.values())
    assert info["files"][0]["message_count"] == sum(counts.values())
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert {k: v["message_count"] for k, v in topics.items()} == counts
    for entry in topics.values():
        meta = entry["topic_metadata"]
        assert meta["serialization_format"] == "cdr"
        assert meta["type_description_hash"].startswith("RIHS01_")
        assert isinstance(meta["offered_qos_profiles"], list)  # version 9: a list, not a YAML string
        for qos in meta["offered_qos_profiles"]:
            assert qos["reliability"] in ("reliable", "best_effort")
            assert set(qos["deadline"]) == {"sec", "nsec"}
    assert isinstance(info["starting_time"]["nanoseconds_since_epoch"], int)
    assert isinstance(info["duration"]["nanoseconds"], int)


def test_every_message_published_is_in_the_bag_and_two_readers_agree(procs, tmp_path):
    bag = tmp_path / "run"
    rec = start_recorder(procs, bag)
    # Keep-all on the publisher: under CPU contention (2 cores shared with the
    # rest of the suite) a keep-last writer may overwrite a sample before the
    # transport repaired it; what is tested here is the recorder.
    pub = procs.helper("publish_odometry.py", "--count", "3000", "--rate", "3000", "--report", "1000", "--keep-all")
    pub.wait_line("done", timeout=30)
    rec.signal(signal.SIGINT)
    assert rec.wait() == 0, rec.stderr_text()
    assert "wrote 3000 messages" in rec.stderr_text()

    check_metadata(bag, {"/odom": 3000})
    msgs = read_rosbags(bag)
    assert [m[0] for m in msgs] == ["/odom"] * 3000
    assert {m[1] for m in msgs} == {ODOM}
    assert [m[3].pose.pose.position.x for m in msgs] == [float(i) for i in range(3000)]
    assert [stamp_ns(m[3]) for m in msgs] == [i * 1_000_000 for i in range(3000)]
    assert msgs[0][3].header.frame_id == "odom" and msgs[0][3].child_frame_id == "base_link"
    log_times = [m[2] for m in msgs]
    assert all(b > a for a, b in zip(log_times, log_times[1:])), "log times must increase strictly"
    # wall-clock receive times: within the run, not 0 and not the header stamps
    assert log_times[-1] - log_times[0] < 60e9 and log_times[0] > 1e18

    other = read_mcap(bag)
    assert [(t, s, lt) for t, s, lt, _ in other] == [(t, s, lt) for t, s, lt, _ in msgs]
    assert [d.pose.pose.position.x for *_, d in other] == [float(i) for i in range(3000)]
    assert [d.twist.twist.linear.x for *_, d in other] == [m[3].twist.twist.linear.x for m in msgs]
    # raw subscriptions: the stored CDR is what the publisher serialized (the
    # same length and fields; CDR padding bytes are not defined, so not compared)
    stored, sent = raw_payloads(bag)[:100], odometry_payloads(100)
    assert [len(b) for b in stored] == [len(b) for b in sent]
    assert [decode_odometry(b) for b in stored] == [decode_odometry(b) for b in sent]


def decode_odometry(data: bytes):
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message

    return deserialize_message(data, Odometry)


def raw_payloads(bag: Path) -> list[bytes]:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return [bytes(raw) for _, _, raw in reader.messages()]


def odometry_payloads(n: int) -> list[bytes]:
    """What helpers/publish_odometry.py sends, serialized by rclpy."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    out = []
    for i in range(n):
        m = Odometry()
        m.header.frame_id, m.child_frame_id = "odom", "base_link"
        m.pose.pose.orientation.w = 1.0
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
        m.pose.pose.position.x = float(i)
        m.twist.twist.linear.x = 0.001 * i
        out.append(serialize_message(m))
    return out


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_stopped_mid_run_the_bag_holds_a_gapless_prefix(procs, tmp_path, signum):
    bag = tmp_path / "cut"
    rec = start_recorder(procs, bag)
    pub = procs.helper("publish_odometry.py", "--count", "20000", "--rate", "2000", "--report", "500")
    pub.wait_line("published 1500", timeout=30)
    rec.signal(signum)
    if signum == signal.SIGINT:
        rec.signal(signum)  # a second one (impatient user) changes nothing
    assert rec.wait() == 0, rec.stderr_text()
    msgs = read_rosbags(bag)
    n = len(msgs)
    assert n >= 1000, f"only {n} messages"
    assert n < 20000
    assert [m[3].pose.pose.position.x for m in msgs] == [float(i) for i in range(n)], "lost or reordered messages"
    check_metadata(bag, {"/odom": n})
    assert len(read_mcap(bag)) == n


def test_stopped_while_starting_leaves_no_broken_bag(procs, tmp_path):
    """SIGTERM before the node is up: either no bag, or one that opens."""
    from rosbags.highlevel import AnyReader

    bag = tmp_path / "early"
    rec = procs.node("bag_recorder", "-p", f"bag:={bag}")
    wait_for(lambda: rec.proc.poll() is not None or bag.exists() or len(rec.err) > 0, 20, "the recorder to start")
    rec.signal(signal.SIGTERM)
    assert rec.wait() == 0, rec.stderr_text()
    if bag.exists():
        with AnyReader([bag]) as reader:
            assert reader.message_count == 0


def test_a_second_run_on_the_same_path_never_overwrites_the_bag(procs, tmp_path):
    bag = tmp_path / "taken"
    first = start_recorder(procs, bag)
    first.signal(signal.SIGINT)
    assert first.wait() == 0
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    assert "metadata.yaml" in before
    second = procs.node("bag_recorder", "-p", f"bag:={bag}")
    assert second.wait() == 2
    lines = [line for line in second.err if line.strip()]
    assert len(lines) == 1, lines
    assert str(bag) in lines[0] and "exists" in lines[0] and "Traceback" not in second.stderr_text()
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before


def test_a_bare_topic_name_is_typed_from_the_graph_when_its_publisher_appears(procs, tmp_path):
    bag = tmp_path / "late"
    rec = start_recorder(procs, bag, "-p", "topics:=scan_odom")
    pub = procs.helper("publish_odometry.py", "--count", "200", "--topic", "scan_odom")
    pub.wait_line("done", timeout=30)  # matched only once the recorder saw the publisher's type
    rec.signal(signal.SIGINT)
    assert rec.wait() == 0
    msgs = read_rosbags(bag)
    assert len(msgs) == 200 and {m[:2] for m in msgs} == {("/scan_odom", ODOM)}


def test_bad_topics_parameter_is_one_line(procs, tmp_path):
    rec = procs.node("bag_recorder", "-p", f"bag:={tmp_path / 'x'}", "-p", "topics:=odom:not-a-type")
    assert rec.wait() == 2
    lines = [line for line in rec.err if line.strip()]
    assert len(lines) == 1 and "not-a-type" in lines[0], lines
    assert not (tmp_path / "x").exists()


def test_cdr_header_offsets_used_by_the_analysis_match_rclpy():
    """The analysis reads stamps straight from CDR: check the layout on rclpy's bytes."""
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = 12, 345
    m.header.frame_id = "odom_frame_x"
    data = serialize_message(m)
    assert data[:2] == b"\x00\x01"  # CDR little-endian
    assert struct.unpack_from("<iI", data, 4) == (12, 345)


def test_types_missing_from_the_rosbags_store_come_from_the_installed_msg_files():
    """nav_msgs/Goals is not in rosbags' Jazzy store: its schema is built from
    share/nav_msgs/msg/Goals.msg, with the hash rclpy computes."""
    from unicycle_control.nodes.bag_types import TypeDefinitions

    types = TypeDefinitions()
    if "nav_msgs/msg/Goals" in types.store.fielddefs:
        pytest.skip("rosbags knows nav_msgs/msg/Goals now")
    msgdef, rihs01 = types.definition("nav_msgs/msg/Goals")
    assert msgdef.startswith("std_msgs/Header header\ngeometry_msgs/PoseStamped[] goals")
    assert "MSG: geometry_msgs/PoseStamped" in msgdef
    assert rihs01 == "RIHS01_02305a51633b5c04d8979b878a7577cafd422f8a07465c878b17a920af3759e9"
    assert types.stamped("nav_msgs/msg/Goals") and not types.stamped("std_msgs/msg/Float64MultiArray")
