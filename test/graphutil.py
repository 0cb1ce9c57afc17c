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

