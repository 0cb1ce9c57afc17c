"""What a published reference asks of the robot's limits.

On h's path (:func:`limit_usage`) and of the commands of a base that
follows h exactly, its heading integrated over the samples
(:func:`base_commands`) or by an adaptive Runge-Kutta
(:func:`exact_tracking`).
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from ..geometry import base_velocity
from ..limits import Limits
from ..trajectory import RefSample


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
