"""Reference trajectories for point h, with analytic velocity and acceleration.

``sample(t)`` returns a :class:`RefSample` ``(xd, yd, vxd, vyd, axd, ayd)``
[m, m, m/s, m/s, m/s^2, m/s^2]. The trajectory starts at ``start_time`` [s]:
before it the reference holds its initial point with zero velocity; after
``end_time`` (if set) it holds its final point (no extrapolation).
``offset`` shifts the whole path [m] (the excitation's figure eight is
centred on it).

Kinds (the published model's types):
    figure_eight  xd = r sin(2 W t), yd = r (cos(W t) - 1)   (default, r=1, W=0.25)
    circle        xd = r sin(W t),   yd = r (1 - cos(W t)), r stepping by
                  ``radius_step`` every ``radius_step_period`` seconds
    line          xd = x0 + vx t,    yd = y0 + vy t           (x0=1, vy=0.25)
    fixed_point   xd = px, yd = py                             ((1, -2))
    waypoints     a path of h (``path``: a core.path.timing TimedPath, e.g. waypoints
                  timed within the robot's limits, see core/path/)
    excitation    a figure eight for identification (:func:`excitation_sample`):
                  xd = (Sx/2) sin(phi), yd = (Sy/2) sin(2 phi) around ``offset``,
                  its phase rate sweeping so that the speed of h sweeps its range
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

from .numeric import all_finite

#: The curves defined by their parameters alone (``waypoints`` also needs a path).
BUILT_IN = ("figure_eight", "circle", "line", "fixed_point", "excitation")
TRAJECTORIES = (*BUILT_IN, "waypoints")


class RefSample(NamedTuple):
    xd: float
    yd: float
    vxd: float
    vyd: float
    axd: float
    ayd: float


def advanced(ref: RefSample, dt: float) -> RefSample:
    """The sample ``dt`` [s] later along its own velocity and acceleration (the acceleration held);
    the sample as it is where moving it on would overflow (values near the float range's ends)."""
    moved = RefSample(ref.xd + (ref.vxd + 0.5 * ref.axd * dt) * dt, ref.yd + (ref.vyd + 0.5 * ref.ayd * dt) * dt,
                      ref.vxd + ref.axd * dt, ref.vyd + ref.ayd * dt, ref.axd, ref.ayd)
    return moved if all_finite(*moved) else ref


def advance_span(stamp: int, interval: int, now: int) -> int:
    """How far [ns] to move on a reference sample stamped ``stamp`` to use it at ``now``: its age,
    but never before its stamp and never by more than ``interval`` (the spacing of the samples,
    0 when unknown): the sample stands for the reference until the next one is due, not beyond."""
    return min(max(now - stamp, 0), max(interval, 0))


def sample_at(ref: RefSample, stamp: int, interval: int, now: int) -> tuple[RefSample, int]:
    """(the sample, its stamp [ns]) of ``ref`` (stamped ``stamp``) moved on to ``now`` within
    ``interval`` (:func:`advance_span`, :func:`advanced`)."""
    span = advance_span(stamp, interval, now)
    return (advanced(ref, span * 1e-9), stamp + span) if span else (ref, stamp)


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
    path: Any = None  # waypoints only: a core.path.timing TimedPath (sample(tau) -> RefSample)
    excitation_size: tuple[float, float] = (4.0, 2.0)  # [m] excitation only: (Sx, Sy), the extents
    excitation_speed: tuple[float, float] = (0.1, 0.7)  # [m/s] excitation only: peak speed of h, slowest and fastest
    excitation_sweep_period: float = 27.5  # [s] excitation only: slowest -> fastest -> slowest

    @classmethod
    def from_params(cls, p, path: Any = None, end_time: float = math.inf) -> "Trajectory":
        """From ``reference_trajectory`` parameters (see params.py); ``path``:
        the timed path of a waypoints file, which the caller loads."""
        return cls(
            kind=p["trajectory"], radius=p["radius"], omega=p["omega"], start_time=p["start_time"], end_time=end_time,
            offset=tuple(p["offset"]), radius_step=p["radius_step"], radius_step_period=p["radius_step_period"],
            line_start=tuple(p["line_start"]), line_velocity=tuple(p["line_velocity"]), point=tuple(p["point"]),
            excitation_size=tuple(p["excitation_size"]),
            excitation_speed=tuple(p["excitation_speed"]), excitation_sweep_period=p["excitation_sweep_period"],
            path=path,
        )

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
        if self.kind == "excitation":
            check_excitation(self.excitation_size, self.excitation_speed, self.excitation_sweep_period)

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
        elif kind == "excitation":
            ref = excitation_sample(tau, self.excitation_size, self.excitation_speed, self.excitation_sweep_period)
        else:
            ref = (self.point[0], self.point[1], 0.0, 0.0, 0.0, 0.0)
        if hold:
            return RefSample(ref[0] + ox, ref[1] + oy, 0.0, 0.0, 0.0, 0.0)
        return RefSample(ref[0] + ox, ref[1] + oy, ref[2], ref[3], ref[4], ref[5])


def check_excitation(size: tuple[float, float], speed: tuple[float, float], sweep_period: float) -> None:
    """Raise ValueError unless the excitation's size, speeds and sweep period make sense."""
    if not all(v > 0.0 and math.isfinite(v) for v in size):
        raise ValueError(f"excitation_size must be two positive extents [m], got {list(size)}")
    lo, hi = speed
    if not (0.0 < lo <= hi and math.isfinite(hi)):
        raise ValueError(f"excitation_speed must be [slowest, fastest] with 0 < slowest <= fastest [m/s], got {list(speed)}")
    if not (sweep_period > 0.0 and math.isfinite(sweep_period)):
        raise ValueError(f"excitation_sweep_period must be positive [s], got {sweep_period!r}")


def excitation_sample(tau: float, size: tuple[float, float], speed: tuple[float, float],
                      sweep_period: float) -> tuple[float, ...]:
    """Position, velocity and acceleration of h on the excitation path at ``tau`` [s].

    A lemniscate of Gerono (a figure eight) filling the box ``size`` = (Sx, Sy)
    [m] around the origin (its crossing point; the trajectory's ``offset``
    moves it), with A = (Sx/2, Sy/2)::

        p(phi) = (Ax sin phi, Ay sin 2 phi)
        phi'   = Om(tau) = Om_lo + (Om_hi - Om_lo) (1 - cos(2 pi tau / P)) / 2
        v = p'(phi) phi',   a = p''(phi) phi'^2 + p'(phi) phi''

    The peak speed over a loop, |p'(0)| phi' = sqrt(Ax^2 + 4 Ay^2) phi',
    sweeps from ``speed[0]`` (at tau = 0, P, 2P, ...) to ``speed[1]`` (at P/2)
    with the sweep period P [s]; along each loop the speed also varies (about
    1:2 for the default box) and the curvature changes sign, so that u, u',
    w and w' all vary over a wide range, as the least squares of
    :mod:`~unicycle_control.core.identification` need. A sweep period that is
    not a whole number of loops (the default 27.5 s is about 0.6 of the
    default's mean loop, 44 s) puts the fastest part of each sweep on another
    stretch of the path, so that speed and turn rate do not vary together.
    """
    (sx, sy), (v_lo, v_hi) = size, speed
    ax, ay = 0.5 * sx, 0.5 * sy
    peak = math.hypot(ax, 2.0 * ay)  # |dp/dphi| at phi = 0, its largest value
    om_lo, om_hi = v_lo / peak, v_hi / peak
    k = 2.0 * math.pi / sweep_period
    half = 0.5 * (om_hi - om_lo)
    phi = om_lo * tau + half * (tau - math.sin(k * tau) / k)
    dphi = om_lo + half * (1.0 - math.cos(k * tau))
    ddphi = half * k * math.sin(k * tau)
    s1, c1 = math.sin(phi), math.cos(phi)
    s2, c2 = math.sin(2.0 * phi), math.cos(2.0 * phi)
    px, py = ax * c1, 2.0 * ay * c2  # dp/dphi
    qx, qy = -ax * s1, -4.0 * ay * s2  # d2p/dphi2
    return (ax * s1, ay * s2, px * dphi, py * dphi,
            qx * dphi * dphi + px * ddphi, qy * dphi * dphi + py * ddphi)
