"""``unicycle-run``: the experiment as a ROS 2 graph of separate processes.

Starts the nodes of :mod:`unicycle_control.graph` (the same nodes and
remappings as ``launch/tracking.launch.py``) with a generated parameters
file, watches what crosses the topics, stops the nodes cleanly (SIGINT, then
a timeout) when the experiment is over, and prints the indexes.

    unicycle-run --case 3 --json
    unicycle-run --case 1 --realtime --duration 20

Lockstep (default): the plant is the clock; the run is deterministic and
reproduces ``unicycle-sim`` with the same options. ``--realtime``: wall
clock, as on a robot.
"""
from __future__ import annotations

import os
import random
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .. import params as P
from ..graph import NodeSpec, graph_nodes, odom_subscribers
from .options import ArgumentParser, add_experiment_args, fail, load_experiment, print_summary

STOP_TIMEOUT = 10.0  # [s] after SIGINT, before SIGKILL
STALL_TIMEOUT = 60.0  # [s] lockstep: no step for this long is a failure
START_TIMEOUT = 60.0  # [s] for the graph to connect


def ros_environment(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for the nodes: everything the ROS wheels need is
    inherited; ROS_DOMAIN_ID and the discovery range are set unless the user
    set them, so concurrent runs on one machine never see each other."""
    env = dict(os.environ if base is None else base)
    if "ROS_DOMAIN_ID" not in env:
        env["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 101))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


def node_command(spec: NodeSpec, params_file: Path, extra: dict[str, Any] | None = None) -> list[str]:
    cmd = [sys.executable, "-m", f"unicycle_control.nodes.{spec.executable}", "--ros-args",
           "--params-file", str(params_file)]
    for src, dst in spec.remappings:
        cmd += ["-r", f"{src}:={dst}"]
    for name, value in (extra or {}).items():
        cmd += ["-p", f"{name}:={P.yaml_value(value)}"]
    return cmd


@dataclass
class Child:
    spec: NodeSpec
    proc: subprocess.Popen
    log: Path


def _stamp_of(cdr: bytes) -> int:
    """Header stamp [ns] of a serialized message whose first field is a
    std_msgs/Header (CDR: 4-byte encapsulation, int32 sec, uint32 nanosec)."""
    sec, nanosec = struct.unpack_from("<iI", cdr, 4)
    return sec * 1_000_000_000 + nanosec


@dataclass
class Monitor:
    """What crossed the topics, collected by a node in this process as the
    serialized bytes (raw subscriptions: nothing is decoded while the run
    goes, so the monitor costs the graph little); :meth:`decode` after it."""

    raw_truths: list = field(default_factory=list)
    raw_references: list = field(default_factory=list)
    raw_thetas: list = field(default_factory=list)
    truths: list = field(default_factory=list)
    references: list = field(default_factory=list)
    thetas: list = field(default_factory=list)

    @property
    def steps(self) -> int:
        return len(self.raw_truths)

    def newest_truth(self) -> int:
        return _stamp_of(self.raw_truths[-1]) if self.raw_truths else -1

    def first_reference(self) -> int | None:
        return _stamp_of(self.raw_references[0]) if self.raw_references else None

    def decode(self) -> None:
        from nav_msgs.msg import Odometry
        from rclpy.serialization import deserialize_message
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        from ..nodes.conversions import odom_from_msg, reference_from_msg

        self.truths = [tuple(odom_from_msg(deserialize_message(b, Odometry))) for b in self.raw_truths]
        self.references = []
        for b in self.raw_references:
            stamp, ref = reference_from_msg(deserialize_message(b, MultiDOFJointTrajectory))
            self.references.append((stamp, ref.xd, ref.yd))
        self.thetas = [tuple(deserialize_message(b, Float64MultiArray).data) for b in self.raw_thetas]


def run_graph(args, params: dict[str, dict[str, Any]], run_dir: Path, env: dict[str, str], *, realtime: bool,
              progress: bool, bag: Path | None = None) -> tuple[int, Monitor, list[Child]]:
    """Start the graph (and the recorder when ``bag`` is given), wait for the
    end of the experiment, stop it."""
    import rclpy
    from nav_msgs.msg import Odometry
    from std_msgs.msg import Float64MultiArray
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from rclpy.executors import SingleThreadedExecutor

    from ..nodes.common import RELIABLE_DEEP

    case = args.case
    nodes = graph_nodes(case)
    P.set_lockstep(params, not realtime)  # explicit: the nodes default to real time
    params["robot_sim"]["wait_for_subscribers"] = odom_subscribers(case) + (bag is not None)  # + the recorder
    params["robot_sim"]["wait_for_truth_subscribers"] = 1 + (bag is not None)  # this monitor, the recorder
    if not realtime:
        # /clock: the time source of every node (all use sim time), plus the
        # reference's own subscription and the recorder's.
        params["robot_sim"]["wait_for_clock_subscribers"] = len(nodes) + (bag is not None) + 1 + (bag is not None)
    if bag is not None:
        params["bag_recorder"]["bag"] = str(bag)
        # Lockstep: log each message at its step time (receive times on sim
        # time lag a few steps behind).
        params["bag_recorder"]["log_time"] = "receive" if realtime else "header"
    if realtime:
        params["reference_trajectory"]["wait_for_subscribers"] = 2  # the controller and this monitor
        params["robot_sim"]["duration"] = 0.0  # runs until stopped: this launcher times the experiment
    params_file = run_dir / "params.yaml"
    params_file.write_text(P.render_params_yaml({n: params[n] for n in P.NODES if n in params},
                                                header="Parameters of this run, written by unicycle-run."))
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    monitor = Monitor()
    node = rclpy.create_node("unicycle_run_monitor", context=context)

    node.create_subscription(Odometry, "ground_truth", monitor.raw_truths.append, RELIABLE_DEEP, raw=True)
    ref_sub = node.create_subscription(MultiDOFJointTrajectory, "reference", monitor.raw_references.append,
                                       RELIABLE_DEEP, raw=True)
    theta_sub = None
    if case == 3:
        theta_sub = node.create_subscription(Float64MultiArray, "theta_hat", monitor.raw_thetas.append,
                                             RELIABLE_DEEP, raw=True)
    # The Python executor: rclpy's events executor does not deliver here
    # when spun from a background thread with its own context.
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()

    children: list[Child] = []
    status = 0
    t_launch = time.monotonic()
    try:
        if bag is not None:
            nodes = [NodeSpec("bag_recorder")] + nodes  # first up, last down
        if realtime:
            # The plant first (it waits for its subscribers, then stands still
            # on zero commands), the reference last: its t = 0 is then the
            # robot's start too, as the lockstep run has it.
            nodes = [n for n in nodes if n.executable != "reference_trajectory"] + \
                    [n for n in nodes if n.executable == "reference_trajectory"]
        for spec in nodes:
            if spec.executable == "robot_sim" and not realtime:
                # Everyone else must be listening before the plant starts the clock.
                _wait(lambda: ref_sub.get_publisher_count() >= 1 and (theta_sub is None or theta_sub.get_publisher_count() >= 1),
                      START_TIMEOUT, "the reference (and compensator) to connect", children)
                if bag is not None:  # ... the recorder too, to the controllers' topics
                    topics = ["/reference", "/cmd_vel"] + (["/cmd_vel_desired", "/theta_hat"] if case == 3 else [])
                    rec_log = children[0].log
                    _wait(lambda: all(f"matched 1 publisher(s) on {t} " in rec_log.read_text() for t in topics),
                          START_TIMEOUT, "the recorder to match the controllers", children)
            if spec.executable == "reference_trajectory" and realtime:
                _wait(lambda: monitor.steps > 0, START_TIMEOUT, "the plant to start", children)
            log = run_dir / f"{spec.name}.log"
            fh = open(log, "w")
            proc = subprocess.Popen(node_command(spec, params_file), stdout=fh, stderr=subprocess.STDOUT, env=env,
                                    start_new_session=True)
            children.append(Child(spec, proc, log))
        print(f"unicycle-run: started {', '.join(c.spec.name for c in children)} "
              f"(ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}); logs in {run_dir}", file=sys.stderr)
        duration = params["reference_trajectory"]["duration"]
        steps = int(round(duration / params["robot_sim"]["period"]))
        t_start = time.monotonic()
        newest_seen, last_change = -1, time.monotonic()
        while True:
            failed = [c for c in children if c.proc.poll() is not None]
            if failed:
                c = failed[0]
                raise RuntimeError(f"{c.spec.name} exited with status {c.proc.returncode}: {_tail(c.log)}")
            now = time.monotonic()
            if realtime:
                # The experiment spans ``duration`` of the plant's own stamps.
                # (with a wall-clock bound: early messages may be missed
                # while discovery completes, and the plant stops at the end).
                first = monitor.first_reference()
                span = (monitor.newest_truth() - first) / 1e9 if first is not None and monitor.steps else 0.0
                if span >= duration - 1e-9 or (monitor.steps and now - t_start > duration + 5.0):
                    break
                if not monitor.raw_references:
                    t_start = now
            else:
                if not monitor.steps:
                    t_start = now  # the run starts with step 0; before it, start-up
                if monitor.steps >= steps + 1 and len(monitor.raw_references) >= steps and (theta_sub is None or len(monitor.raw_thetas) >= steps + 1):
                    break
                # Progress is a new step time (a republished step is no progress).
                newest = monitor.newest_truth()
                if newest != newest_seen:
                    newest_seen, last_change = newest, now
                elif now - last_change > (START_TIMEOUT if newest_seen < 0 else STALL_TIMEOUT):
                    step = int(round(newest_seen / 1e9 / params["robot_sim"]["period"])) if newest_seen >= 0 else 0
                    raise RuntimeError(f"lockstep stalled at step {step} (see the logs in {run_dir})")
            if progress:
                t_sim = max(0, monitor.steps - 1) * params["robot_sim"]["period"]
                wall = now - t_start
                print(f"\r  t = {t_sim:7.1f} / {duration:g} s  ({t_sim / wall if wall > 0 else 0:5.1f}x real time)",
                      end="", file=sys.stderr, flush=True)
            time.sleep(0.02)
        if progress:
            print(file=sys.stderr)
        wall = time.monotonic() - t_start
        if realtime:
            print(f"unicycle-run: {duration:g} s of experiment in {wall:.2f} s wall", file=sys.stderr)
        else:
            print(f"unicycle-run: {steps} steps in {wall:.2f} s wall ({steps * params['robot_sim']['period'] / wall:.0f}x "
                  f"real time; start-up {t_start - t_launch:.2f} s)", file=sys.stderr)
            # The reference's last message (one step ahead of the final state)
            # is still on its way: let it land before the nodes stop.
            end = time.monotonic() + 2.0
            while len(monitor.raw_references) < steps + 2 and time.monotonic() < end:
                time.sleep(0.01)
    except RuntimeError as exc:
        print(f"\nunicycle-run: error: {exc}", file=sys.stderr)
        status = 1
    except KeyboardInterrupt:
        print("\nunicycle-run: interrupted, stopping the nodes", file=sys.stderr)
        status = 130
    finally:
        # The recorder last, once every publisher has stopped (it drains its
        # queues and closes the bag on SIGINT).
        recorders = [c for c in children if c.spec.executable == "bag_recorder"]
        others = [c for c in children if c not in recorders]
        codes_by = dict(zip(map(id, others), stop_children(others)))
        codes_by.update(zip(map(id, recorders), stop_children(recorders)))
        codes = [codes_by[id(c)] for c in children]
        executor.shutdown(timeout_sec=2.0)
        spinner.join(timeout=2.0)
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    for child, code in zip(children, codes):
        if code not in (0, None) and status == 0:
            print(f"unicycle-run: error: {child.spec.name} ended with status {code}: {_tail(child.log)}", file=sys.stderr)
            status = 1
    return status, monitor, children


def _wait(condition, timeout: float, what: str, children: list[Child]) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        for c in children:
            if c.proc.poll() is not None:
                raise RuntimeError(f"{c.spec.name} exited with status {c.proc.returncode}: {_tail(c.log)}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.01)


def stop_children(children: list[Child], timeout: float = STOP_TIMEOUT) -> list[int | None]:
    """SIGINT to every child (plant first), then SIGKILL after ``timeout``."""
    for c in reversed(children):
        if c.proc.poll() is None:
            c.proc.send_signal(signal.SIGINT)
    deadline = time.monotonic() + timeout
    codes = []
    for c in children:
        try:
            codes.append(c.proc.wait(max(0.1, deadline - time.monotonic())))
        except subprocess.TimeoutExpired:
            os.killpg(c.proc.pid, signal.SIGKILL)
            codes.append(c.proc.wait())
            print(f"unicycle-run: warning: {c.spec.name} ignored SIGINT for {timeout:g} s and was killed", file=sys.stderr)
    return codes


def _tail(path: Path, lines: int = 3) -> str:
    try:
        text = path.read_text().strip().splitlines()
    except OSError:
        return "(no log)"
    return " | ".join(text[-lines:]) if text else "(empty log)"


def summarize(monitor: Monitor, params: dict[str, dict[str, Any]], case: int, *, realtime: bool) -> dict[str, Any]:
    from ..analysis.series import series_indexes, tracking_series

    sim = params["robot_sim"]
    series = tracking_series(monitor.references, monitor.truths, a=sim["a"], duration=params["reference_trajectory"]["duration"],
                             exact=not realtime,
                             start_ns=min(r[0] for r in monitor.references) if realtime and monitor.references else None)
    indexes = series_indexes(series, params["dynamic_compensator"]["adapt_start"],
                             None if realtime else sim["period"])
    # theta_hat of step k is the estimate used for that step's command; the
    # estimate after the last step's update is the one sent with step N.
    steps = len(series["t"])
    theta = list(monitor.thetas[min(len(monitor.thetas) - 1, steps)]) if (case == 3 and monitor.thetas) \
        else list(params["dynamic_compensator"]["theta_hat0"])
    out: dict[str, Any] = dict(indexes)
    out.update(theta_hat_final=theta, case=case, saturation=params["kinematic_controller"]["saturation"],
               noise=sim["noise"], duration=params["reference_trajectory"]["duration"], steps=len(series["t"]),
               mode="realtime" if realtime else "lockstep")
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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    params, _ = load_experiment(parser, args)  # the same validation as unicycle-sim
    if args.realtime and params["robot_sim"]["duration"] <= 0:
        fail(parser.prog, "--realtime needs a positive --duration")
    run_dir = Path(args.log_dir) if args.log_dir else Path(tempfile.mkdtemp(prefix="unicycle-run-"))
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        fail(parser.prog, f"cannot create log directory {run_dir}: {exc.strerror}")
    bag = None
    if not args.no_record:
        bag = Path(args.bag) if args.bag else Path("bags") / time.strftime("%Y%m%d-%H%M%S")
        if bag.exists():
            fail(parser.prog, f"bag {bag} already exists: choose another --bag (nothing is overwritten)")
        try:
            bag.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            fail(parser.prog, f"cannot create {bag.parent}: {exc.strerror}")
        bag = bag.resolve()
    env = ros_environment()
    status, monitor, _ = run_graph(args, params, run_dir, env, realtime=args.realtime,
                                   progress=sys.stderr.isatty() and not args.json, bag=bag)
    if bag is not None and bag.is_dir():
        (bag / "params.yaml").write_text((run_dir / "params.yaml").read_text())
        print(f"unicycle-run: recorded {bag}", file=sys.stderr)
    if status != 0:
        return status
    try:
        monitor.decode()
        summary = summarize(monitor, params, args.case, realtime=args.realtime)
    except ValueError as exc:
        fail(parser.prog, f"cannot compute the indexes: {exc}", status=1)
    print_summary(summary, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
