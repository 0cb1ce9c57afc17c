"""The node graph of one experiment, defined once for both launchers:
``unicycle-run`` (pip world) and ``launch/tracking.launch.py`` (ROS world)
import it, so the two start the same nodes with the same remappings."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Collection, Sequence, TypeVar

from . import params as P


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


#: The topics of a run, named as the nodes name them (relative; ``clock`` is
#: ``/clock``) -> message type, in the order each step publishes them.
#: What the analysis reads, the monitor watches and the offline bag writes
#: (``reference_path``, the path shown, is not among them).
TOPIC_TYPES = {
    "clock": "rosgraph_msgs/msg/Clock",
    "ground_truth": "nav_msgs/msg/Odometry",
    "odom": "nav_msgs/msg/Odometry",
    "reference": "trajectory_msgs/msg/MultiDOFJointTrajectory",
    "cmd_vel_desired": "geometry_msgs/msg/TwistStamped",
    "cmd_vel": "geometry_msgs/msg/TwistStamped",
    "theta_hat": "std_msgs/msg/Float64MultiArray",
}

#: What each node of the graph publishes of :data:`TOPIC_TYPES`, by its own (unremapped) names.
PUBLISHES = {
    "reference_trajectory": ("reference",),
    "kinematic_controller": ("cmd_vel",),
    "dynamic_compensator": ("cmd_vel", "theta_hat"),
    "robot_sim": ("clock", "ground_truth", "odom"),
}


#: The topics of the view (nodes/view_publisher.py), named as it names them -> message type.
VIEW_TOPICS = {
    "view/markers": "visualization_msgs/msg/MarkerArray",
    "view/reference_ahead": "nav_msgs/msg/Path",
    "view/trail_truth": "nav_msgs/msg/Path",
    "view/trail_odom": "nav_msgs/msg/Path",
    "view/error": "geometry_msgs/msg/Vector3Stamped",
    "view/limits": "geometry_msgs/msg/TwistStamped",
}
VIEW_NODE = "view_publisher"


def view_recorder_topics() -> str:
    """The view's topics as the recorder's ``topics`` entries (name:type), to add to its list."""
    return "".join(f" {name}:{kind}" for name, kind in VIEW_TOPICS.items())

#: The node that serves a run over the Foxglove WebSocket protocol (nodes/foxglove_server.py).
LIVE_NODE = "foxglove_server"
#: The run's topics it subscribes by default (besides the view's and the latched reference_path).
LIVE_TOPICS = ("odom", "ground_truth", "cmd_vel_desired", "cmd_vel", "theta_hat")


def topic_publishers(case: int) -> dict[str, str]:
    """The node publishing each topic of a run of ``case`` (the names after
    the remappings of :func:`graph_nodes`), in the order of :data:`TOPIC_TYPES`."""
    out = {}
    for spec in graph_nodes(case):
        remap = dict(spec.remappings)
        out.update({remap.get(topic, topic): spec.name for topic in PUBLISHES[spec.executable]})
    return {name: out[name] for name in TOPIC_TYPES if name in out}


def run_topics(case: int) -> dict[str, str]:
    """Name -> type of the topics a run of ``case`` has (Case I and II: no
    compensator's ``cmd_vel_desired`` and ``theta_hat``), in publishing order."""
    return {name: TOPIC_TYPES[name] for name in topic_publishers(case)}


def odom_subscribers(case: int) -> int:
    """How many graph nodes subscribe ``odom`` (robot_sim waits for them)."""
    return 2 if case == 3 else 1


# The plant logs PLANT_STARTED when its start gate opens (step 0 goes out),
# PLANT_FINISHED once the last step of a lockstep run is done; the reference
# logs TRAJECTORY_ENDED at the end of its duration (real time).
PLANT_STARTED = "): starting step 0"
PLANT_FINISHED = "experiment finished at t = "
TRAJECTORY_ENDED = "trajectory ended at t = "


def gated_node(*, realtime: bool) -> str:
    """The node started last: in real time the reference, once the plant
    runs (its t = 0 the robot's start); in lockstep the clock (robot_sim),
    though there each node gates its own output and the order is free."""
    return "reference_trajectory" if realtime else "robot_sim"


def start_order(case: int, *, realtime: bool, recorder: bool, view: bool = False,
                live: bool = False) -> list[NodeSpec]:
    """Every node of the run in start order: the recorder first (last down),
    then the observers (the Foxglove server, the view), the node of
    :func:`gated_node` last."""
    nodes = graph_nodes(case)
    last = gated_node(realtime=realtime)
    nodes = [n for n in nodes if n.executable != last] + [n for n in nodes if n.executable == last]
    observers = [NodeSpec(LIVE_NODE)] * live + [NodeSpec(VIEW_NODE)] * view
    return ([NodeSpec("bag_recorder")] if recorder else []) + observers + nodes


_T = TypeVar("_T")


def stop_order(started: Sequence[_T]) -> list[_T]:
    """The order a run's nodes are stopped in, given their start order
    (:func:`start_order`): the reverse, the recorder (started first) last, so
    that it takes everything the others sent.

    Both launchers stop the nodes one at a time, each gone before the next
    is told: nodes/middleware.py, item 1 (a Fast DDS teardown livelock)."""
    return list(reversed(started))


#: The node of unicycle-run's own process (its monitor): it subscribes what the analysis reads.
MONITOR_NODE = "unicycle_run_monitor"


def run_node_names(case: int, *, recorder: bool, monitor: bool, view: bool = False, live: bool = False) -> str:
    """``run_nodes`` of a run: every node that may subscribe its topics."""
    names = ([n.name for n in graph_nodes(case)] + ["bag_recorder"] * recorder + [MONITOR_NODE] * monitor
             + [VIEW_NODE] * view + [LIVE_NODE] * live)
    return " ".join(names)


def clock_subscribers(params: dict[str, dict[str, Any]], case: int, *, recorder: bool) -> int:
    """Subscriptions of ``/clock`` in a lockstep run: one per node with
    ``use_sim_time`` (its time source), the reference's own (it answers each
    clock) and the recorder's (it records /clock)."""
    nodes = [n.name for n in graph_nodes(case)] + ["bag_recorder"] * recorder
    return sum(bool(params.get(n, {}).get("use_sim_time")) for n in nodes) + 1 + recorder


def run_parameters(params: dict[str, dict[str, Any]], case: int, *, realtime: bool, recorder: bool,
                   monitor: Collection[str], view: bool = False, live: bool = False) -> dict[str, dict[str, Any]]:
    """Set, in place, what a run of the graph needs on top of the user's
    parameters: the time mode of every node, and the start gates of its
    publishers (nodes/gate.py): how many subscribers each must have matched
    on its own side before it sends anything, and the names of the run's
    nodes (a subscriber of any other node does not open a gate). The plant's
    step 0 waits for its subscribers, in lockstep the reference and the
    controllers hold their answers until theirs listen, so that nothing of
    the run is sent before everyone listens and no launcher needs a gate of
    its own. ``monitor``: the topics (names without '/') a launcher's own
    node subscribes (unicycle-run's, :data:`MONITOR_NODE`; none: no such
    node); the recorder subscribes them all. ``view``: the view publisher
    (:data:`VIEW_NODE`) runs too, a subscriber of ``ground_truth``, ``odom``
    and ``reference`` whose views wait for the recorder (it records them).
    ``live``: the Foxglove server (:data:`LIVE_NODE`) runs too, a subscriber
    of :data:`LIVE_TOPICS` and of the view's topics, counted like the
    recorder (with its ``wait_for_client`` the run waits for a client)."""
    P.set_lockstep(params, not realtime)

    def observers(topic: str) -> int:
        """The subscribers of ``topic`` beyond the graph's own: the recorder, the monitor."""
        return (recorder + (topic in monitor) + (view and topic in ("odom", "ground_truth", "reference"))
                + (live and topic in LIVE_TOPICS))

    sim = params["robot_sim"]
    sim["wait_for_subscribers"] = odom_subscribers(case) + observers("odom")
    sim["wait_for_truth_subscribers"] = observers("ground_truth")
    params["reference_trajectory"]["wait_for_subscribers"] = 1 + observers("reference")
    names = run_node_names(case, recorder=recorder, monitor=bool(monitor), view=view, live=live)
    for node in [n.name for n in graph_nodes(case)] + [VIEW_NODE] * view:
        params[node]["run_nodes"] = names
    if view:
        v = params[VIEW_NODE]
        v["wait_for_subscribers"] = int(recorder) + int(live)
        v["a"] = sim["a"]
        v["frame_id"], v["base_frame_id"] = sim["odom_frame_id"], sim["base_frame_id"]
        v["u_max"], v["w_max"] = sim["u_max"], sim["w_max"]
    if recorder:
        # Lockstep: log each message at its step time (receive times on sim
        # time lag a few steps behind).
        params["bag_recorder"]["log_time"] = "receive" if realtime else "header"
    # cmd_vel (Case III: cmd_vel_desired): the plant or the compensator, and the observers.
    params["kinematic_controller"]["wait_for_subscribers"] = 1 + observers("cmd_vel_desired" if case == 3 else "cmd_vel")
    if case == 3:
        params["dynamic_compensator"]["wait_for_subscribers"] = 1 + observers("cmd_vel")
        params["dynamic_compensator"]["wait_for_theta_subscribers"] = observers("theta_hat")
    if realtime:
        sim["duration"] = 0.0  # runs until stopped: the launcher ends the experiment
    else:
        sim["wait_for_clock_subscribers"] = clock_subscribers(params, case, recorder=recorder)
    return params


def robot_nodes(*, compensator: bool, odom: str = "odom", cmd_vel: str = "cmd_vel") -> list[NodeSpec]:
    """The nodes that drive a real base: the graph of Case III (with the
    compensator) or of Case I/II (the kinematic controller alone) without
    the plant, their ``odom`` and final ``cmd_vel`` remapped to the base's
    topics (the controller's output stays ``cmd_vel_desired`` in front of the
    compensator)."""
    out = []
    for spec in graph_nodes(3 if compensator else 1):
        if spec.executable == "robot_sim":
            continue
        remaps = dict(spec.remappings)
        if spec.executable != "reference_trajectory":
            remaps.setdefault("cmd_vel", cmd_vel)
            remaps["odom"] = odom
        out.append(NodeSpec(spec.executable, tuple((k, v) for k, v in remaps.items() if k != v)))
    return out
