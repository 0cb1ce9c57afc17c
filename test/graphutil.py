"""Helpers for tests that start real node processes (no mocks of rclpy).

Every child inherits os.environ (the ROS wheels re-exec Python with their
library path set; a cleaned environment cannot import rclpy), including the
session's ROS_DOMAIN_ID and ROS_AUTOMATIC_DISCOVERY_RANGE from conftest.py.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from helpers.procs import ROOT


def start_node(executable: str, *ros_args: str, log: Path | None = None) -> subprocess.Popen:
    """Start ``unicycle_control.nodes.<executable>`` as a process."""
    cmd = [sys.executable, "-m", f"unicycle_control.nodes.{executable}"]
    if ros_args:
        cmd += ["--ros-args", *ros_args]
    out = open(log, "w") if log else subprocess.PIPE
    return subprocess.Popen(cmd, cwd=ROOT, env=os.environ.copy(), stdout=out, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def stop(proc: subprocess.Popen, timeout: float = 15.0) -> int:
    """SIGINT, then SIGKILL of the process group after ``timeout``; the exit status."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            return proc.wait(timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            raise AssertionError(f"{proc.args} ignored SIGINT for {timeout:g} s")
    return proc.returncode


def run_tool(tool: str, *args: str | os.PathLike, timeout: float = 180.0) -> subprocess.CompletedProcess:
    """Run ``python -m unicycle_control.<tool>`` to completion (paths as arguments are written as strings)."""
    return subprocess.run([sys.executable, "-m", f"unicycle_control.{tool}", *map(str, args)], cwd=ROOT,
                          env=os.environ.copy(), capture_output=True, text=True, timeout=timeout)


def run_tools(*runs: tuple[str, ...], own_domains: bool = False,
              timeout: float = 180.0) -> list[subprocess.CompletedProcess]:
    """Run several tools at once, each ``(tool, *args)`` as :func:`run_tool`
    runs it, to completion; their results in the same order. What one waits
    for (discovery, a lockstep run's last search for foreign publishers) is
    the others' time to compute. Two runs of the graph at once need
    ``own_domains`` (each reserves a domain of its own, as unicycle-run does
    without ROS_DOMAIN_ID): a lockstep run refuses another's publishers."""
    env = os.environ.copy()
    if own_domains:
        env.pop("ROS_DOMAIN_ID", None)
    procs = [subprocess.Popen([sys.executable, "-m", f"unicycle_control.{tool}", *map(str, args)], cwd=ROOT, env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for tool, *args in runs]
    deadline = time.monotonic() + timeout
    results = []
    try:
        for proc in procs:
            out, err = proc.communicate(timeout=max(0.1, deadline - time.monotonic()))
            results.append(subprocess.CompletedProcess(proc.args, proc.returncode, out, err))
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    return results


def processes_mentioning(text: str) -> list[int]:
    """PIDs whose command line contains ``text`` (orphan check)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if text in cmdline and int(entry.name) != os.getpid():
            pids.append(int(entry.name))
    return pids


#: The indexes a graph run and its offline run must share.
INDEX_KEYS = ("iae", "ise", "itae", "itse", "energy", "iae_before_adaptation", "iae_after_adaptation")


def assert_same_indexes(graph: dict, offline: dict, rel: float = 1e-9, keys: tuple[str, ...] = INDEX_KEYS) -> None:
    """A graph run's indexes (its --json) equal its offline run's to ``rel``, theta_hat_final too."""
    import pytest

    for key in keys:
        assert graph[key] == pytest.approx(offline[key], rel=rel, abs=1e-12), key
    assert graph["theta_hat_final"] == pytest.approx(offline["theta_hat_final"], rel=rel, abs=1e-12)


#: [ns] the step of the graph tests' runs (Case I-III: 0.1 s).
PERIOD_NS = 100_000_000


def missing_steps(bag: Path, steps: int) -> dict[str, list[int]]:
    """Per topic, the steps of the run missing from the bag: the states
    0..N (``/clock``, ``/odom``, ``/ground_truth``), the references and
    commands of the steps 0..N-1, and N estimates (``/theta_hat`` has no
    stamp: counted)."""
    from rosbags.highlevel import AnyReader

    seen: dict[str, set[int]] = {}
    with AnyReader([bag]) as reader:
        for c, _, raw in reader.messages():
            if c.topic == "/reference_path":
                continue
            if c.topic == "/theta_hat":  # no header: counted
                seen.setdefault(c.topic, set()).add(len(seen.get(c.topic, ())))
                continue
            m = reader.deserialize(raw, c.msgtype)
            s = m.clock if c.topic == "/clock" else m.header.stamp
            seen.setdefault(c.topic, set()).add((s.sec * 1_000_000_000 + s.nanosec) // PERIOD_NS)
    want = {t: range(steps + 1) for t in ("/clock", "/odom", "/ground_truth")}
    want.update({t: range(steps) for t in ("/reference", "/cmd_vel_desired", "/cmd_vel", "/theta_hat")})
    return {t: [k for k in ks if k not in seen.get(t, set())] for t, ks in want.items()
            if any(k not in seen.get(t, set()) for k in ks)}
