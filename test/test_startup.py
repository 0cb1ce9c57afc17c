"""The Fast DDS profile of local runs is shipped, valid XML, sets only the
initial announcements and the writers' heartbeat, and is used only where the
user has none of their own."""
from __future__ import annotations

import xml.etree.ElementTree as ET

from unicycle_control.tools.run_graph import FASTDDS_PROFILE, ros_environment

NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


def _leaves(element) -> list[str]:
    """The paths of the elements below ``element`` that hold a value."""
    out = []
    for child in element:
        tag = child.tag.removeprefix(NS)
        out += [f"{tag}/{leaf}" for leaf in _leaves(child)] if len(child) else [tag]
    return out


def test_the_profile_sets_only_the_initial_announcements_and_the_heartbeat():
    root = ET.parse(FASTDDS_PROFILE).getroot()
    participant, writer = root.find(f"{NS}participant"), root.find(f"{NS}data_writer")
    assert participant.get("is_default_profile") == writer.get("is_default_profile") == "true"
    announcements = participant.find(f"{NS}rtps/{NS}builtin/{NS}discovery_config/{NS}initialAnnouncements")
    assert int(announcements.find(f"{NS}count").text) > 5  # Fast DDS's default is 5
    heartbeat = writer.find(f"{NS}times/{NS}heartbeatPeriod")
    period = int(heartbeat.find(f"{NS}sec").text) + int(heartbeat.find(f"{NS}nanosec").text) * 1e-9
    assert 0 < period <= 0.1  # Fast DDS's default is 3 s
    assert _leaves(participant) == ["rtps/builtin/discovery_config/initialAnnouncements/count",
                                    "rtps/builtin/discovery_config/initialAnnouncements/period/sec",
                                    "rtps/builtin/discovery_config/initialAnnouncements/period/nanosec"]
    assert _leaves(writer) == ["times/heartbeatPeriod/sec", "times/heartbeatPeriod/nanosec"]
    assert len(root) == 2


def test_the_profile_is_used_only_without_one_of_the_users(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert ros_environment({})["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILE)
    for user in ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"}, {"FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"}):
        assert ros_environment(user).get("FASTRTPS_DEFAULT_PROFILES_FILE") == user.get("FASTRTPS_DEFAULT_PROFILES_FILE")
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in ros_environment({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in ros_environment({})
