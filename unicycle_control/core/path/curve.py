"""Untimed points as a curve: a C2 spline r(s) by arc length, corners rounded.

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
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .waypoints import BLEND_SAMPLES, SPACING, PathError, check_waypoints

if TYPE_CHECKING:  # imported where the splines are made (start-up time)
    import scipy.interpolate

#: Turns sharper than this [rad] are refused (the path turns back on itself).
MAX_TURN = math.radians(175.0)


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


def corner_cut(turn: float, tolerance: float) -> float:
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
            cut[i] = min(corner_cut(turn, tolerance), 0.5 * length[i - 1], 0.5 * length[i])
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
