"""Shared fixtures: DDS isolation for every test process and its children,
the session's temporary files, the node processes a test starts (``procs``)
and an rclpy Context of its own (``rclpy_context``) with nodes made in it
(``make_node``).

Each test session reserves its own ROS_DOMAIN_ID (unless the user set one)
with domain_coordinator, as unicycle-run does, and holds it until the
session ends; discovery stays on localhost. So concurrent test sessions and
runs on one machine never share a domain. The nodes get the package's Fast
DDS profile, as in unicycle-run (unless the user has a profile).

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

_reservation = None
if "ROS_DOMAIN_ID" not in os.environ:
    if importlib.util.find_spec("domain_coordinator") is None:  # a ROS install without it: unchecked
        import random

        os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 232))
    else:
        from unicycle_control.tools.run_graph import reserved_domain

        _reservation = reserved_domain(os.environ)
        _reservation.__enter__()  # released when the session's process ends
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# The nodes the tests start get the Fast DDS profile unicycle-run gives its own (unless the user has one).
from unicycle_control.tools.run_graph import ros_environment  # noqa: E402

os.environ.update({k: v for k, v in ros_environment({**os.environ}).items() if k == "FASTRTPS_DEFAULT_PROFILES_FILE"})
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
