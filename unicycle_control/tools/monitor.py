"""unicycle-run's own node in the run's graph (:class:`Monitor`): raw
subscriptions on the analysed topics, taken without an executor while the
run goes and decoded afterwards as a bag's would be, and the graph queries
that tell a foreign publisher on the run's topics."""
from __future__ import annotations

import struct
import time
from typing import Collection

from ..graph import MONITOR_NODE, TOPIC_TYPES, run_topics, topic_publishers
from ..nodes.middleware import wait_departed

TAKE_PERIOD = 0.005  # [s] how often the monitor takes what arrived while the run waits

#: What the analysis reads, as the monitor subscribes it (name -> type): the run's topics but /clock.
WATCHED = {name: msgtype for name, msgtype in TOPIC_TYPES.items() if name != "clock"}


def monitor_topics(case: int) -> list[str]:
    """The topics the monitor subscribes: what the analysis reads
    (:data:`WATCHED`; Case I and II have no compensator's), with or without
    a recorder: the run's summary is computed from them while the nodes
    stop (:func:`.run_end.stop_while_summarizing`)."""
    return [n for n in run_topics(case) if n in WATCHED]


def _never_called(_raw: bytes) -> None:
    """The callback of the monitor's subscriptions: no executor runs it (Monitor.take)."""


_UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"  # rmw's name of an endpoint whose node is not discovered yet


def expected_publishers(case: int) -> dict[str, str]:
    """The node publishing each topic of the run ('/topic' -> node): any other publisher is foreign."""
    return {f"/{name}": node for name, node in topic_publishers(case).items()}


def _header_stamp(cdr: bytes) -> int:
    """Header stamp [ns] of a serialized message whose first field is a
    std_msgs/Header (CDR: 4-byte encapsulation, int32 sec, uint32 nanosec)."""
    sec, nanosec = struct.unpack_from("<iI" if cdr[1] == 1 else ">iI", cdr, 4)
    return sec * 1_000_000_000 + nanosec


class Monitor:
    """This process's node in the run's graph: raw subscriptions on the
    analysed topics (nothing is decoded while the run goes; the payloads go
    to :func:`~unicycle_control.analysis.bag.analyze_topics` afterwards, as a
    bag's would), which the publishers' start gates count
    (graph.run_parameters; lockstep: made just after the nodes are forked,
    and step 0 waits for them) and the graph queries of the foreign-publisher check. Its own Context;
    the waits of the run take what arrived (:meth:`spin`) in this process's main thread."""

    def __init__(self, case: int, topics: list[str]) -> None:
        import rclpy

        from ..nodes.bag_types import message_class
        from ..nodes.common import RELIABLE_DEEP

        self.case = case
        self.topics: dict[str, list[tuple[str, bytes]]] = {name: [] for name in WATCHED}
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.node = rclpy.create_node(MONITOR_NODE, context=self.context)
        # No executor: take() empties the subscriptions itself (their callback never runs).
        self.subscriptions = {name: self.node.create_subscription(message_class(WATCHED[name]), name, _never_called,
                                                                  RELIABLE_DEEP, raw=True)
                              for name in topics}
        self.t_created = time.monotonic()

    def take(self) -> None:
        """Take every payload that has arrived onto :attr:`topics` (in
        arrival order): a raw take per message, no executor and no callback
        (rclpy's events executor, spun here, cost the launcher about 0.14 ms
        more CPU a lockstep step; its Python executor on a thread of its own
        made the launcher the run's largest CPU user)."""
        for name, sub in self.subscriptions.items():
            store, msgtype, take, msg_class = self.topics[name], WATCHED[name], sub.handle.take_message, sub.msg_type
            while (item := take(msg_class, True)) is not None:
                store.append((msgtype, item[0]))

    def spin(self, seconds: float) -> None:
        """:meth:`take` every TAKE_PERIOD for ``seconds`` of wall time (the waits of the run)."""
        deadline = time.monotonic() + seconds
        while True:
            self.take()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return
            time.sleep(min(remaining, TAKE_PERIOD))

    def count(self, name: str) -> int:
        return len(self.topics[name])

    def newest_truth(self) -> int:
        truths = self.topics["ground_truth"]
        return _header_stamp(truths[-1][1]) if truths else -1

    def first_reference(self) -> int | None:
        refs = self.topics["reference"]
        return _header_stamp(refs[0][1]) if refs else None

    def foreign_publisher(self, started: set[str], final: bool = False) -> str | None:
        """The first publisher on the run's topics that is not the run's own
        node ('/ns/name on /topic'), or None. Before a node is started, any
        publisher of its topics is foreign; after, any but one of its own.
        A publisher whose node is not named yet is judged once it is, or,
        ``final`` (at the end of the run, when every node of the run has long
        been named), foreign."""
        for topic, owner in expected_publishers(self.case).items():
            try:
                infos = self.node.get_publishers_info_by_topic(topic)
            except Exception:  # the graph is shutting down
                return None
            own_seen = False  # (a node not started yet has none)
            for info in infos:
                if info.node_name == _UNKNOWN_NODE:
                    if final:
                        return f"a publisher of a node not named yet on {topic}"
                    continue  # discovered before its node's name: judged once the name is known
                if owner in started and not own_seen and info.node_name == owner and info.node_namespace == "/":
                    own_seen = True
                    continue
                return f"{info.node_namespace.rstrip('/')}/{info.node_name} on {topic}"
        return None

    def wait_departed(self, topics: Collection[str]) -> None:
        """Until the graph shows no endpoint on ``topics`` but this monitor's
        own (middleware.wait_departed: the nodes' departures are taken in
        before this participant goes)."""
        wait_departed(self.node, topics, own=self.subscriptions, poll=TAKE_PERIOD)

    def close(self, topics: Collection[str] = ()) -> None:
        """Destroy the monitor, once the endpoints on ``topics`` have left (:meth:`wait_departed`)."""
        import rclpy

        self.wait_departed(topics)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
