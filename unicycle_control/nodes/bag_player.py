"""``bag_player``: republishes a bag's topics with their recorded timing.

The stored CDR payloads are published as they are (raw publishing, no
decoding), on the recorded topic names: select with ``topics``, rename with
ROS remapping (``-r /odom:=/odom_recorded``), speed up or slow down with
``rate``; ``clock: false`` leaves the recorded ``/clock`` out. Each topic is
published with the QoS its publishers offered in the recording (reliable
unless they were all best effort, transient local if they all were), keep
last ``depth``.

Timing: a message is published when ``(log time - first log time) / rate``
of wall time has passed since the start (the recorder logs receive time, so
this is the timing as recorded). ``wait_for_subscribers`` holds the start
until every played topic has that many matched subscriptions, so that a
node started with the player misses nothing. At the end the player waits
until the reliable messages are acknowledged (``wait_timeout``) and exits.

Example: re-run the kinematic controller against a recorded run and record
what it does::

    bag_player --ros-args -p bag:=bags/run1 -p topics:="reference odom /clock" -p wait_for_subscribers:=1
    kinematic_controller --ros-args --params-file bags/run1/params.yaml -r cmd_vel:=cmd_vel_replayed
"""
from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Any, Callable

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..analysis.bagfile import bag_path_problem, reindex_hint
from .bag_types import message_class
from .common import ConfigError, ParameterizedNode, _one_line, run

PROG = "bag_player"
SLEEP_SLICE = 0.05  # [s] longest sleep between checks for a stop request


def recorded_qos(offered: list, depth: int) -> QoSProfile:
    """QoS to replay a topic with, from the profiles offered in the recording."""
    from rosbags.interfaces import QosDurability, QosReliability

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    if offered:
        if all(q.reliability == QosReliability.BEST_EFFORT for q in offered):
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        if all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered):
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


class BagPlayer(ParameterizedNode):
    """Opens the bag and creates one publisher per played connection."""

    TABLE = "bag_player"
    READ_ONLY = frozenset({"bag", "topics", "clock", "depth"})

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        from rosbags.highlevel import AnyReader

        p = self.p
        if not p["bag"]:
            raise ConfigError("parameter 'bag' is required: the bag to play (-p bag:=bags/<name>)")
        self.path = Path(p["bag"])
        problem = bag_path_problem(self.path)
        if problem:
            raise ConfigError(problem)
        try:
            self.reader = AnyReader([self.path])
            self.reader.open()
        except Exception as exc:
            raise ConfigError(f"cannot read bag {self.path}: {_one_line(exc)}; {reindex_hint(self.path)}") from None
        try:
            self.connections = self._select(self.reader.connections)
            self.publishers_: dict[int, Any] = {}
            for conn in self.connections:
                try:
                    msg_class = message_class(conn.msgtype)
                except (ImportError, AttributeError):
                    raise ConfigError(f"cannot play {conn.topic}: message type {conn.msgtype} is not installed") from None
                offered = list(getattr(conn.ext, "offered_qos_profiles", []) or [])
                self.publishers_[conn.id] = self.create_publisher(msg_class, conn.topic,
                                                                  recorded_qos(offered, p["depth"]))
        except BaseException:
            self.reader.close()
            raise
        self.played = 0
        self.get_logger().info(
            f"playing {self.path} at rate {p['rate']:g}: "
            + ", ".join(f"{c.topic} ({c.msgcount})" for c in self.connections))

    def _select(self, connections) -> list:
        wanted = [t if t.startswith("/") else "/" + t for t in re.split(r"[\s,]+", self.p["topics"].strip()) if t]
        in_bag = sorted({c.topic for c in connections})
        unknown = [t for t in wanted if t not in in_bag]
        if unknown:
            raise ConfigError(f"bag {self.path} has no topic {unknown[0]} (topics in it: {', '.join(in_bag) or 'none'})")
        chosen = [c for c in connections if (not wanted or c.topic in wanted)
                  and (self.p["clock"] or c.topic != "/clock")]
        if not chosen:
            raise ConfigError(f"nothing to play in {self.path} with topics={self.p['topics']!r} clock={self.p['clock']}")
        return chosen

    def _wait_for_subscribers(self, stop: Callable[[], bool]) -> bool:
        need = self.p["wait_for_subscribers"]
        if need <= 0:
            return True
        deadline = time.monotonic() + self.p["wait_timeout"]
        while not stop():
            short = [pub.topic_name for pub in self.publishers_.values() if pub.get_subscription_count() < need]
            if not short:
                return True
            if time.monotonic() > deadline:
                raise ConfigError(f"no {need} subscriber(s) on {', '.join(sorted(set(short)))} "
                                  f"within wait_timeout = {self.p['wait_timeout']:g} s")
            time.sleep(0.01)
        return False

    def play(self, stop: Callable[[], bool]) -> None:
        """Publish every selected message at its time; return early if ``stop()``."""
        if not self._wait_for_subscribers(stop):
            return
        rate = self.p["rate"]
        publishers = self.publishers_
        start_wall = time.monotonic()
        first: int | None = None
        for conn, stamp, raw in self._messages():
            if first is None:
                first = stamp
            due = start_wall + (stamp - first) / 1e9 / rate
            while True:
                if stop():
                    return
                delay = due - time.monotonic()
                if delay <= 0.0:
                    break
                time.sleep(min(delay, SLEEP_SLICE))
            publishers[conn.id].publish(bytes(raw))
            self.played += 1
        expected = sum(c.msgcount for c in self.connections)
        if self.played != expected:  # the index promised more than the data held: damaged
            raise ConfigError(f"cannot read bag {self.path}: {self.played} of its {expected} messages could be read; "
                              f"{reindex_hint(self.path)}")
        self.get_logger().info(f"played {self.played} messages in {time.monotonic() - start_wall:.2f} s")
        timeout = Duration(nanoseconds=int(self.p["wait_timeout"] * 1e9))
        for pub in publishers.values():
            if stop():
                return
            if not pub.wait_for_all_acked(timeout):
                self.get_logger().warning(f"{pub.topic_name}: not every message was acknowledged "
                                          f"within {self.p['wait_timeout']:g} s")

    def _messages(self):
        """The selected messages in log-time order; a damaged bag (bad
        chunk, flipped bytes) ends the playback with one line (ConfigError)."""
        messages = self.reader.messages(connections=self.connections)
        while True:
            try:
                item = next(messages)
            except StopIteration:
                return
            except Exception as exc:  # rosbags' ReaderError, zstd, struct, ...
                raise ConfigError(f"cannot read bag {self.path} after {self.played} messages: {_one_line(exc)}; "
                                  f"{reindex_hint(self.path)}") from None
            yield item

    def on_shutdown(self) -> None:
        self.close()

    def close(self) -> None:
        reader, self.reader = getattr(self, "reader", None), None
        if reader is not None:
            reader.close()


def main(args: list[str] | None = None) -> int:
    """Jazzy-style main (common.run): play once; SIGINT/SIGTERM stop the playback."""
    return run(BagPlayer, args, prog=PROG, body=lambda player, stopping: player.play(stopping))


if __name__ == "__main__":
    raise SystemExit(main())
