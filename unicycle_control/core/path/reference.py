"""Paths received one after another, each replacing the one before while it is followed.

A new path starts at the present reference of the one followed, position
and velocity continuous (:func:`replace_path`); an empty one brings the
reference to rest along it (:func:`stop_path`); :class:`PathReference` is
the state of ``reference_trajectory``'s ``trajectory: path``.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..trajectory import RefSample
from .curve import corner_cut, round_corners
from .timing import CurveTiming, HeldPoint, PathSettings, TimedPath, time_curve
from .waypoints import PathError, check_waypoints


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
    leads = (2.0 * settings.tolerance, stop + corner_cut(math.pi / 2.0, settings.tolerance))
    for length in leads:
        pts = _joined(lead_in(p, v, length), xy, length)
        try:
            return time_curve(round_corners(pts, settings.tolerance), settings, v_start=speed)
        except PathError:
            if length == leads[-1]:
                raise


def stop_path(current: TimedPath, tau: float, settings: PathSettings) -> TimedPath:
    """Come to rest from the present reference of ``current`` at ``tau``:
    along its own curve when it has one (over the braking distance, or
    twice, four times ... that while a corner ahead needs more room, at
    most to the curve's end), else straight ahead."""
    ref = current.sample(tau)
    speed = math.hypot(ref.vxd, ref.vyd)
    reach = speed * speed / (2.0 * settings.margin * settings.limits.du_max)
    if isinstance(current, CurveTiming) and speed > 1e-6:
        s = current.progress(tau)[0]
        length = 1.02 * reach + 0.01
        while True:
            end = min(current.curve.s1, s + length)
            try:
                return time_curve(current.curve.part(s, end), settings, v_start=speed)
            except PathError:
                if end >= current.curve.s1:
                    raise
            length *= 2.0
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
