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

from typing import Any, Callable

from .conversions import InvalidMessage, odom_from_msg


class StampJoin:
    """Pairs input ``0`` and input ``1`` by stamp [ns].

    ``step(stamp, first, second)`` runs once per stamp, when both inputs of
    that stamp have come; ``resend()`` runs when an input of the stamp last
    answered comes again.
    """

    def __init__(self, step: Callable[[int, Any, Any], None], resend: Callable[[], None]) -> None:
        self._step = step
        self._resend = resend
        self._pending: tuple[dict[int, Any], dict[int, Any]] = ({}, {})  # per input: stamp -> value
        self.last_stamp = -1  # the stamp answered last [ns]

    def offer(self, which: int, stamp: int, value: Any) -> None:
        """Input ``which`` (0 or 1) of the step stamped ``stamp`` [ns]."""
        if stamp == self.last_stamp:
            self._resend()
            return
        if stamp < self.last_stamp:
            return
        self._pending[which][stamp] = value
        if all(stamp in buf for buf in self._pending):
            first, second = (buf.pop(stamp) for buf in self._pending)
            for buf in self._pending:
                for old in [s for s in buf if s < stamp]:
                    del buf[old]
            self.last_stamp = stamp
            self._step(stamp, first, second)


class OdomInput:
    """Odometry messages as input ``which`` of a :class:`StampJoin` (call it
    with each message): converted to ``OdomState``, a message that fails is
    logged (throttled) and dropped. ``child_frame`` is the last message's
    ``child_frame_id``: the frame commands are stamped in when the node's
    ``base_frame_id`` is empty."""

    def __init__(self, logger: Any, join: StampJoin, which: int) -> None:
        self._logger = logger
        self._join = join
        self._which = which
        self.child_frame = "base_link"

    def __call__(self, msg: Any) -> None:
        try:
            odom = odom_from_msg(msg)
        except InvalidMessage as exc:
            self._logger.warning(f"odometry rejected: {exc}", throttle_duration_sec=1.0)
            return
        self.child_frame = msg.child_frame_id or self.child_frame
        self._join.offer(self._which, odom.stamp_ns, odom)
