"""The real-time output stage (nodes/output.py RealtimeOutput) in process:
a real node and publisher in their own Context, the published messages
taken from the stage's own record of them. Whatever the control law gives,
what goes out is finite, within the velocity limits (a lowered one from the
next command) and the acceleration limits; a non-finite command is a fault:
one zero, then nothing, until a finite command."""
from __future__ import annotations

import math

import pytest

rclpy = pytest.importorskip("rclpy", reason="the node tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

from geometry_msgs.msg import TwistStamped  # noqa: E402

from helpers.live import context_node  # noqa: E402
from unicycle_control.core.limits import Limits  # noqa: E402
from unicycle_control.nodes.output import RealtimeOutput  # noqa: E402

PERIOD = 0.1  # [s]
MS = 1_000_000  # [ns]
LIMITS = Limits(u_max=0.75, w_max=1.745, du_max=0.3, dw_max=1.745)


class Sent:
    """Every message the publisher was given (a real publisher underneath)."""

    def __init__(self, publisher) -> None:
        self._publisher = publisher
        self.messages: list[tuple[float, float]] = []
        self.topic_name = publisher.topic_name

    def publish(self, msg) -> None:
        self._publisher.publish(msg)
        self.messages.append((msg.twist.linear.x, msg.twist.angular.z))


@pytest.fixture
def stage():
    with context_node("output_stage_test") as node:
        sent = Sent(node.create_publisher(TwistStamped, "cmd_vel", 10))
        yield RealtimeOutput(node, sent, stamped=True, limits=LIMITS, period=PERIOD), sent.messages


def test_a_non_finite_command_gives_one_zero_then_nothing_until_a_finite_one(stage):
    out, sent = stage
    assert out.send(0.01, 0.0, "base_link", 0, (0.0, 0.0)) == (0.01, 0.0)
    for k, bad in enumerate((math.nan, math.inf, -math.inf, math.nan), start=1):
        assert out.send(bad, 0.0, "base_link", k * 100 * MS, (0.0, 0.0), lambda: "a test input") is None
    assert sent == [(0.01, 0.0), (0.0, 0.0)]
    assert out.fault.cause is not None and "a test input" in out.fault.cause and out.fault.withheld == 4
    assert out.send(0.02, 0.1, "base_link", 500 * MS, (0.0, 0.0)) == (0.02, 0.1)
    assert out.fault.cause is None and sent[-1] == (0.02, 0.1)


def test_a_fault_before_any_command_still_sends_one_zero(stage):
    out, sent = stage
    out.send(math.nan, math.nan, "base_link", 0, (0.0, 0.0))
    out.send(math.nan, math.nan, "base_link", 100 * MS, (0.0, 0.0))
    assert sent == [(0.0, 0.0)]


@pytest.mark.parametrize("u, w", [(1e308, -1e308), (-1e300, 1e300), (5.0, 0.0), (0.0, -9.0)])
def test_every_command_is_within_the_velocity_and_acceleration_limits(stage, u, w):
    out, sent = stage
    prev, t = (0.0, 0.0), 0
    for k in range(40):
        t = k * 100 * MS
        got = out.send(u, w, "base_link", t, (0.0, 0.0))
        assert abs(got[0]) <= LIMITS.u_max and abs(got[1]) <= LIMITS.w_max
        # From rest (first step: over one period) and then over the 0.1 s between commands.
        assert abs(got[0] - prev[0]) <= LIMITS.du_max * PERIOD + 1e-12
        assert abs(got[1] - prev[1]) <= LIMITS.dw_max * PERIOD + 1e-12
        prev = got
    assert all(math.isfinite(a) and math.isfinite(b) for a, b in sent)


def test_a_lowered_velocity_limit_holds_from_the_next_command(stage):
    out, sent = stage
    for k in range(30):  # ramp up to u_max
        out.send(5.0, 0.0, "base_link", k * 100 * MS, (0.0, 0.0))
    assert sent[-1][0] == LIMITS.u_max
    out.limits = Limits(u_max=0.1, w_max=1.745, du_max=0.3, dw_max=1.745)
    assert out.send(5.0, 0.0, "base_link", 3000 * MS, (0.0, 0.0))[0] == 0.1
