"""The Fast DDS profiles of local runs are shipped, valid XML, set only the
initial announcements, the writers' heartbeat and (without a transport or
discovery range of the user's) UDPv4 only on localhost, and are used only
where the user has none of their own; a node killed with them leaves no
shared-memory files in /dev/shm."""
from __future__ import annotations

import os
import signal
import xml.etree.ElementTree as ET

import pytest

from helpers.procs import wait_for
from helpers.shm import domain_port_files, fastdds_shm_files, held_shm_files
from unicycle_control.nodes.middleware import FASTDDS_ANNOUNCEMENTS_PROFILE, FASTDDS_PROFILE
from unicycle_control.tools.isolation import ros_environment

NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


def _leaves(element) -> list[str]:
    """The paths of the elements below ``element`` that hold a value."""
    out = []
    for child in element:
        tag = child.tag.removeprefix(NS)
        out += [f"{tag}/{leaf}" for leaf in _leaves(child)] if len(child) else [tag]
    return out


ANNOUNCEMENTS = ["rtps/builtin/discovery_config/initialAnnouncements/count",
                 "rtps/builtin/discovery_config/initialAnnouncements/period/sec",
                 "rtps/builtin/discovery_config/initialAnnouncements/period/nanosec"]


def check_announcements_and_heartbeat(root):
    """The default participant announces itself more often than Fast DDS's
    5 times at start, the default writer's heartbeat is at most 0.1 s (Fast
    DDS: 3 s) and nothing else of the writers is set; the participant."""
    participant, writer = root.find(f"{NS}participant"), root.find(f"{NS}data_writer")
    assert participant.get("is_default_profile") == writer.get("is_default_profile") == "true"
    announcements = participant.find(f"{NS}rtps/{NS}builtin/{NS}discovery_config/{NS}initialAnnouncements")
    assert int(announcements.find(f"{NS}count").text) > 5  # Fast DDS's default is 5
    heartbeat = writer.find(f"{NS}times/{NS}heartbeatPeriod")
    period = int(heartbeat.find(f"{NS}sec").text) + int(heartbeat.find(f"{NS}nanosec").text) * 1e-9
    assert 0 < period <= 0.1  # Fast DDS's default is 3 s
    assert _leaves(writer) == ["times/heartbeatPeriod/sec", "times/heartbeatPeriod/nanosec"]
    return participant


def test_the_announcements_profile_sets_only_the_initial_announcements_and_the_heartbeat():
    root = ET.parse(FASTDDS_ANNOUNCEMENTS_PROFILE).getroot()
    assert _leaves(check_announcements_and_heartbeat(root)) == ANNOUNCEMENTS
    assert len(root) == 2


def test_the_local_profile_adds_udpv4_only_on_localhost():
    root = ET.parse(FASTDDS_PROFILE).getroot()
    participant = check_announcements_and_heartbeat(root)
    rtps = participant.find(f"{NS}rtps")
    assert rtps.find(f"{NS}useBuiltinTransports").text == "false"  # no SHM: only the transports below
    used = [t.text for t in rtps.find(f"{NS}userTransports")]
    kinds = {d.find(f"{NS}transport_id").text: d.find(f"{NS}type").text for d in root.iter(f"{NS}transport_descriptor")}
    assert used and {kinds[t] for t in used} == {"UDPv4"}
    assert sorted(_leaves(participant)) == sorted(ANNOUNCEMENTS + [
        "rtps/userTransports/transport_id", "rtps/useBuiltinTransports",
        "rtps/builtin/metatrafficUnicastLocatorList/locator/udpv4",  # unicast only: no multicast locator
        "rtps/builtin/initialPeersList/locator/udpv4/address"])
    assert [a.text for a in rtps.iter(f"{NS}address")] == ["127.0.0.1"]
    assert len(root) == 3


def test_the_profiles_are_used_only_without_one_of_the_users(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    env = ros_environment({})
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILE)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"  # under LOCALHOST rmw_fastrtps adds SHM itself
    for user in ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"}, {"FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"}):
        env = ros_environment(user)
        assert env.get("FASTRTPS_DEFAULT_PROFILES_FILE") == user.get("FASTRTPS_DEFAULT_PROFILES_FILE")
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    env = ros_environment({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in env and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    for choice, range_ in ((("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"), "SUBNET"),
                           (("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST"), "LOCALHOST"),
                           (("ROS_LOCALHOST_ONLY", "1"), "LOCALHOST"),
                           (("FASTDDS_BUILTIN_TRANSPORTS", "SHM"), "LOCALHOST")):
        env = ros_environment(dict([choice]))
        assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_ANNOUNCEMENTS_PROFILE), choice
        assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == range_, choice
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in ros_environment({})


def shm_mappings(pid: int) -> set[str]:
    """The Fast DDS files of /dev/shm that process ``pid`` has mapped."""
    with open(f"/proc/{pid}/maps") as maps:
        return {line.rsplit("/", 1)[1].strip() for line in maps if "/dev/shm/fast" in line}


@pytest.mark.ros
def test_a_killed_node_leaves_no_fast_dds_file_in_dev_shm(procs):
    """The session's environment is unicycle-run's (conftest.py): a node
    that has delivered messages to this process holds no shared-memory
    segment, neither does this process, and SIGKILL leaves nothing of the
    session's domain behind (the files of other sessions on the machine come
    and go meanwhile)."""
    pytest.importorskip("rclpy", reason="needs rclpy")
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt64

    from helpers.live import Probe

    before = fastdds_shm_files()
    probe = Probe("shm_probe")
    try:
        got = probe.record(UInt64, "shm_check", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        child = procs.helper("publish_numbered.py", "shm_check", "--burst", "1", "--period", "0.01")
        wait_for(lambda: len(got) >= 20, 30.0, "20 messages from the publisher process")
        assert shm_mappings(child.proc.pid) == set() and shm_mappings(os.getpid()) == set()
        os.killpg(child.proc.pid, signal.SIGKILL)
        child.proc.wait(10.0)
    finally:
        probe.close()
    left = fastdds_shm_files() - before - held_shm_files()
    assert domain_port_files(left, int(os.environ["ROS_DOMAIN_ID"])) == set(), left


def test_the_launch_files_run_their_nodes_without_shared_memory_unless_the_user_chose(tmp_path, monkeypatch):
    from unicycle_control.tools.launch_plan import middleware_variables

    monkeypatch.chdir(tmp_path)
    assert middleware_variables({}, local=True) == {"FASTRTPS_DEFAULT_PROFILES_FILE": str(FASTDDS_PROFILE),
                                                    "ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"}
    assert middleware_variables({}, local=False) == {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}  # ROS's discovery stays
    for user in ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, {"FASTDDS_BUILTIN_TRANSPORTS": "SHM"},
                 {"ROS_LOCALHOST_ONLY": "1"}, {"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"},
                 {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"}):
        assert middleware_variables(user, local=True) == {} and middleware_variables(user, local=False) == {}, user
