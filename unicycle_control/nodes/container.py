"""Several of the package's nodes in one process, on one rclpy context and
one executor: what ``unicycle-run`` runs the lockstep step chain in.

    python -m unicycle_control.nodes.container reference_trajectory robot_sim \\
        --ros-args --params-file params.yaml -r robot_sim:odom:=odom_sim

The arguments before ``--ros-args`` name the nodes (their executables), in
start order; the ROS arguments are one command line for all of them, so a
remapping meant for one node names it (``NODE:FROM:=TO``, rcl's node-specific
form) and each node takes its own section of the parameters files. Each node
is the same rclpy node as its own executable runs (the same class, topics,
parameters and checks); together they are one DDS participant, so a message
between two of them is delivered inside the process. A lockstep step is a
chain of callbacks (the plant's state, the controllers' answers, the plant's
next step): on one executor in one process it costs no inter-process hop and
no context switch, where a process per node pays both at each hop.

SIGINT or SIGTERM stops them all (:func:`~.common.run_nodes`: the node made
last stops first, each acknowledged by its subscribers before any is
destroyed); SIGUSR1 writes the stacks to stderr, as each node's own process
does. Exit status: 2 for a configuration a node refuses (its line names it).
"""
from __future__ import annotations

import importlib
import sys
from typing import Callable

from .common import ParameterizedNode, run_nodes

PROG = "container"


def node_class(executable: str) -> Callable[[], ParameterizedNode]:
    """The node class of ``unicycle_control.nodes.<executable>``: the one it
    defines whose parameter table is its own (``TABLE == executable``)."""
    module = importlib.import_module(f"{__package__}.{executable}")
    for value in vars(module).values():
        if (isinstance(value, type) and issubclass(value, ParameterizedNode) and value.__module__ == module.__name__
                and value.TABLE == executable):
            return value
    raise LookupError(f"unicycle_control.nodes.{executable} defines no node with the table {executable!r}")


def main(args: list[str] | None = None) -> int:
    argv = sys.argv if args is None else args
    ros = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    executables = argv[1:ros]
    if not executables:
        print(f"{PROG}: error: name the nodes to run (e.g. {PROG} reference_trajectory robot_sim --ros-args ...)",
              file=sys.stderr)
        return 2
    try:
        factories = {name: node_class(name) for name in executables}
    except (ImportError, LookupError) as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    return run_nodes(factories, args, PROG)


if __name__ == "__main__":
    raise SystemExit(main())
