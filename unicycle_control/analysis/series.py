"""Time series of a run rebuilt from what crossed the topics (live, or from a
bag): the reference of h and the true odometry of B, matched by stamp.

Used by ``unicycle-run --json`` (from its live subscriptions) and by bag
analysis, so both compute the indexes exactly as ``unicycle-sim`` does: one
row per control step k with t_k < duration, d = |hd - h|, h = B + a (cos psi,
sin psi), energy from the true u, w.
"""
from __future__ import annotations

import bisect
from typing import Iterable, Sequence

import numpy as np

from ..core.geometry import h_from_base
from ..core.metrics import performance_indexes


class SeriesError(ValueError):
    """The samples cannot form a run (nothing recorded, nothing matched)."""


def tracking_series(
    references: Iterable[tuple[int, float, float]],
    truths: Iterable[tuple[int, float, float, float, float, float]],
    *,
    a: float,
    duration: float | None = None,
    exact: bool = True,
    start_ns: int | None = None,
) -> dict[str, np.ndarray]:
    """Rows ``t, x, y, psi, u, w, xd, yd, d`` from stamped samples.

    Args:
        references: (stamp_ns, xd, yd) of the reference of h.
        truths: (stamp_ns, xb, yb, psi, u, w) true odometry of base_link.
        a: offset of h ahead of B [m].
        duration: keep steps with t < duration (seconds after the first step).
        exact: match references by equal stamp (lockstep); otherwise take the
            latest reference at or before each odometry stamp (real time).
        start_ns: stamp of t = 0 (default: the first odometry stamp).
    Repeated stamps (a lockstep step republished) count once.
    """
    refs = {}
    for stamp, xd, yd in references:
        refs.setdefault(int(stamp), (xd, yd))
    seen = {}
    for row in truths:
        seen.setdefault(int(row[0]), row)
    stamps = sorted(seen)
    if not stamps:
        raise SeriesError("no odometry samples")
    if not refs:
        raise SeriesError("no reference samples")
    t0 = stamps[0] if start_ns is None else start_ns
    ref_stamps = sorted(refs)
    rows = []
    for stamp in stamps:
        t = (stamp - t0) / 1e9
        if duration is not None and t >= duration - 1e-12:
            continue
        if exact:
            if stamp not in refs:
                continue
            xd, yd = refs[stamp]
        else:
            i = bisect.bisect_right(ref_stamps, stamp) - 1
            if i < 0:
                continue
            xd, yd = refs[ref_stamps[i]]
        _, xb, yb, psi, u, w = seen[stamp]
        x, y = h_from_base(xb, yb, psi, a)
        rows.append((t, x, y, psi, u, w, xd, yd, float(np.hypot(xd - x, yd - y))))
    if not rows:
        raise SeriesError("no odometry sample matches a reference stamp")
    table = np.array(rows)
    return {name: table[:, i] for i, name in enumerate(("t", "x", "y", "psi", "u", "w", "xd", "yd", "d"))}


def step_period(t: Sequence[float]) -> float:
    """The control period of a series (median step)."""
    t = np.asarray(t)
    if len(t) < 2:
        raise SeriesError("a run needs at least two steps")
    return float(np.median(np.diff(t)))


def series_indexes(series: dict[str, np.ndarray], adapt_start: float, period: float | None = None) -> dict[str, float]:
    """The indexes of ``unicycle-sim --json`` for a rebuilt series."""
    period = step_period(series["t"]) if period is None else period
    return performance_indexes(series["t"], series["d"], series["u"], series["w"], period, adapt_start)
