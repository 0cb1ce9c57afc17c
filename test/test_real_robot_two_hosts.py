"""Two hosts: the controller and the plant in two network namespaces joined
by a veth pair, talking DDS over that link (as a robot and a workstation).

The test creates the namespaces and the link and removes them afterwards
(root and iproute2 needed; it skips with the reason otherwise). The node
processes run with ``ip netns exec NS <python> -m ...`` and inherit the
environment, with: discovery range SUBNET (not the session's LOCALHOST), a
fresh ROS_DOMAIN_ID, the peer's address in ROS_STATIC_PEERS and Fast DDS
restricted to UDPv4 (so that no shared-memory shortcut is taken: the data
must cross the veth link), without the session's Fast DDS profile (it keeps
discovery on localhost).

``ns_ctrl``: reference_trajectory + kinematic_controller (real time).
``ns_plant``: robot_sim (real time) + a probe process that waits for
non-zero commands on cmd_vel. A non-zero command there has crossed the link
from the controller, which only computes it from odometry that crossed the
link the other way.
"""
from __future__ import annotations

import json
import os
import random
import shutil
import subprocess
import sys

import pytest

pytest.importorskip("rclpy", reason="the real-robot tests need rclpy")

from helpers.live import ROOT, NodeProcess  # noqa: E402
from unicycle_control.nodes.middleware import FASTDDS_PROFILE  # noqa: E402


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=check)


def _rx_tx_bytes(ns: str, dev: str) -> tuple[int, int]:
    stats = json.loads(_ip("-n", ns, "-s", "-j", "link", "show", dev).stdout)[0]["stats64"]
    return stats["rx"]["bytes"], stats["tx"]["bytes"]


@pytest.fixture
def two_hosts():
    """(ctrl ns, plant ns, ctrl ip, plant ip, veth names); removed afterwards."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    if shutil.which("ip") is None:
        pytest.skip("the 'ip' command (iproute2) is not installed")
    tag = f"{os.getpid() % 100000}"
    ns_c, ns_p = f"uc_ctrl_{tag}", f"uc_plant_{tag}"
    veth_c, veth_p = f"ucc{tag}", f"ucp{tag}"
    subnet = f"10.{random.randint(100, 250)}.{random.randint(0, 255)}"
    ip_c, ip_p = f"{subnet}.1", f"{subnet}.2"
    made: list[str] = []
    try:
        for ns in (ns_c, ns_p):
            r = _ip("netns", "add", ns, check=False)
            if r.returncode != 0:
                pytest.skip(f"cannot create a network namespace here: {r.stderr.strip()}")
            made.append(ns)
        r = _ip("link", "add", veth_c, "type", "veth", "peer", "name", veth_p, check=False)
        if r.returncode != 0:
            pytest.skip(f"cannot create a veth pair here: {r.stderr.strip()}")
        for ns, dev, addr in ((ns_c, veth_c, ip_c), (ns_p, veth_p, ip_p)):
            _ip("link", "set", dev, "netns", ns)
            _ip("-n", ns, "addr", "add", f"{addr}/24", "dev", dev)
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", dev, "up")
            _ip("-n", ns, "route", "add", "224.0.0.0/4", "dev", dev)  # DDS discovery multicast over the link
        yield ns_c, ns_p, ip_c, ip_p, veth_c, veth_p
    finally:
        for ns in made:
            _ip("netns", "del", ns, check=False)  # removes the veth end inside it, and so the pair


def _env(peer: str, domain: int) -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", ROS_DOMAIN_ID=str(domain), ROS_STATIC_PEERS=peer,
               FASTDDS_BUILTIN_TRANSPORTS="UDPv4", PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    if env.get("FASTRTPS_DEFAULT_PROFILES_FILE") == str(FASTDDS_PROFILE):  # the session's: localhost only
        del env["FASTRTPS_DEFAULT_PROFILES_FILE"]
    return env


def test_controller_and_plant_in_two_network_namespaces_talk_over_the_veth_link(two_hosts, tmp_path):
    ns_c, ns_p, ip_c, ip_p, veth_c, veth_p = two_hosts
    domain = random.SystemRandom().randint(102, 200)  # fresh, away from the session's 1..101
    env_c, env_p = _env(ip_p, domain), _env(ip_c, domain)
    rt = {"lockstep": False, "use_sim_time": False}
    before = _rx_tx_bytes(ns_c, veth_c)
    nodes = [
        NodeProcess("robot_sim", tmp_path / "robot_sim.log", {**rt, "duration": 0.0},
                    prefix=["ip", "netns", "exec", ns_p], env=env_p),
        NodeProcess("reference_trajectory", tmp_path / "reference.log", {**rt, "duration": 0.0},
                    prefix=["ip", "netns", "exec", ns_c], env=env_c),
        NodeProcess("kinematic_controller", tmp_path / "kinematic.log", rt,
                    prefix=["ip", "netns", "exec", ns_c], env=env_c),
    ]
    probe = subprocess.Popen(["ip", "netns", "exec", ns_p, sys.executable, str(ROOT / "test" / "helpers" / "cmd_probe.py"),
                              "--count", "20", "--timeout", "90"], cwd=ROOT, env=env_p, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        out, _ = probe.communicate(timeout=120)
    finally:
        if probe.poll() is None:
            probe.kill()
            probe.wait()
        codes = [n.stop() for n in nodes]
    logs = {n.log.name: n.text() for n in nodes}
    assert probe.returncode == 0, f"no commands crossed the link: {out}\n{logs}"
    seen = json.loads(out.strip().splitlines()[-1])
    assert seen["nonzero"] >= 20 and seen["frames"] == ["base_link"]
    rx, tx = _rx_tx_bytes(ns_c, veth_c)
    assert rx - before[0] > 10_000 and tx - before[1] > 10_000, "the DDS traffic went over the veth link"
    assert codes == [0, 0, 0], logs
