"""Shared fixtures: DDS isolation for every test process and its children,
the session's temporary files, the node processes a test starts (``procs``)
and an rclpy Context of its own (``rclpy_context``) with nodes made in it
(``make_node``).

Each test session reserves its own ROS_DOMAIN_ID (unless the user set one)
with domain_coordinator, as unicycle-run does, and holds it until the
session ends; discovery stays on localhost. So concurrent test sessions and
runs on one machine never share a domain. The nodes run with unicycle-run's
middleware settings (run_graph.middleware_environment): the package's Fast
DDS profile, UDPv4 only, unless the user chose transports, a discovery range
or a profile of their own. Without the shared-memory transport a node that
a test kills leaves no files in /dev/shm; the session checks that
(``_no_middleware_leftovers``).

What the tools make with ``tempfile`` (unicycle-run's log directories
without ``--log-dir``, the launch file's run directories, dask's scratch
space) goes to pytest's temporary directory of the session, not /tmp:
TMPDIR for the children, ``tempfile.tempdir`` for this process; so do the
ROS log files of every node (ROS_LOG_DIR, not ~/.ros/log)."""
from __future__ import annotations

import importlib.util
import os
import tempfile

import pytest

from unicycle_control.tools.run_graph import middleware_environment

_reservation = None
if "ROS_DOMAIN_ID" not in os.environ:
    if importlib.util.find_spec("domain_coordinator") is None:  # a ROS install without it: unchecked
        import random

        os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 232))
    else:
        from unicycle_control.tools.run_graph import reserved_domain

        _reservation = reserved_domain(os.environ)
        _reservation.__enter__()  # released when the session's process ends
middleware_environment(os.environ)
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session", autouse=True)
def _session_tmpdir(tmp_path_factory):
    """The session's temporary directory, ``<basetemp>/tmp`` (pytest keeps
    the last three sessions' and removes older ones)."""
    path = str(tmp_path_factory.mktemp("tmp", numbered=False))
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("TMPDIR", path)
        patch.setattr(tempfile, "tempdir", path)
        patch.setenv("ROS_LOG_DIR", os.path.join(path, "ros_log"))
        yield path


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import sys

    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")


@pytest.fixture
def procs():
    """The processes a test starts (helpers.procs.Processes): each stopped
    (SIGINT, then SIGKILL of its process group) and reaped at teardown."""
    from helpers.procs import Processes

    processes = Processes()
    yield processes
    processes.cleanup()


@pytest.fixture
def rclpy_context():
    """An rclpy Context of the test's own (helpers.live.own_context), shut
    down at teardown; nodes made in it are the test's to destroy first."""
    from helpers.live import own_context

    with own_context() as context:
        yield context


@pytest.fixture
def make_node(rclpy_context):
    """``make_node(NodeClass, **parameters)``: a node of the test's own
    Context (``rclpy_context``), the parameters as overrides, not spun (the
    test calls into it); each destroyed at teardown, before the Context."""
    from rclpy.parameter import Parameter

    made = []

    def factory(node_class, **overrides):
        node = node_class(context=rclpy_context,
                          parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        made.append(node)
        return node

    yield factory
    for node in made:
        node.destroy_node()


# -- middleware leftovers -----------------------------------------------------------
_shm_counts: dict[str, int] = {}


@pytest.fixture(scope="session", autouse=True)
def _no_middleware_leftovers():
    """The session leaves no Fast DDS file in /dev/shm: a node the suite
    kills (SIGKILL) would leave its shared-memory segments there, were they
    used. At the end, every Fast DDS file that appeared during the session
    and that no live process holds is a leftover; the session fails if one
    is of its own domain (its port files; other sessions on this machine
    make files too, and those of a participant's own segment do not say
    whose it was). The counts go to the terminal summary."""
    from helpers.shm import SHM_DIR, domain_port_files, fastdds_shm_files, held_shm_files

    before = fastdds_shm_files()
    _shm_counts["start"] = len(before)
    yield
    after = fastdds_shm_files()
    _shm_counts["end"] = len(after)
    new = after - before
    left = new - held_shm_files() if new else set()
    _shm_counts["left"] = len(left)
    ours = domain_port_files(left, int(os.environ["ROS_DOMAIN_ID"]))
    assert not ours, f"Fast DDS shared-memory files of this session's domain left in {SHM_DIR}: {sorted(ours)}"


def pytest_terminal_summary(terminalreporter):
    if "end" in _shm_counts:
        terminalreporter.write_line(
            f"Fast DDS files in /dev/shm: {_shm_counts['start']} at the start, {_shm_counts['end']} at the end; "
            f"{_shm_counts['left']} new that no live process holds")
