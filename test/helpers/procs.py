"""Start the package's executables and the helper scripts as real processes.

Every child inherits os.environ (the ROS wheels re-exec Python with their
library path; a cleaned environment cannot import rclpy) and with it the
session's ROS_DOMAIN_ID from conftest.py. Each child leads its own process
group, so :meth:`Processes.cleanup` can end it with everything it started.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parents[2]
HELPERS = Path(__file__).resolve().parent


def wait_for(condition: Callable[[], bool], timeout: float, what: str, interval: float = 0.01) -> None:
    """Poll ``condition`` until it holds; fail naming ``what`` after ``timeout`` s."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(interval)


class Child:
    """A running process whose output lines are collected by a thread."""

    def __init__(self, cmd: list[str]) -> None:
        self.cmd = cmd
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=os.environ.copy(), stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, start_new_session=True)
        self.out: list[str] = []
        self.err: list[str] = []
        self._threads = [threading.Thread(target=self._pump, args=(self.proc.stdout, self.out), daemon=True),
                         threading.Thread(target=self._pump, args=(self.proc.stderr, self.err), daemon=True)]
        for t in self._threads:
            t.start()

    @staticmethod
    def _pump(stream, lines: list[str]) -> None:
        for line in stream:
            lines.append(line.rstrip("\n"))

    def has_line(self, prefix: str, stream: str = "out") -> bool:
        return any(line.startswith(prefix) for line in (self.out if stream == "out" else self.err))

    def wait_line(self, prefix: str, timeout: float = 20.0, stream: str = "out") -> str:
        def found() -> bool:
            if self.proc.poll() is not None and not self.has_line(prefix, stream):
                time.sleep(0.1)  # let the pump read the last lines
                if not self.has_line(prefix, stream):
                    raise AssertionError(f"{self.cmd[:4]} exited ({self.proc.returncode}) before printing {prefix!r}: "
                                         f"{self.stderr_text()[-2000:]}")
            return self.has_line(prefix, stream)

        wait_for(found, timeout, f"{prefix!r} from {' '.join(self.cmd[:4])}")
        return next(line for line in (self.out if stream == "out" else self.err) if line.startswith(prefix))

    def signal(self, signum: int) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signum)

    def wait(self, timeout: float = 20.0) -> int:
        rc = self.proc.wait(timeout)
        for t in self._threads:
            t.join(2.0)
        return rc

    def stderr_text(self) -> str:
        return "\n".join(self.err)

    def kill_group(self) -> None:
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        try:
            self.proc.wait(5.0)
        except subprocess.TimeoutExpired:
            pass


class Processes:
    """The children of one test; :meth:`cleanup` leaves none behind."""

    def __init__(self) -> None:
        self.children: list[Child] = []

    def start(self, cmd: list[str]) -> Child:
        child = Child(cmd)
        self.children.append(child)
        return child

    def node(self, executable: str, *ros_args: str) -> Child:
        cmd = [sys.executable, "-m", f"unicycle_control.nodes.{executable}"]
        return self.start(cmd + (["--ros-args", *ros_args] if ros_args else []))

    def helper(self, script: str, *args: str) -> Child:
        return self.start([sys.executable, str(HELPERS / script), *args])

    def cleanup(self) -> None:
        for child in self.children:
            if child.proc.poll() is None:
                child.signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for child in self.children:
            try:
                child.proc.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
            child.kill_group()  # whatever is left of its group
