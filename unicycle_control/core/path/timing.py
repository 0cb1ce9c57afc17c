"""Paths timed within the robot's limits (toppra), and timed points as given.

Timing: a speed profile s(t) from rest to rest with, on h's path
(v = |h'| = s', kappa the curvature of r, theta its tangent angle)::

    v <= m u_max,  |theta'| = |kappa v| <= m w_max,
    |v'| <= m du_max,  |theta''| = |kappa' v^2 + kappa v'| <= m dw_max

and, given the offset ``a`` of h, on the base's forward velocity u::

    |u| = v cos(delta) <= m u_max,
    |u'| = |cos(delta) v' - a kappa' tan(delta) v^2| <= m du_max,
    sin(delta) = a kappa

with ``margin`` m (0 < m <= 1) leaving (1 - m) of every limit to the
controller's corrections. Where the limits apply: the reference is h's, so
the limits are imposed on h's path, as the commands (u, w) of a base that
follows it: |h'|^2 = u^2 + a^2 w^2 gives u <= v exactly, and w = theta'
once the heading psi of the base has settled on the curve at the offset
delta = theta - psi that keeps h on it (sin delta = a kappa, which needs a
radius of curvature above a; |a kappa| is capped at ``SETTLED_SIN_MAX``).
The base's exact commands depend on its heading, which lags (w = (v/a)
sin(theta - psi), psi' = w) and is no property of the path (it depends on
where the robot starts and on the controller), so the settled base is the
model; the benchmark checks the exact ideal commands along the published
reference too (:func:`.feasibility.limit_usage`). The u constraints matter:
without them the base's u' reaches 1.07-1.18x du_max at the corner spirals
of the examples and 3-5 % of the Case I commands are limited; with them
0-3 % (the exact base's u' still reaches 1.00-1.12x du_max for a moment,
while its heading turns in).

Time parameterisation by toppra (TOPP-RA, reachability analysis): the path
is handed to it as the "joints" q = (s, theta(s), b(s)), b the settled
base's distance (b' = cos delta), so its joint velocity and acceleration
constraints are exactly the limits above. A hand-written forward-backward
pass over the same grid (speed caps min(m u_max, m w_max/|kappa|), then
|v'| <= m du_max forwards and backwards; ``bench/bench_paths.py`` prints
both) is 3-7 % faster but ignores the coupled bounds (theta'' and u' depend
on v' and v^2 at once), and on the three example paths asks for 1.26x,
1.68x and 1.66x dw_max at the corner spirals. Adding those bounds by hand is what TOPP-RA already does
(its per-gridpoint LPs take any constraint linear in v' and v^2), so
toppra it is.
toppra's solution is piecewise constant in s'' between gridpoints; the
reference follows it exactly (s(t) quadratic on each piece), so the
published velocity is continuous and the acceleration is piecewise
continuous. toppra (which imports matplotlib.pyplot) is imported only when
an untimed path is timed.

Timed points (t_i, x_i, y_i) are followed as given: a cubic spline through
them (scipy.interpolate.CubicSpline, C2) gives h, h' and h''.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..limits import Limits
from ..trajectory import RefSample
from .curve import Curve, curvature, round_corners
from .waypoints import GRID_STEP, MIN_GRID, PathError, check_waypoints, read_waypoints

if TYPE_CHECKING:  # imported where the splines are made (start-up time)
    import scipy.interpolate

#: Largest |sin delta| = |a kappa| of the settled base's heading offset (a kappa >= 1 has none).
SETTLED_SIN_MAX = 0.95
#: Fraction by which time_curve may lower a start speed to one the limits can stop from.
START_SLACK = 0.05


class TimedPath(Protocol):
    """A timed path of h: t in [0, duration] [s]."""

    duration: float

    def sample(self, tau: float) -> RefSample: ...


@dataclass(frozen=True)
class PathSettings:
    """How untimed points become a timed path (module docstring)."""

    limits: Limits = field(default_factory=Limits)
    margin: float = 0.8  # fraction m of each limit the timing may use
    tolerance: float = 0.2  # [m] largest corner cut
    a: float | None = 0.2  # [m] offset of h; None: no constraints on the settled base's u

    def __post_init__(self) -> None:
        if not (0.0 < self.margin <= 1.0):
            raise PathError(f"limit margin must be in (0, 1], got {self.margin!r}")
        if not (self.tolerance > 0.0 and math.isfinite(self.tolerance)):
            raise PathError(f"corner tolerance must be a positive number of metres, got {self.tolerance!r}")
        if self.a is not None and not (self.a > 0.0 and math.isfinite(self.a)):
            raise PathError(f"a must be a positive number of metres, got {self.a!r}")


def _toppra_path(curve: Curve, a: float | None):
    """The curve as toppra's joints: q' and q'' of (arc length, tangent
    angle) and, with ``a``, of the settled base's distance b (b' = cos delta,
    b'' = -a kappa' tan delta, sin delta = a kappa; module docstring).
    Positions are not needed by velocity and acceleration constraints."""
    from toppra.interpolator import AbstractGeometricPath

    class TangentPath(AbstractGeometricPath):
        def __call__(self, path_positions, order=0):
            s = np.atleast_1d(np.asarray(path_positions, dtype=float))
            speed, dtheta, ddtheta = curvature(curve, s)
            if order == 1:
                cols = [speed, dtheta]
            elif order == 2:
                d1, d2 = (np.atleast_2d(curve(s, k)) for k in (1, 2))
                cols = [(d1 * d2).sum(axis=1) / speed, ddtheta]
            else:
                raise ValueError(f"path derivative of order {order} not provided")
            if a is not None:
                sin_d = np.clip(a * dtheta / speed, -SETTLED_SIN_MAX, SETTLED_SIN_MAX)
                cos_d = np.sqrt(1.0 - sin_d * sin_d)
                kappa1 = ddtheta / speed**2  # d kappa / ds on the unit-speed curve
                cols.append(cos_d * speed if order == 1 else -a * kappa1 * sin_d / cos_d * speed**2)
            out = np.column_stack(cols)
            return out[0] if np.ndim(path_positions) == 0 else out

        @property
        def dof(self):
            return 2 if a is None else 3

        @property
        def path_interval(self):
            return np.array([curve.s0, curve.s1])

        @property
        def waypoints(self):
            return None

    return TangentPath()


@dataclass(frozen=True)
class CurveTiming:
    """h(t) = r(s(t)) with s'' constant on each grid interval [t_i, t_i+1]."""

    curve: Curve
    s: np.ndarray  # [m] gridpoints, N + 1
    t: np.ndarray  # [s] time at each gridpoint, t[0] = 0
    sd: np.ndarray  # [m/s] s' at each gridpoint
    sdd: np.ndarray  # [m/s^2] s'' on each interval, N

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    def progress(self, tau: float) -> tuple[float, float, float]:
        """(s, s', s'') at time tau [s] (held at the ends)."""
        if tau <= 0.0:
            return float(self.s[0]), float(self.sd[0]), 0.0
        if tau >= self.t[-1]:
            return float(self.s[-1]), float(self.sd[-1]), 0.0
        i = int(np.searchsorted(self.t, tau, side="right")) - 1
        dt = tau - self.t[i]
        sdd = float(self.sdd[i])
        return float(self.s[i] + self.sd[i] * dt + 0.5 * sdd * dt * dt), float(self.sd[i] + sdd * dt), sdd

    def sample(self, tau: float) -> RefSample:
        """h, h' = r' s', h'' = r'' s'^2 + r' s'' at time tau [s]."""
        s, sd, sdd = self.progress(tau)
        if tau < 0.0 or tau > self.t[-1]:
            sd, sdd = 0.0, 0.0
        p, d1, d2 = self.curve(s), self.curve(s, 1), self.curve(s, 2)
        return RefSample(float(p[0]), float(p[1]), float(d1[0] * sd), float(d1[1] * sd),
                         float(d2[0] * sd * sd + d1[0] * sdd), float(d2[1] * sd * sd + d1[1] * sdd))


def time_curve(curve: Curve, settings: PathSettings, v_start: float = 0.0) -> CurveTiming:
    """The time-optimal speed profile along ``curve`` within the margin x
    the limits of ``settings`` (module docstring), from speed ``v_start``
    [m/s] to rest. Raises PathError when toppra finds none.

    A start speed at most START_SLACK above the highest one from which the
    limits still allow a stop on this grid starts at that one instead: a
    path braking for a corner ahead runs on the boundary of what its own
    grid allows, and a curve cut from it at that speed has other
    gridpoints (toppra itself lowers a speed by 0.1 % when a step is just
    infeasible)."""
    import toppra
    from toppra import constraint

    toppra.setup_logging("CRITICAL")
    limits, m, a = settings.limits, settings.margin, settings.a
    speeds, accels = [limits.u_max, limits.w_max], [limits.du_max, limits.dw_max]
    if a is not None:
        speeds, accels = speeds + [limits.u_max], accels + [limits.du_max]
    vel = constraint.JointVelocityConstraint(np.array([[-m * v, m * v] for v in speeds]))
    acc = constraint.JointAccelerationConstraint(np.array([[-m * v, m * v] for v in accels]),
                                                 discretization_scheme=constraint.DiscretizationType.Interpolation)
    count = max(MIN_GRID, int(math.ceil(curve.length / GRID_STEP)))
    grid = np.linspace(curve.s0, curve.s1, count + 1)
    algo = toppra.algorithm.TOPPRA([vel, acc], _toppra_path(curve, a), gridpoints=grid, solver_wrapper="seidel")
    _, sd, _, controllable = algo.compute_parameterization(float(v_start), 0.0, return_data=True)
    if sd is None and v_start > 0.0 and np.isfinite(controllable[0]).all():
        highest = math.sqrt(max(float(controllable[0, 1]), 0.0))  # K holds squared speeds
        if highest >= (1.0 - START_SLACK) * v_start:
            _, sd, _ = algo.compute_parameterization(highest, 0.0)
    if sd is None or not np.isfinite(sd).all():
        raise PathError(f"no speed profile within the limits along the path ({curve.length:.2f} m from {v_start:.2f} m/s)")
    sd = np.maximum(sd, 0.0)
    sd[-1] = 0.0
    ds = np.diff(grid)
    dt = 2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12)
    sdd = (sd[1:] - sd[:-1]) / dt
    return CurveTiming(curve, grid, np.concatenate([[0.0], np.cumsum(dt)]), sd, sdd)


@dataclass(frozen=True)
class TimedPoints:
    """Points timed by the user: a C2 cubic spline through (t_i, x_i, y_i), t from t_0."""

    spline: scipy.interpolate.CubicSpline
    t0: float
    duration: float

    def sample(self, tau: float) -> RefSample:
        if tau < 0.0 or tau > self.duration:
            x, y = self.spline(min(max(tau, 0.0), self.duration) + self.t0)
            return RefSample(float(x), float(y), 0.0, 0.0, 0.0, 0.0)
        t = tau + self.t0
        (x, y), (vx, vy), (ax, ay) = (self.spline(t, k) for k in (0, 1, 2))
        return RefSample(float(x), float(y), float(vx), float(vy), float(ax), float(ay))


@dataclass(frozen=True)
class HeldPoint:
    """A point held at rest (a stopped reference)."""

    x: float
    y: float
    duration: float = 0.0

    def sample(self, tau: float) -> RefSample:
        return RefSample(self.x, self.y, 0.0, 0.0, 0.0, 0.0)


def timed_points(t: np.ndarray, xy: np.ndarray) -> TimedPoints:
    """Follow (t, x, y) as given: time 0 of the path is t_0."""
    t = np.asarray(t, dtype=float)
    check_waypoints(xy, t)
    from scipy.interpolate import CubicSpline

    return TimedPoints(CubicSpline(t, np.asarray(xy, dtype=float)), float(t[0]), float(t[-1] - t[0]))


def plan(t: np.ndarray | None, xy: np.ndarray, settings: PathSettings) -> TimedPath:
    """The timed path for waypoints: as given if timed, else rounded and timed."""
    if t is not None:
        return timed_points(t, xy)
    return time_curve(round_corners(xy, settings.tolerance), settings)


def load_path(file: str | FilePath, settings: PathSettings) -> TimedPath:
    """:func:`plan` for the waypoints of a file (raises PathError)."""
    t, xy = read_waypoints(file)
    return plan(t, xy, settings)


def settings_from_params(ref) -> PathSettings:
    """The PathSettings of ``reference_trajectory``'s parameters."""
    return PathSettings(Limits.from_params(ref), ref["limit_margin"],
                        ref["corner_tolerance"], ref["a"])


def path_from_params(ref) -> TimedPath:
    """The timed path of ``reference_trajectory``'s parameters (``waypoints``
    file, ``corner_tolerance``, ``limit_margin``, the limits); raises PathError."""
    if ref["trajectory"] == "path":
        raise PathError("trajectory 'path' comes from a nav_msgs/Path topic: only the ROS node has it")
    if not ref["waypoints"]:
        raise PathError("trajectory 'waypoints' needs a waypoints file (parameter waypoints)")
    return load_path(ref["waypoints"], settings_from_params(ref))
