"""``bag_recorder``: records topics of the graph into a rosbag2 bag (MCAP).

The bag is a rosbag2 directory, ``metadata.yaml`` (version 9, as rosbag2
Jazzy writes it) plus one ``.mcap`` file with ``ros2msg`` schemas and the CDR
payloads exactly as they arrived (raw subscriptions, no re-encoding). So
``ros2 bag info``/``play``, rosbags, the mcap library and Foxglove open it.

Topics (parameter ``topics``): ``name:type`` entries are subscribed at once,
so the recorder can start before their publishers and miss nothing once
they connect; a bare name is subscribed when a publisher shows its type in
the graph (checked every ``discovery_period``), with the publishers'
reliability and durability (a latched topic is then still caught). A type
that shows up later on a recorded topic (e.g. ``cmd_vel`` as Twist) is
added as a second connection.

Log time (parameter ``log_time``): ``receive`` (default, as rosbag2) logs
each message at its receive time on the node's clock -- the rmw receive
time, or under ``use_sim_time`` the sim time when the recorder took it --
made strictly increasing, so that every reader sees the messages in the
order they arrived (one received at the same sim time as the one before is
logged 1 ns later). In lockstep the recorder takes messages some steps after
they were sent, so ``header`` is the better choice there: messages with a
header (and /clock) are logged at their stamp, the step they belong to, and
read back step by step; the others (theta_hat) at their receive time. The
analysis needs neither: it uses the stamps in the payloads.

Queues: every subscription keeps all (``KEEP_ALL``, reliable unless the
publishers are all best effort), so the middleware's receive threads, which
run in C++ whatever this process's Python thread is doing, store every sample
that arrives until the recorder takes it; none is ever overwritten by a newer
one. The store is bounded by Fast DDS's default resource limits (5,000
samples per subscription); a reliable sample that arrives at a full store is
not acknowledged, so a writer that still holds it sends it again. A keep-last
queue would drop its oldest samples whenever the process is starved of CPU
for longer than the queue covers, the tail before a stop included (the drain
then meets a message sent after the stop and ends, with no gap in the bag).

Losses the recorder cannot prevent are counted, per topic, and said at the
end (a warning line, and ``unicycle_control.lost`` in the bag's
``custom_data``): samples the middleware reports lost (the subscription's
``message_lost`` event: a writer gave up on them) and samples skipped in the
publisher's sequence numbers (counted while one publisher is matched, whose
numbers then run without a gap).

Speed: the Python executor dispatches about 2,600 callbacks/s here, so each
callback takes every message waiting on its subscription (up to ``depth``)
before it returns, and the recorder pauses TAKE_PERIOD after each callback,
so that what arrives meanwhile waits in the queues and is taken in one
callback a topic: a lockstep run sends its messages one at a time, and a
wake-up per message would make the recorder the busiest process of the run
(its CPU a step, and how many messages a second it records without loss:
docs/speed.md, bench/bench_bag.py).

Each change in the number of publishers matched on a recorded topic (the
subscription's ``matched`` event) is logged (``matched N publisher(s) on
/topic (type)``) and published on ``~/matched`` (diagnostic_msgs/
DiagnosticStatus, latched: one key per recorded topic, the value the count
of matched publishers): a message sent before the recorder matched its
publisher cannot be recorded, so a launcher that must miss nothing waits
for these counts before it starts the run (``unicycle-run`` does).

Stop with SIGINT or SIGTERM at any time: the handlers only set a flag, so a
write is never cut in half; the recorder then takes every message sent before
the signal, on every subscription, closes the MCAP
(index, summary) and writes ``metadata.yaml``. A crash (SIGKILL, power cut)
or a full disk loses at most the last FLUSH_PERIOD (1 s) of messages: the
open chunk is closed and flushed that often; ``unicycle-bag reindex BAG``
rebuilds the summary and ``metadata.yaml`` from what was written.
"""
from __future__ import annotations

import struct
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import SingleThreadedExecutor
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..analysis.bagfile import rewrite_metadata
from .bag_types import TypeDefinitions, default_bag_path, message_class, parse_topics, ros_qos_to_rosbags
from .common import SIGNAL_POLL, ConfigError, ParameterizedNode, _one_line, run

PROG = "bag_recorder"
DRAIN_QUIET = 0.1  # [s] on stop: a topic whose publishers are gone is done after this long without a message
DRAIN_LIMIT = 4.0  # [s] on stop: at most this long without a message written, for every topic to show one
#                    sent after the stop (more than Fast DDS's 3 s heartbeat period, which paces the
#                    repair of lost samples)
FLUSH_PERIOD = 1.0  # [s] the open MCAP chunk is closed and flushed this often: what a crash can lose
TAKE_PERIOD = 0.005  # [s] the pause after each callback while recording: what arrives meanwhile is taken at once

#: QoS of ``~/matched``: latched, so a launcher that subscribes late gets the last counts.
MATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

_LE_STAMP = struct.Struct("<iI")
_BE_STAMP = struct.Struct(">iI")


@dataclass
class Recorded:
    """One (topic, type) being recorded."""

    topic: str
    msgtype: str
    msg_class: Any
    qos: QoSProfile
    stamped: bool = False  # starts with a std_msgs/Header or builtin_interfaces/Time
    subscription: Any = None
    connection: Any = None
    count: int = 0
    matched: int = 0  # publishers matched, as last logged
    past_cutoff: bool = False  # on stop: a message sent after the stop request was seen
    lost: int = 0  # samples the middleware reported lost (message_lost events)
    skipped: int = 0  # publication sequence numbers skipped while one publisher was matched
    last_seq: int = 0  # publication sequence number of the last message taken


@dataclass
class _Stats:
    received: int = 0  # messages written
    last_stamp: int = 0  # [ns] last receive-time log stamp (kept strictly increasing)


def bag_qos(publishers: list | None = None) -> QoSProfile:
    """Reliable, keep all, volatile -- unless every publisher offers best
    effort (then best effort, or nothing would match) or transient local (then
    transient local, to receive the latched history), as rosbag2 does. Keep
    all: a sample is never dropped for a newer one while the recorder is
    starved of CPU (see the module docstring)."""
    qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
    if publishers:
        if all(p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in publishers):
            qos.reliability = ReliabilityPolicy.BEST_EFFORT
        if all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers):
            qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


class BagRecorder(ParameterizedNode):
    """Subscribes the configured topics raw and writes every message to the bag."""

    TABLE = "bag_recorder"
    READ_ONLY = frozenset({"bag", "topics", "depth"})

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        p = self.p
        try:
            wanted = parse_topics(p["topics"])
        except ValueError as exc:
            raise ConfigError(f"parameter 'topics': {exc}") from None
        if not wanted:
            raise ConfigError("parameter 'topics' names no topic")
        self._wanted: dict[str, list[str]] = {}
        for name, msgtype in wanted:
            try:
                resolved = self.resolve_topic_name(name)
            except Exception as exc:
                raise ConfigError(f"parameter 'topics': invalid topic name {name!r} ({_one_line(exc)})") from None
            types = self._wanted.setdefault(resolved, [])
            if msgtype and msgtype not in types:
                types.append(msgtype)
        self.path = Path(p["bag"]) if p["bag"] else default_bag_path()
        if self.path.exists() or self.path.is_symlink():
            raise ConfigError(f"{self.path} exists already; not overwriting it (choose another path with -p bag:=...)")
        self._types = TypeDefinitions()
        self._recorded: dict[tuple[str, str], Recorded] = {}
        self._skipped: set[tuple[str, str]] = set()
        self._stats = _Stats()
        self._ros_clock = self.get_clock()
        self._cutoff: int | None = None  # set by drain(): wall-clock ns of the stop request
        self.error: str | None = None

        from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

        writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.set_custom_data("unicycle_control.recorder", "bag_recorder (raw CDR as received; log time = receive time)")
        try:
            writer.open()
        except (WriterError, OSError) as exc:
            raise ConfigError(f"cannot create bag {self.path}: {_one_line(exc)}") from None
        self.writer = writer
        from diagnostic_msgs.msg import DiagnosticStatus

        self._pub_matched = self.create_publisher(DiagnosticStatus, "~/matched", MATCHED_QOS)
        self._matched_sent: dict[str, int] | None = None
        for topic, types in self._wanted.items():
            for msgtype in types:
                self._subscribe(topic, msgtype, None)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._discovery = self.create_timer(p["discovery_period"], self._discover, clock=steady)
        self._flush_timer = self.create_timer(FLUSH_PERIOD, self._flush, clock=steady)
        self._discover()
        subscribed = sorted({r.topic for r in self._recorded.values()})
        waiting = sorted(set(self._wanted) - set(subscribed))
        self.get_logger().info(
            f"recording to {self.path}: subscribed {', '.join(subscribed) or 'nothing yet'}"
            + (f"; waiting for publishers of {', '.join(waiting)}" if waiting else ""))

    # -- subscriptions ----------------------------------------------------------
    def _discover(self) -> None:
        """Subscribe every (wanted topic, type) that a publisher now offers."""
        if self.writer is None:
            return
        for topic in self._wanted:
            try:
                publishers = self.get_publishers_info_by_topic(topic)
            except Exception:  # graph not ready (shutting down)
                return
            for msgtype in sorted({p.topic_type for p in publishers}):
                key = (topic, msgtype)
                if key in self._recorded or key in self._skipped:
                    continue
                self._subscribe(topic, msgtype, [p for p in publishers if p.topic_type == msgtype])
        self._report_matched()

    def _report_matched(self, _info=None) -> None:
        """Log and publish (``~/matched``) the publishers matched on each
        recorded topic when they change: a launcher waits for them before it
        lets the run start. Called on every subscription's matched event."""
        if self.writer is None:
            return
        counts: dict[str, int] = {topic: 0 for topic in self._wanted}
        for rec in self._recorded.values():
            count = rec.subscription.get_publisher_count() if rec.subscription is not None else 0
            counts[rec.topic] = counts.get(rec.topic, 0) + count
            if count != rec.matched:
                rec.matched = count
                self.get_logger().info(f"matched {count} publisher(s) on {rec.topic} ({rec.msgtype})")
        if counts != self._matched_sent:
            from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

            self._matched_sent = counts
            self._pub_matched.publish(DiagnosticStatus(
                level=DiagnosticStatus.OK, name=self.get_fully_qualified_name(), message="matched publishers",
                values=[KeyValue(key=topic, value=str(n)) for topic, n in sorted(counts.items())]))

    def _subscribe(self, topic: str, msgtype: str, publishers: list | None) -> None:
        key = (topic, msgtype)
        try:
            msg_class = message_class(msgtype)
            self._types.definition(msgtype)
        except (ImportError, AttributeError, LookupError, ValueError) as exc:
            self._skipped.add(key)
            self.get_logger().warning(f"not recording {topic} ({msgtype}): {_one_line(exc)}")
            return
        rec = Recorded(topic, msgtype, msg_class, bag_qos(publishers), self._types.stamped(msgtype))
        rec.subscription = self.create_subscription(
            msg_class, topic, self._callback(rec), rec.qos, raw=True,
            event_callbacks=SubscriptionEventCallbacks(matched=self._report_matched,
                                                       message_lost=self._on_lost(rec)))
        self._recorded[key] = rec
        if publishers is not None:
            self.get_logger().info(f"subscribed {topic} ({msgtype})")

    @staticmethod
    def _on_lost(rec: Recorded):
        def on_lost(info) -> None:  # the middleware gave these samples up (a writer's GAP)
            rec.lost += info.total_count_change

        return on_lost

    def _callback(self, rec: Recorded):
        handle = None  # the subscription exists only after create_subscription returns
        clock, stats, depth, msg_class = self._ros_clock, self._stats, self.p["depth"], rec.msg_class
        by_header = self.p["log_time"] == "header" and rec.stamped

        def on_message(data: bytes, info: dict) -> None:
            nonlocal handle
            writer = self.writer
            if writer is None or self.error is not None:
                return
            if handle is None:
                handle = rec.subscription.handle
            take = handle.take_message
            # Sim time only moves in the /clock callback, so one reading serves
            # the batch; in real time each message has its rmw receive time.
            sim_now = clock.now().nanoseconds if clock.ros_time_is_active else None
            cutoff = self._cutoff
            last, written = stats.last_stamp, 0
            # One matched publisher: its sequence numbers run without a gap
            # (several interleave theirs, so a jump means nothing then).
            single = rec.subscription.get_publisher_count() == 1
            last_seq, skipped = rec.last_seq, 0
            try:
                conn = rec.connection
                if conn is None:
                    conn = rec.connection = self._add_connection(rec)
                write, item = writer.write, (data, info)
                # This message and whatever else is already queued on the
                # subscription (see the module docstring).
                while item is not None:
                    received = item[1].get("received_timestamp") or 0
                    if cutoff is not None and (item[1].get("source_timestamp") or received) > cutoff:
                        rec.past_cutoff = True  # sent after the stop request: not ours
                        break
                    buf = item[0]
                    seq = item[1].get("publication_sequence_number") or 0
                    if single and last_seq and seq > last_seq + 1:
                        skipped += seq - last_seq - 1
                    last_seq = seq
                    if by_header:  # header.stamp (Clock.clock): the first 8 bytes of the data
                        sec, nsec = (_LE_STAMP if buf[1] == 1 else _BE_STAMP).unpack_from(buf, 4)
                        write(conn, sec * 1_000_000_000 + nsec, buf)
                    else:
                        stamp = sim_now if sim_now is not None else received
                        if stamp <= last:
                            stamp = last + 1
                        write(conn, stamp, buf)
                        last = stamp
                    written += 1
                    if written > depth:
                        break
                    # (no ``with handle``: 5% of the time per message; the
                    # subscription is only destroyed in close(), after spinning)
                    item = take(msg_class, True)
            except Exception as exc:  # disk full, ...: stop recording, keep what is written
                self._fail(exc)
            finally:
                stats.last_stamp = last
                rec.last_seq = last_seq
                rec.skipped += skipped
                rec.count += written
                stats.received += written

        return on_message

    def _add_connection(self, rec: Recorded):
        msgdef, rihs01 = self._types.definition(rec.msgtype)
        try:
            offered = [ros_qos_to_rosbags(p.qos_profile) for p in self.get_publishers_info_by_topic(rec.topic)
                       if p.topic_type == rec.msgtype]
        except Exception:
            offered = []
        return self.writer.add_connection(rec.topic, rec.msgtype, msgdef=msgdef, rihs01=rihs01,
                                          offered_qos_profiles=offered)

    # -- shutdown ---------------------------------------------------------------
    @property
    def received(self) -> int:
        return self._stats.received

    def drain(self, executor) -> None:
        """Take every message sent before the stop request, on every
        subscription: spin until each has shown one sent later (the
        publisher's source timestamp; one publisher's samples arrive in
        order) or, its publishers gone, nothing came for DRAIN_QUIET; it
        gives up once nothing was written for DRAIN_LIMIT (a topic whose live
        publisher is silent costs that much). The limit runs from the last
        write, not from the stop: a recorder that was starved of CPU may
        hold thousands of messages per topic when it stops, and takes them
        all. Stopping at the first later message on any topic would leave
        the queued tails of the others; judging by this process's receive
        time would leave what its middleware took late under load."""
        self._cutoff = time.time_ns()  # the clock of the rmw source/receive time stamps
        self._discovery.cancel()
        self._flush_timer.cancel()
        recorded = [r for r in self._recorded.values() if r.subscription is not None]
        last_write = time.monotonic()

        def done(rec: Recorded, now: float) -> bool:
            # A live publisher may still owe samples (a reliable writer repairs
            # what the transport dropped on its heartbeat): wait for a later
            # one. Publishers gone: nothing more can come.
            return rec.past_cutoff or (rec.subscription.get_publisher_count() == 0 and now - last_write >= DRAIN_QUIET)

        while self.writer is not None and self.error is None:
            now = time.monotonic()
            if now - last_write >= DRAIN_LIMIT or all(done(r, now) for r in recorded):
                break
            before = self.received
            executor.spin_once(timeout_sec=DRAIN_QUIET / 2)
            if self.received != before:
                last_write = time.monotonic()

    def _flush(self) -> None:
        """Close the open MCAP chunk and hand it to the OS (every
        FLUSH_PERIOD): a crash then loses at most that much of the recording,
        and ``unicycle-bag reindex`` recovers the rest. (rosbags' MCAP writer
        has no public call for it; ``close_chunk`` is what its ``write``
        calls at 1 MiB.)"""
        storage = getattr(self.writer, "storage", None)
        if storage is None or self.error is not None or not storage.chunk.bio.tell():
            return
        try:
            storage.close_chunk()
            storage.bio.flush()
        except Exception as exc:  # disk full, ...
            self._fail(exc)

    def _fail(self, exc: BaseException) -> None:
        """A write failed (disk full, ...): one line, recording stops; what is
        on disk stays (closing would fail again) for ``unicycle-bag reindex``."""
        self.error = (f"cannot write to {self.path}: {_one_line(exc)}; recording stopped, "
                      f"to read what was written: unicycle-bag reindex {self.path}")
        self.get_logger().error(self.error)

    def on_shutdown(self) -> int | None:
        if self.error is not None:  # said already; the partial bag is left for reindex
            self._abandon()
            return 1
        try:
            self.close()
        except Exception as exc:
            print(f"{PROG}: error: cannot finish the bag {self.path}: {_one_line(exc)}", file=sys.stderr)
            return 1
        return 1 if self.error else None

    def _abandon(self) -> None:
        """Close the bag's file without the summary (after a write error)."""
        writer, self.writer = self.writer, None
        if writer is None:
            return
        try:
            writer.storage.bio.close()
        except Exception:  # the same error again: nothing more can be written
            pass

    def close(self) -> None:
        """Finish the bag (MCAP summary, metadata.yaml); safe to call twice."""
        writer, self.writer = getattr(self, "writer", None), None
        if writer is None:
            return
        for rec in self._recorded.values():
            if rec.subscription is not None:
                self.destroy_subscription(rec.subscription)
                rec.subscription = None
        losses = self.losses()
        if losses:
            writer.set_custom_data("unicycle_control.lost", " ".join(
                f"{topic}:lost={lost},skipped={skipped}" for topic, (lost, skipped) in sorted(losses.items())))
        writer.close()
        rewrite_metadata(self.path / "metadata.yaml")
        counts = {}
        for rec in self._recorded.values():
            if rec.count:
                counts[rec.topic] = counts.get(rec.topic, 0) + rec.count
        silent = sorted(set(self._wanted) - set(counts))
        self.get_logger().info(
            f"wrote {self.received} messages on {len(counts)} topics to {self.path}"
            + (f"; nothing received on {', '.join(silent)}" if silent else ""))
        if losses:
            self.get_logger().warning("messages that never reached the recorder: " + ", ".join(
                f"{topic} {lost} reported lost by the middleware, {skipped} skipped in the publisher's sequence"
                for topic, (lost, skipped) in sorted(losses.items())))

    def losses(self) -> dict[str, tuple[int, int]]:
        """Per topic with a loss, (samples the middleware reported lost,
        sequence numbers skipped)."""
        out: dict[str, tuple[int, int]] = {}
        for rec in self._recorded.values():
            if rec.lost or rec.skipped:
                lost, skipped = out.get(rec.topic, (0, 0))
                out[rec.topic] = (lost + rec.lost, skipped + rec.skipped)
        return out


def _record(recorder: BagRecorder, stopping) -> int:
    """Spin the recorder until SIGINT/SIGTERM or a write error, then take
    what had arrived before the signal (the bag is closed in on_shutdown).
    After each callback it pauses TAKE_PERIOD (see the module docstring):
    the middleware keeps every sample meanwhile (keep all), and the drain
    after the signal spins without a pause."""
    executor = SingleThreadedExecutor()
    executor.add_node(recorder)
    while not stopping() and recorder.error is None and rclpy.ok():
        executor.spin_once(timeout_sec=SIGNAL_POLL)
        time.sleep(TAKE_PERIOD)
    recorder.drain(executor)
    return 1 if recorder.error else 0


def main(args: list[str] | None = None) -> int:
    """Jazzy-style main (common.run), with the bag closed in the shutdown
    path whatever ends the recording."""
    return run(BagRecorder, args, prog=PROG, body=_record)


if __name__ == "__main__":
    raise SystemExit(main())
