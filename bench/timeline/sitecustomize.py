"""Start-up timeline probe for bench/bench_startup.py (not part of the package).

Put this directory on PYTHONPATH and set UNICYCLE_TIMELINE=DIR: every Python
process of a run (the launcher and each node) then appends what it did when to
DIR/<pid>.tl, one ``<unix time [s]> <event> <detail>`` line each:

``python`` (the interpreter runs this file), ``spawn NODE PID`` (the launcher
starts a node's interpreter), ``fork PID`` (the launcher forks a node),
``imported`` (rclpy.init is called: the imports are done),
``node NAME`` (the node object exists, its endpoints created; a process of
several nodes has one each), ``matched TOPIC N``
(a publisher or subscription matched its N-th peer), ``publish TOPIC`` (a
publisher's first message), ``exit``.

Nothing of the run itself changes: creation calls are wrapped, the hot path
is not (a publisher's first publish restores the original method).
"""
from __future__ import annotations

import atexit
import importlib.abc
import importlib.machinery
import os
import sys
import time

_DIR = os.environ.get("UNICYCLE_TIMELINE")


def _log(event: str, detail: str = "") -> None:
    with open(os.path.join(_DIR, f"{os.getpid()}.tl"), "a") as fh:
        fh.write(f"{time.time():.6f} {event} {detail}\n")


def _patch_subprocess() -> None:
    import subprocess

    class Popen(subprocess.Popen):
        def __init__(self, args, *a, **kw):
            t = time.time()
            super().__init__(args, *a, **kw)
            node = next((str(x).rsplit(".", 1)[1] for x in args if str(x).startswith("unicycle_control.nodes.")), None)
            if node:
                with open(os.path.join(_DIR, f"{os.getpid()}.tl"), "a") as fh:
                    fh.write(f"{t:.6f} spawn {node} {self.pid}\n")

    subprocess.Popen = Popen


def _matched_callback(kind: str, topic: str, previous):
    def on_matched(info) -> None:
        _log("matched", f"{topic} {info.current_count}")
        if previous is not None:
            previous(info)
    return on_matched


def _patch_rclpy(rclpy) -> None:
    init = rclpy.init

    def timed_init(*a, **kw):
        _log("imported")
        return init(*a, **kw)

    rclpy.init = timed_init
    from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
    from rclpy.node import Node

    create_publisher, create_subscription = Node.create_publisher, Node.create_subscription

    def publisher(self, msg_type, topic, qos, *, event_callbacks=None, **kw):
        cbs = event_callbacks or PublisherEventCallbacks()
        cbs.matched = _matched_callback("pub", topic, cbs.matched)
        pub = create_publisher(self, msg_type, topic, qos, event_callbacks=cbs, **kw)

        def first_publish(msg, pub=pub):
            _log("publish", pub.topic_name)
            del pub.publish
            return pub.publish(msg)

        pub.publish = first_publish
        return pub

    def subscription(self, msg_type, topic, callback, qos, *, event_callbacks=None, **kw):
        cbs = event_callbacks or SubscriptionEventCallbacks()
        cbs.matched = _matched_callback("sub", topic, cbs.matched)
        return create_subscription(self, msg_type, topic, callback, qos, event_callbacks=cbs, **kw)

    Node.create_publisher, Node.create_subscription = publisher, subscription


def _timed(factory):
    def timed_factory():
        node = factory()
        _log("node", node.get_name())
        return node
    return timed_factory


def _patch_common(common) -> None:
    """A ``node NAME`` event per node made: through ``run_nodes`` (one or
    several nodes in a process), or ``run`` in a tree without it."""
    if hasattr(common, "run_nodes"):
        run_nodes = common.run_nodes

        def timed_run_nodes(factories, *a, **kw):
            return run_nodes({name: _timed(f) for name, f in factories.items()}, *a, **kw)

        common.run_nodes = timed_run_nodes
        return
    run = common.run

    def timed_run(factory, *a, **kw):
        return run(_timed(factory), *a, **kw)

    common.run = timed_run


def _patch_os() -> None:
    """Nodes forked by the launcher (processes.fork_node): ``fork PID`` in
    the launcher (the child names itself in its ``node`` event), ``exit`` in
    the child, which leaves with os._exit (past atexit)."""
    fork, _exit = os.fork, os._exit

    def timed_fork():
        t = time.time()
        pid = fork()
        if pid:
            with open(os.path.join(_DIR, f"{os.getpid()}.tl"), "a") as fh:
                fh.write(f"{t:.6f} fork {pid}\n")
        return pid

    def timed_exit(status):
        _log("exit")
        _exit(status)

    os.fork, os._exit = timed_fork, timed_exit


_PATCHES = {"rclpy": _patch_rclpy, "unicycle_control.nodes.common": _patch_common}


class _Finder(importlib.abc.MetaPathFinder):
    """Applies a patch right after its module is executed."""

    def find_spec(self, name, path, target=None):
        if name not in _PATCHES:
            return None
        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None:
            return spec
        exec_module = spec.loader.exec_module

        def patched(module):
            exec_module(module)
            _PATCHES[name](module)

        spec.loader.exec_module = patched
        return spec


if _DIR:
    _log("python", " ".join(sys.argv[:3]))
    _patch_subprocess()
    _patch_os()
    sys.meta_path.insert(0, _Finder())
    atexit.register(_log, "exit")
