"""What the real-robot tests check of a controller's commands
(geometry_msgs/TwistStamped as a :class:`helpers.live.Recorder` holds them):
one zero command when it stops, then silence over an observation window."""
from __future__ import annotations

import time

from .procs import wait_for

QUIET_WINDOW = 0.6  # [s] observation window after a zero command: nothing may be published in it
WAIT = 20.0  # [s] generous timeouts of the condition waits (the machine is shared)
#: Output limits that never bind on what the tests command.
BIG_LIMITS = {"u_max": 10.0, "w_max": 10.0, "du_max": 1000.0, "dw_max": 1000.0}


def uw(msg) -> tuple[float, float]:
    """(u [m/s], w [rad/s]) of a TwistStamped."""
    return msg.twist.linear.x, msg.twist.angular.z


def is_zero(msg) -> bool:
    return uw(msg) == (0.0, 0.0)


def wait_zero_after(rec, t0: float, what: str) -> float:
    """Arrival time (time.monotonic) of the first zero command ``rec`` got after ``t0``."""
    wait_for(lambda: any(is_zero(m) for m in rec.since(t0)), WAIT, f"one zero command ({what})")
    return next(ta for ta, m in rec.timed_since(t0) if is_zero(m))


def assert_quiet_after(rec, t_zero: float, what: str) -> None:
    """After the zero command that arrived at ``t_zero``: nothing for QUIET_WINDOW."""
    time.sleep(QUIET_WINDOW)  # an observation window, not a synchronisation
    after = rec.timed_since(t_zero)
    assert len(after) == 1 and is_zero(after[0][1]), \
        f"{what}: expected one zero command then silence, got {[uw(m) for _, m in after]}"
