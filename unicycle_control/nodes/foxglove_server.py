"""``foxglove_server``: the run's topics, live, over the Foxglove WebSocket
protocol (the Foxglove SDK, PyPI ``foxglove-sdk``: the [view] extra), so that
the Foxglove app shows a run while it runs without a ROS install.

Serves at ``ws://host:port`` (default ``ws://127.0.0.1:8765``; port 0: a
free one, said in the log) one channel per topic of ``topics`` (relative
names follow the namespace and remappings), advertised at start-up with its
ROS 2 schema (``ros2msg``, the definitions a bag's schemas have); each
message goes out as it arrived, CDR bytes from a raw subscription (no
decoding, no re-encoding), logged at its header stamp (a message without
a header at the last stamp seen: theta_hat follows its step's cmd_vel), so
that a lockstep run's timeline is its simulated time.

``wait_for_client``: the ROS subscriptions are made only once a client has
subscribed every channel. In a run whose start gates count this node
(``unicycle-run --foxglove --foxglove-wait``) nothing of the run is sent
before then, so the client gets every step from step 0.

Subscriptions: reliable, depth 1000, volatile; ``reference_path``
transient local (its publisher latches it).
"""
from __future__ import annotations

import threading
from typing import Any

from .bag_types import TypeDefinitions, message_class, parse_topics
from .common import LATCHED, RELIABLE_DEEP, ConfigError, ParameterizedNode, _one_line, run

#: Topics whose publishers latch them (transient local): subscribed so.
LATCHED_TOPICS = frozenset({"reference_path"})
POLL = 0.005  # [s] wall time between checks for the first client (wait_for_client)


class _Listener:
    """The server's callbacks (its own threads): which channels have a subscriber."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.subscribed: dict[int, set[int]] = {}  # channel id -> client ids

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self.lock:
            self.subscribed.setdefault(channel.id, set()).add(client.id)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self.lock:
            self.subscribed.get(channel.id, set()).discard(client.id)

    def all_subscribed(self, ids) -> bool:
        with self.lock:
            return all(self.subscribed.get(i) for i in ids)


class FoxgloveServer(ParameterizedNode):
    TABLE = "foxglove_server"
    READ_ONLY = frozenset({"host", "port", "topics", "wait_for_client"})

    def __init__(self) -> None:
        super().__init__()
        from ..extras import require

        foxglove = require("foxglove")
        p = self.p
        try:
            wanted = parse_topics(p["topics"])
        except ValueError as exc:
            raise ConfigError(f"parameter 'topics': {exc}") from None
        if not wanted or any(not kind for _, kind in wanted):
            raise ConfigError("parameter 'topics': give each topic as name:type")
        types = TypeDefinitions()
        self._fg_context = foxglove.Context()
        self._listener = _Listener()
        try:
            self._server = foxglove.start_server(host=p["host"], port=p["port"], server_listener=self._listener,
                                                 context=self._fg_context, name="unicycle_control")
        except Exception as exc:  # e.g. the port is taken
            raise ConfigError(f"cannot serve on {p['host']}:{p['port']}: {_one_line(exc)}") from None
        self._topics: list[tuple[str, str, Any, bool]] = []  # (resolved name, type, channel, stamped)
        for name, kind in wanted:
            topic = self.resolve_topic_name(name)
            text, _ = types.definition(kind)
            schema = foxglove.Schema(name=kind, encoding="ros2msg", data=text.encode())
            channel = foxglove.Channel(topic, message_encoding="cdr", schema=schema, context=self._fg_context)
            self._topics.append((topic, kind, channel, types.stamped(kind)))
        self._last_stamp = 0
        self.url = f"ws://{p['host']}:{self._server.port}"
        self.get_logger().info(f"serving {len(self._topics)} topics at {self.url}"
                               + ("; subscribing them once a client has subscribed every one" if p["wait_for_client"] else ""))
        if p["wait_for_client"]:
            from rclpy.clock import Clock, ClockType

            ids = [channel.id() for _, _, channel, _ in self._topics]

            def poll() -> None:
                if self._listener.all_subscribed(ids):
                    timer.cancel()
                    self.get_logger().info("a client subscribed every channel: subscribing the topics")
                    self._subscribe()

            timer = self.create_timer(POLL, poll, clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._subscribe()

    def _subscribe(self) -> None:
        for topic, kind, channel, stamped in self._topics:
            qos = LATCHED if topic.rsplit("/", 1)[-1] in LATCHED_TOPICS else RELIABLE_DEEP
            self.create_subscription(message_class(kind), topic, self._forwarder(channel, stamped), qos, raw=True)

    def _forwarder(self, channel: Any, stamped: bool):
        def forward(data: bytes) -> None:
            if stamped and len(data) >= 12:
                order = "little" if data[1] == 1 else "big"
                sec = int.from_bytes(data[4:8], order, signed=True)
                nsec = int.from_bytes(data[8:12], order)
                self._last_stamp = max(0, sec * 1_000_000_000 + nsec)
            channel.log(data, log_time=self._last_stamp)
        return forward

    def on_shutdown(self) -> None:
        self._server.stop()


def main(args: list[str] | None = None) -> int:
    return run(FoxgloveServer, args, prog="foxglove_server")


if __name__ == "__main__":
    raise SystemExit(main())
