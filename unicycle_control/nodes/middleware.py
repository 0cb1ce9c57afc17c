"""Every piece of the package that exists because of how the middleware
behaves, in one place: the Fast DDS and rclpy versions of the Jazzy PyPI
wheels, what each workaround is for, and the upstream report it answers.

When the installed Fast DDS is no longer :data:`FASTDDS_VERSION`,
test/test_middleware.py fails, so that each entry below is re-examined
(kept, changed or dropped) against the new version before the test is told
the new one.

1. Teardown livelock (Fast DDS 2.14.5, eProsima/Fast-DDS#6513, open):
   ``DomainParticipant::set_listener(nullptr)``, the first step of
   rmw_fastrtps's ``destroy_participant``, waits for a running listener
   callback with an infinite timeout in a loop that retakes the
   participant's mutex; a discovery callback of a peer that is leaving needs
   that mutex to finish, so both spin. Peers that leave together make exactly
   those callbacks. Hence: the launchers stop the node processes **one at a
   time**, each gone before the next is told (unicycle-run's ``stop_graph``
   and tracking.launch.py, in ``graph.stop_order``; unicycle-run's lockstep
   chain is one process, one participant, stopped as one), nodes poll for a stop
   request every :data:`SIGNAL_POLL` (the stop is sequential, so each poll is
   paid once per node), and unicycle-run's own monitor is destroyed only once
   the nodes' endpoints have left the graph (:func:`wait_departed`).
2. Acknowledgements wait for a heartbeat (Fast DDS default heartbeat period
   3 s): a reliable reader acknowledges only in answer to a heartbeat, so
   ``Publisher.wait_for_all_acked`` before a writer goes waited up to 3 s for
   samples that had arrived long before. The package's profile
   (:data:`PROFILE`, ``fastdds_local.xml``) sends heartbeats every 50 ms.
3. Start-up discovery (Fast DDS default: 5 initial announcements 0.1 s
   apart, then one every 3 s): a participant that announced itself before
   the others existed was found only at its next periodic announcement. The
   profile announces every 0.1 s for the first 5 s.
4. An executor keeps its node's entities alive (rclpy 7.1): destroy_node on
   a node an executor still holds only marks the entities, and their DDS
   endpoints leave when the executor is collected (:func:`release_executor`).
5. Shared-memory files outlive a killed process (Fast DDS's SHM transport
   keeps its segments and port locks as files in /dev/shm, fastrtps_*; a
   participant that is killed leaves them for good). The package's profile
   runs UDPv4 only on localhost (:func:`middleware_environment`);
   rmw_fastrtps adds the SHM transport itself under the LOCALHOST discovery
   range whatever the profile says, hence SYSTEM_DEFAULT with that profile.
6. Finding a participant that was already there (:data:`FOREIGN_SETTLE`):
   a lockstep run refuses to go on with a foreign publisher on its topics,
   but a participant that was there before the run's monitor joined is found
   only at its next periodic announcement (every 3 s on Fast DDS's
   defaults; bench/bench_discovery.py). A participant that joins later
   announces itself at once. So the monitor waits FOREIGN_SETTLE only where
   one could have been there: when discovery reaches beyond this host, or
   the domain's ports were in use on it before the run started
   (:func:`foreign_possible`).
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Collection

#: The Fast DDS release the workarounds here were written and checked against
#: (the ``ros-fastrtps`` wheel of ROS 2 Jazzy on PyPI).
FASTDDS_VERSION = "2.14.5"
#: The distribution that ships Fast DDS with the PyPI wheels.
FASTDDS_DISTRIBUTION = "ros-fastrtps"
#: The upstream report of each workaround that answers a defect.
UPSTREAM = {
    "teardown livelock": "https://github.com/eProsima/Fast-DDS/issues/6513",
}

#: The Fast DDS profile of the package's local runs (items 2, 3 and 5): UDPv4 on localhost only,
#: the writers' heartbeat and the initial announcements (the file says what each element does).
FASTDDS_PROFILE = Path(__file__).resolve().parents[1] / "fastdds_local.xml"
#: The profile when the user chose transports or a discovery range: the heartbeat and announcements only.
FASTDDS_ANNOUNCEMENTS_PROFILE = Path(__file__).resolve().parents[1] / "fastdds_announcements.xml"
#: The variables by which a user chooses the middleware's transports or discovery range.
TRANSPORT_CHOICES = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY", "FASTDDS_BUILTIN_TRANSPORTS")
#: [s] the longest a node takes to see a stop request (item 1).
SIGNAL_POLL = 0.02
#: [s] how long a monitor that has just joined is given to find the participants that
#: were already there before the run may say that none of them publishes on its topics
#: (item 6): Fast DDS's 3 s announcement period and a margin. bench/bench_discovery.py
#: measures how long it takes.
FOREIGN_SETTLE = 3.5
#: The RTPS well-known ports (RTPS 2.x 9.6.1.1, the defaults of Fast DDS and of the other DDS
#: of ROS 2): port base, domain gain, participant gain, and the offsets of the multicast
#: discovery and user ports (d0, d2) and of a participant's unicast ones (d1, d3).
PORT_BASE, DOMAIN_GAIN, PARTICIPANT_GAIN, MULTICAST_OFFSETS, UNICAST_OFFSETS = 7400, 250, 2, (0, 1), (10, 11)
#: The participant ids looked at on one host (rmw_fastrtps's LOCALHOST range reaches 32).
PARTICIPANT_IDS = range(32)
#: [s] the longest wait for a run's endpoints to leave the graph (item 1, :func:`wait_departed`).
DEPARTURE_TIMEOUT = 5.0


def installed_fastdds_version() -> str | None:
    """The version of the Fast DDS wheel installed here (None: not from the
    PyPI wheels, e.g. a ROS install, where the version is the distribution's)."""
    from importlib import metadata  # here, not at the top: only the middleware test asks, and its imports are slow

    try:
        return metadata.version(FASTDDS_DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return None


def uses_default_fastdds_profile(env: dict[str, str]) -> bool:
    """True when Fast DDS would run without a user profile: the RMW is Fast
    DDS (the default) and no profile file is set or in the working directory."""
    return (env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") == "rmw_fastrtps_cpp"
            and not env.get("FASTRTPS_DEFAULT_PROFILES_FILE") and not env.get("FASTDDS_DEFAULT_PROFILES_FILE")
            and not Path("DEFAULT_FASTRTPS_PROFILES.xml").exists())


def middleware_environment(env: dict[str, str]) -> dict[str, str]:
    """What the nodes' middleware settings add to ``env`` (updated in place
    and returned): discovery on localhost and, on Fast DDS without a profile
    of the user's, the package's profile.

    Without a transport or range of the user's (:data:`TRANSPORT_CHOICES`)
    that is :data:`FASTDDS_PROFILE` with the discovery range SYSTEM_DEFAULT:
    UDPv4 only, on localhost (item 5). Otherwise the range is the user's
    (LOCALHOST when only the transports are) and the profile
    :data:`FASTDDS_ANNOUNCEMENTS_PROFILE`."""
    if uses_default_fastdds_profile(env):
        if any(env.get(name) for name in TRANSPORT_CHOICES):
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_ANNOUNCEMENTS_PROFILE)
        else:
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
            env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


def domain_ports(domain_id: int) -> set[int]:
    """The well-known UDP ports the participants of ``domain_id`` bind on a
    host: its multicast ports and the unicast ones of its first
    participants (item 6)."""
    first = PORT_BASE + DOMAIN_GAIN * domain_id
    ports = {first + d for d in MULTICAST_OFFSETS}
    ports |= {first + d + PARTICIPANT_GAIN * p for d in UNICAST_OFFSETS for p in PARTICIPANT_IDS}
    return {port for port in ports if port < 65536}


def _bound_udp_ports() -> set[int] | None:
    """The local ports of this host's UDP sockets (Linux /proc/net/udp and
    udp6); None where they cannot be read."""
    ports: set[int] = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            with open(table) as fh:
                lines = fh.read().splitlines()[1:]
        except OSError:
            if table.endswith("6"):
                continue  # no IPv6 on this host
            return None
        ports.update(int(line.split()[1].rsplit(":", 1)[1], 16) for line in lines if line.strip())
    return ports


def domain_in_use(domain_id: int) -> bool:
    """Whether a socket on this host is bound to one of ``domain_id``'s ports,
    i.e. a participant of that domain runs here (True where it cannot be told)."""
    ports = _bound_udp_ports()
    return ports is None or not ports.isdisjoint(domain_ports(domain_id))


def discovery_is_local(env: dict[str, str]) -> bool:
    """Whether the nodes of ``env`` discover only participants on this host:
    the LOCALHOST range, or the package's UDP profile (localhost peers only),
    and no static peers."""
    if env.get("ROS_STATIC_PEERS"):
        return False
    scope = env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
    return (scope == "LOCALHOST" or env.get("ROS_LOCALHOST_ONLY") == "1"
            or (scope == "SYSTEM_DEFAULT" and env.get("FASTRTPS_DEFAULT_PROFILES_FILE") == str(FASTDDS_PROFILE)))


def foreign_possible(env: dict[str, str]) -> bool:
    """Before a run's nodes start: whether a participant not of the run could
    already be on its domain (item 6), so that its monitor must give it
    FOREIGN_SETTLE to be found."""
    return not discovery_is_local(env) or domain_in_use(int(env.get("ROS_DOMAIN_ID", "0")))


def release_executor(node, timeout: float = 1.0) -> None:
    """Before destroy_node: shut down the executor that spun the node (rclpy's
    Executor.shutdown takes the node off it), so that its DDS endpoints leave
    the graph at once and its peers are told so (item 4)."""
    executor = node.executor
    if executor is not None and not executor.shutdown(timeout_sec=timeout):
        executor.remove_node(node)  # still spinning somewhere after ``timeout``: at least let go of this node


def wait_departed(node, topics: Collection[str], own: Collection[str] = (), timeout: float = DEPARTURE_TIMEOUT,
                  poll: float = 0.005) -> bool:
    """Until the graph ``node`` sees shows no endpoint on ``topics`` but
    ``node``'s own subscriptions on ``own`` (at most ``timeout``); whether
    they left. Destroying a participant while the departures of its peers
    are still being taken in is what meets the teardown livelock (item 1)."""
    topics = [node.resolve_topic_name(t) for t in topics]
    own = {node.resolve_topic_name(t) for t in own}

    def departed() -> bool:
        return all(node.count_publishers(t) == 0 and node.count_subscribers(t) == (t in own) for t in topics)

    deadline = time.monotonic() + timeout
    while not departed():
        if time.monotonic() >= deadline:
            return False
        time.sleep(poll)
    return True
