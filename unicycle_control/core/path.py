"""Paths of point h: a smooth curve through waypoints, timed within the robot's limits.

Geometry (untimed points p_0 .. p_n):

1. every interior corner p_i (turning angle D_i between the segments) is
   rounded by a symmetric spiral of length l whose curvature rises from
   zero and falls back, kappa(x) = (2 D_i / l) sin^2(pi x / l): tangent to
   both segments with zero curvature at its ends (G2, and kappa' is
   continuous too). It starts and ends at a distance d_i from the corner,
   the largest that keeps it within ``tolerance`` [m] of the corner and at
   most half of each adjacent segment, so the curve passes through p_0 and
   p_n, along the straight parts, and within ``tolerance`` of every corner;
2. the lines and blends are sampled every ``SPACING`` metres and one quintic
   interpolating spline (scipy.interpolate.make_interp_spline, k = 5, C4)
   r(s) = (x(s), y(s)) is fitted through the samples against their
   cumulative chord length s, which is the arc length to O((ds kappa)^2).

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
reference too (:func:`limit_usage`). The u constraints matter: without them
the base's u' reached 1.07-1.18x du_max at the corner spirals of the
examples and 3-5 % of the Case I commands were limited; with them 0-3 %
(the exact base's u' still reaches 1.00-1.12x du_max for a moment, while
its heading turns in).

Time parameterisation by toppra (TOPP-RA, reachability analysis): the path
is handed to it as the "joints" q = (s, theta(s), b(s)), b the settled
base's distance (b' = cos delta), so its joint velocity and acceleration
constraints are exactly the limits above. Tried against a hand-written
forward-backward pass over the same grid (speed caps min(m u_max, m
w_max/|kappa|), then |v'| <= m du_max forwards and backwards;
``bench/bench_paths.py`` prints both): the pass is 3-7 % faster but
ignores the coupled bounds (theta'' and u' depend on v' and v^2 at once),
and on the three example paths asked for 1.26x, 1.68x and 1.66x dw_max at
the corner spirals. Adding those bounds by hand is what TOPP-RA already does
(its per-gridpoint LPs take any constraint linear in v' and v^2), so
toppra it is.
toppra's solution is piecewise constant in s'' between gridpoints; the
reference follows it exactly (s(t) quadratic on each piece), so the
published velocity is continuous and the acceleration is piecewise
continuous. toppra (which imports matplotlib.pyplot) is imported only when
an untimed path is timed.

Timed points (t_i, x_i, y_i) are followed as given: a cubic spline through
them (scipy.interpolate.CubicSpline, C2) gives h, h' and h''.

Every path holds its first point (at rest) before t = 0 and its last point
(at rest) after its duration.

What a path may cost: :func:`check_waypoints` refuses, in one line and
before anything is allocated, points whose timing would not fit in bounded
time and memory, whether they come from a file or from the ``path`` topic:
more than MAX_POINTS points (a file: more than MAX_FILE_BYTES), a
coordinate beyond MAX_COORDINATE or a time beyond MAX_TIME, consecutive
points closer than MIN_STEP and, untimed, a polyline longer than MAX_GRID x
GRID_STEP (toppra's gridpoints) or one whose rounding would take more than
MAX_CURVE_SAMPLES samples (one per SPACING of line, BLEND_SAMPLES per
bending point). A run's reference covers at most margin x u_max x its
duration of the path; the bounds do not depend on the run, so a node with
no end (duration 0) is bounded too.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field
from pathlib import Path as FilePath
from typing import TYPE_CHECKING, Callable, Protocol, Sequence

import numpy as np

from .geometry import base_velocity
from .limits import Limits
from .trajectory import RefSample

if TYPE_CHECKING:  # imported where the splines are made (start-up time)
    import scipy.interpolate

#: Sample spacing of the rounded polyline before the spline fit [m].
SPACING = 0.02
#: Distance between toppra gridpoints [m] (at least MIN_GRID points per path).
GRID_STEP = 0.02
MIN_GRID = 50
#: Largest |sin delta| = |a kappa| of the settled base's heading offset (a kappa >= 1 has none).
SETTLED_SIN_MAX = 0.95
#: Turns sharper than this [rad] are refused (the path turns back on itself).
MAX_TURN = math.radians(175.0)
#: Samples of a corner spiral (before the spline fit).
BLEND_SAMPLES = 801

# What a path may cost (module docstring): check_waypoints refuses more,
# before anything is allocated. The spline fit's memory and time grow with
# the samples of the rounded polyline, toppra's with its gridpoints.
#: Largest |x|, |y| of a point [m] (a local frame: coordinates resolve 1.2e-10 m, MIN_STEP / 1000).
MAX_COORDINATE = 1e6
#: Consecutive points closer than this [m] are the same point (the rounded
#: polyline's samples closer than 1e-9 m are merged: a curve needs room).
MIN_STEP = 1e-7
#: Largest |t| of a timed point [s].
MAX_TIME = 1e9
#: Most points of a path (a timed one: 10,000 points are 1,000 s at 10 Hz).
MAX_POINTS = 10_000
#: Largest waypoints file [bytes] (200 a point), refused before it is read.
MAX_FILE_BYTES = 200 * MAX_POINTS
#: Most samples of the rounded polyline of untimed points (one every SPACING
#: metres of line, BLEND_SAMPLES per bending point: about 1,200 bends).
MAX_CURVE_SAMPLES = 1_000_000
#: Most toppra gridpoints (GRID_STEP apart): untimed points at most
#: MAX_GRID x GRID_STEP = 500 m along, about 14 min at 0.8 x 0.75 m/s (a
#: default run, 200 s, drives at most 120 m of it).
MAX_GRID = 25_000


class PathError(ValueError):
    """Waypoints that cannot be followed (the message is one line)."""


class TimedPath(Protocol):
    """A timed path of h: t in [0, duration] [s]."""

    duration: float

    def sample(self, tau: float) -> RefSample: ...


# ---------------------------------------------------------------------------
# Input


def read_waypoints(file: str | FilePath) -> tuple[np.ndarray | None, np.ndarray]:
    """(t or None, xy) from a CSV or YAML file; raises PathError.

    CSV: a header line ``x,y`` or ``t,x,y`` (any column order, extra
    columns refused), then one point per line. YAML (``.yaml``/``.yml``): a
    list of ``[x, y]`` / ``[t, x, y]`` rows or of ``{x:, y:}`` / ``{t:, x:,
    y:}`` mappings, at the top level or under the key ``points``.
    """
    file = FilePath(file)
    try:
        size = file.stat().st_size
        if size > MAX_FILE_BYTES:
            raise PathError(f"{file}: {size:,} bytes, more than the {MAX_FILE_BYTES:,} of a waypoints file "
                            f"(at most {MAX_POINTS:,} points)")
        text = file.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise PathError(f"cannot read waypoints file {str(file)!r}: {getattr(exc, 'strerror', None) or exc}") from None
    if file.suffix.lower() in (".yaml", ".yml"):
        rows, columns = _yaml_rows(text, file)
    else:
        rows, columns = _csv_rows(text, file)
    if len(rows) > MAX_POINTS:
        raise PathError(f"{file}: {len(rows):,} points, more than {MAX_POINTS:,}")
    try:
        table = np.array(rows, dtype=float).reshape(len(rows), len(columns))
    except (TypeError, ValueError):
        raise PathError(f"{file}: every point must hold the numbers {', '.join(columns)}") from None
    t = table[:, columns.index("t")] if "t" in columns else None
    xy = np.column_stack([table[:, columns.index("x")], table[:, columns.index("y")]])
    check_waypoints(xy, t, where=str(file))
    return t, xy


def _csv_rows(text: str, file: FilePath) -> tuple[list[list[str]], list[str]]:
    lines = [row for row in csv.reader(text.splitlines()) if row and any(c.strip() for c in row)]
    if not lines:
        raise PathError(f"{file}: empty waypoints file (expected a header x,y or t,x,y)")
    columns = [c.strip().lower() for c in lines[0]]
    if sorted(columns) not in (["x", "y"], ["t", "x", "y"]):
        raise PathError(f"{file}: header must be x,y or t,x,y, got {','.join(lines[0])!r}")
    rows = lines[1:]
    for i, row in enumerate(rows, start=2):
        if len(row) != len(columns):
            raise PathError(f"{file}: line {i} has {len(row)} values, expected {len(columns)}")
    return rows, columns


def _yaml_rows(text: str, file: FilePath) -> tuple[list, list[str]]:
    import yaml

    try:  # libyaml's parser where PyYAML has it: the same values, about four times faster
        data = yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))
    except yaml.YAMLError as exc:
        raise PathError(f"{file}: not valid YAML ({str(exc).splitlines()[0]})") from None
    if isinstance(data, dict):
        data = data.get("points")
    if not isinstance(data, list) or not data:
        raise PathError(f"{file}: expected a list of points (or a mapping with 'points')")
    if all(isinstance(p, dict) for p in data):
        columns = ["t", "x", "y"] if all("t" in p for p in data) else ["x", "y"]
        if any(set(p) - {"t", "x", "y"} or not {"x", "y"} <= set(p) for p in data):
            raise PathError(f"{file}: every point needs x and y (and optionally t), nothing else")
        return [[p[c] for c in columns] for p in data], columns
    lengths = {len(p) if isinstance(p, list) else -1 for p in data}
    if lengths == {2}:
        return data, ["x", "y"]
    if lengths == {3}:
        return data, ["t", "x", "y"]
    raise PathError(f"{file}: every point must be [x, y] or every point [t, x, y]")


def check_waypoints(xy: np.ndarray, t: np.ndarray | None = None, where: str = "path") -> None:
    """Raise PathError unless the points can be followed: at least two and at
    most MAX_POINTS, finite and within MAX_COORDINATE of the origin, no two
    consecutive ones within MIN_STEP, times (if any) increasing and within MAX_TIME;
    untimed ones within what their timing may cost (:func:`check_cost`)."""
    xy = np.asarray(xy, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2 or len(xy) < 2:
        raise PathError(f"{where}: need at least two points, got {len(xy)}")
    if len(xy) > MAX_POINTS:
        raise PathError(f"{where}: {len(xy):,} points, more than {MAX_POINTS:,}")
    bad = ~np.isfinite(xy).all(axis=1) | (~np.isfinite(t) if t is not None else False)
    if bad.any():
        raise PathError(f"{where}: point {int(np.argmax(bad)) + 1} is not a finite number (NaN or inf)")
    far = (np.abs(xy) > MAX_COORDINATE).any(axis=1)
    if far.any():
        i = int(np.argmax(far))
        raise PathError(f"{where}: point {i + 1} ({xy[i, 0]:g}, {xy[i, 1]:g}) is beyond {MAX_COORDINATE:g} m "
                        "of the origin (use a local frame)")
    if t is not None and (np.abs(t) > MAX_TIME).any():
        i = int(np.argmax(np.abs(t) > MAX_TIME))
        raise PathError(f"{where}: point {i + 1} has t = {t[i]:g}, beyond {MAX_TIME:g} s")
    steps = np.hypot(*np.diff(xy, axis=0).T)
    if (steps < MIN_STEP).any():
        i = int(np.argmax(steps < MIN_STEP))
        raise PathError(f"{where}: points {i + 1} and {i + 2} are the same point ({xy[i, 0]:g}, {xy[i, 1]:g}; "
                        f"closer than {MIN_STEP:g} m)")
    if t is not None and not (np.diff(t) > 0.0).all():
        i = int(np.argmax(np.diff(t) <= 0.0))
        raise PathError(f"{where}: times must increase, point {i + 2} has t = {t[i + 1]:g} after {t[i]:g}")
    if t is None:
        check_cost(xy, steps, where)


def check_cost(xy: np.ndarray, steps: np.ndarray, where: str = "path") -> None:
    """Raise PathError when timing the untimed points ``xy`` (finite, within
    MAX_COORDINATE; ``steps`` [m] the lengths of their segments) would take
    more than MAX_GRID toppra gridpoints (a polyline longer than MAX_GRID x
    GRID_STEP metres; the rounded curve is no longer) or MAX_CURVE_SAMPLES
    samples of the rounded polyline (at most ceil(step / SPACING) + 1 per
    segment and BLEND_SAMPLES per bending point; :func:`round_corners`)."""
    length = float(steps.sum())
    if length > MAX_GRID * GRID_STEP:
        raise PathError(f"{where}: {length:,.1f} m long, more than the {MAX_GRID * GRID_STEP:,.0f} m that can be timed "
                        f"({MAX_GRID:,} gridpoints {GRID_STEP:g} m apart; split the path)")
    bends, samples = rounding_samples(xy, steps)
    if samples > MAX_CURVE_SAMPLES:
        raise PathError(f"{where}: {bends:,} bending points make {samples:,} samples of the rounded polyline, more "
                        f"than {MAX_CURVE_SAMPLES:,} ({BLEND_SAMPLES} a bend, one per {SPACING:g} m; thin the points)")


def rounding_samples(xy: np.ndarray, steps: np.ndarray) -> tuple[int, int]:
    """(bending points, samples): how many points of ``xy`` :func:`round_corners`
    rounds (every turn over 1e-6 rad, none missed) and at most how many
    samples its polyline takes (``steps`` [m] the segments' lengths)."""
    seg = np.diff(xy, axis=0) / steps[:, None]
    bends = int(((seg[:-1] * seg[1:]).sum(axis=1) < math.cos(0.999e-6)).sum())
    return bends, 1 + int(np.ceil(steps / SPACING).sum()) + len(steps) + BLEND_SAMPLES * bends


# ---------------------------------------------------------------------------
# Geometry


@dataclass(frozen=True)
class Curve:
    """r(s) on [s0, s1]: a planar spline parameterised by arc length s [m]."""

    spline: scipy.interpolate.BSpline
    s0: float
    s1: float

    @property
    def length(self) -> float:
        return self.s1 - self.s0

    def __call__(self, s, order: int = 0) -> np.ndarray:
        """d^order r / ds^order at s (scalar -> (2,), array -> (N, 2))."""
        return self.spline(np.clip(s, self.s0, self.s1), nu=order)

    def part(self, s0: float, s1: float) -> "Curve":
        """The same curve restricted to [s0, s1]."""
        return Curve(self.spline, max(s0, self.s0), min(s1, self.s1))


def _unit_blend(turn: float) -> tuple[np.ndarray, float, float]:
    """The corner spiral of length 1 turning by ``turn`` [rad] (> 0, left),
    starting at the origin along +x: kappa(x) = 2 turn sin^2(pi x), so
    theta(x) = turn (x - sin(2 pi x) / (2 pi)). Returns its points (N, 2),
    the distance d from its start to the corner (where the two tangent lines
    meet) and its distance to that corner."""
    x = np.linspace(0.0, 1.0, BLEND_SAMPLES)
    theta = turn * (x - np.sin(2.0 * np.pi * x) / (2.0 * np.pi))
    c, s = np.cos(theta), np.sin(theta)
    half = 0.5 * np.diff(x)
    pts = np.column_stack([np.concatenate([[0.0], np.cumsum(half * (c[1:] + c[:-1]))]),
                           np.concatenate([[0.0], np.cumsum(half * (s[1:] + s[:-1]))])])
    d = float(pts[-1, 0] - pts[-1, 1] / math.tan(turn))
    return pts, d, float(np.hypot(pts[:, 0] - d, pts[:, 1]).min())


def _corner_cut(turn: float, tolerance: float) -> float:
    """Distance d from the corner at which a blend of the given turn [rad]
    must start to pass ``tolerance`` [m] from the corner (the spiral scales
    linearly with its length)."""
    _, d, deviation = _unit_blend(turn)
    return tolerance * d / deviation


def _blend(corner: np.ndarray, t_in: np.ndarray, t_out: np.ndarray, d: float) -> np.ndarray:
    """Points of the corner spiral from corner - d t_in to corner + d t_out."""
    cross = float(t_in[0] * t_out[1] - t_in[1] * t_out[0])
    turn = math.acos(max(-1.0, min(1.0, float(t_in @ t_out))))
    pts, d_unit, _ = _unit_blend(turn)
    pts = pts * (d / d_unit)
    if cross < 0.0:
        pts[:, 1] = -pts[:, 1]
    normal = np.array([-t_in[1], t_in[0]])
    return corner - d * t_in + pts[:, :1] * t_in + pts[:, 1:] * normal


def round_corners(xy: np.ndarray, tolerance: float) -> Curve:
    """The C2 curve through the points with corners rounded within
    ``tolerance`` [m] (module docstring). Raises PathError."""
    if not (tolerance > 0.0 and math.isfinite(tolerance)):
        raise PathError(f"corner tolerance must be a positive number of metres, got {tolerance!r}")
    xy = np.asarray(xy, dtype=float)
    check_waypoints(xy)
    seg = np.diff(xy, axis=0)
    length = np.hypot(*seg.T)
    tangent = seg / length[:, None]
    cut = np.zeros(len(xy))  # d_i at every point (0: no blend)
    for i in range(1, len(xy) - 1):
        turn = math.acos(max(-1.0, min(1.0, float(tangent[i - 1] @ tangent[i]))))
        if turn > MAX_TURN:
            raise PathError(f"path turns back on itself at point {i + 1} ({math.degrees(turn):.0f} deg)")
        if turn > 1e-6:
            cut[i] = min(_corner_cut(turn, tolerance), 0.5 * length[i - 1], 0.5 * length[i])
    pieces = [xy[:1]]
    for i in range(len(seg)):
        a, b = xy[i] + cut[i] * tangent[i], xy[i + 1] - cut[i + 1] * tangent[i]
        span = float(np.hypot(*(b - a)))
        count = max(2, int(math.ceil(span / SPACING)) + 1)
        pieces.append(a + np.linspace(0.0, 1.0, count)[:, None] * (b - a))
        if cut[i + 1] > 0.0:
            pieces.append(_blend(xy[i + 1], tangent[i], tangent[i + 1], cut[i + 1]))
    pts = np.concatenate(pieces)
    step = np.hypot(*np.diff(pts, axis=0).T)
    pts = pts[np.concatenate([[True], step > 1e-9])]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
    k = min(5, len(pts) - 1)
    from scipy.interpolate import make_interp_spline  # here: 2-3 s of every node's start-up under load otherwise

    return Curve(make_interp_spline(s, pts, k=k), 0.0, float(s[-1]))


def curvature(curve: Curve, s) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(speed |r'|, theta' , theta'') of the tangent angle theta at s:
    theta' = (x'y'' - y'x'') / |r'|^2 (= kappa |r'|) and its derivative."""
    d1, d2, d3 = (np.atleast_2d(curve(s, k)) for k in (1, 2, 3))
    speed2 = (d1 * d1).sum(axis=1)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    cross1 = d1[:, 0] * d3[:, 1] - d1[:, 1] * d3[:, 0]
    dspeed2 = 2.0 * (d1 * d2).sum(axis=1)
    return np.sqrt(speed2), cross / speed2, (cross1 * speed2 - cross * dspeed2) / speed2**2


# ---------------------------------------------------------------------------
# Timing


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
    [m/s] to rest. Raises PathError when toppra finds none."""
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
    _, sd, _ = algo.compute_parameterization(float(v_start), 0.0)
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


# ---------------------------------------------------------------------------
# Replacing a path while it is followed


def lead_in(position: Sequence[float], velocity: Sequence[float], length: float) -> np.ndarray:
    """The points that start a replacement path at the present reference:
    the point itself and, while moving, a point ``length`` [m] straight
    ahead along the velocity, so the new curve leaves in the direction the
    reference moves (position and velocity continuous)."""
    p, v = np.asarray(position, dtype=float), np.asarray(velocity, dtype=float)
    speed = float(np.hypot(*v))
    if speed < 1e-6:
        return p[None, :]
    return np.array([p, p + length * v / speed])


def _joined(head: np.ndarray, xy: np.ndarray, reach: float) -> np.ndarray:
    """``head`` then the new points ``xy`` from the first one farther than
    ``reach`` from head[0], after the one nearest head[0] (among those no
    farther along the new path than the distance to its start plus reach: a
    planner's path starts at the robot's base, behind h)."""
    gap = np.hypot(*(xy - head[0]).T)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    nearest = int(np.argmin(np.where(along <= gap[0] + reach, gap, np.inf)))
    beyond = np.flatnonzero(gap[nearest:] > reach + 1e-6)
    return np.concatenate([head, xy[nearest + beyond[0]:]]) if len(beyond) else head


def replace_path(current: TimedPath, tau: float, xy: np.ndarray, settings: PathSettings) -> TimedPath:
    """A new path from the present reference of ``current`` at time ``tau``
    (its time 0 is ``tau``). At rest: from the reference point to the new
    points, those within ``tolerance`` of it skipped. Moving: a straight
    lead-in along the present velocity (:func:`lead_in`), 2 x ``tolerance``
    long, or if no speed profile exists from the present speed (a sharp
    turn right after it), long enough to stop on (v^2 / (2 m du_max)) plus
    a 90 deg corner; the new points within the lead-in are skipped. An empty
    ``xy`` stops the reference along ``current`` as soon as the limits allow."""
    ref = current.sample(tau)
    p, v = (ref.xd, ref.yd), (ref.vxd, ref.vyd)
    speed = math.hypot(*v)
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    if len(xy) == 0:
        return stop_path(current, tau, settings)
    if not np.isfinite(xy).all():
        raise PathError("path: a point is not a finite number (NaN or inf)")
    if speed < 1e-6:
        pts = _joined(lead_in(p, v, 0.0), xy, settings.tolerance)
        return time_curve(round_corners(pts, settings.tolerance), settings) if len(pts) > 1 else HeldPoint(*p)
    stop = speed * speed / (2.0 * settings.margin * settings.limits.du_max)
    leads = (2.0 * settings.tolerance, stop + _corner_cut(math.pi / 2.0, settings.tolerance))
    for length in leads:
        pts = _joined(lead_in(p, v, length), xy, length)
        try:
            return time_curve(round_corners(pts, settings.tolerance), settings, v_start=speed)
        except PathError:
            if length == leads[-1]:
                raise


def stop_path(current: TimedPath, tau: float, settings: PathSettings) -> TimedPath:
    """Come to rest from the present reference of ``current`` at ``tau``:
    along its own curve when it has one, else straight ahead."""
    ref = current.sample(tau)
    speed = math.hypot(ref.vxd, ref.vyd)
    reach = speed * speed / (2.0 * settings.margin * settings.limits.du_max)
    if isinstance(current, CurveTiming) and speed > 1e-6:
        s = current.progress(tau)[0]
        end = min(current.curve.s1, s + 1.02 * reach + 0.01)
        return time_curve(current.curve.part(s, end), settings, v_start=speed)
    if speed < 1e-6:
        return HeldPoint(ref.xd, ref.yd)
    ahead = lead_in((ref.xd, ref.yd), (ref.vxd, ref.vyd), 1.02 * reach + 0.01)
    return time_curve(round_corners(ahead, settings.tolerance), settings, v_start=speed)


class PathReference:
    """The reference of paths received one after another, each replacing
    the one before while it is followed (``reference_trajectory``'s
    ``trajectory: path``); t [s] is the caller's trajectory time.

    State: the path followed (``path``; None: no reference), its time 0 on
    t (``t0``), the last reference given out (:meth:`take`) and ``now``,
    where a new path starts: the time of the newest reference given out, or,
    while there is no path, the newest time reached (:meth:`tick`). A new
    path (:meth:`replace`) starts at ``now``:

    - while a path is followed: from its reference at ``now``, position and
      velocity continuous (:func:`replace_path`); an empty path brings the
      reference to rest along it (:func:`stop_path`);
    - after :meth:`stop` (a path that could not be followed): from the last
      reference given out, at rest;
    - the first path: from its own first point, at rest (an empty first
      path is ignored).
    """

    def __init__(self) -> None:
        self.path: TimedPath | None = None  # the path followed; None: no reference
        self.t0 = 0.0  # [s] time t of the path's time 0
        self.now = 0.0  # [s] where a new path starts
        self._last: RefSample | None = None  # the last reference given out

    def sample(self, t: float) -> RefSample | None:
        """The reference at t [s]; None when there is none. Changes nothing."""
        return None if self.path is None else self.path.sample(t - self.t0)

    def take(self, t: float) -> RefSample | None:
        """The reference at t [s], given out (published): a new path starts from it, or from a later one."""
        ref = self.sample(t)
        if ref is not None:
            self.now, self._last = max(self.now, t), ref
        return ref

    def tick(self, t: float) -> None:
        """Time t [s] has come: while there is no path, a new one starts at
        t (while one is followed, at the last reference given out)."""
        if self.path is None:
            self.now = max(self.now, t)

    def replace(self, xy: np.ndarray, settings: PathSettings) -> TimedPath | None:
        """Follow the points ``xy`` ((N, 2) [m]; N = 0: stop) from ``now`` on
        (class docstring), timed within ``settings``. Returns the new path
        (its time 0 is t = ``now``), or None for an empty first path (nothing
        changes). Raises PathError for points that cannot be followed (one
        point, NaN, two consecutive equal, or no speed profile), the state
        unchanged: the caller decides (``reference_trajectory`` calls :meth:`stop`)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if len(xy):
            check_waypoints(xy, where="path")
        if self.path is not None:
            current, tau = self.path, self.now - self.t0
        elif self._last is not None:
            current, tau = HeldPoint(self._last.xd, self._last.yd), 0.0
        elif len(xy):
            current, tau = HeldPoint(*xy[0]), 0.0
        else:
            return None
        self.path, self.t0 = replace_path(current, tau, xy, settings), self.now
        return self.path

    def stop(self) -> None:
        """No reference from now on (until :meth:`replace`); the next path
        starts, at rest, from the reference at ``now``."""
        if self.path is not None:
            self._last = self.sample(self.now)
        self.path = None


# ---------------------------------------------------------------------------
# Checks on a published reference


def limit_usage(t: np.ndarray, vx: np.ndarray, vy: np.ndarray, ax: np.ndarray, ay: np.ndarray,
                limits: Limits, a: float) -> dict[str, float]:
    """Largest fraction of each limit a reference sampled at times t asks for.

    On h's path: ``u_max`` |h'|, ``w_max`` |theta'| = |h' x h''| / |h'|^2,
    ``du_max`` |d|h'|/dt| = |h'.h''| / |h'|, ``dw_max`` |theta''| (finite
    differences of theta' between samples). ``base_*``: the same of the
    commands (u, w) of a base that follows h exactly (the inverse of eq. 1's
    kinematics, heading integrated from the path's initial direction):
    u = h'.(cos psi, sin psi), w = h'.(-sin psi, cos psi) / a, psi' = w.
    """
    t = np.asarray(t, dtype=float)
    speed = np.hypot(vx, vy)
    moving = speed > 1e-9
    turn = np.where(moving, (vx * ay - vy * ax) / np.where(moving, speed * speed, 1.0), 0.0)
    along = np.where(moving, (vx * ax + vy * ay) / np.where(moving, speed, 1.0), np.hypot(ax, ay))
    dt = np.diff(t)
    out = {
        "u_max": float(speed.max() / limits.u_max),
        "w_max": float(np.abs(turn).max() / limits.w_max),
        "du_max": float(np.abs(along).max() / limits.du_max),
        "dw_max": float((np.abs(np.diff(turn)) / dt).max() / limits.dw_max) if len(t) > 1 else 0.0,
    }
    u, w = base_commands(t, vx, vy, a)
    out["base_u_max"] = float(np.abs(u).max() / limits.u_max)
    out["base_w_max"] = float(np.abs(w).max() / limits.w_max)
    out["base_du_max"] = float((np.abs(np.diff(u)) / dt).max() / limits.du_max) if len(t) > 1 else 0.0
    out["base_dw_max"] = float((np.abs(np.diff(w)) / dt).max() / limits.dw_max) if len(t) > 1 else 0.0
    return out


def base_commands(t: np.ndarray, vx: np.ndarray, vy: np.ndarray, a: float) -> tuple[np.ndarray, np.ndarray]:
    """(u, w) of a base whose point h follows the velocity (vx, vy) exactly,
    heading integrated over the samples (midpoint rule), starting along the
    first nonzero velocity."""
    vx, vy = np.asarray(vx, dtype=float), np.asarray(vy, dtype=float)
    moving = np.flatnonzero(np.hypot(vx, vy) > 1e-9)
    psi = math.atan2(vy[moving[0]], vx[moving[0]]) if len(moving) else 0.0
    u, w = np.zeros(len(t)), np.zeros(len(t))
    for k in range(len(t)):
        u[k], w[k] = base_velocity(math.cos(psi), math.sin(psi), vx[k], vy[k], a)
        if k + 1 < len(t):
            dt = t[k + 1] - t[k]
            half = psi + 0.5 * dt * w[k]
            psi += dt * base_velocity(math.cos(half), math.sin(half), vx[k], vy[k], a)[1]
    return u, w


def exact_tracking(sample: Callable[[float], RefSample], a: float, psi0: float, duration: float,
                   dt: float = 0.01) -> dict[str, np.ndarray]:
    """What a base asks of its limits to keep h exactly on the reference ``sample``.

    The heading is the internal dynamics of h, psi' = w (integrated from
    ``psi0`` [rad] by an adaptive Runge-Kutta to 1e-10), the velocities
    :func:`base_velocity` and their derivatives, with (ax, ay) = hd''::

        u' = ax c + ay s + a w^2,   w' = (-ax s + ay c - u w) / a

    Returns arrays over t = 0, dt, ... < ``duration`` [s]: ``t``, ``psi``,
    ``u`` [m/s], ``w`` [rad/s], ``du`` [m/s^2], ``dw`` [rad/s^2].
    """
    from scipy.integrate import solve_ivp

    def w_of(t: float, psi: float) -> float:
        ref = sample(t)
        return base_velocity(math.cos(psi), math.sin(psi), ref.vxd, ref.vyd, a)[1]

    t = np.arange(0.0, duration, dt)
    psi = solve_ivp(lambda t_, y: [w_of(t_, y[0])], (0.0, duration), [psi0], t_eval=t, rtol=1e-10, atol=1e-12).y[0]
    ref = np.array([sample(float(x)) for x in t])
    c, s = np.cos(psi), np.sin(psi)
    u, w = base_velocity(c, s, ref[:, 2], ref[:, 3], a)
    du = ref[:, 4] * c + ref[:, 5] * s + a * w * w
    dw = (-ref[:, 4] * s + ref[:, 5] * c - u * w) / a
    return {"t": t, "psi": psi, "u": u, "w": w, "du": du, "dw": dw}
