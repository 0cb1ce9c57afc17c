"""Live node processes and a probe node in the test process.

Every child inherits os.environ (the ROS wheels re-exec Python with their
library path; a cleaned environment breaks rclpy), including the session's
ROS_DOMAIN_ID and discovery range from conftest.py. Waits are on conditions
with timeouts, never fixed sleeps.
"""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator

from .procs import ROOT, wait_for  # noqa: F401 (re-exported for the tests)

STOP_TIMEOUT = 15.0  # [s] after SIGINT, before SIGKILL


def param_args(params: dict[str, Any]) -> list[str]:
    """``-p name:=value`` ROS arguments (floats written as floats)."""
    from unicycle_control import params as P

    out: list[str] = []
    for name, value in params.items():
        out += ["-p", f"{name}:={P.yaml_value(value)}"]
    return out


class NodeProcess:
    """One node executable as a process (``python -m unicycle_control.nodes.X``),
    its output in a log file."""

    def __init__(self, executable: str, log: Path, params: dict[str, Any] | None = None,
                 remap: Iterable[tuple[str, str]] = (), prefix: list[str] | None = None,
                 env: dict[str, str] | None = None, name: str | None = None) -> None:
        cmd = list(prefix or []) + [sys.executable, "-m", f"unicycle_control.nodes.{executable}", "--ros-args"]
        if name:
            cmd += ["-r", f"__node:={name}"]
        for src, dst in remap:
            cmd += ["-r", f"{src}:={dst}"]
        cmd += param_args(params or {})
        self.log = log
        self._fh = open(log, "w")
        self.proc = subprocess.Popen(cmd, cwd=ROOT, env=dict(os.environ if env is None else env), stdout=self._fh,
                                     stderr=subprocess.STDOUT, start_new_session=True)

    def text(self) -> str:
        if not self._fh.closed:
            self._fh.flush()
        return self.log.read_text()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout: float = STOP_TIMEOUT) -> int:
        """SIGINT, then SIGKILL of its process group after ``timeout``; the exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._fh.close()
        return self.proc.returncode


class Recorder:
    """Messages of one topic with their arrival time (time.monotonic)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.items: list[tuple[float, Any]] = []

    def __call__(self, msg) -> None:
        with self.lock:
            self.items.append((time.monotonic(), msg))

    def __len__(self) -> int:
        with self.lock:
            return len(self.items)

    def since(self, t: float) -> list[Any]:
        with self.lock:
            return [m for (ta, m) in self.items if ta >= t]

    def timed_since(self, t: float) -> list[tuple[float, Any]]:
        with self.lock:
            return [(ta, m) for (ta, m) in self.items if ta >= t]

    def last(self):
        with self.lock:
            return self.items[-1][1] if self.items else None


def new_context():
    """An rclpy Context of its own (not the process's default one), initialised."""
    import rclpy

    context = rclpy.Context()
    rclpy.init(context=context)
    return context


@contextlib.contextmanager
def own_context() -> Iterator[Any]:
    """:func:`new_context`, shut down on exit (the ``rclpy_context`` fixture)."""
    import rclpy

    context = new_context()
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@contextlib.contextmanager
def context_node(name: str) -> Iterator[Any]:
    """An rclpy node in its own Context, not spun (the test calls into it or
    asks the graph through it); destroyed and the Context shut down on exit."""
    import rclpy

    with own_context() as context:
        node = rclpy.create_node(name, context=context)
        try:
            yield node
        finally:
            node.destroy_node()


class Probe:
    """An rclpy node in the test process, spun by its own executor thread."""

    def __init__(self, name: str = "test_probe") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = new_context()
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        try:
            while self.context.ok():
                self.executor.spin_once(timeout_sec=0.05)
        except (ExternalShutdownException, Exception):  # context shut down under us
            pass

    def record(self, msg_type, topic: str, qos) -> Recorder:
        rec = Recorder()
        self.node.create_subscription(msg_type, topic, rec, qos)
        return rec

    def call(self, client, request, timeout: float = 10.0):
        """A service call from the test thread (the executor thread completes it)."""
        wait_for(client.service_is_ready, timeout, f"service {client.srv_name}")
        future = client.call_async(request)
        wait_for(future.done, timeout, f"the answer of {client.srv_name}")
        return future.result()

    def close(self) -> None:
        import rclpy

        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)


def probe_fixture(name: str, scope: str = "function"):
    """A pytest fixture ``probe``: a :class:`Probe` node called ``name``, one
    per test (or per module: ``scope="module"``), closed at teardown. A test
    module takes it with ``probe = probe_fixture("..._probe")``."""
    import pytest

    @pytest.fixture(scope=scope, name="probe")
    def probe():
        p = Probe(name)
        yield p
        p.close()

    return probe


class Ticker:
    """Calls ``fn`` every ``period`` s on its own thread until stopped (a
    fake base publishing odometry)."""

    def __init__(self, period: float, fn: Callable[[], None]) -> None:
        self._period, self._fn = period, fn
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                self._fn()
            except Exception:  # context going down at the end of a test
                return
            next_t += self._period
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
