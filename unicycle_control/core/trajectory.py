"""Reference trajectories for point h, with analytic velocity and acceleration.

``sample(t)`` returns a :class:`RefSample` ``(xd, yd, vxd, vyd, axd, ayd)``
[m, m, m/s, m/s, m/s^2, m/s^2]. The trajectory starts at ``start_time`` [s]:
before it the reference holds its initial point with zero velocity; after
``end_time`` (if set) it holds its final point (no extrapolation).
``offset`` shifts the whole path [m].

Kinds (the published model's types):
    figure_eight  xd = r sin(2 W t), yd = r (cos(W t) - 1)   (default, r=1, W=0.25)
    circle        xd = r sin(W t),   yd = r (1 - cos(W t)), r stepping by
                  ``radius_step`` every ``radius_step_period`` seconds
    line          xd = x0 + vx t,    yd = y0 + vy t           (x0=1, vy=0.25)
    fixed_point   xd = px, yd = py                             ((1, -2))
    waypoints     a path of h (``path``: a core.path TimedPath, e.g. waypoints
                  timed within the robot's limits, see core/path.py)
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

#: The curves defined by their parameters alone (``waypoints`` also needs a path).
BUILT_IN = ("figure_eight", "circle", "line", "fixed_point")
TRAJECTORIES = (*BUILT_IN, "waypoints")


class RefSample(NamedTuple):
    xd: float
    yd: float
    vxd: float
    vyd: float
    axd: float
    ayd: float


@dataclass(frozen=True)
class Trajectory:
    """A reference trajectory of point h (see the module docstring)."""

    kind: str = "figure_eight"
    radius: float = 1.0  # [m] r
    omega: float = 0.25  # [rad/s] W
    start_time: float = 0.0  # [s] trajectory time zero
    end_time: float = math.inf  # [s] hold the last point after this
    offset: tuple[float, float] = (0.0, 0.0)  # [m]
    radius_step: float = -0.1  # [m] circle only
    radius_step_period: float = 60.0  # [s] circle only
    line_start: tuple[float, float] = (1.0, 0.0)  # [m]
    line_velocity: tuple[float, float] = (0.0, 0.25)  # [m/s]
    point: tuple[float, float] = (1.0, -2.0)  # [m]
    path: Any = None  # waypoints only: a core.path TimedPath (sample(tau) -> RefSample)

    def __post_init__(self) -> None:
        if self.kind not in TRAJECTORIES:
            raise ValueError(f"unknown trajectory {self.kind!r}: expected one of {', '.join(TRAJECTORIES)}")
        if not (self.radius > 0.0 and math.isfinite(self.radius)):
            raise ValueError(f"radius must be positive, got {self.radius!r}")
        if not math.isfinite(self.omega):
            raise ValueError(f"omega must be finite, got {self.omega!r}")
        if self.radius_step_period <= 0.0:
            raise ValueError("radius_step_period must be positive")
        if self.end_time < self.start_time:
            raise ValueError("end_time must not be before start_time")
        if self.kind == "waypoints" and self.path is None:
            raise ValueError("trajectory 'waypoints' needs a path (a waypoints file)")

    def sample(self, t: float) -> RefSample:
        """Desired position, velocity and acceleration of h at time ``t`` [s]."""
        hold = False
        if t < self.start_time:
            tau, hold = 0.0, True
        elif t > self.end_time:
            tau, hold = self.end_time - self.start_time, True
        else:
            tau = t - self.start_time
        ox, oy = self.offset
        kind = self.kind
        if kind == "figure_eight":
            r, W = self.radius, self.omega
            s2, c2 = math.sin(2.0 * W * tau), math.cos(2.0 * W * tau)
            s1, c1 = math.sin(W * tau), math.cos(W * tau)
            ref = (r * s2, r * (c1 - 1.0), 2.0 * r * W * c2, -r * W * s1,
                   -4.0 * r * W * W * s2, -r * W * W * c1)
        elif kind == "circle":
            W = self.omega
            r = self.radius + self.radius_step * math.floor(tau / self.radius_step_period)
            r = max(r, 0.0)
            s1, c1 = math.sin(W * tau), math.cos(W * tau)
            ref = (r * s1, r * (1.0 - c1), r * W * c1, r * W * s1, -r * W * W * s1, r * W * W * c1)
        elif kind == "waypoints":
            ref = self.path.sample(tau)
        elif kind == "line":
            (x0, y0), (vx, vy) = self.line_start, self.line_velocity
            ref = (x0 + vx * tau, y0 + vy * tau, vx, vy, 0.0, 0.0)
        else:
            ref = (self.point[0], self.point[1], 0.0, 0.0, 0.0, 0.0)
        if hold:
            return RefSample(ref[0] + ox, ref[1] + oy, 0.0, 0.0, 0.0, 0.0)
        return RefSample(ref[0] + ox, ref[1] + oy, ref[2], ref[3], ref[4], ref[5])
