"""Time series of a run rebuilt from what crossed the topics (live, or from a
bag): the reference of h and the true odometry of B, matched by stamp.

Used by bag analysis, for bags and for ``unicycle-run``'s live
subscriptions alike (analysis.bag.analyze_topics), so both compute the indexes exactly as ``unicycle-sim`` does: one
row per control step k with t_k < duration, d = |hd - h|, h = B + a (cos psi,
sin psi), energy from the true u, w.
"""
from __future__ import annotations

import bisect
import math
from typing import Iterable, Sequence

import numpy as np

from ..core.geometry import h_from_base, ns_to_seconds
from ..core.metrics import performance_indexes


class SeriesError(ValueError):
    """The samples cannot form a run (nothing recorded, nothing matched)."""


#: Stamps below this are sim time (counted from 0); above, wall-clock epoch.
SIM_TIME_LIMIT_NS = 10**9 * 10**7


def is_sim_time(stamp_ns: int) -> bool:
    """True for a lockstep (sim-time) stamp, False for a wall-clock one."""
    return int(stamp_ns) < SIM_TIME_LIMIT_NS


def time_origin(truth_stamps: Iterable[int], ref_stamps: Iterable[int], ref_starts: Iterable[int] = ()) -> int:
    """The stamp of t = 0 of a run, for every tool that rebuilds one
    (``unicycle-run``'s summary and ``unicycle-analyze``; docs/bags.md):

    * lockstep (sim-time stamps): 0, the plant's step 0 (sim time counts
      from the start of the experiment);
    * real time (wall-clock stamps): the first odometry stamp at or after the
      start of the reference, i.e. the first step at which a reference is in
      force (the plant runs, standing still, before the reference starts).
      The start is the first reference stamp, or an earlier start that a
      reference gives (``ref_starts``: its stamp less its trajectory time),
      so that a recording that missed the first references (a reader
      discovered late) keeps the run's t = 0.
    """
    truth_stamps = sorted(int(s) for s in truth_stamps)
    ref_stamps = [int(s) for s in ref_stamps]
    if not truth_stamps:
        raise SeriesError("no odometry samples")
    if not ref_stamps:
        raise SeriesError("no reference samples")
    if is_sim_time(truth_stamps[0]):
        return 0
    i = bisect.bisect_left(truth_stamps, min(ref_stamps + [int(s) for s in ref_starts]))
    if i == len(truth_stamps):
        raise SeriesError("no odometry sample after the first reference")
    return truth_stamps[i]


def tracking_series(
    references: Iterable[tuple[int, float, float]],
    truths: Iterable[tuple[int, float, float, float, float, float]],
    *,
    a: float,
    duration: float | None = None,
    exact: bool = True,
    start_ns: int | None = None,
) -> dict[str, np.ndarray]:
    """Rows ``t, x, y, psi, u, w, xd, yd, d`` (and ``stamp``, int64 ns) from
    stamped samples.

    Args:
        references: (stamp_ns, xd, yd) of the reference of h.
        truths: (stamp_ns, xb, yb, psi, u, w) true odometry of base_link.
        a: offset of h ahead of B [m].
        duration: keep steps with t < duration [s].
        exact: match references by equal stamp (lockstep); otherwise take the
            latest reference at or before each odometry stamp (real time).
        start_ns: stamp of t = 0 (default :func:`time_origin`).
    Repeated stamps (a lockstep step republished) count once.
    """
    refs = {}
    for stamp, xd, yd in references:
        refs.setdefault(int(stamp), (xd, yd))
    seen = {}
    for row in truths:
        seen.setdefault(int(row[0]), row)
    stamps = sorted(seen)
    t0 = time_origin(stamps, refs) if start_ns is None else start_ns
    ref_stamps = sorted(refs)
    rows, kept = [], []
    for stamp in stamps:
        t = ns_to_seconds(stamp - t0)
        if t < 0.0 or (duration is not None and t >= duration - 1e-12):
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
        rows.append((t, x, y, psi, u, w, xd, yd, math.hypot(xd - x, yd - y)))
        kept.append(stamp)
    if not rows:
        raise SeriesError("no odometry sample matches a reference stamp" if exact
                          else "no odometry sample has a reference before it")
    table = np.array(rows)
    out = {name: table[:, i] for i, name in enumerate(("t", "x", "y", "psi", "u", "w", "xd", "yd", "d"))}
    out["stamp"] = np.array(kept, dtype=np.int64)
    return out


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
