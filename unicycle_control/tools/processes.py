"""The node processes of a run: started as fresh interpreters or forked
from the launcher (lockstep: the modules imported once for all nodes), each
in a session of its own that the kernel stops when the launcher dies, and
stopped with SIGINT, then SIGKILL after a timeout with a warning that says
where the node was stuck."""
from __future__ import annotations

import ctypes
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import params as P
from ..graph import NodeSpec

STOP_TIMEOUT = 10.0  # [s] after SIGINT, before SIGKILL
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

def node_command(spec: NodeSpec, params_file: Path, extra: dict[str, Any] | None = None) -> list[str]:
    cmd = [sys.executable, "-m", f"unicycle_control.nodes.{spec.executable}", "--ros-args",
           "--params-file", str(params_file)]
    for src, dst in spec.remappings:
        cmd += ["-r", f"{src}:={dst}"]
    for name, value in (extra or {}).items():
        cmd += ["-p", f"{name}:={P.yaml_value(value)}"]
    return cmd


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


_PR_SET_PDEATHSIG = 1
_prctl = ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith("linux") else None


def die_with_parent(parent: int):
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
    """One node of a run: its spec, its process and its log. ``shared``: the
    nodes of the process when it runs several (the lockstep chain), each a
    Child with the same ``proc``."""

    spec: NodeSpec
    proc: subprocess.Popen | ForkedNode
    log: Path
    shared: tuple[str, ...] = ()

    @property
    def what(self) -> str:
        """The node, or the process of the nodes it shares, as a message names it."""
        return f"the process of {', '.join(self.shared)}" if self.shared else self.spec.name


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


def fork_node(executable: str, argv: list[str], env: dict[str, str], log: Path) -> ForkedNode:
    """Start ``unicycle_control.nodes.<executable>`` (a node, or the
    container of several) as a fork of this process, its modules imported here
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

    module = importlib.import_module(f"unicycle_control.nodes.{executable}")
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
        preexec = die_with_parent(parent)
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
        print(f"unicycle-run: warning: {c.what} was still running {timeout:g} s after SIGINT and was killed"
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


def log_tail(path: Path, lines: int = 3) -> str:
    try:
        text = path.read_text().strip().splitlines()
    except OSError:
        return "(no log)"
    return " | ".join(text[-lines:]) if text else "(empty log)"

