"""``unicycle-run``: the experiment as a ROS 2 graph of separate processes.

Starts the nodes of :mod:`unicycle_control.graph` (the same nodes and
remappings as ``launch/tracking.launch.py``) with a generated parameters
file, watches what crosses the topics, stops the nodes cleanly when the
experiment is over, and prints the indexes.

    unicycle-run --case 3 --json
    unicycle-run --case 1 --realtime --duration 20

Lockstep (default): the plant is the clock; the run is deterministic and
reproduces ``unicycle-sim`` with the same options. ``--realtime``: wall
clock, as on a robot.

One run goes through four phases (:func:`run_graph`): :func:`setup` (the
parameters of the run, its parameters file), :func:`start_graph` (the
processes, in order, each behind the gates that make the run complete;
lockstep: all at once, forked from this one, :func:`fork_node`),
:func:`wait_for_end` and :func:`stop_graph` (SIGINT to the nodes one at a time, the plant
first and the recorder last, then SIGKILL after a timeout).

Signals: SIGINT, SIGTERM and SIGHUP stop the run the same way at any
moment (exit status 128 + the signal: 130, 143, 129), also when SIGINT came
in ignored (a background job of a non-interactive shell). If this process
is killed outright, each node gets SIGTERM from the kernel
(PR_SET_PDEATHSIG, Linux) and stops by itself: the controllers with one zero
command, the recorder closing the bag.

Isolation: unless ROS_DOMAIN_ID is set, each run reserves a free domain id
(1..232) with ``domain_coordinator`` (as launch_testing does) for as long as
it runs; discovery stays on localhost, over UDP only (no shared-memory
files left in /dev/shm by a killed node: :func:`middleware_environment`). A lockstep run that finds a
publisher on its topics that is not its own refuses to go on.
"""
from __future__ import annotations

import ctypes
import gc
import os
import random
import re
import signal
import struct
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Collection, Iterator, NoReturn

from .. import params as P
from ..graph import (MONITOR_NODE, TOPIC_TYPES, NodeSpec, clock_subscribers, run_parameters, run_topics, start_order,
                     stop_order, topic_publishers)
from .options import ArgumentParser, add_experiment_args, fail, load_experiment, print_summary

STOP_TIMEOUT = 10.0  # [s] after SIGINT, before SIGKILL
STALL_TIMEOUT = 60.0  # [s] lockstep: no step for this long is a failure
START_TIMEOUT = 60.0  # [s] for the graph to connect
TAKE_PERIOD = 0.005  # [s] how often the monitor takes what arrived while the run waits
DEPARTURE_TIMEOUT = 5.0  # [s] the longest wait, at the end, for the nodes' endpoints to leave the graph (Monitor.wait_departed)
FOREIGN_CHECK_PERIOD = 0.2  # [s] lockstep: how often the graph is searched for foreign publishers
#: [s] lockstep: the monitor's time to discover what already runs on the domain, before the run's
#: last search for foreign publishers (wait_for_end): a participant on Fast DDS's defaults announces
#: itself every 3 s once its first 0.5 s are over, and one found only then was missed by short runs
#: (1.5 s). A margin, not a guarantee.
FOREIGN_SETTLE = 3.5
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
#: Domain ids Fast DDS accepts (above, its ports pass 65535) and this tool reserves from.
DOMAIN_IDS = range(0, 233)
RESERVED_DOMAIN_IDS = range(1, 233)  # 0 is everyone's default domain: never taken for a run


class RunError(Exception):
    """The run failed (message is one line); exit status 1."""


class Interrupted(Exception):
    """A stop signal arrived; ``signum`` is which."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class StopSignals:
    """SIGINT, SIGTERM and SIGHUP as a stop request. The handlers are
    installed explicitly, so an inherited SIG_IGN (SIGINT of a background job
    of a non-interactive shell) is replaced; they only record the signal, and
    the waits of the run raise :class:`Interrupted` (nothing is cut in half:
    no process is left unrecorded between fork and bookkeeping)."""

    def __init__(self) -> None:
        self.signum: int | None = None
        for signum in STOP_SIGNALS:
            signal.signal(signum, self._on_signal)

    def _on_signal(self, signum, frame) -> None:  # noqa: ARG002
        if self.signum is None:
            self.signum = signum

    def check(self) -> None:
        if self.signum is not None:
            raise Interrupted(self.signum)


# -- isolation ----------------------------------------------------------------------
class _DomainSelector:
    """domain_coordinator selector: the ids of RESERVED_DOMAIN_IDS from a
    random start, so concurrent runs seldom try the same one first."""

    def __init__(self) -> None:
        self._i = random.SystemRandom().randrange(len(RESERVED_DOMAIN_IDS))

    def __call__(self) -> int:
        self._i += 1
        return RESERVED_DOMAIN_IDS[self._i % len(RESERVED_DOMAIN_IDS)]


def check_domain_id(text: str) -> int:
    """A user-set ROS_DOMAIN_ID as an int; ValueError (one line) outside DOMAIN_IDS."""
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer, got {text!r}") from None
    if value not in DOMAIN_IDS:
        raise ValueError(f"ROS_DOMAIN_ID {value} is outside 0..{DOMAIN_IDS[-1]}, the ids Fast DDS accepts")
    return value


@contextmanager
def reserved_domain(env: dict[str, str]) -> Iterator[int]:
    """The run's domain id, set in ``env``: the user's ROS_DOMAIN_ID
    (checked), else one reserved with domain_coordinator for the duration of
    the block (it holds a local port per id, so no two concurrent runs or
    tests get the same one)."""
    if "ROS_DOMAIN_ID" in env:
        yield check_domain_id(env["ROS_DOMAIN_ID"])
        return
    from domain_coordinator import domain_id

    # Entered and left by hand, never with an exception: its generator
    # retries on OSError, which would swallow one raised in the block.
    reservation = domain_id(_DomainSelector())
    value = reservation.__enter__()
    try:
        env["ROS_DOMAIN_ID"] = str(value)
        yield value
    finally:
        reservation.__exit__(None, None, None)


#: Nodes that read no clock in lockstep: unicycle-run runs them without use_sim_time (setup).
CLOCKLESS_IN_LOCKSTEP = ("robot_sim", "kinematic_controller", "dynamic_compensator")
#: The Fast DDS profile of local runs: UDPv4 on localhost only, no shared-memory transport (whose
#: files a killed process leaves in /dev/shm), faster initial announcements (see the file).
FASTDDS_PROFILE = Path(__file__).resolve().parents[1] / "fastdds_local.xml"
#: The profile when the user chose transports or a discovery range: the announcements only.
FASTDDS_ANNOUNCEMENTS_PROFILE = Path(__file__).resolve().parents[1] / "fastdds_announcements.xml"
#: The variables by which a user chooses the middleware's transports or discovery range.
TRANSPORT_CHOICES = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_LOCALHOST_ONLY", "FASTDDS_BUILTIN_TRANSPORTS")
#: The node environment variables this process's monitor takes over too (rclpy reads them at init).
MONITOR_ENV = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE")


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
    UDPv4 only, on localhost (rmw_fastrtps adds its shared-memory transport
    to any profile under the LOCALHOST range). Otherwise the range is the
    user's (LOCALHOST when only the transports are) and the profile
    :data:`FASTDDS_ANNOUNCEMENTS_PROFILE`."""
    if uses_default_fastdds_profile(env):
        if any(env.get(name) for name in TRANSPORT_CHOICES):
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_ANNOUNCEMENTS_PROFILE)
        else:
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(FASTDDS_PROFILE)
            env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    return env


def ros_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for the nodes: everything the ROS wheels need is
    inherited; discovery stays on localhost, on UDP, unless the user set
    otherwise (:func:`middleware_environment`; the domain id:
    :func:`reserved_domain`)."""
    env = middleware_environment(dict(os.environ if base is None else base))
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


# -- the processes ------------------------------------------------------------------
def node_command(spec: NodeSpec, params_file: Path, extra: dict[str, Any] | None = None) -> list[str]:
    cmd = [sys.executable, "-m", f"unicycle_control.nodes.{spec.executable}", "--ros-args",
           "--params-file", str(params_file)]
    for src, dst in spec.remappings:
        cmd += ["-r", f"{src}:={dst}"]
    for name, value in (extra or {}).items():
        cmd += ["-p", f"{name}:={P.yaml_value(value)}"]
    return cmd


_PR_SET_PDEATHSIG = 1
_prctl = ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith("linux") else None


def _die_with_parent(parent: int):
    """preexec_fn of a node: the kernel sends it SIGTERM when this process
    dies, however it dies (Linux PR_SET_PDEATHSIG; the node stops cleanly on
    SIGTERM). A parent already gone before the call: exit at once."""
    if _prctl is None:
        return None

    def preexec() -> None:
        _prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM))
        if os.getppid() != parent:
            os._exit(1)

    return preexec


@dataclass
class Child:
    spec: NodeSpec
    proc: subprocess.Popen | ForkedNode
    log: Path


class ForkedNode:
    """A node process forked from this one (:func:`fork_node`): what the run
    uses of :class:`subprocess.Popen` (pid, returncode, poll, wait, send_signal)."""

    def __init__(self, pid: int) -> None:
        self.pid = pid
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.returncode = os.waitstatus_to_exitcode(status)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(f"node process {self.pid}", timeout)
            time.sleep(0.005)
        return self.returncode

    def send_signal(self, signum: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, signum)


#: A loaded LTTng-UST tracer library in /proc/self/maps (the ROS wheels bundle
#: ``liblttng-ust-<hash>.so.0``, 2.8; not its -tracepoint, -fork, -dl, ... helpers).
_LTTNG_UST = re.compile(r"/liblttng-ust(-[0-9a-f]{8})?\.so(\.[0-9]+)*$")
#: Its fork hooks, (before, after in the parent, after in the child), each taking a sigset_t *:
#: the names up to 2.12 (lttng-ust-comm.c), then 2.13's (lttng/ust-fork.h).
_LTTNG_FORK_HOOKS = (("ust_before_fork", "ust_after_fork_parent", "ust_after_fork_child"),
                     ("lttng_ust_before_fork", "lttng_ust_after_fork_parent", "lttng_ust_after_fork_child"))
_SIGSET_BYTES = 128  # sizeof(sigset_t), glibc: 1024 signal bits


def lttng_fork_hooks() -> list[tuple[Any, Any, Any]]:
    """The fork hooks of each LTTng-UST tracer loaded in this process (none
    loaded: []): the library as already loaded (RTLD_NOLOAD: never a second copy)."""
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({line.split(maxsplit=5)[-1].strip() for line in fh if "liblttng-ust" in line})
    except OSError:
        return []
    hooks = []
    for path in paths:
        if not _LTTNG_UST.search(path):
            continue
        try:
            lib = ctypes.CDLL(path, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        except OSError:
            continue
        for names in _LTTNG_FORK_HOOKS:
            if all(hasattr(lib, name) for name in names):
                hooks.append(tuple(getattr(lib, name) for name in names))
                break
    return hooks


def fork_traced() -> int:
    """``os.fork()`` as ``LD_PRELOAD=liblttng-ust-fork.so`` wraps fork(), which
    LTTng-UST requires of a process that forks without exec: before, the
    tracer blocks every signal and takes its locks (its listener threads are
    then outside their critical sections); after, the parent releases them,
    and the child drops the parent's tracing state, releases them and starts
    its own listener threads (LTTng 2.8 lttng-ust-comm.c ust_before_fork,
    ust_after_fork_child), so that a traced run's forked node is traced as
    itself, not as a copy of this process. Nothing but the fork without a
    loaded tracer. Returns what os.fork returns (0 in the child)."""
    hooks = lttng_fork_hooks()
    saved = [ctypes.create_string_buffer(_SIGSET_BYTES) for _ in hooks]
    for (before, _, _), sigset in zip(hooks, saved):
        before(sigset)
    pid = -1
    try:
        pid = os.fork()
    finally:
        for (_, in_parent, in_child), sigset in reversed(list(zip(hooks, saved))):
            (in_child if pid == 0 else in_parent)(sigset)
    return pid


def fork_node(spec: NodeSpec, argv: list[str], env: dict[str, str], log: Path) -> ForkedNode:
    """Start a node as a fork of this process, its modules imported here
    first (once for all nodes: rclpy, numpy and the core cost ~0.3 s of CPU
    per fresh interpreter, most of a lockstep start-up on two cores).

    The child is a process of its own as :func:`start_node` makes one: its own
    session, SIGTERM when this process dies, the environment ``env``,
    ``sys.argv`` = ``argv`` (the node's command line), stdout and stderr to
    ``log``; it runs the node's ``main()`` and exits with its status.

    A fork copies only the calling thread, and this process has others: no
    Python thread yet (before the Monitor; one holding a lock would leave it
    held in the child), but C threads of the libraries imported here.
    OpenBLAS's worker (numpy) is stopped before each fork by OpenBLAS's own
    pthread_atfork handler (and started again when next needed). LTTng-UST's two listener threads (liblttng-ust,
    linked by rcl and rmw) wait for a session daemon on a futex, holding no
    lock while there is none, but handle its commands under the tracer's
    lock when there is one (a traced run): the fork goes through the
    tracer's fork hooks (:func:`fork_traced`), and the child starts listener
    threads of its own."""
    import importlib

    module = importlib.import_module(f"unicycle_control.nodes.{spec.executable}")
    fd = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    sys.stdout.flush()
    sys.stderr.flush()
    parent = os.getpid()
    pid = fork_traced()
    if pid == 0:
        _forked_node_main(module, argv, env, fd, parent)
    os.close(fd)
    return ForkedNode(pid)


def load_type_supports() -> None:
    """Load the C type support of every ROS message and service imported so
    far (rclpy loads it at the first endpoint of a type: the first Odometry
    cost ~50 ms of CPU, the libraries of its packages), so that the nodes
    forked after inherit it."""
    for name, module in list(sys.modules.items()):
        package, _, rest = name.partition(".")
        kind, _, leaf = rest.partition(".")
        if kind in ("msg", "srv") and leaf.startswith("_") and "." not in leaf:
            for value in list(vars(module).values()):
                if isinstance(value, type) and value.__module__ == name and hasattr(value, "__import_type_support__"):
                    value.__import_type_support__()


def _forked_node_main(module, argv: list[str], env: dict[str, str], fd: int, parent: int) -> None:
    """The forked child of :func:`fork_node`: set up as an exec'd node would be, run, exit."""
    status = 1
    try:
        os.setsid()
        preexec = _die_with_parent(parent)
        if preexec is not None:
            preexec()
        os.dup2(fd, 1)
        os.dup2(fd, 2)
        os.close(fd)
        sys.stdout.reconfigure(line_buffering=True)
        for signum in STOP_SIGNALS:  # as in a fresh interpreter (the node's run() sets its own)
            signal.signal(signum, signal.default_int_handler if signum == signal.SIGINT else signal.SIG_DFL)
        os.environ.clear()
        os.environ.update(env)
        sys.argv = [module.__file__] + argv
        status = module.main()
    except SystemExit as exc:
        status = exc.code if isinstance(exc.code, int) else 1
    except BaseException:  # noqa: BLE001 -- the child must never return into the launcher's code
        import traceback

        traceback.print_exc()
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(status if isinstance(status, int) else 1)


# -- watching the graph ---------------------------------------------------------------
#: What the analysis reads, as the monitor subscribes it (name -> type): the run's topics but /clock.
WATCHED = {name: msgtype for name, msgtype in TOPIC_TYPES.items() if name != "clock"}


#: What a recorded lockstep run's monitor subscribes: what the end of the run is judged by
#: (_lockstep_complete); its summary comes from the bag (:func:`summarize`).
END_WATCHED = ("reference", "ground_truth", "theta_hat")


def monitor_topics(case: int, *, realtime: bool, record: bool) -> list[str]:
    """The topics the monitor subscribes: what the analysis reads
    (:data:`WATCHED`; Case I and II have no compensator's), or in a recorded
    lockstep run only :data:`END_WATCHED` (the recorder has the rest: two
    deliveries fewer a step on the controllers' path, and this process's
    share of the CPU less)."""
    names = [n for n in run_topics(case) if n in WATCHED]
    return [n for n in names if n in END_WATCHED] if record and not realtime else names


def _never_called(_raw: bytes) -> None:
    """The callback of the monitor's subscriptions: no executor runs it (Monitor.take)."""


_UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"  # rmw's name of an endpoint whose node is not discovered yet


def expected_publishers(case: int) -> dict[str, str]:
    """The node publishing each topic of the run ('/topic' -> node): any other publisher is foreign."""
    return {f"/{name}": node for name, node in topic_publishers(case).items()}


def _header_stamp(cdr: bytes) -> int:
    """Header stamp [ns] of a serialized message whose first field is a
    std_msgs/Header (CDR: 4-byte encapsulation, int32 sec, uint32 nanosec)."""
    sec, nanosec = struct.unpack_from("<iI" if cdr[1] == 1 else ">iI", cdr, 4)
    return sec * 1_000_000_000 + nanosec


class Monitor:
    """This process's node in the run's graph: raw subscriptions on the
    analysed topics (nothing is decoded while the run goes; the payloads go
    to :func:`~unicycle_control.analysis.bag.analyze_topics` afterwards, as a
    bag's would), which the publishers' start gates count
    (graph.run_parameters; lockstep: made just after the nodes are forked,
    and step 0 waits for them) and the graph queries of the foreign-publisher check. Its own Context;
    the waits of the run take what arrived (:meth:`spin`) in this process's main thread."""

    def __init__(self, case: int, topics: list[str]) -> None:
        import rclpy

        from ..nodes.bag_recorder import message_class
        from ..nodes.common import RELIABLE_DEEP

        self.case = case
        self.topics: dict[str, list[tuple[str, bytes]]] = {name: [] for name in WATCHED}
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node(MONITOR_NODE, context=self.context)
        # No executor: take() empties the subscriptions itself (their callback never runs).
        self.subscriptions = {name: self.node.create_subscription(message_class(WATCHED[name]), name, _never_called,
                                                                  RELIABLE_DEEP, raw=True)
                              for name in topics}
        self.t_created = time.monotonic()

    def take(self) -> None:
        """Take every payload that has arrived onto :attr:`topics` (in
        arrival order): a raw take per message, no executor and no callback
        (rclpy's events executor, spun here, cost the launcher about 0.14 ms
        more CPU a lockstep step; its Python executor on a thread of its own
        made the launcher the run's largest CPU user)."""
        for name, sub in self.subscriptions.items():
            store, msgtype, take, msg_class = self.topics[name], WATCHED[name], sub.handle.take_message, sub.msg_type
            while (item := take(msg_class, True)) is not None:
                store.append((msgtype, item[0]))

    def spin(self, seconds: float) -> None:
        """:meth:`take` every TAKE_PERIOD for ``seconds`` of wall time (the waits of the run)."""
        deadline = time.monotonic() + seconds
        while True:
            self.take()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            time.sleep(min(remaining, TAKE_PERIOD))

    def count(self, name: str) -> int:
        return len(self.topics[name])

    def newest_truth(self) -> int:
        truths = self.topics["ground_truth"]
        return _header_stamp(truths[-1][1]) if truths else -1

    def first_reference(self) -> int | None:
        refs = self.topics["reference"]
        return _header_stamp(refs[0][1]) if refs else None

    def foreign_publisher(self, started: set[str], final: bool = False) -> str | None:
        """The first publisher on the run's topics that is not the run's own
        node ('/ns/name on /topic'), or None. Before a node is started, any
        publisher of its topics is foreign; after, any but one of its own.
        A publisher whose node is not named yet is judged once it is, or,
        ``final`` (at the end of the run, when every node of the run has long
        been named), foreign."""
        for topic, owner in expected_publishers(self.case).items():
            try:
                infos = self.node.get_publishers_info_by_topic(topic)
            except Exception:  # the graph is shutting down
                return None
            own_seen = False  # (a node not started yet has none)
            for info in infos:
                if info.node_name == _UNKNOWN_NODE:
                    if final:
                        return f"a publisher of a node not named yet on {topic}"
                    continue  # discovered before its node's name: judged once the name is known
                if owner in started and not own_seen and info.node_name == owner and info.node_namespace == "/":
                    own_seen = True
                    continue
                return f"{info.node_namespace.rstrip('/')}/{info.node_name} on {topic}"
        return None

    def wait_departed(self, topics: Collection[str], timeout: float = DEPARTURE_TIMEOUT) -> None:
        """Until the graph shows no other endpoint on ``topics`` (at most
        ``timeout``): the nodes' departures are taken in by then (the graph
        is updated in the very discovery callbacks that, running while a
        participant is torn down, livelock Fast DDS 2.14.5: graph.stop_order)."""
        own = {self.node.resolve_topic_name(name) for name in self.subscriptions}

        def departed() -> bool:
            return all(self.node.count_publishers(t) == 0 and self.node.count_subscribers(t) == (t in own)
                       for t in map(self.node.resolve_topic_name, topics))

        deadline = time.monotonic() + timeout
        while not departed() and time.monotonic() < deadline:
            time.sleep(TAKE_PERIOD)

    def close(self, topics: Collection[str] = ()) -> None:
        """Destroy the monitor, once the endpoints on ``topics`` have left (:meth:`wait_departed`)."""
        import rclpy

        self.wait_departed(topics)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


# -- the run ------------------------------------------------------------------------
@dataclass
class Run:
    """What :func:`setup` decided for one run and what :func:`start_graph` started."""

    case: int
    realtime: bool
    params: dict[str, dict[str, Any]]
    run_dir: Path
    env: dict[str, str]
    bag: Path | None
    params_file: Path
    specs: list[NodeSpec]
    signals: StopSignals
    progress: bool = False
    children: list[Child] = field(default_factory=list)
    t_launch: float = field(default_factory=time.monotonic)
    t_start: float = 0.0  # step 0 (lockstep) or the first reference (real time)
    t_foreign_check: float = 0.0

    @property
    def duration(self) -> float:
        return float(self.params["reference_trajectory"]["duration"])

    @property
    def period(self) -> float:
        return float(self.params["robot_sim"]["period"])

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.period))


def setup(case: int, params: dict[str, dict[str, Any]], run_dir: Path, env: dict[str, str], *, realtime: bool,
          bag: Path | None, signals: StopSignals, progress: bool = False) -> Run:
    """The run's parameters (mode, the plant's start gates, the recorder),
    written to ``run_dir/params.yaml``, and the nodes in start order."""
    params = {node: dict(values) for node, values in params.items()}
    record = bag is not None
    # The start gates of the publishers count this run's subscribers: the
    # graph's, this monitor's and the recorder's; the same function sets
    # tracking.launch.py's (which has no monitor).
    run_parameters(params, case, realtime=realtime, recorder=record,
                   monitor=monitor_topics(case, realtime=realtime, record=record))
    if not realtime:
        # The plant and the controllers read no clock in lockstep (their
        # stamps are the steps'): without use_sim_time, /clock goes only to
        # the reference and the recorder (three deliveries and callbacks a
        # step fewer: about 15 % of the lockstep's speed here).
        for node in CLOCKLESS_IN_LOCKSTEP:
            params[node]["use_sim_time"] = False
        params["robot_sim"]["wait_for_clock_subscribers"] = clock_subscribers(params, case, recorder=record)
    if record:
        params["bag_recorder"]["bag"] = str(bag)
    # The recorder first, last down; lockstep: the plant last (it starts the
    # clock); real time: the reference last, its t = 0 the robot's start.
    nodes = start_order(case, realtime=realtime, recorder=record)
    params_file = run_dir / "params.yaml"
    write_file(params_file, P.render_params_yaml({n: params[n] for n in P.NODES if n in params},
                                                 header="Parameters of this run, written by unicycle-run."))
    return Run(case, realtime, params, run_dir, env, bag, params_file, nodes, signals, progress)


def write_file(path: Path, text: str) -> None:
    """Write ``text`` to ``path``; RunError (one line) if it cannot, e.g. a full disk."""
    try:
        path.write_text(text)
    except OSError as exc:
        raise RunError(f"cannot write {path}: {exc.strerror or exc}") from None


def start_node(run: Run, spec: NodeSpec, *, fork: bool = False) -> Child:
    """Start one node, its output to ``run_dir/<name>.log``: a fresh
    interpreter running :func:`node_command`, or with ``fork`` a fork of this
    process running the same command line (:func:`fork_node`)."""
    log = run.run_dir / f"{spec.name}.log"
    cmd = node_command(spec, run.params_file)
    try:
        if fork:
            proc = fork_node(spec, cmd[3:], run.env, log)
        else:
            with open(log, "w") as fh:
                proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=run.env,
                                        start_new_session=True, preexec_fn=_die_with_parent(os.getpid()))
    except OSError as exc:
        raise RunError(f"cannot write {log}: {exc.strerror}") from None
    child = Child(spec, proc, log)
    run.children.append(child)
    return child


def wait_until(run: Run, monitor: Monitor, condition, timeout: float, what: str) -> None:
    """Wait for ``condition()``; meanwhile a stop signal raises Interrupted, a
    node that exits or (lockstep) a foreign publisher raises RunError."""
    deadline = time.monotonic() + timeout
    while not condition():
        check_running(run, monitor)
        if time.monotonic() > deadline:
            raise RunError(f"timed out after {timeout:g} s waiting for {what}")
        monitor.spin(0.01)


def check_running(run: Run, monitor: Monitor, *, force: bool = False, final: bool = False) -> None:
    """A stop signal, a node that exited or (lockstep; every
    FOREIGN_CHECK_PERIOD, or now with ``force``) a foreign publisher: raise
    (``final``: see :meth:`Monitor.foreign_publisher`)."""
    run.signals.check()
    for c in run.children:
        if c.proc.poll() is not None:
            raise RunError(f"{c.spec.name} exited with status {c.proc.returncode}: {_tail(c.log)}")
    if not run.realtime and (force or time.monotonic() - run.t_foreign_check > FOREIGN_CHECK_PERIOD):
        run.t_foreign_check = time.monotonic()
        foreign = monitor.foreign_publisher({c.spec.executable for c in run.children}, final)
        if foreign:
            raise RunError(f"a publisher not of this run is on its topics: {foreign} "
                           f"(another graph on ROS_DOMAIN_ID {run.env['ROS_DOMAIN_ID']}?); a lockstep run would mix with it")


def start_lockstep_nodes(run: Run) -> None:
    """Lockstep: start every node at once, each forked from this process
    (:func:`fork_node`) before its Monitor (and so any thread) exists, with
    the node modules and their message types' C support loaded here first."""
    import importlib

    for spec in run.specs:
        importlib.import_module(f"unicycle_control.nodes.{spec.executable}")
    load_type_supports()
    # What is here now, the children's start, the children's garbage
    # collector leaves alone (no pass over it, no copy of its pages).
    gc.freeze()
    try:
        for spec in run.specs:
            start_node(run, spec, fork=True)
    finally:
        gc.unfreeze()
    _print_started(run)


def _print_started(run: Run) -> None:
    print(f"unicycle-run: started {', '.join(c.spec.name for c in run.children)} "
          f"(ROS_DOMAIN_ID={run.env['ROS_DOMAIN_ID']}); logs in {run.run_dir}", file=sys.stderr)


def start_graph(run: Run, monitor: Monitor) -> None:
    """Lockstep: the nodes run already (:func:`start_lockstep_nodes`); real
    time: the reference starts once the plant runs (its t = 0 the robot's
    start), the others at once. Nothing else to wait for: each publisher
    sends nothing before its subscribers, this monitor's and the recorder's
    among them, have matched on its own side (nodes/gate.py,
    graph.run_parameters). The run's parameters go next to the bag once the
    recorder has created it."""
    check_running(run, monitor)
    if run.realtime:
        for spec in run.specs:
            if spec.executable == "reference_trajectory":
                wait_until(run, monitor, lambda: monitor.count("ground_truth") > 0, START_TIMEOUT,
                           "the plant to start")
            start_node(run, spec)
        _print_started(run)
    if run.bag is not None:
        wait_until(run, monitor, run.bag.is_dir, START_TIMEOUT, "the recorder to create the bag")
        write_file(run.bag / "params.yaml", run.params_file.read_text())


def _lockstep_expected(run: Run) -> dict[str, int]:
    """The messages of the run's N steps: the states 0..N, the references
    0..N-1 and, Case III, the estimates 0..N."""
    n = run.steps
    return {"ground_truth": n + 1, "reference": n, **({"theta_hat": n + 1} if run.case == 3 else {})}


def _lockstep_complete(run: Run, monitor: Monitor) -> bool:
    """Every message of the run's N steps seen (:func:`_lockstep_expected`)."""
    return all(monitor.count(name) >= n for name, n in _lockstep_expected(run).items())


def wait_for_end(run: Run, monitor: Monitor) -> None:
    """Until the experiment is over (lockstep: its last step; real time:
    ``duration`` and two steps of the plant's stamps after the reference
    started, or ``duration`` of wall time plus 5 s), or a stall / failure (RunError)."""
    run.t_start = time.monotonic()
    newest_seen, last_change = -1, time.monotonic()
    while True:
        check_running(run, monitor)
        now = time.monotonic()
        if run.realtime:
            first = monitor.first_reference()
            if first is None:
                run.t_start = now
            # (two steps more: the answers to the last step are in too)
            elif monitor.newest_truth() - first >= round((run.duration + 2 * run.period) * 1e9) \
                    or now - run.t_start > run.duration + 5.0:
                break
        else:
            if not monitor.count("ground_truth"):
                run.t_start = now  # the run starts with step 0; before it, start-up
            if _lockstep_complete(run, monitor):
                break
            # Progress is a new step time (a republished step is no progress).
            newest = monitor.newest_truth()
            if newest != newest_seen:
                newest_seen, last_change = newest, now
            elif now - last_change > (START_TIMEOUT if newest_seen < 0 else STALL_TIMEOUT):
                step = int(round(newest_seen / 1e9 / run.period)) if newest_seen >= 0 else 0
                seen = ", ".join(f"{name} {monitor.count(name)}/{n}" for name, n in _lockstep_expected(run).items())
                raise RunError(f"lockstep stalled at step {step}; messages seen: {seen} (see the logs in {run.run_dir})")
        if run.progress:
            t_sim = max(0, monitor.count("ground_truth") - 1) * run.period
            wall = now - run.t_start
            print(f"\r  t = {t_sim:7.1f} / {run.duration:g} s  ({t_sim / wall if wall > 0 else 0:5.1f}x real time)",
                  end="", file=sys.stderr, flush=True)
        monitor.spin(0.02)
    if run.progress:
        print(file=sys.stderr)
    wall = time.monotonic() - run.t_start
    if run.realtime:
        print(f"unicycle-run: {run.duration:g} s of experiment in {wall:.2f} s wall", file=sys.stderr)
        return
    print(f"unicycle-run: {run.steps} steps in {wall:.2f} s wall ({run.steps * run.period / wall:.0f}x "
          f"real time; start-up {run.t_start - run.t_launch:.2f} s)", file=sys.stderr)
    # The reference's last message (one step ahead of the final state) is
    # still on its way: let it land before the nodes stop.
    end = time.monotonic() + 2.0
    while monitor.count("reference") < run.steps + 2 and time.monotonic() < end:
        run.signals.check()
        monitor.spin(0.01)


def stop_graph(run: Run, timeout: float = STOP_TIMEOUT) -> list[int | None]:
    """Stop every node one at a time, in :func:`~unicycle_control.graph.stop_order`
    (the reverse of the start: the recorder last): SIGINT, then wait until it
    has gone (:func:`stop_child`). Returns the exit statuses in start order."""
    codes = {id(c): stop_child(c, timeout) for c in stop_order(run.children)}
    return [codes[id(c)] for c in run.children]


def stop_child(c: Child, timeout: float) -> int:
    """SIGINT to one node and its exit status once it has gone; SIGKILL to its
    process group if it is still there after ``timeout``, with a warning that
    says where it was (:func:`stack_of`)."""
    if c.proc.poll() is None:
        c.proc.send_signal(signal.SIGINT)
    try:
        return c.proc.wait(timeout)
    except subprocess.TimeoutExpired:
        where = stack_of(c)
        os.killpg(c.proc.pid, signal.SIGKILL)
        code = c.proc.wait()
        print(f"unicycle-run: warning: {c.spec.name} was still running {timeout:g} s after SIGINT and was killed"
              + (f"; it was in {where}" if where else ""), file=sys.stderr)
        return code


STACK_WAIT = 1.0  # [s] the longest wait for a stuck node's stacks (stack_of)


def stack_of(child: Child, timeout: float = STACK_WAIT) -> str:
    """Where a node that does not stop is stuck: asked for its Python stacks
    (common.STACK_SIGNAL, which faulthandler writes to its log), its frames,
    innermost first, on one line ('' if none came within ``timeout``)."""
    from ..nodes.common import STACK_SIGNAL

    start = child.log.stat().st_size if child.log.exists() else 0
    try:
        os.kill(child.proc.pid, STACK_SIGNAL)
    except ProcessLookupError:
        return ""
    deadline, text = time.monotonic() + timeout, ""
    while time.monotonic() < deadline:
        time.sleep(0.05)
        with open(child.log, "rb") as f:
            f.seek(start)
            now = f.read().decode(errors="replace")
        if "most recent call first" in now and now == text:
            break  # the dump is there and complete (its size held for one poll)
        text = now
    return stack_frames(text)


def stack_frames(text: str) -> str:
    """The frames of a faulthandler dump on one line: 'function (file:line) <
    caller (file:line) < ...', thread after thread separated by ' | '."""
    threads: list[list[str]] = []
    for line in text.splitlines():
        if "(most recent call first)" in line:
            threads.append([])
        elif threads and line.strip().startswith('File "'):
            path, _, rest = line.strip()[len('File "'):].partition('", line ')
            lineno, _, func = rest.partition(" in ")
            threads[-1].append(f"{func} ({path.rsplit('/', 1)[-1]}:{lineno})")
    return " | ".join(" < ".join(frames) for frames in threads if frames)


def run_graph(run: Run) -> tuple[int, Monitor | None]:
    """Start, wait for the end, stop: the exit status (0, 1 for a failure,
    128 + signal when stopped by one) and the monitor with what it received
    (None if the run failed before it existed)."""
    # This process's node joins the run's domain and discovery range (rclpy reads them at init).
    os.environ.update({k: run.env[k] for k in MONITOR_ENV if k in run.env})
    monitor = None
    status = 0
    try:
        if not run.realtime:
            start_lockstep_nodes(run)
        monitor = Monitor(run.case, monitor_topics(run.case, realtime=run.realtime, record=run.bag is not None))
        start_graph(run, monitor)
        wait_for_end(run, monitor)
    except RunError as exc:
        print(f"\nunicycle-run: error: {exc}", file=sys.stderr)
        status = 1
    except Interrupted as exc:
        print(f"\nunicycle-run: interrupted ({exc}), stopping the nodes", file=sys.stderr)
        status = 128 + exc.signum
    finally:
        codes = stop_graph(run)
    for child, code in zip(run.children, codes):
        if code not in (0, None) and status == 0:
            print(f"unicycle-run: error: {child.spec.name} ended with status {code}: {_tail(child.log)}", file=sys.stderr)
            status = 1
    if status != 0 and monitor is not None:
        monitor.close(run_topics(run.case))
    return status, monitor


def last_foreign_check(run: Run, monitor: Monitor) -> str | None:
    """Lockstep, after the nodes have stopped: a publisher on the run's
    topics now is foreign (its description, else None); then the monitor is
    closed. The run's own endpoints are waited out first (Monitor.wait_departed's
    wait), and the search waits until the monitor has been up FOREIGN_SETTLE:
    a foreign participant already there when the monitor came up (after the
    nodes, start_lockstep_nodes) announces itself within it, also when a
    short run is over before. Done after the stop, not before it, so that
    this wait overlaps the stop and the summary (what unicycle-run prints).
    A stop signal cuts the wait short (no verdict)."""
    try:
        if run.realtime:
            return None
        monitor.wait_departed(run_topics(run.case))
        while time.monotonic() - monitor.t_created < FOREIGN_SETTLE and run.signals.signum is None:
            monitor.spin(0.01)
        if run.signals.signum is not None:
            return None
        foreign = monitor.foreign_publisher(set(), final=True)  # none of the run's nodes is left: any publisher is foreign
        return None if foreign is None else (
            f"a publisher not of this run is on its topics: {foreign} "
            f"(another graph on ROS_DOMAIN_ID {run.env['ROS_DOMAIN_ID']}?); a lockstep run would mix with it")
    finally:
        monitor.close()


def _tail(path: Path, lines: int = 3) -> str:
    try:
        text = path.read_text().strip().splitlines()
    except OSError:
        return "(no log)"
    return " | ".join(text[-lines:]) if text else "(empty log)"


def summarize(monitor: Monitor, run: Run) -> dict[str, Any]:
    """The indexes of the run, computed as ``unicycle-analyze`` computes
    them from the run's bag (one function:
    :func:`~unicycle_control.analysis.bag.analyze_topics`): of the bag itself
    in a recorded lockstep run (:func:`monitor_topics`), else of what this
    process received."""
    from ..analysis.bag import analyze, analyze_topics

    if run.bag is not None and not run.realtime:
        result = analyze(run.bag)
    else:
        result = analyze_topics(monitor.topics, run.params, path=Path("unicycle-run"))
    out = {k: v for k, v in result.summary.items() if k not in ("bag", "source", "period")}
    out["mode"] = "realtime" if run.realtime else "lockstep"
    return out


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="unicycle-run", description=__doc__.split("\n\n")[0].replace("``", ""))
    add_experiment_args(parser)
    parser.add_argument("--realtime", action="store_true", help="wall clock instead of lockstep simulated time")
    rec = parser.add_mutually_exclusive_group()
    rec.add_argument("--no-record", action="store_true", help="do not record a bag")
    rec.add_argument("--bag", metavar="PATH", default=None, help="bag directory (default bags/<timestamp>)")
    parser.add_argument("--log-dir", metavar="DIR", default=None, help="where the nodes' logs and params go (default: a new temporary directory)")
    return parser


def main(argv: list[str] | None = None) -> NoReturn:
    """The command: :func:`run_command`, then the process ends at once with
    its status (the output flushed): the interpreter's teardown after rclpy
    and Fast DDS took 0.16 s idle, 0.4-0.75 s with other jobs on the cores,
    and there is nothing left to release (the nodes are stopped, the
    monitor's context shut down, its logging closed, the domain returned)."""
    status = run_command(argv)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def run_command(argv: list[str] | None = None) -> int:
    """unicycle-run's work: parse, run the graph, print the indexes; the exit status."""
    signals = StopSignals()  # first: a signal during start-up stops the run too
    parser = build_parser()
    args = parser.parse_args(argv)
    params, _ = load_experiment(parser, args)  # the same validation as unicycle-sim
    if args.realtime and params["robot_sim"]["duration"] <= 0:
        fail(parser.prog, "--realtime needs a positive --duration")
    env = ros_environment()
    try:
        if "ROS_DOMAIN_ID" in env:
            check_domain_id(env["ROS_DOMAIN_ID"])
    except ValueError as exc:
        fail(parser.prog, str(exc))
    run_dir = Path(args.log_dir) if args.log_dir else Path(tempfile.mkdtemp(prefix="unicycle-run-"))
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        fail(parser.prog, f"cannot create log directory {run_dir}: {exc.strerror}")
    bag = None
    if not args.no_record:
        bag = Path(args.bag) if args.bag else Path("bags") / time.strftime("%Y%m%d-%H%M%S")
        if bag.exists() or bag.is_symlink():
            fail(parser.prog, f"bag {bag} already exists: choose another --bag (nothing is overwritten)")
        try:
            bag.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            fail(parser.prog, f"cannot create {bag.parent}: {exc.strerror}")
        bag = bag.resolve()
    with reserved_domain(env):
        try:
            run = setup(args.case, params, run_dir, env, realtime=args.realtime, bag=bag, signals=signals,
                        progress=sys.stderr.isatty() and not args.json)
        except RunError as exc:
            fail(parser.prog, str(exc), status=1)
        status, monitor = run_graph(run)
    if status == 0 and signals.signum is not None:  # arrived while the nodes stopped
        status = 128 + signals.signum
    if bag is not None and bag.is_dir():
        print(f"unicycle-run: recorded {bag}", file=sys.stderr)
    if status != 0:
        return status
    from ..analysis.bag import BagError

    try:
        summary = summarize(monitor, run)
    except BagError as exc:
        last_foreign_check(run, monitor)
        fail(parser.prog, f"cannot compute the indexes: {exc}", status=1)
    foreign = last_foreign_check(run, monitor)
    if signals.signum is not None:
        return 128 + signals.signum
    if foreign:
        print(f"unicycle-run: error: {foreign}", file=sys.stderr)
        return 1
    print_summary(summary, args.json)
    return 0


if __name__ == "__main__":
    main()
