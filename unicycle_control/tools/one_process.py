"""Lockstep: the step chain of a run (reference, controllers, plant) in one
process forked from ``unicycle-run``, each node still its own rclpy node on
its own topics (:mod:`unicycle_control.nodes.container`).

A lockstep step is a chain of hops (state -> controller -> compensator ->
plant): in one process on one executor each hop is a delivery inside one DDS
participant, not a trip through the loopback and a context switch. Real time
keeps a process per node, as on a robot; the recorder and the observers (the
view, the Foxglove server) stay processes of their own in both modes, so
that their work does not take the chain's interpreter lock.

The chain's process writes one log, ``CHAIN.log`` in the run's directory;
each of its nodes' ``<node>.log`` is a link to it (every line names its
node). A stop signal, a stuck node's SIGKILL and the kernel's SIGTERM at the
launcher's death reach the process, so all its nodes together.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from ..graph import NodeSpec, graph_nodes
from .processes import Child, fork_node

#: The name of the chain's process: its log, and what ``unicycle-run`` calls it.
CHAIN = "lockstep_nodes"


def chain_specs(specs: list[NodeSpec], case: int) -> list[NodeSpec]:
    """The nodes of ``specs`` (a run's, in start order) that make its step chain: the graph's nodes of ``case``."""
    chain = {spec.executable for spec in graph_nodes(case)}
    return [spec for spec in specs if spec.executable in chain]


def container_command(specs: list[NodeSpec], params_file: Path) -> list[str]:
    """The command line of the container running ``specs`` (in start order):
    each node's remappings in rcl's node-specific form (``NODE:FROM:=TO``),
    one parameters file for all."""
    cmd = [sys.executable, "-m", "unicycle_control.nodes.container", *(s.executable for s in specs),
           "--ros-args", "--params-file", str(params_file)]
    for spec in specs:
        cmd += [arg for src, dst in spec.remappings for arg in ("-r", f"{spec.name}:{src}:={dst}")]
    return cmd


def fork_chain(specs: list[NodeSpec], params_file: Path, env: dict[str, str], run_dir: Path) -> list[Child]:
    """Fork the container of ``specs`` (:func:`~.processes.fork_node`), its
    output to ``run_dir/CHAIN.log`` and each node's log a link to that; one
    Child per node, all with the one process. Raises OSError."""
    log = run_dir / f"{CHAIN}.log"
    links = [run_dir / f"{spec.name}.log" for spec in specs]
    for link in links:
        if link.is_symlink() or link.exists():
            link.unlink()
        os.symlink(log.name, link)
    proc = fork_node("container", container_command(specs, params_file)[3:], env, log)
    shared = tuple(spec.name for spec in specs)
    return [Child(spec, proc, link, shared) for spec, link in zip(specs, links)]


def processes(children: list[Child]) -> list[Child]:
    """One Child per process of ``children``, the first of each in their order."""
    first: dict[int, Child] = {}
    for c in children:
        first.setdefault(id(c.proc), c)
    return list(first.values())
