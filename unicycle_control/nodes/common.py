"""What every node of the package shares: parameters declared from the table
in :mod:`unicycle_control.params` (with descriptors, validated on every set),
QoS profiles, and the Jazzy-style ``main()`` with clean SIGINT/SIGTERM
shutdown and one-line errors for a bad configuration."""
from __future__ import annotations

import faulthandler
import functools
import io
import os
import signal
import sys
import time
from typing import Any, Callable, Sequence

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from .. import params as P
from .middleware import SIGNAL_POLL, release_executor  # noqa: F401 -- SIGNAL_POLL: the nodes take it from here

#: On this signal a node writes the Python stack of each of its threads to stderr (its log):
#: a launcher about to kill a node that did not stop asks it where it is stuck.
STACK_SIGNAL = signal.SIGUSR1
#: [s] at shutdown, the longest wait (all publishers together) for reliable subscribers to acknowledge
#: what the node published (deliver_published)
DELIVERY_TIMEOUT = 1.0

#: Lockstep and internal topics: nothing may be lost.
RELIABLE_DEEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
#: Latched (transient local) topics such as the reference path.
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class ConfigError(Exception):
    """The node cannot start with its configuration (message is one line)."""


def descriptor(spec: P.ParamSpec, read_only: bool = False) -> ParameterDescriptor:
    desc = spec.description + (f" [{spec.unit}]" if spec.unit else "")
    if spec.choices:
        desc += f" One of: {', '.join(spec.choices)}."
    d = ParameterDescriptor(description=desc, read_only=read_only)
    kind = spec.type_name
    if kind == "double" and spec.min is not None and spec.max is not None:
        d.floating_point_range = [FloatingPointRange(from_value=float(spec.min), to_value=float(spec.max), step=0.0)]
    elif kind == "integer" and spec.min is not None and spec.max is not None:
        d.integer_range = [IntegerRange(from_value=int(spec.min), to_value=int(spec.max), step=0)]
    elif kind == "double[]":
        # A YAML or command-line [1, 2] is an integer array: accepted (the table's check converts it
        # and refuses anything but numbers), so rclpy's own type check is off for arrays.
        d.dynamic_typing = True
    return d


class ParameterizedNode(Node):
    """A node whose parameters are its entry of :data:`params.NODE_PARAMS`.

    Subclasses set ``TABLE`` (the node's key in the table) and ``READ_ONLY``
    (names that cannot change at runtime), read ``self.p`` (a dict of the
    current values) and override :meth:`on_parameters` to rebuild what
    depends on them. Values are validated against the table at start-up and
    in the set-parameters callback: an invalid value is refused with the
    reason and the old value kept.
    """

    TABLE = ""
    READ_ONLY: frozenset[str] = frozenset()

    def __init__(self, node_name: str | None = None, **kwargs: Any) -> None:
        super().__init__(node_name or self.TABLE, **kwargs)
        table = P.NODE_PARAMS[self.TABLE]
        overrides = dict(getattr(self, "_parameter_overrides", {}) or {})
        known = {s.name for s in table}
        unknown = sorted(n for n in own_parameter_names(sys.argv, self.get_name(), self.get_namespace())
                         if n not in known and n not in P.ROS_BUILTIN and not n.startswith("qos_overrides."))
        if unknown:
            raise ConfigError(f"unknown parameter {unknown[0]!r} for node {self.get_name()!r} "
                              f"(known: {', '.join(sorted(s.name for s in table))})")
        self.p: dict[str, Any] = {}
        for spec in table:
            if spec.name in overrides:
                try:
                    value = spec.check(_plain(overrides[spec.name].value))
                except P.ParamError as exc:
                    raise ConfigError(str(exc)) from None
            else:
                value = spec.default
            try:  # the checked value, converted (e.g. [1, 2] -> [1.0, 2.0]), rather than rclpy's raw override
                self.declare_parameter(spec.name, value, descriptor(spec, spec.name in self.READ_ONLY),
                                       ignore_override=True)
            except Exception as exc:  # rclpy's own range checks
                raise ConfigError(f"parameter {spec.name!r}: {_one_line(exc).rsplit(':', 1)[0]}") from None
            self.p[spec.name] = value
        self._check_all(self.p)
        self.add_on_set_parameters_callback(self._validate)
        self.add_post_set_parameters_callback(self._apply)

    # -- parameter handling ---------------------------------------------------
    def check_parameters(self, values: dict[str, Any]) -> None:
        """Cross-parameter checks of a subclass; raise ParamError to refuse."""

    def _check_all(self, values: dict[str, Any]) -> None:
        try:
            self.check_parameters(values)
        except (P.ParamError, ValueError) as exc:
            raise ConfigError(str(exc)) from None

    def _validate(self, parameters: list[Parameter]) -> SetParametersResult:
        table = {s.name: s for s in P.NODE_PARAMS[self.TABLE]}
        candidate = dict(self.p)
        for param in parameters:
            spec = table.get(param.name)
            if spec is None:
                continue  # not ours (use_sim_time, ...): let rclpy handle it
            try:
                candidate[param.name] = spec.check(_plain(param.value))
            except P.ParamError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
        try:
            self.check_parameters(candidate)
        except (P.ParamError, ValueError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply(self, parameters: list[Parameter]) -> None:
        table = {s.name: s for s in P.NODE_PARAMS[self.TABLE]}
        changed = []
        for param in parameters:
            if param.name in table:
                self.p[param.name] = table[param.name].check(_plain(param.value))
                changed.append(param.name)
        if changed:
            self.on_parameters(changed)

    def on_parameters(self, changed: list[str]) -> None:
        """Called after valid parameters were set (names in ``changed``)."""

    def on_shutdown(self) -> int | None:
        """Called once before the node is destroyed (e.g. publish a zero
        command); a non-None result is the process's exit status."""


def announce_lockstep(node: Node, waits_for: str) -> None:
    """The start-up line of a node in lockstep: what it waits for, and how a
    real base gets real time (a node that silently waits for simulated time
    looks broken)."""
    node.get_logger().info(f"lockstep: waiting for {waits_for}; for a real base set lockstep:=false")


def _plain(value: Any) -> Any:
    """rclpy gives arrays as array.array or numpy; the table checks lists."""
    if isinstance(value, (str, bytes, bool, int, float)) or value is None:
        return value
    try:
        return [v for v in value]
    except TypeError:
        return value


def make_executor(context=None):
    """The executor every node spins: rclpy's C++ EventsExecutor (about 1.6x
    the message rate of the Python SingleThreadedExecutor here), or the
    SingleThreadedExecutor when UNICYCLE_EXECUTOR=single or the events
    executor is not available."""
    if os.environ.get("UNICYCLE_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor

            return EventsExecutor(context=context)
        except ImportError:
            pass
    return SingleThreadedExecutor(context=context)


class _StopRequest:
    """Set by SIGINT/SIGTERM; the spin loop checks it between waits. (An
    exception raised from a signal handler would land inside whatever
    callback runs, and the events executor swallows callback exceptions.)"""

    signum: int | None = None

    @classmethod
    def handler(cls, signum, frame):  # noqa: ARG003
        cls.signum = signum


def spin_until_stopped(nodes: ParameterizedNode | Sequence[ParameterizedNode], stopping: Callable[[], bool]) -> int:
    """The default body of :func:`run`: spin the node (or the nodes, all on
    one executor) until SIGINT/SIGTERM.

    spin_once with a timeout, not spin(): the wait must return now and then
    so that the Python signal handlers can run while the context is still
    valid (on_shutdown publishes a stop)."""
    executor = make_executor()
    for node in [nodes] if isinstance(nodes, Node) else nodes:
        executor.add_node(node)
    while rclpy.ok() and not stopping():
        executor.spin_once(timeout_sec=SIGNAL_POLL)
    return 0


def run(factory: Callable[[], ParameterizedNode], args: list[str] | None = None, prog: str | None = None,
        body: Callable[[ParameterizedNode, Callable[[], bool]], int | None] | None = None) -> int:
    """Jazzy-style main: init, run the node, clean shutdown on SIGINT/SIGTERM.

    ``body(node, stopping)`` runs the node (default :func:`spin_until_stopped`)
    and may return an exit status; ``stopping()`` turns true on SIGINT or
    SIGTERM (the handlers only set a flag: nothing is cut in half). Then, in
    every case, ``node.on_shutdown()`` (a non-None result is the exit status
    unless one was set), destroy, try_shutdown. A bad configuration ends with
    one line on stderr and exit status 2.
    """
    prog = prog or (sys.argv[0].rsplit("/", 1)[-1] if sys.argv else "node")
    return run_nodes({prog: factory}, args, prog, body)


def run_nodes(factories: dict[str, Callable[[], ParameterizedNode]], args: list[str] | None = None,
              prog: str = "nodes", body: Callable[[Any, Callable[[], bool]], int | None] | None = None) -> int:
    """:func:`run` for one or several nodes in this process, on one context:
    ``factories`` maps each node's name (for its error lines) to what makes
    it, in start order; ``prog`` names the process in its own error lines.
    ``body`` gets the node (one factory) or the list of nodes; by default
    they all spin on one executor. At the stop each node, the last made
    first, publishes its stop and waits for its subscribers' acknowledgements
    (on_shutdown, :func:`deliver_published`), then the executor lets go of
    them and they are destroyed."""
    _StopRequest.signum = None
    signal.signal(signal.SIGINT, _StopRequest.handler)
    signal.signal(signal.SIGTERM, _StopRequest.handler)
    try:
        faulthandler.register(STACK_SIGNAL, all_threads=True)
    except (AttributeError, ValueError, OSError, io.UnsupportedOperation):
        pass  # stderr is not a file (an embedding host, a captured stream): no stacks on STACK_SIGNAL
    try:
        params_files(sys.argv if args is None else args)
    except ConfigError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # e.g. a params file rcl cannot parse
        print(f"{prog}: error: cannot initialise ROS: {_one_line(exc)}", file=sys.stderr)
        return 2
    nodes: list[ParameterizedNode] = []
    status = 0
    name = prog
    try:
        for name, factory in factories.items():
            if _StopRequest.signum is not None:
                break
            nodes.append(factory())
        if len(nodes) == len(factories):
            status = (body or spin_until_stopped)(nodes[0] if len(nodes) == 1 else nodes,
                                                  lambda: _StopRequest.signum is not None) or 0
    except ConfigError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        status = 2 if len(nodes) < len(factories) else 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        for node in reversed(nodes):
            try:
                code = node.on_shutdown()
            except Exception as exc:  # shutting down anyway: report, don't mask
                who = prog if len(factories) == 1 else node.get_name()
                print(f"{who}: warning: during shutdown: {_one_line(exc)}", file=sys.stderr)
                code = None
            if code is not None and status == 0:
                status = code
            deliver_published(node)
        for node in reversed(nodes):
            release_executor(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def deliver_published(node: Node, timeout: float = DELIVERY_TIMEOUT) -> None:
    """Before the node's writers go: wait (at most ``timeout`` in all) until
    every reliable subscriber has acknowledged what was published. A writer
    destroyed earlier drops the samples a lagging reader (a recorder under
    load) has not received yet; in lockstep the plant stops before the
    recorder. (How long an acknowledgement takes: middleware, item 2.)"""
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout
    for publisher in list(node.publishers):
        left = deadline - time.monotonic()
        if left <= 0.0:
            return
        try:
            publisher.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9)))
        except Exception:  # best-effort publisher or context going down: nothing to wait for
            pass


def _ros_arguments(argv: list[str]) -> list[tuple[str, str]]:
    """(flag, value) of each ``-p``/``--param NAME:=VALUE`` and
    ``--params-file PATH`` among the ROS arguments of ``argv`` (after
    ``--ros-args``, up to ``--``)."""
    out: list[tuple[str, str]] = []
    in_ros_args = False
    for i, arg in enumerate(argv):
        if arg == "--ros-args":
            in_ros_args = True
        elif arg == "--":
            in_ros_args = False
        elif in_ros_args and i + 1 < len(argv) and (
                arg == "--params-file" or (arg in ("-p", "--param") and ":=" in argv[i + 1])):
            out.append((arg, argv[i + 1]))
    return out


@functools.lru_cache(maxsize=16)
def _params_yaml(path: str, version: tuple[int, int] | None) -> dict:
    """params.read_params_yaml of ``path``, read once per ``version`` (size,
    modification time) of the file; raises ConfigError (one line)."""
    try:
        return P.read_params_yaml(path)
    except P.ParamError as exc:
        raise ConfigError(str(exc)) from None


def params_files(argv: list[str]) -> list[dict]:
    """The sections of each ``--params-file`` of the ROS arguments, each file
    read once in the process: :func:`run` checks them before rcl parses them
    (a missing or malformed file gets one clear line; rcl's own message is
    several lines of parser internals), the node takes the names given to
    it from them (:func:`own_parameter_names`). Each call gets its own copy
    of the sections: a caller's change reaches neither the cache nor another
    caller. Raises ConfigError."""
    import copy

    files = []
    for flag, path in _ros_arguments(argv):
        if flag == "--params-file":
            try:
                st = os.stat(path)
                version = (st.st_size, st.st_mtime_ns)
            except OSError:
                version = None  # read_params_yaml says why
            files.append(copy.deepcopy(_params_yaml(path, version)))
    return files


def own_parameter_names(argv: list[str], name: str, namespace: str = "/") -> set[str]:
    """Parameter names given to this node by name: ``-p NAME:=VALUE`` and the
    sections of ``--params-file`` files that name the node. Names from ``/**``
    sections are left out: such a block serves many nodes (Nav2's among
    them), so a parameter another node owns is no mistake there."""
    full = (namespace.rstrip("/") + "/" + name).lstrip("/")
    names = {value.split(":=", 1)[0] for flag, value in _ros_arguments(argv) if flag != "--params-file"}
    for data in params_files(argv):
        for key, block in data.items():
            if str(key).lstrip("/") in (name, full) and isinstance(block, dict):
                values = block.get("ros__parameters")
                if isinstance(values, dict):
                    names.update(_flatten(values))
    return names


def params_file_of(argv: list[str], name: str, parameter: str, namespace: str = "/") -> str | None:
    """The ``--params-file`` the value of ``parameter`` for this node comes
    from (its section or ``/**``; the last of the ROS arguments that sets it,
    as rcl applies them in order), for a message that names the file; None
    when none sets it or a later ``-p`` does."""
    full = (namespace.rstrip("/") + "/" + name).lstrip("/")
    source = None
    for flag, value in _ros_arguments(argv):
        if flag != "--params-file":
            if value.split(":=", 1)[0] == parameter:
                source = None
            continue
        try:
            st = os.stat(value)
            data = _params_yaml(value, (st.st_size, st.st_mtime_ns))
        except (OSError, ConfigError):
            continue
        for key, block in data.items():
            values = block.get("ros__parameters") if isinstance(block, dict) else None
            if str(key).lstrip("/") in (name, full, "**", "*") and isinstance(values, dict) and parameter in values:
                source = value
    return source


def _flatten(values: dict, prefix: str = "") -> set[str]:
    out: set[str] = set()
    for key, value in values.items():
        if isinstance(value, dict):
            out |= _flatten(value, f"{prefix}{key}.")
        else:
            out.add(f"{prefix}{key}")
    return out


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) < 400 else text[:397] + "..."
