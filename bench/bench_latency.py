"""Latency of the real-time controllers (not a test: it prints, it never fails).

    .venv/bin/python bench/bench_latency.py [--seconds 10] [--rate 100]

Real-time mode, control loop at ``--rate`` (default 100 Hz, ``trigger:
odom``). This process plays the robot base: it publishes nav_msgs/Odometry
at the same rate, each stamped with its send time (system clock), and
records when each cmd_vel arrives. Measured for the kinematic controller
alone and for the chain kinematic controller -> dynamic compensator, each a
separate node process, over real DDS (Fast DDS, localhost):

* round trip: odometry sent -> cmd_vel received here. An upper bound of
  "odometry arrival to command publication": it includes both DDS hops
  (odom in, cmd_vel out) and this process's own receive path.
* stamp - sent: the command's header stamp (the node clock, taken just
  before publish) minus the odometry's send time: arrival plus compute,
  including the inbound DDS hop but not the outbound one.
* in-node: what the nodes report on /diagnostics every second, from the
  moment the input's callback starts to the return of publish()
  (p50 = median over the windows, p99 = worst window's p99). For the chain it
  is given per node; the hop between them is in the two figures above.

Each command is matched to the newest odometry sent before it arrived (at
100 Hz a command comes back well within the 10 ms to the next odometry).
The first second of each run is warm-up and not counted.

Both cases run twice: with normal scheduling (the default), and with every
thread of the node processes and of this process under SCHED_FIFO
(``thread_priority``, ``--priority``), as a control loop on a robot runs.
On a shared machine the tail of the first round is the other processes'
(the process is preempted during a step); the second round shows what the
code itself costs.

Targets: p99 under 2 ms for the kinematic controller alone and
under 5 ms for the chain, on this machine.
"""
from __future__ import annotations

import argparse
import os
import platform
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

TARGET_P99_MS = {"kinematic controller alone": 2.0, "kinematic controller -> dynamic compensator": 5.0}
WARMUP = 1.0  # [s]


def percentile(values, q):
    from unicycle_control.core.timing import percentile as pct

    return pct(sorted(values), q)


def start(executable: str, log: Path, params: dict, remap=()) -> subprocess.Popen:
    from unicycle_control import params as P

    cmd = [sys.executable, "-m", f"unicycle_control.nodes.{executable}", "--ros-args"]
    for src, dst in remap:
        cmd += ["-r", f"{src}:={dst}"]
    for k, v in params.items():
        cmd += ["-p", f"{k}:={P.yaml_value(v)}"]
    return subprocess.Popen(cmd, env=os.environ.copy(), stdout=open(log, "w"), stderr=subprocess.STDOUT,
                            start_new_session=True)


def stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(10.0)
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def run_case(name: str, chain: bool, seconds: float, rate: float, log_dir: Path, priority: int) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from unicycle_control.nodes.conversions import odom_to_msg

    period = 1.0 / rate
    common = {"lockstep": False, "use_sim_time": False, "period": period, "report_period": 1.0,
              "odom_timeout": 0.5, "thread_priority": priority}
    tag = f"{'chain' if chain else 'alone'}_prio{priority}"
    procs = [start("reference_trajectory", log_dir / f"{tag}_reference.log",
                   {"lockstep": False, "use_sim_time": False, "duration": 0.0})]
    if chain:
        procs.append(start("kinematic_controller", log_dir / f"{tag}_kinematic.log", {**common, "trigger": "odom"},
                           remap=[("cmd_vel", "cmd_vel_desired")]))
        procs.append(start("dynamic_compensator", log_dir / f"{tag}_compensator.log", common))
    else:
        procs.append(start("kinematic_controller", log_dir / f"{tag}_kinematic.log", {**common, "trigger": "odom"}))

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("bench_latency_base", context=context)
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    odom_pub = node.create_publisher(Odometry, "odom", reliable)
    lock = threading.Lock()
    sent: list[int] = []  # send times [ns, system clock]
    samples: list[tuple[int, int, int]] = []  # (sent, stamp, received)
    diags: dict[str, list[tuple[float, float]]] = {}
    measuring = threading.Event()

    def on_cmd(msg):
        received = time.time_ns()
        with lock:
            if not sent or not measuring.is_set():
                return
            samples.append((sent[-1], msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, received))

    def on_diag(msg):
        if not measuring.is_set():
            return
        for s in msg.status:
            v = {kv.key: kv.value for kv in s.values}
            if int(v.get("steps", "0")) > 0 and v.get("compute_p99_ms", "-") != "-":
                diags.setdefault(s.name.split(":")[0], []).append((float(v["compute_p50_ms"]), float(v["compute_p99_ms"])))

    node.create_subscription(TwistStamped, "cmd_vel", on_cmd, reliable)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, reliable)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    def spin():
        try:
            while context.ok():
                executor.spin_once(timeout_sec=0.05)
        except Exception:  # the context went down under us
            pass

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    if priority:  # this process plays the base driver: as real-time as the controllers
        from unicycle_control.nodes.realtime import set_thread_priority

        problem = set_thread_priority(priority)
        if problem:
            print(f"  (this process stays at normal scheduling: {problem})")
    try:
        deadline = time.monotonic() + 60.0
        while odom_pub.get_subscription_count() < (2 if chain else 1) or not samples_possible(node, chain):
            if time.monotonic() > deadline:
                raise RuntimeError("the nodes did not connect within 60 s")
            time.sleep(0.05)
        t_start = time.monotonic()
        next_t = t_start
        while True:
            now = time.monotonic()
            if now - t_start >= WARMUP and not measuring.is_set():
                measuring.set()
            if now - t_start >= WARMUP + seconds:
                break
            stamp = time.time_ns()
            msg = odom_to_msg(stamp, "odom", "base_link", 0.0, 0.0, 0.0, 0.0, 0.0)
            with lock:
                sent.append(stamp)
            odom_pub.publish(msg)
            next_t += period
            time.sleep(max(0.0, next_t - time.monotonic()))
        measuring.clear()
    finally:
        stop(procs)
        rclpy.try_shutdown(context=context)
        spinner.join(timeout=5.0)
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
    rt = [(r - s) / 1e6 for s, _, r in samples]
    st = [(p - s) / 1e6 for s, p, _ in samples]
    return {"name": name, "odom_sent": len(sent), "commands": len(samples), "round_trip": rt, "stamp": st, "diag": diags}


def samples_possible(node, chain: bool) -> bool:
    """Publishers of cmd_vel (and of the reference) are matched."""
    return node.count_publishers("/cmd_vel") >= 1 and node.count_publishers("/reference") >= 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measured seconds per case (default 10)")
    parser.add_argument("--rate", type=float, default=100.0, help="control loop and odometry rate [Hz] (default 100)")
    parser.add_argument("--priority", type=int, default=40,
                        help="SCHED_FIFO priority of the second round (nodes' thread_priority and this process; default 40)")
    args = parser.parse_args(argv)
    from unicycle_control.nodes.middleware import middleware_environment

    middleware_environment(os.environ)  # unicycle-run's middleware settings, unless the user chose
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    log_dir = Path(tempfile.mkdtemp(prefix="bench-latency-"))
    print(f"python {platform.python_version()}, {os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}, "
          f"rmw {os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp (default)')}, ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}")
    print(f"real time, loop and odometry at {args.rate:g} Hz (trigger: odom), {args.seconds:g} s measured per case; "
          f"node logs in {log_dir}")
    cases = [(name, chain, prio) for prio in (0, args.priority)
             for name, chain in (("kinematic controller alone", False), ("kinematic controller -> dynamic compensator", True))]
    for name, chain, prio in cases:
        r = run_case(name, chain, args.seconds, args.rate, log_dir, prio)
        sched = f"SCHED_FIFO {prio} (thread_priority: {prio}, and this process)" if prio else "normal scheduling (thread_priority: 0, the default)"
        print(f"\n{name}, {sched}: {r['commands']} commands for {r['odom_sent']} odometry messages "
              f"(load average {os.getloadavg()[0]:.2f})")
        if not r["round_trip"]:
            print("  no commands measured")
            continue
        for label, values in (("round trip (odom sent -> cmd_vel received)", r["round_trip"]),
                              ("stamp - sent (odom sent -> command stamped)", r["stamp"])):
            print(f"  {label:46s} p50 {percentile(values, 50):6.3f} ms  p99 {percentile(values, 99):6.3f} ms  "
                  f"max {max(values):6.3f} ms")
        for node_name, windows in sorted(r["diag"].items()):
            p50 = sorted(w[0] for w in windows)[len(windows) // 2]
            p99 = max(w[1] for w in windows)
            print(f"  in-node {node_name:38s} p50 {p50:6.3f} ms  p99 {p99:6.3f} ms  ({len(windows)} windows)")
        target = TARGET_P99_MS[name]
        p99 = percentile(r["round_trip"], 99)
        print(f"  target p99 < {target:g} ms: round trip p99 {p99:.3f} ms -> {'met' if p99 < target else 'NOT met'}")
    return 0


if __name__ == "__main__":
    from unicycle_control.tools.isolation import reserved_domain

    with reserved_domain(os.environ):  # a domain of its own, as the tests and unicycle-run reserve theirs
        status = main()
    sys.exit(status)
