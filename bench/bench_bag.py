"""Benchmark of the bag tools (not a test: it prints, it never fails).

    .venv/bin/python bench/bench_bag.py [--rates 10000,15000,20000,25000,30000] [--seconds 3] [--repeat 3]

1. Recorder throughput with zero drops: a ``bag_recorder`` process records
   ``/odom`` while a second process publishes pre-serialized
   nav_msgs/Odometry (raw, reliable, keep last 1000) at a fixed rate for
   ``--seconds``; the bag is then counted. Each rate is tried up to
   ``--repeat`` times (other processes on the machine disturb single runs);
   the figure is the highest rate with a complete bag, plus the recorder's
   own CPU time per message (from /proc), which gives what one core can take
   when nothing else runs. Target: at least 20,000 messages/s.
2. For scale, the rosbags writer alone: pre-serialized Odometry into MCAP,
   in this process.
3. Analysis of a 200 s Case III bag (2000 steps, written from the offline
   run in the layout of docs/interfaces.md): ``analyze()`` in this process
   (best of ``--repeat``), and ``unicycle-analyze BAG --json`` as a process,
   start-up included. Target: under 1 s.

The two processes of 1. share this machine's cores with everything else;
``os.getloadavg()`` is printed with the figures.
"""
from __future__ import annotations

import argparse
import os
import platform
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "test"))

from unicycle_control.nodes.middleware import middleware_environment

middleware_environment(os.environ)  # unicycle-run's middleware settings, unless the user chose

TARGET_RATE = 20_000  # messages/s, zero drops
TARGET_ANALYSIS = 1.0  # s for a 200 s Case III bag


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def count_messages(bag: Path) -> int:
    from rosbags.rosbag2 import Reader

    with Reader(bag) as reader:
        return reader.message_count


def record_once(rate: float, seconds: float, workdir: Path, depth: int = 1000) -> tuple[int, int, float, float]:
    """(published, recorded, recorder CPU s, publishing rate reached) of one trial."""
    from helpers.procs import Processes

    count = int(rate * seconds)
    topic = f"bench_odom_{os.getpid()}_{time.monotonic_ns()}"
    bag = workdir / topic
    procs = Processes()
    try:
        rec = procs.node("bag_recorder", "-p", f"bag:={bag}", "-p", f"topics:={topic}:nav_msgs/msg/Odometry",
                         "-p", f"depth:={depth}")
        rec.wait_line("[INFO]", stream="err")
        pub = procs.helper("publish_odometry.py", "--count", str(count), "--rate", str(rate), "--topic", topic,
                           "--report", str(max(1, count)), "--timeout", "60")
        pub.wait_line("matched", timeout=60)
        cpu0 = cpu_seconds(rec.proc.pid)  # start-up and discovery are not recording
        done = pub.wait_line("done", timeout=seconds * 5 + 60)
        cpu = cpu_seconds(rec.proc.pid) - cpu0
        achieved = count / float(done.split()[2])
        rec.signal(signal.SIGINT)
        rec.wait(60)
    finally:
        procs.cleanup()
    recorded = count_messages(bag)
    shutil.rmtree(bag, ignore_errors=True)
    return count, recorded, cpu, achieved


def bench_recorder(rates: list[float], seconds: float, repeat: int, workdir: Path, depth: int) -> None:
    print(f"1. bag_recorder (depth {depth}), Odometry over DDS between two processes, {seconds:g} s per trial")
    best_ok = 0.0
    per_msg = []
    for rate in rates:
        results = []
        for _ in range(repeat):
            published, recorded, cpu, achieved = record_once(rate, seconds, workdir, depth)
            results.append((published, recorded, achieved))
            per_msg.append(cpu / max(1, recorded))
            if recorded == published:
                break
        ok = any(p == r for p, r, _ in results)
        if ok:
            best_ok = max(best_ok, rate)
        tries = ", ".join(f"{r}/{p} (sent at {a:,.0f}/s)" for p, r, a in results)
        print(f"   {rate:8.0f} msg/s: recorded {tries} -> {'complete' if ok else 'DROPS'}")
    cpu_us = min(per_msg) * 1e6 if per_msg else float("nan")
    print(f"   highest rate with zero drops: {best_ok:,.0f} messages/s (target >= {TARGET_RATE:,})")
    print(f"   recorder CPU per message: {cpu_us:.1f} us -> about {1e6 / cpu_us:,.0f} messages/s on one free core")


def bench_writer(repeat: int, workdir: Path) -> None:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    data = serialize_message(Odometry())
    ts = get_typestore(Stores.ROS2_JAZZY)
    n = 100_000
    best = float("inf")
    for i in range(repeat):
        path = workdir / f"writer{i}"
        with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            conn = writer.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
            t0 = time.perf_counter()
            for k in range(n):
                writer.write(conn, k, data)
            best = min(best, time.perf_counter() - t0)
        shutil.rmtree(path, ignore_errors=True)
    print(f"2. rosbags writer alone (pre-serialized Odometry -> MCAP, in process): {n / best:,.0f} messages/s")


def bench_analysis(repeat: int, workdir: Path) -> None:
    from unicycle_control import params as P
    from unicycle_control.analysis.bag import analyze, write_simulation_bag
    from unicycle_control.tools.options import apply_case
    from unicycle_control.core.simulation import Experiment, simulate

    params = apply_case(P.all_defaults(), 3, duration=200.0)
    bag = write_simulation_bag(workdir / "case3_200s", simulate(Experiment.from_params(3, params)), params)
    size = sum(f.stat().st_size for f in bag.iterdir())
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        run = analyze(bag)
        best = min(best, time.perf_counter() - t0)
    walls = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "unicycle_control.tools.analyze", str(bag), "--json"], cwd=ROOT,
                              capture_output=True, text=True, env=os.environ.copy())
        walls.append(time.perf_counter() - t0)
        if proc.returncode != 0:
            print(f"   unicycle-analyze failed: {proc.stderr.strip()}")
            return
    print(f"3. analysis of a 200 s Case III bag ({run.summary['steps']} steps, "
          f"{count_messages(bag):,} messages, {size / 1e6:.1f} MB):")
    print(f"   analyze() {best:.3f} s; unicycle-analyze --json as a process {min(walls):.3f} s "
          f"(target < {TARGET_ANALYSIS:g} s)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rates", default="10000,15000,20000,25000,30000")
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--depth", type=int, default=1000, help="the recorder's depth parameter")
    parser.add_argument("--skip-recorder", action="store_true")
    args = parser.parse_args()
    print(f"bench_bag: {platform.python_implementation()} {platform.python_version()}, {os.cpu_count()} CPUs, "
          f"load average {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    with tempfile.TemporaryDirectory(prefix="bench_bag_") as tmp:
        workdir = Path(tmp)
        if not args.skip_recorder:
            bench_recorder([float(r) for r in args.rates.split(",")], args.seconds, args.repeat, workdir, args.depth)
        bench_writer(args.repeat, workdir)
        bench_analysis(args.repeat, workdir)
    print(f"   load average after: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    from unicycle_control.tools.isolation import reserved_domain

    with reserved_domain(os.environ):  # a domain of its own, as the tests and unicycle-run reserve theirs
        status = main()
    sys.exit(status)
