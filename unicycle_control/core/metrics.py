"""Performance indexes of the reference model on the distance error.

With d_k = |hd(t_k) - h(t_k)| sampled at the control period T, each sample
standing for [t_k, t_k + T) (rectangle rule, so the split at t_adapt adds up)::

    IAE  = sum |d_k| T        ISE  = sum d_k^2 T
    ITAE = sum t_k |d_k| T    ITSE = sum t_k d_k^2 T
    energy = sum (u_k^2 + w_k^2) T    (true robot velocities)

``iae_before_adaptation`` sums t_k < t_adapt, ``iae_after_adaptation`` the rest.

Against the path rather than the timed reference: :func:`path_distance` (the
cross-track distance to the curve hd traces) and :func:`path_lag` (how far
behind hd(t), in time, the point of the path that h is at lies).

Over one run (arrays of the steps) each index is a float; over a batch
(d, u, w of shape (steps, N), one column per run) an array of N.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

INDEX_KEYS = ("iae", "ise", "itae", "itse", "energy", "iae_before_adaptation", "iae_after_adaptation")


def performance_indexes(
    t: Sequence[float], d: Sequence[float], u: Sequence[float], w: Sequence[float], period: float, t_adapt: float
) -> dict[str, float]:
    """The indexes of the module docstring, as a dict keyed by :data:`INDEX_KEYS`
    (t of shape (steps,); d, u, w of shape (steps,) or (steps, N))."""
    t = np.asarray(t, dtype=float)
    d = np.abs(np.asarray(d, dtype=float))
    u = np.asarray(u, dtype=float)
    w = np.asarray(w, dtype=float)
    if not (d.shape == u.shape == w.shape and d.shape[:1] == t.shape):
        raise ValueError("t, d, u and w must have the same length")
    before = t < t_adapt
    tk = t.reshape(t.shape + (1,) * (d.ndim - 1))

    def total(values):
        out = np.sum(values, axis=0) * period
        return float(out) if out.ndim == 0 else out

    return {
        "iae": total(d),
        "ise": total(d * d),
        "itae": total(tk * d),
        "itse": total(tk * d * d),
        "energy": total(u * u + w * w),
        "iae_before_adaptation": total(d[before]),
        "iae_after_adaptation": total(d[~before]),
    }


def path_distance(x, y, path) -> np.ndarray:
    """Distance [m] of each point (x, y) to the polyline ``path`` (M, 2): the
    cross-track distance to the path's curve, whatever the time."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    path = np.asarray(path, dtype=float)
    a, b = path[:-1], path[1:]
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=1), 1e-300)
    out = np.empty(len(x))
    for start in range(0, len(x), 200):  # (200, M) at a time
        px, py = x[start:start + 200, None], y[start:start + 200, None]
        f = np.clip(((px - a[:, 0]) * ab[:, 0] + (py - a[:, 1]) * ab[:, 1]) / length2, 0.0, 1.0)
        dx, dy = a[:, 0] + f * ab[:, 0] - px, a[:, 1] + f * ab[:, 1] - py
        out[start:start + 200] = np.sqrt(dx * dx + dy * dy).min(axis=1)
    return out


def path_lag(t, x, y, tau, path, *, window: float = 2.0, stiffness: float = 0.3) -> np.ndarray:
    """Time lag [s] along the path of each sample: ``t_k - tau_k``, tau_k the
    reference time of h's point on the path (``path`` (M, 2) = hd(``tau``),
    tau increasing and finer than the samples), followed from tau_0 = t_0:
    tau_k is the tau within ``window`` [s] of the prediction p = tau_{k-1} +
    (t_k - t_{k-1}) that minimises |h_k - hd(tau)| + ``stiffness`` |tau - p|
    ([m/s]). The prediction keeps h's point moving with the reference where
    the geometry is ambiguous (a robot cutting a hairpin is nearer the
    incoming branch than the outgoing one), and a path that crosses or
    repeats itself is not jumped (pass the run from its start). Positive:
    behind the timed reference; negative: ahead of it."""
    t, x, y = (np.asarray(v, dtype=float) for v in (t, x, y))
    tau, path = np.asarray(tau, dtype=float), np.asarray(path, dtype=float)
    out = np.empty(len(t))
    now = float(np.clip(t[0], tau[0], tau[-1])) if len(t) else 0.0
    for k in range(len(t)):
        pred = now + (t[k] - t[k - 1] if k else 0.0)
        lo = int(np.searchsorted(tau, pred - window))
        hi = max(int(np.searchsorted(tau, pred + window, side="right")), lo + 1)
        near = tau[lo:hi]
        cost = np.hypot(path[lo:hi, 0] - x[k], path[lo:hi, 1] - y[k]) + stiffness * np.abs(near - pred)
        now = float(near[int(np.argmin(cost))])
        out[k] = t[k] - now
    return out
