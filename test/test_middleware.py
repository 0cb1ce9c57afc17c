"""The middleware workarounds (unicycle_control/nodes/middleware.py) are
written for one Fast DDS release: a different one installed here fails this
test, so that each workaround is re-examined before the version is moved."""
from __future__ import annotations

import pytest

from unicycle_control.nodes import middleware as M


def test_the_installed_fast_dds_is_the_release_the_workarounds_were_checked_against():
    installed = M.installed_fastdds_version()
    if installed is None:
        pytest.skip(f"Fast DDS is not from the PyPI wheel {M.FASTDDS_DISTRIBUTION} here (a ROS install?)")
    assert installed == M.FASTDDS_VERSION, (
        f"Fast DDS {installed} is installed, the workarounds in nodes/middleware.py were checked against "
        f"{M.FASTDDS_VERSION}: re-examine each of them (their docstring lists them), then set FASTDDS_VERSION")


def test_each_defect_names_its_upstream_report():
    assert all(url.startswith("https://github.com/eProsima/Fast-DDS/issues/") for url in M.UPSTREAM.values())
    assert M.UPSTREAM["teardown livelock"].rsplit("/", 1)[1] in M.__doc__


def test_discovery_is_local_on_localhost_or_the_packages_udp_profile_only():
    local = M.middleware_environment({})
    assert M.discovery_is_local(local) and local["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert M.discovery_is_local({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
    assert not M.discovery_is_local({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})
    assert not M.discovery_is_local({})  # the RMW's default range is SUBNET
    assert not M.discovery_is_local({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SYSTEM_DEFAULT"})  # a profile decides
    assert not M.discovery_is_local({**local, "ROS_STATIC_PEERS": "192.0.2.1"})
    assert M.foreign_possible({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_DOMAIN_ID": "7"})


def test_the_well_known_ports_of_a_domain():
    ports = M.domain_ports(3)
    assert {8150, 8151, 8160, 8161, 8162, 8163} <= ports and 8149 not in ports and max(ports) < 8400
    assert max(M.domain_ports(232)) <= 65535


@pytest.mark.ros
def test_a_participant_on_a_domain_puts_its_ports_in_use(rclpy_context):
    """A real Fast DDS participant binds its domain's ports while it exists,
    so a run's monitor knows whether someone was there before it."""
    import rclpy

    from helpers.procs import wait_for
    from unicycle_control.tools.isolation import reserved_domain

    env: dict[str, str] = {}
    with reserved_domain(env):  # an id no other run or test holds, and free on this host
        domain = int(env["ROS_DOMAIN_ID"])
        assert not M.domain_in_use(domain)
        context = rclpy.Context()
        rclpy.init(context=context, domain_id=domain)
        node = rclpy.create_node("ports_probe", context=context)
        try:
            wait_for(lambda: M.domain_in_use(domain), 10.0, f"domain {domain}'s ports to be bound")
        finally:
            node.destroy_node()
            rclpy.try_shutdown(context=context)
        wait_for(lambda: not M.domain_in_use(domain), 10.0, f"domain {domain}'s ports to be released")
