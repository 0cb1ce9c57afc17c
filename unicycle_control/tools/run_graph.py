"""``unicycle-run``: the experiment as a ROS 2 graph of node processes.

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
lockstep: all at once, forked from this one, the step chain's four nodes
in one process), :func:`wait_for_end` and :func:`~.run_end.stop_graph`
(SIGINT to the processes one at a time in ``graph.stop_order``, then
SIGKILL after a timeout). The processes are :mod:`.processes`' (the
chain's :mod:`.one_process`'s), this process's own node :mod:`.monitor`'s, the run's
domain and environment :mod:`.isolation`'s, what follows the last step
:mod:`.run_end`'s.

Signals: SIGINT, SIGTERM and SIGHUP stop the run the same way at any
moment (exit status 128 + the signal: 130, 143, 129), also when SIGINT came
in ignored (a background job of a non-interactive shell). If this process
is killed outright, each node gets SIGTERM from the kernel
(PR_SET_PDEATHSIG, Linux) and stops by itself: the controllers with one zero
command, the recorder closing the bag. A lockstep run that finds a
publisher on its topics that is not its own refuses to go on.
"""
from __future__ import annotations

import gc
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

from .. import params as P
from ..graph import (LIVE_NODE, VIEW_NODE, NodeSpec, clock_subscribers, run_parameters, run_topics, start_order,
                     view_recorder_topics)
from ..nodes.middleware import foreign_possible
from .isolation import check_domain_id, reserved_domain, ros_environment
from .monitor import Monitor, monitor_topics
from .one_process import chain_specs, fork_chain
from .options import ArgumentParser, add_experiment_args, fail, load_experiment, print_summary
from .processes import (Child, Interrupted, StopSignals, die_with_parent, fork_node, load_type_supports, log_tail,
                        node_command)
from .run_end import last_foreign_check, prepare_summary, stop_graph, stop_while_summarizing, summarize

STALL_TIMEOUT = 60.0  # [s] lockstep: no step for this long is a failure
START_TIMEOUT = 60.0  # [s] for the graph to connect
FOREIGN_CHECK_PERIOD = 0.2  # [s] lockstep: how often the graph is searched for foreign publishers


class RunError(Exception):
    """The run failed (message is one line); exit status 1."""


#: Nodes that read no clock in lockstep: unicycle-run runs them without use_sim_time (setup).
CLOCKLESS_IN_LOCKSTEP = ("robot_sim", "kinematic_controller", "dynamic_compensator", VIEW_NODE)
#: The node environment variables this process's monitor takes over too (rclpy reads them at init).
MONITOR_ENV = ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE")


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
    #: Whether a participant not of the run could be on its domain before it started
    #: (middleware.foreign_possible): then the last search waits FOREIGN_SETTLE.
    foreign_before: bool = True
    #: The indexes, or the BagError that says why there are none, where they were computed
    #: while the nodes stopped (:func:`stop_while_summarizing`).
    summary: Any = None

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
          bag: Path | None, signals: StopSignals, progress: bool = False, view: bool = False,
          live: dict[str, Any] | None = None) -> Run:
    """The run's parameters (mode, the plant's start gates, the recorder),
    written to ``run_dir/params.yaml``, and the nodes in start order.
    ``view``: the view publisher runs too (its topics recorded); ``live``:
    the Foxglove server too, with these of its parameters (host, port,
    wait_for_client)."""
    params = {node: dict(values) for node, values in params.items()}
    record = bag is not None
    # The start gates of the publishers count this run's subscribers: the
    # graph's, this monitor's and the recorder's; the same function sets
    # tracking.launch.py's (which has no monitor).
    run_parameters(params, case, realtime=realtime, recorder=record,
                   monitor=monitor_topics(case), view=view, live=live is not None)
    if live is not None:
        params[LIVE_NODE].update(live)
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
        if view:
            params["bag_recorder"]["topics"] += view_recorder_topics()
    # The recorder first, last down; lockstep: the plant last (it starts the
    # clock); real time: the reference last, its t = 0 the robot's start.
    nodes = start_order(case, realtime=realtime, recorder=record, view=view, live=live is not None)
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
            proc = fork_node(spec.executable, cmd[3:], run.env, log)
        else:
            with open(log, "w") as fh:
                proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=run.env,
                                        start_new_session=True, preexec_fn=die_with_parent(os.getpid()))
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
            raise RunError(f"{c.what} exited with status {c.proc.returncode}: {log_tail(c.log)}")
    if not run.realtime and (force or time.monotonic() - run.t_foreign_check > FOREIGN_CHECK_PERIOD):
        run.t_foreign_check = time.monotonic()
        foreign = monitor.foreign_publisher({c.spec.executable for c in run.children}, final)
        if foreign:
            raise RunError(f"a publisher not of this run is on its topics: {foreign} "
                           f"(another graph on ROS_DOMAIN_ID {run.env['ROS_DOMAIN_ID']}?); a lockstep run would mix with it")


def start_lockstep_nodes(run: Run) -> None:
    """Lockstep: start every node at once, forked from this process
    (:func:`fork_node`) before its Monitor (and so any thread) exists, with
    the node modules and their message types' C support loaded here first:
    the recorder and the observers each a process of its own, the step
    chain together in one (:mod:`.one_process`)."""
    import importlib

    for spec in run.specs:
        importlib.import_module(f"unicycle_control.nodes.{spec.executable}")
    importlib.import_module("unicycle_control.nodes.container")
    load_type_supports()
    chain = chain_specs(run.specs, run.case)
    # What is here now, the children's start, the children's garbage
    # collector leaves alone (no pass over it, no copy of its pages).
    gc.freeze()
    try:
        for spec in run.specs:
            if spec not in chain:
                start_node(run, spec, fork=True)
        try:
            run.children += fork_chain(chain, run.params_file, run.env, run.run_dir)
        except OSError as exc:
            raise RunError(f"cannot write the logs in {run.run_dir}: {exc.strerror}") from None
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
            run.foreign_before = foreign_possible(run.env)
            start_lockstep_nodes(run)
        monitor = Monitor(run.case, monitor_topics(run.case))
        start_graph(run, monitor)
        prepare_summary()
        wait_for_end(run, monitor)
    except RunError as exc:
        print(f"\nunicycle-run: error: {exc}", file=sys.stderr)
        status = 1
    except Interrupted as exc:
        print(f"\nunicycle-run: interrupted ({exc}), stopping the nodes", file=sys.stderr)
        status = 128 + exc.signum
    finally:
        if status == 0 and monitor is not None:
            codes = stop_while_summarizing(run, monitor)
        else:
            codes = stop_graph(run)
    for child, code in zip(run.children, codes):
        if code not in (0, None) and status == 0:
            print(f"unicycle-run: error: {child.what} ended with status {code}: {log_tail(child.log)}", file=sys.stderr)
            status = 1
    if status != 0 and monitor is not None:
        monitor.close(run_topics(run.case))
    return status, monitor


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="unicycle-run", description=__doc__.split("\n\n")[0].replace("``", ""))
    add_experiment_args(parser)
    parser.add_argument("--realtime", action="store_true", help="wall clock instead of lockstep simulated time")
    rec = parser.add_mutually_exclusive_group()
    rec.add_argument("--no-record", action="store_true", help="do not record a bag")
    rec.add_argument("--bag", metavar="PATH", default=None, help="bag directory (default bags/<timestamp>)")
    parser.add_argument("--view", action="store_true",
                        help="also run view_publisher: the robot's footprint, h, the path ahead and the trails on "
                             "view/* in the odom frame (recorded in the bag), for Foxglove or RViz")
    parser.add_argument("--foxglove", nargs="?", const="127.0.0.1:8765", metavar="HOST:PORT", default=None,
                        help="serve the run live over the Foxglove WebSocket protocol (the [view] extra; implies --view), "
                             "default 127.0.0.1:8765; open ws://HOST:PORT in the Foxglove app")
    parser.add_argument("--foxglove-wait", action="store_true",
                        help="with --foxglove: start the run once a client has subscribed every topic served")
    parser.add_argument("--log-dir", metavar="DIR", default=None, help="where the nodes' logs and params go (default: a new temporary directory)")
    return parser


def main(argv: list[str] | None = None) -> NoReturn:
    """The command: :func:`run_command`, then the process ends at once with
    its status (the output flushed): the interpreter's teardown after rclpy
    and Fast DDS costs tenths of a second (more with other jobs on the
    cores), and there is nothing left to release (the nodes are stopped, the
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
    live = None
    if args.foxglove is not None:
        host, sep, port = args.foxglove.rpartition(":")
        if not sep or not port.isdigit() or int(port) > 65535:
            fail(parser.prog, f"--foxglove {args.foxglove}: give HOST:PORT, e.g. 127.0.0.1:8765")
        live = {"host": host or "127.0.0.1", "port": int(port), "wait_for_client": args.foxglove_wait}
        from ..extras import require

        require("foxglove")  # one line naming the extra, before anything starts
    elif args.foxglove_wait:
        fail(parser.prog, "--foxglove-wait needs --foxglove")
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
                        progress=sys.stderr.isatty() and not args.json, view=args.view or live is not None,
                        live=live)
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
        summary = summarize(monitor, run) if run.summary is None else run.summary
        if isinstance(summary, BagError):
            raise summary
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
