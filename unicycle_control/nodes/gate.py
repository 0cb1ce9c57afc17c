"""The start gate of a lockstep publisher: nothing goes out before the run's
subscribers are matched *on the writer's side*.

A reliable, volatile DDS writer sends a sample only to the readers it has
matched itself when the sample is written (DDS: the service "does not need
to keep any samples ... on behalf of any DataReader that is not known by the
DataWriter at the time the instance is written"); a sample written before
is never delivered to a reader matched after, whatever the reader's side
says. ``Publisher.get_subscription_count()`` is that writer-side count:
rclpy -> ``rmw_publisher_count_matched_subscriptions``, which in
rmw_fastrtps (jazzy, ``custom_publisher_info.cpp``) is the set of reader
GUIDs the DataWriter reported in ``on_publication_matched``. So a node that
publishes only once each of its publishers counts its expected subscribers
knows, without any margin, that each of them gets every message.

Foreign subscribers (another process reading the run's topics): a count of
at least ``need`` is not held by an extra reader, but an extra reader could
make the count reach ``need`` while one of the run's readers is not matched
yet. With ``run_nodes`` (the names of the run's nodes) set, the gate also
reads the graph (``get_subscriptions_info_by_topic``): it needs ``need``
readers of the run's nodes there, and a writer-side count of ``need`` plus
every other reader the graph shows that could match this writer (same type,
compatible QoS). Fast DDS reports a discovered reader to the participant
before it pairs it with a local writer (2.14.x: ``PDP::addReaderProxyData``
calls the listener's ``onReaderDiscovery``, then ``EDPSimpleSUBListener``
pairs; rmw_fastrtps's ``on_subscriber_discovery`` adds it to the graph cache
in that call), so every matched reader is in the graph: the count then
covers every reader shown, the run's among them. (A reader of a node whose
name is not discovered yet counts as foreign until it is: the gate waits a
moment more, never opens early.) What remains: a foreign reader that the
graph shows but that never matches this writer (e.g. unreachable) holds the
gate, and one of a node named like one of the run's counts as the run's.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

from rclpy.qos import QoSCompatibility, qos_check_compatible

GATE_POLL = 0.005  # [s] wall time between checks while a gate is closed (stopped once it opens)


def type_name(msg_class: Any) -> str:
    """'pkg/msg/Type' of a generated message class (as the graph names types)."""
    return f"{msg_class.__module__.split('.')[0]}/msg/{msg_class.__name__}"


def node_names(text: str) -> frozenset[str]:
    """The names of ``run_nodes`` (separated by spaces or commas)."""
    return frozenset(text.replace(",", " ").split())


class SubscriberGate:
    """Closed until every ``(publisher, need)`` has ``need`` subscribers
    matched (module docstring); then open for good. ``run_nodes``: the
    run's node names ('' = counts only)."""

    def __init__(self, node: Any, wants: Sequence[tuple[Any, int]], run_nodes: str = "") -> None:
        self._node = node
        self._wants = [(pub, need) for pub, need in wants if need > 0]
        self._own = node_names(run_nodes)
        self.is_open = not self._wants

    def describe(self) -> str:
        """What the gate waits for, e.g. '3 subscriber(s) of /cmd_vel'."""
        return ", ".join(f"{need} subscriber(s) of {pub.topic_name}" for pub, need in self._wants) or "nothing"

    def counts(self) -> str:
        """The writer-side counts now, e.g. '/cmd_vel 3'."""
        return ", ".join(f"{pub.topic_name} {pub.get_subscription_count()}" for pub, _ in self._wants)

    def check(self) -> bool:
        """True once every publisher's subscribers are matched (and ever after)."""
        if not self.is_open:
            self.is_open = all(self._matched(pub, need) for pub, need in self._wants)
        return self.is_open

    def _matched(self, pub: Any, need: int) -> bool:
        matched = pub.get_subscription_count()
        if matched < need or not self._own:
            return matched >= need
        node, ns, kind = self._node, self._node.get_namespace(), type_name(pub.msg_type)
        try:
            infos = node.get_subscriptions_info_by_topic(pub.topic_name)
            # This writer's QoS as the graph gives it (the publisher's own profile
            # leaves deadline and liveliness at 0, which the check takes for unset).
            mine = next(i.qos_profile for i in node.get_publishers_info_by_topic(pub.topic_name)
                        if i.node_name == node.get_name() and i.node_namespace == ns and i.topic_type == kind)
        except StopIteration:  # not in the graph yet
            return False
        except Exception:  # the graph is shutting down
            return False
        readers = [i for i in infos if i.topic_type == kind
                   and qos_check_compatible(mine, i.qos_profile)[0] != QoSCompatibility.ERROR]
        own = sum(1 for i in readers if i.node_name in self._own and i.node_namespace == ns)
        return own >= need and matched >= need + len(readers) - own


def when_open(node: Any, gate: SubscriberGate, then: Callable[[], None]) -> None:
    """Call ``then()`` once ``gate`` is open: checked every GATE_POLL of wall
    time from now (the timer is cancelled once it has opened)."""
    if gate.check():
        then()
        return
    from rclpy.clock import Clock, ClockType

    def poll() -> None:
        if gate.check():
            timer.cancel()
            then()

    timer = node.create_timer(GATE_POLL, poll, clock=Clock(clock_type=ClockType.STEADY_TIME))
