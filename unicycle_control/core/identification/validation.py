"""Validation of an identified theta on data its fit did not use.

The last ``holdout`` share of each record is held out: theta fitted without
it (:class:`~unicycle_control.core.model.DynamicPlant`, with the plant's
limits) is driven there by the recorded commands from the measured initial
velocity (:func:`replay`), and the variance accounted for,
VAF = 1 - var(measured - replayed) / var(measured), is reported per axis
(:func:`held_out_vaf`).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from ..model import DynamicPlant, Limits, PlantState, RobotParams
from .record import Record


def replay(theta: Sequence[float], rec: Record, limits: Limits) -> tuple[np.ndarray, np.ndarray]:
    """u, w of the model ``theta`` driven by the record's commands from its first measured velocity.

    RK4 substeps of at most half the faster time constant (theta1/theta4,
    theta2/theta6): an unresolved lag of T/10 in one step per period would be
    outside RK4's stability region and the replay would diverge."""
    tau = min(theta[0] / theta[3], theta[1] / theta[5])
    substeps = max(1, math.ceil(2.0 * rec.period / tau)) if tau > 0.0 else 1
    plant = DynamicPlant(RobotParams(theta=tuple(theta), limits=limits), PlantState(0.0, 0.0, 0.0, float(rec.u[0]), float(rec.w[0])),
                         substeps)
    n = len(rec.u)
    out = np.empty((n, 2))
    out[0] = rec.u[0], rec.w[0]
    for k in range(n - 1):
        s = plant.step(float(rec.u_cmd[k]), float(rec.w_cmd[k]), rec.period)
        out[k + 1] = s.u, s.w
    return out[:, 0], out[:, 1]


def vaf(measured: np.ndarray, predicted: np.ndarray) -> float:
    """Variance accounted for [%]: 100 (1 - var(measured - predicted) / var(measured))."""
    measured, predicted = np.asarray(measured, dtype=float), np.asarray(predicted, dtype=float)
    spread = float(np.var(measured))
    return 100.0 * (1.0 - float(np.var(measured - predicted)) / spread) if spread > 0.0 else math.nan


def held_out_vaf(theta: Sequence[float], tests: Sequence[Record], limits: Limits) -> dict[str, float]:
    """The VAF [%] of ``theta`` replayed on the held-out parts ``tests``, per axis ("u", "w"), over all parts at once."""
    pred = [replay(theta, h, limits) for h in tests]
    return {"u": vaf(np.concatenate([h.u for h in tests]), np.concatenate([p[0] for p in pred])),
            "w": vaf(np.concatenate([h.w for h in tests]), np.concatenate([p[1] for p in pred]))}
