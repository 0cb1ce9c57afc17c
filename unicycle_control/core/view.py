"""What a viewer draws of a run, over floats and numpy arrays: the robot's
footprint, point h, the tracking error, the travelled trails (bounded) and
the stretch of the reference path ahead of the present reference.

The view node (nodes/view_publisher.py) only turns these into messages.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geometry import h_from_base


@dataclass(frozen=True)
class Footprint:
    """The outline of the base seen from above, in base_link (point B at the
    origin, x along the heading): a rectangle ``length`` x ``width`` [m]
    centred ``offset`` [m] ahead of B, with a nose (a point on the front edge's
    middle) so that the heading shows."""

    length: float = 0.45  # [m]
    width: float = 0.38  # [m]
    offset: float = 0.0  # [m] centre of the rectangle ahead of B

    def outline(self) -> np.ndarray:
        """Closed polyline (N, 2) in base_link: the corners, the nose, back to the first corner."""
        hl, hw, c = 0.5 * self.length, 0.5 * self.width, self.offset
        return np.array([[c - hl, -hw], [c + hl, -hw], [c + hl + 0.25 * hw, 0.0], [c + hl, hw], [c - hl, hw],
                         [c - hl, -hw]])


def tracking_error(xh: float, yh: float, xd: float, yd: float) -> tuple[float, float, float]:
    """(ex, ey, distance) [m] of point h from its reference: e = h_d - h."""
    ex, ey = xd - xh, yd - yh
    return ex, ey, math.hypot(ex, ey)


class Trail:
    """The last ``length`` positions of a point, one kept each time it has
    moved ``spacing`` [m] from the last one kept (a parked robot adds none),
    oldest first; each with its time [ns] and heading [rad]."""

    def __init__(self, length: int, spacing: float) -> None:
        if length < 1:
            raise ValueError("a trail holds at least one position")
        self.length = int(length)
        self.spacing = float(spacing)
        self._buf = np.zeros((2 * self.length, 3))  # x, y, heading; a window of it is the trail
        self._stamps = np.zeros(2 * self.length, dtype=np.int64)
        self._start = 0
        self._count = 0
        self._last = (math.inf, math.inf)  # the last position kept (floats: read each step, cheaper than the array)

    def __len__(self) -> int:
        return self._count

    def add(self, stamp: int, x: float, y: float, heading: float) -> bool:
        """Keep (x, y) if it is ``spacing`` from the last position kept (or the
        first); True when the trail changed."""
        if self._count and math.hypot(x - self._last[0], y - self._last[1]) < self.spacing:
            return False
        if self._start + self._count == len(self._buf):  # full window at the end: move the newest half back
            keep = min(self._count, self.length - 1)
            src = self._start + self._count - keep
            self._buf[:keep] = self._buf[src:src + keep]
            self._stamps[:keep] = self._stamps[src:src + keep]
            self._start, self._count = 0, keep
        elif self._count == self.length:
            self._start += 1
            self._count -= 1
        i = self._start + self._count
        self._buf[i] = (x, y, heading)
        self._stamps[i] = stamp
        self._count += 1
        self._last = (x, y)
        return True

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) x, y, heading, oldest first (a view: copy to keep)."""
        return self._buf[self._start:self._start + self._count]

    @property
    def stamps(self) -> np.ndarray:
        """(N,) [ns], oldest first."""
        return self._stamps[self._start:self._start + self._count]


class PathAhead:
    """The stretch of a path (points in order, (N, 2)) from the point nearest
    the present reference on, at most ``length`` points. The search runs
    forward from the last match over a window of ``search`` points, so that
    a path that crosses itself (a figure eight) is followed along, not cut
    at the crossing; a new path starts the search over."""

    def __init__(self, length: int, search: int = 50) -> None:
        self.length = int(length)
        self.search = int(search)
        self.points = np.zeros((0, 2))
        self.index = 0

    def set_path(self, points) -> None:
        self.points = np.asarray(points, dtype=float).reshape(-1, 2)
        self.index = 0

    def update(self, x: float, y: float) -> bool:
        """Move the start to the point nearest (x, y) ahead; True when it moved."""
        if not len(self.points):
            return False
        window = self.points[self.index:self.index + self.search]
        d2 = (window[:, 0] - x) ** 2 + (window[:, 1] - y) ** 2
        new = self.index + int(np.argmin(d2))
        moved = new != self.index
        self.index = new
        return moved

    def window(self) -> np.ndarray:
        """(M, 2) the points ahead, M <= length."""
        return self.points[self.index:self.index + self.length]


def heading_along(points: np.ndarray) -> np.ndarray:
    """The heading [rad] of a polyline at each point (towards the next; the
    last point keeps the one before), for the poses of a path."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(points) < 2:
        return np.zeros(len(points))
    d = np.diff(points, axis=0)
    psi = np.arctan2(d[:, 1], d[:, 0])
    return np.append(psi, psi[-1])


def point_h(xb: float, yb: float, psi: float, a: float) -> tuple[float, float]:
    """Point h of a base pose (the controlled point, ``a`` [m] ahead of B)."""
    return h_from_base(xb, yb, psi, a)
