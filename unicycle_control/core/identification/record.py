"""The data of an identification: the commands a base received and the
velocities it measured, on one uniform time grid (:class:`Record`).

A record comes from time-stamped messages (:func:`resample`, e.g. a bag's
cmd_vel and odom) or from an offline run: at the control period, as
robot_sim publishes the odometry (:func:`record_from_simulation`), or at the
physics plant's odometry rate (:func:`record_at_odometry_rate`).
The command of each grid period is the mean of the held commands over it
(:func:`hold_average`): the model integrates the command over the period.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class IdentificationError(ValueError):
    """The data cannot identify the model (message is one line naming why)."""


@dataclass(frozen=True)
class Record:
    """Signals on a uniform grid t_k = t0 + k T (k = 0..N-1).

    ``u``, ``w`` [m/s, rad/s] are the measured velocities at t_k; ``u_cmd``,
    ``w_cmd`` the commands held over [t_k, t_k+1) (the mean of the command
    over that period when it changes within it; the last entry is unused).
    """

    period: float  # [s] T
    u: np.ndarray
    w: np.ndarray
    u_cmd: np.ndarray
    w_cmd: np.ndarray
    t0: float = 0.0  # [s]
    label: str = ""

    def __post_init__(self) -> None:
        n = len(self.u)
        if not all(len(v) == n for v in (self.w, self.u_cmd, self.w_cmd)):
            raise ValueError("u, w, u_cmd and w_cmd must have the same length")
        if not (self.period > 0.0 and math.isfinite(self.period)):
            raise ValueError(f"period must be positive, got {self.period!r}")

    @property
    def duration(self) -> float:
        """Time covered by the record [s]."""
        return max(len(self.u) - 1, 0) * self.period


def hold_average(t_cmd: np.ndarray, v_cmd: np.ndarray, edges: np.ndarray) -> np.ndarray:
    """Mean over each [edges[i], edges[i+1]) of the piecewise-constant signal
    that takes ``v_cmd[j]`` from ``t_cmd[j]`` to ``t_cmd[j+1]`` (zero before
    the first command, the last command after the last stamp).

    Returns len(edges) - 1 means. ``t_cmd`` must be increasing.
    """
    t_cmd, v_cmd, edges = (np.asarray(a, dtype=float) for a in (t_cmd, v_cmd, edges))
    knots = np.concatenate(([min(edges[0], t_cmd[0])], t_cmd, [max(edges[-1], t_cmd[-1])]))
    values = np.concatenate(([0.0], v_cmd))
    integral = np.concatenate(([0.0], np.cumsum(values * np.diff(knots))))  # F(knot)

    def F(t: np.ndarray) -> np.ndarray:
        j = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, len(values) - 1)
        return integral[j] + values[j] * (t - knots[j])

    return np.diff(F(edges)) / np.diff(edges)


def resample(t_odom, u, w, t_cmd, u_cmd, w_cmd, *, period: float | None = None, label: str = "") -> Record:
    """A :class:`Record` from time-stamped samples [s].

    The grid runs from the first odometry stamp at or after the first command
    to the last odometry stamp, with ``period`` (default: the median odometry
    interval); u, w are interpolated linearly onto it (an identity when the
    odometry is already on the grid, as in lockstep) and each command is the
    mean of the held commands over the grid period (:func:`hold_average`).
    """
    t_odom, u, w = (np.asarray(a, dtype=float) for a in (t_odom, u, w))
    t_cmd, u_cmd, w_cmd = (np.asarray(a, dtype=float) for a in (t_cmd, u_cmd, w_cmd))
    if len(t_odom) < 2 or len(t_cmd) < 1:
        raise IdentificationError(f"too short: {len(t_odom)} odometry and {len(t_cmd)} command messages")
    if period is None:
        period = float(np.median(np.diff(t_odom)))
    if not period > 0.0:
        raise IdentificationError("odometry stamps do not increase: cannot build a time grid")
    start = t_odom[np.searchsorted(t_odom, t_cmd[0] - 1e-9 * period)] if t_cmd[0] <= t_odom[-1] else t_odom[-1]
    n = int(math.floor((t_odom[-1] - start) / period + 1e-6)) + 1
    grid = start + period * np.arange(n)
    edges = np.append(grid, grid[-1] + period)
    return Record(period, np.interp(grid, t_odom, u), np.interp(grid, t_odom, w),
                  hold_average(t_cmd, u_cmd, edges), hold_average(t_cmd, w_cmd, edges), float(start), label)


def record_from_simulation(result, label: str = "simulation") -> Record:
    """The :class:`Record` an offline run (:func:`~unicycle_control.core.simulation.simulate`)
    would have recorded: the commands it sent (u_ref, w_ref) and the
    velocities robot_sim publishes on odom (um, wm: as the controllers
    measured them, noise and the physics plant's wheel odometry included)."""
    exp, s = result.experiment, result.series
    return Record(exp.period, s["um"].copy(), s["wm"].copy(), s["u_ref"].copy(), s["w_ref"].copy(),
                  float(s["t"][0]) if len(s["t"]) else 0.0, label)


def record_at_odometry_rate(result, label: str = "simulation") -> Record:
    """The :class:`Record` of an offline run on the physics plant at its odometry's own rate.

    ``result`` is ``simulate(exp, odometry=True)``'s: the grid is the
    odometry's updates (period Ts = 1 / odom_rate), the velocities its
    reported twist, and each command the mean of the held control commands
    over the grid period (:func:`resample`), so within each held command the
    record keeps every odometry sample instead of one per control period.
    With ``exp.noise`` the twist gets white noise of the same power as the
    control-rate noise (variance std_uw^2 T / Ts per sample: band-limited
    noise of one power sampled faster), seeded from the run's noise seed.
    """
    exp, s, odom = result.experiment, result.series, result.odometry
    if odom is None or len(odom) < 2:
        raise ValueError("the run kept no odometry of its own rate (simulate(exp, odometry=True) on the physics plant)")
    t, u, w = odom[:, 0], odom[:, 1].copy(), odom[:, 2].copy()
    step = float(np.median(np.diff(t)))
    if exp.noise and exp.noise_std_uw > 0.0:
        std = exp.noise_std_uw * math.sqrt(exp.period / step)
        noise = np.random.default_rng((int(exp.noise_seed), 1)).standard_normal((len(t), 2)) * std
        u += noise[:, 0]
        w += noise[:, 1]
    return resample(t, u, w, s["t"], s["u_ref"], s["w_ref"], period=step, label=label)
