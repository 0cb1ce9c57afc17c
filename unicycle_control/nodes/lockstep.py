"""The lockstep input stage both controllers use: two input streams joined
by header stamp (docs/interfaces.md).

In lockstep every message of a step carries the step's time as its stamp.
A controller computes once it holds both of its inputs with the same stamp
(the kinematic controller: odometry and reference; the compensator: desired
velocities and odometry), answers with that stamp, and forgets older
inputs. A stamp it already answered is a resent step (robot_sim republishes
a step whose command did not arrive): it gets the same answer again. Older
stamps are stale and dropped.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

from nav_msgs.msg import Odometry

from .common import RELIABLE_DEEP, announce_lockstep
from .conversions import InvalidMessage
from .gate import SubscriberGate
from .view_cdr import odom_input_from_cdr


class StampJoin:
    """Joins ``inputs`` input streams (default two: ``0`` and ``1``) by stamp [ns].

    ``step(stamp, first, second, ...)`` runs once per stamp, when every input
    of that stamp has come; ``resend()`` runs when an input of the stamp last
    answered comes again.
    """

    def __init__(self, step: Callable[..., None], resend: Callable[[], None], inputs: int = 2) -> None:
        self._step = step
        self._resend = resend
        self._pending: tuple[dict[int, Any], ...] = tuple({} for _ in range(inputs))  # per input: stamp -> value
        self.last_stamp = -1  # the stamp answered last [ns]

    def offer(self, which: int, stamp: int, value: Any) -> None:
        """Input ``which`` (0, 1, ...) of the step stamped ``stamp`` [ns]."""
        if stamp == self.last_stamp:
            self._resend()
            return
        if stamp < self.last_stamp:
            return
        self._pending[which][stamp] = value
        if all(stamp in buf for buf in self._pending):
            values = [buf.pop(stamp) for buf in self._pending]
            for buf in self._pending:
                for old in [s for s in buf if s < stamp]:
                    del buf[old]
            self.last_stamp = stamp
            self._step(stamp, *values)


class OdomInput:
    """Odometry messages as input ``which`` of a :class:`StampJoin` (call it
    with each message's CDR bytes: the subscription is raw, read by
    view_cdr.odom_input_from_cdr): converted to ``OdomState``, a message
    that fails is logged (throttled) and dropped. ``child_frame`` is the
    last message's ``child_frame_id``: the frame commands are stamped in
    when the node's ``base_frame_id`` is empty."""

    def __init__(self, logger: Any, join: StampJoin, which: int) -> None:
        self._logger = logger
        self._join = join
        self._which = which
        self.child_frame = "base_link"

    def __call__(self, data: bytes) -> None:
        try:
            odom, child_frame = odom_input_from_cdr(data)
        except InvalidMessage as exc:
            self._logger.warning(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            return
        self.child_frame = child_frame or self.child_frame
        self._join.offer(self._which, odom.stamp_ns, odom)


class LockstepMode:
    """What the two controllers' lockstep modes share: their output (a
    :class:`~unicycle_control.nodes.output.LockstepOutput`) held until the
    start gate over ``gated`` ((publisher, count) pairs, see
    :mod:`~unicycle_control.nodes.gate`) opens, a :class:`StampJoin` whose
    input ``odom_input`` is ``odom``, and the start-up line. A subclass
    subscribes its other input (offering it to ``self.join``), implements
    ``_step(stamp, first, second)`` and calls :meth:`announce`."""

    def __init__(self, node, output, gated: Sequence[tuple[Any, int]], odom_input: int) -> None:
        self._node = node
        self.output = output
        self._gate = SubscriberGate(node, gated, node.p["run_nodes"])
        output.hold_until(self._gate)
        self.join = StampJoin(self._step, output.resend)
        self.odom = OdomInput(node.get_logger(), self.join, odom_input)
        node.create_subscription(Odometry, "odom", self.odom, RELIABLE_DEEP, raw=True)

    def _step(self, stamp: int, first: Any, second: Any) -> None:
        raise NotImplementedError

    def announce(self, inputs: str) -> None:
        """Say at start-up what the node waits for: ``inputs``, and the gate if it is closed."""
        announce_lockstep(self._node, inputs + ("" if self._gate.is_open
                                                else f"; nothing published before {self._gate.describe()} (matched)"))

    @property
    def topic_name(self) -> str:
        return self.output.cmd.topic_name

    def describe(self) -> str:
        return "lockstep"

    def apply(self, p: dict[str, Any], changed) -> None:
        """Nothing to change: the gains are the node's; lockstep applies no output limits."""

    def shutdown(self) -> None:
        """Nothing to stop: the simulated plant stops with the run."""
