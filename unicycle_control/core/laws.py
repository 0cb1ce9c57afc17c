"""Tracking laws beside the paper's eq. 7, selected by kinematic_controller's ``law``.

``point_h`` (default)
    The seed paper's eq. 7 on point h (:mod:`.kinematic`), stateless.

``kanayama``
    Kanayama, Kimura, Miyazaki, Noguchi, "A stable tracking control method
    for an autonomous mobile robot" (ICRA 1990), on the base point B::

        u = v_r cos e_th + Kx e_x
        w = w_r + v_r (Ky e_y + Kth sin e_th)
        [e_x, e_y] = R(-psi) (B_r - B),   e_th = psi_r - psi

    The reference message gives the position, velocity and acceleration of
    point h. The reference pose is that of the *reference unicycle whose
    point h follows hd(t)* (a feasible reference, so that with zero error
    the robot's h is exactly on hd): its heading psi_r obeys the zero
    dynamics of point h, ``psi_r' = (-sin psi_r vxd + cos psi_r vyd) / a``,
    and then ``B_r = hd - a (cos psi_r, sin psi_r)``, ``v_r = cos psi_r vxd +
    sin psi_r vyd``, ``w_r = psi_r'``. psi_r is the law's one state: it
    starts on the direction of the reference velocity (the robot's heading
    while the reference stands still) and is carried from one reference
    sample to the next over their time difference, exactly for the mean of
    their two velocities held over the interval
    (:func:`advance_reference_heading`; second order in the step).

``pure_pursuit``
    Regulated Pure Pursuit (Macenski, Singh, Martin, Gines, Autonomous
    Robots 2023; Nav2's default controller) on the base point B, following
    the reference's *path* (the curve hd traces, as reference_trajectory
    publishes it on ``reference_path``): the lookahead point is the point of
    the path ahead of the closest one at distance L from B, L = |u_measured|
    lookahead_time within [min_lookahead, max_lookahead]; the curvature to it
    is 2 y_L / L^2; the speed is the reference's speed |hd'| (a path follower
    has no time index, it goes as fast as the reference asks), reduced on
    curves tighter than min_radius (not below min_speed) and on the
    approach to the path's end, never above the reference's speed; w = u
    curvature. Within goal_tolerance of the path's end the robot stops.
    Nav2's collision and cost regulation and its rotate-to-heading are
    left out: there is no costmap, and the references start on the robot.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .numeric import bounded, number

LAWS = ("point_h", "kanayama", "pure_pursuit")

#: Most points of the reference path (reference_trajectory's ``reference_path``).
REFERENCE_PATH_POINTS = 5000

#: [m/s] below this reference speed the heading of the reference velocity is undefined.
STANDING = 1e-9


def _wrap(angle):
    """angle in (-pi, pi] (floats and arrays)."""
    return np.arctan2(np.sin(angle), np.cos(angle))


@dataclass(frozen=True)
class KanayamaGains:
    """Gains of Kanayama et al. (1990) and the point offset a of h [m]."""

    kx: float = 1.0  # [1/s]
    ky: float = 4.0  # [1/m^2]
    ktheta: float = 4.0  # [1/m]
    a: float = 0.2  # [m]

    @classmethod
    def from_params(cls, p) -> "KanayamaGains":
        return cls(kx=p["kanayama_kx"], ky=p["kanayama_ky"], ktheta=p["kanayama_ktheta"], a=p["a"])

    def __post_init__(self) -> None:
        for name in ("kx", "ky", "ktheta", "a"):
            object.__setattr__(self, name, number(name, getattr(self, name), positive=True))


def kanayama_control(gains: KanayamaGains, xr, yr, psi_r, v_r, w_r, xb, yb, psi, cos_sin=None):
    """(u [m/s], w [rad/s]) of Kanayama's law for the reference pose (xr, yr,
    psi_r) with velocities (v_r, w_r) and the base pose (xb, yb, psi);
    floats or arrays."""
    c, s = (np.cos(psi), np.sin(psi)) if cos_sin is None else cos_sin
    dx, dy = xr - xb, yr - yb
    ex, ey = c * dx + s * dy, -s * dx + c * dy
    eth = _wrap(psi_r - psi)
    u = v_r * np.cos(eth) + gains.kx * ex
    w = w_r + v_r * (gains.ky * ey + gains.ktheta * np.sin(eth))
    return bounded(u), bounded(w)


def advance_reference_heading(psi_r, vxd, vyd, a: float, dt: float):
    """psi_r after ``dt`` [s] of ``psi_r' = (v / a) sin(phi - psi_r)`` with the
    reference velocity (vxd, vyd) = v (cos phi, sin phi) held: the exact
    solution ``tan(delta / 2) <- tan(delta / 2) exp(-v dt / a)``, delta = phi - psi_r
    (unconditionally stable for any step)."""
    v = np.hypot(vxd, vyd)
    phi = np.arctan2(vyd, vxd)
    delta = _wrap(phi - psi_r)
    shrink = np.exp(-v * dt / a)
    half = np.arctan2(np.sin(delta) * shrink, 1.0 + np.cos(delta))
    return _wrap(phi - 2.0 * half)


class KanayamaTracker:
    """Kanayama's law with the reference unicycle's heading as its state
    (module docstring); one run (floats) or N at once (arrays)."""

    def __init__(self, gains: KanayamaGains) -> None:
        self.gains = gains
        self.reset()

    def reset(self) -> None:
        """Forget the reference heading (the next sample starts it afresh)."""
        self.psi_r = None
        self._last = None  # (t, vxd, vyd) of the previous sample

    def reference(self, t: float, xd, yd, vxd, vyd, psi):
        """(xr, yr, psi_r, v_r, w_r): the reference unicycle at sample time ``t`` [s]."""
        a = self.gains.a
        if self.psi_r is None:
            self.psi_r = np.where(np.hypot(vxd, vyd) > STANDING, np.arctan2(vyd, vxd), psi)
        elif t > self._last[0]:
            t0, vx0, vy0 = self._last
            self.psi_r = advance_reference_heading(self.psi_r, 0.5 * (vx0 + vxd), 0.5 * (vy0 + vyd), a, t - t0)
        if self._last is None or t >= self._last[0]:
            self._last = (t, vxd, vyd)
        pr = self.psi_r
        c, s = np.cos(pr), np.sin(pr)
        return xd - a * c, yd - a * s, pr, c * vxd + s * vyd, (-s * vxd + c * vyd) / a

    def command(self, t: float, xd, yd, vxd, vyd, xb, yb, psi, um=None, cos_sin=None):
        xr, yr, pr, vr, wr = self.reference(t, xd, yd, vxd, vyd, psi)
        return kanayama_control(self.gains, xr, yr, pr, vr, wr, xb, yb, psi, cos_sin)


@dataclass(frozen=True)
class PurePursuitGains:
    """Regulated Pure Pursuit's parameters (Nav2's names in the comments)."""

    lookahead_time: float = 1.5  # [s] lookahead_time
    min_lookahead: float = 0.3  # [m] min_lookahead_dist
    max_lookahead: float = 0.9  # [m] max_lookahead_dist
    min_radius: float = 0.9  # [m] regulated_linear_scaling_min_radius
    min_speed: float = 0.25  # [m/s] regulated_linear_scaling_min_speed
    approach_distance: float = 0.6  # [m] approach_velocity_scaling_dist
    min_approach_speed: float = 0.05  # [m/s] min_approach_linear_velocity
    goal_tolerance: float = 0.25  # [m] xy_goal_tolerance of Nav2's SimpleGoalChecker
    search_distance: float = 1.0  # [m] max_robot_pose_search_dist: path searched ahead for the closest point

    @classmethod
    def from_params(cls, p) -> "PurePursuitGains":
        return cls(**{name: p[f"pp_{name}"] for name in PP_NAMES})

    def __post_init__(self) -> None:
        for name in PP_NAMES:
            object.__setattr__(self, name, number(name, getattr(self, name), positive=True))
        if self.min_lookahead > self.max_lookahead:
            raise ValueError(f"min_lookahead ({self.min_lookahead:g} m) must not exceed max_lookahead "
                             f"({self.max_lookahead:g} m)")


PP_NAMES = ("lookahead_time", "min_lookahead", "max_lookahead", "min_radius", "min_speed",
            "approach_distance", "min_approach_speed", "goal_tolerance", "search_distance")


def lookahead_distance(gains: PurePursuitGains, speed: float) -> float:
    """L = |speed| lookahead_time within [min_lookahead, max_lookahead] [m]."""
    return min(max(abs(speed) * gains.lookahead_time, gains.min_lookahead), gains.max_lookahead)


def pursuit_curvature(x_l: float, y_l: float) -> float:
    """Curvature [1/m] of the arc from the robot (at the origin, heading +x)
    through the lookahead point (x_l, y_l) in its frame: 2 y_L / L^2."""
    d2 = x_l * x_l + y_l * y_l
    return 2.0 * y_l / d2 if d2 > 0.0 else 0.0


def curvature_regulated(gains: PurePursuitGains, speed: float, curvature: float) -> float:
    """Nav2's curvature constraint: speed x radius / min_radius on curves
    tighter than min_radius, then not below min_speed."""
    if curvature != 0.0:
        radius = abs(1.0 / curvature)
        if radius < gains.min_radius:
            speed = speed * radius / gains.min_radius
    return max(speed, gains.min_speed)


def approach_regulated(gains: PurePursuitGains, speed: float, remaining: float, to_end: float) -> float:
    """Nav2's approach constraint: within approach_distance of the path's end
    (``remaining`` along the path), speed x to_end / approach_distance, not
    below min_approach_speed and never above ``speed``."""
    if remaining < gains.approach_distance:
        return min(speed, max(speed * to_end / gains.approach_distance, gains.min_approach_speed))
    return speed


class PurePursuitTracker:
    """Regulated Pure Pursuit on a polyline path (module docstring); one run (floats)."""

    def __init__(self, gains: PurePursuitGains, path=None) -> None:
        self.gains = gains
        self.set_path(path)

    def set_path(self, path) -> None:
        """Follow ``path`` ((N, 2) positions of h, N >= 1; None: no path yet) from its start."""
        self.path = None if path is None else np.asarray(path, dtype=float).reshape(-1, 2)
        if self.path is not None and len(self.path) == 0:
            self.path = None
        if self.path is not None:
            steps = np.hypot(*np.diff(self.path, axis=0).T) if len(self.path) > 1 else np.zeros(0)
            self._s = np.concatenate(([0.0], np.cumsum(steps)))  # [m] arc length at each point
        self.reset()

    def reset(self) -> None:
        """Search the closest point from the path's start again."""
        self.index = 0

    def closest(self, xb: float, yb: float) -> int:
        """Index of the path point closest to B within search_distance ahead of the last one."""
        s, i0 = self._s, self.index
        stop = int(np.searchsorted(s, s[i0] + self.gains.search_distance, side="right"))
        window = self.path[i0:max(stop, i0 + 1)]
        self.index = i0 + int(np.argmin(np.hypot(window[:, 0] - xb, window[:, 1] - yb)))
        return self.index

    def lookahead_point(self, xb: float, yb: float, distance: float) -> tuple[float, float]:
        """The first point of the path from the closest one on at ``distance``
        from B, interpolated on its segment (the segment's crossing of the
        circle, as Nav2's use_interpolation); the path's end when none is."""
        path, i = self.path, self.index
        far = np.flatnonzero(np.hypot(path[i:, 0] - xb, path[i:, 1] - yb) >= distance)
        if far.size == 0:
            return float(path[-1, 0]), float(path[-1, 1])
        j = i + int(far[0])
        if j == 0:
            return float(path[0, 0]), float(path[0, 1])
        (px, py), (qx, qy) = path[j - 1] - (xb, yb), path[j] - (xb, yb)
        dx, dy = qx - px, qy - py
        aa, bb, cc = dx * dx + dy * dy, 2.0 * (px * dx + py * dy), px * px + py * py - distance * distance
        root = math.sqrt(max(bb * bb - 4.0 * aa * cc, 0.0))
        f = min(max((-bb + root) / (2.0 * aa), 0.0), 1.0) if aa > 0.0 else 1.0
        return float(xb + px + f * dx), float(yb + py + f * dy)

    def command(self, t: float, xd, yd, vxd, vyd, xb, yb, psi, um=0.0, cos_sin=None):
        """(u, w) toward the lookahead point at the reference's speed, regulated."""
        if self.path is None:
            return 0.0, 0.0
        g = self.gains
        c, s = (math.cos(psi), math.sin(psi)) if cos_sin is None else cos_sin
        i = self.closest(xb, yb)
        end_x, end_y = self.path[-1]
        to_end = math.hypot(end_x - xb, end_y - yb)
        remaining = float(self._s[-1] - self._s[i]) + math.hypot(self.path[i, 0] - xb, self.path[i, 1] - yb)
        if remaining < g.approach_distance and to_end < g.goal_tolerance:
            return 0.0, 0.0
        lx, ly = self.lookahead_point(xb, yb, lookahead_distance(g, um))
        dx, dy = lx - xb, ly - yb
        curvature = pursuit_curvature(c * dx + s * dy, -s * dx + c * dy)
        wanted = math.hypot(vxd, vyd)
        speed = approach_regulated(g, curvature_regulated(g, wanted, curvature), remaining, to_end)
        speed = min(max(speed, 0.0), wanted)
        return bounded(speed), bounded(speed * curvature)


def reference_path_window(trajectory: str, start_time: float, duration: float, omega: float,
                          path_duration: float | None = None) -> tuple[float, float]:
    """(start, span) [s] of the reference that ``reference_path`` shows: a
    waypoints path over its duration (within ``duration`` when that is set),
    a built-in curve over ``duration`` (0, forever: four turns of omega)."""
    if trajectory == "waypoints":
        return start_time, min(path_duration, duration) if duration > 0 else path_duration
    return start_time, duration if duration > 0 else 8.0 * math.pi / max(abs(omega), 1e-3)


def reference_path_points(sample, start: float, span: float, period: float, max_points: int) -> np.ndarray:
    """(N, 2) positions of h along the reference: ``sample`` at N points evenly
    over [start, start + span], N = span / period + 1 within [2, max_points]
    (what reference_trajectory publishes on ``reference_path``)."""
    count = min(max_points, max(2, int(span / period) + 1))
    return np.array([sample(start + span * i / (count - 1))[:2] for i in range(count)], dtype=float)


#: The tracker class of each law but point_h (eq. 7 is stateless: core/kinematic.py).
TRACKERS = {"kanayama": KanayamaTracker, "pure_pursuit": PurePursuitTracker}


def law_gains(law: str, p):
    """The gains of ``law`` from kinematic_controller's parameters ``p``
    (None for point_h, whose gains are kinematic.KinematicGains)."""
    gains = {"kanayama": KanayamaGains, "pure_pursuit": PurePursuitGains}.get(law)
    return None if gains is None else gains.from_params(p)


def make_tracker(law: str, gains, path=None):
    """The tracker of ``law`` with ``gains`` (pure pursuit: on ``path``, or
    on none until one is set); None for point_h."""
    if law not in TRACKERS:
        return None
    return TRACKERS[law](gains, path) if law == "pure_pursuit" else TRACKERS[law](gains)

