"""The node graph of one experiment, defined once for both launchers:
``unicycle-run`` (pip world) and ``launch/tracking.launch.py`` (ROS world)
import it, so the two start the same nodes with the same remappings."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class NodeSpec:
    executable: str  # also the node's default name
    remappings: tuple[tuple[str, str], ...] = ()

    @property
    def name(self) -> str:
        return self.executable


def graph_nodes(case: int) -> list[NodeSpec]:
    """Nodes of a case, in start order (the plant last: it starts the clock).

    Case I and II: the kinematic controller drives the plant directly.
    Case III: its output is remapped to ``cmd_vel_desired``, which the dynamic
    compensator turns into the plant's ``cmd_vel``.
    """
    nodes = [NodeSpec("reference_trajectory")]
    if case == 3:
        nodes.append(NodeSpec("kinematic_controller", (("cmd_vel", "cmd_vel_desired"),)))
        nodes.append(NodeSpec("dynamic_compensator"))
    else:
        nodes.append(NodeSpec("kinematic_controller"))
    nodes.append(NodeSpec("robot_sim"))
    return nodes


def odom_subscribers(case: int) -> int:
    """How many graph nodes subscribe ``odom`` (robot_sim waits for them)."""
    return 2 if case == 3 else 1
