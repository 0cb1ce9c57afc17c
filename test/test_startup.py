"""The start-up settings of unicycle-run (issue 14): its Fast DDS profile is
shipped, valid XML, and used only where the user has none of their own."""
from __future__ import annotations

import xml.etree.ElementTree as ET

from unicycle_control.tools.run_graph import FASTDDS_PROFILE, ros_environment

NS = "{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}"


def test_the_profile_is_shipped_and_sets_only_the_initial_announcements():
    root = ET.parse(FASTDDS_PROFILE).getroot()
    participant = root.find(f"{NS}participant")
    assert participant.get("is_default_profile") == "true"
    announcements = participant.find(f"{NS}rtps/{NS}builtin/{NS}discovery_config/{NS}initialAnnouncements")
    assert int(announcements.find(f"{NS}count").text) > 5  # Fast DDS's default is 5
    assert [e.tag for e in participant.iter()][-1].endswith("nanosec")  # nothing else is set


def test_the_profile_is_used_only_without_one_of_the_users(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert ros_environment({})["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(FASTDDS_PROFILE)
    for user in ({"FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"}, {"FASTDDS_DEFAULT_PROFILES_FILE": "/mine.xml"}):
        assert ros_environment(user).get("FASTRTPS_DEFAULT_PROFILES_FILE") == user.get("FASTRTPS_DEFAULT_PROFILES_FILE")
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in ros_environment({"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"})
    (tmp_path / "DEFAULT_FASTRTPS_PROFILES.xml").write_text("<profiles/>")
    assert "FASTRTPS_DEFAULT_PROFILES_FILE" not in ros_environment({})
