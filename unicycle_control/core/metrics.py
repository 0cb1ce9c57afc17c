"""Performance indexes of the reference model on the distance error.

With d_k = |hd(t_k) - h(t_k)| sampled at the control period T, each sample
standing for [t_k, t_k + T) (rectangle rule, so the split at t_adapt adds up)::

    IAE  = sum |d_k| T        ISE  = sum d_k^2 T
    ITAE = sum t_k |d_k| T    ITSE = sum t_k d_k^2 T
    energy = sum (u_k^2 + w_k^2) T    (true robot velocities)

``iae_before_adaptation`` sums t_k < t_adapt, ``iae_after_adaptation`` the rest.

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
