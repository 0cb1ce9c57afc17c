"""What the generated pages ``docs/saturation_study.md`` (:mod:`.study`) and
``docs/tuning.md`` (:mod:`.tuning`) share: the checksum of their settings,
the base parameters of their runs, and the statistics of their verdicts.

Statistics over runs (one value per noise seed)::

    mean +- std:           the runs' mean and (population) standard deviation
    paired difference:     d_i = a_i - b_i (the same seed for both), its mean
                           and standard error std(d, ddof=1) / sqrt(n)
    relative change:       mean(a) / mean(b) - 1
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict

import numpy as np

from .. import params as P
from .options import apply_case
from .plan import Params


class Checksummed:
    """Mixin of a frozen dataclass of settings: :meth:`checksum` names them on the page and in its data file."""

    def checksum(self) -> str:
        """The first 16 hex digits of the SHA-256 of the settings as sorted JSON."""
        return hashlib.sha256(json.dumps(asdict(self), sort_keys=True).encode()).hexdigest()[:16]


def base_params(case: int, *, saturation: str | None = None, noise: bool = True, duration: float = 200.0) -> Params:
    """The facts-sheet parameters of ``case``, with measurement noise unless
    ``noise`` is False, and ``saturation`` (None: the paper's) in eq. 7 and T()."""
    return apply_case(P.all_defaults(), case, saturation=saturation, noise=noise, duration=duration)


def paired(a: np.ndarray, b: np.ndarray, axis: int = -1) -> tuple[np.ndarray, np.ndarray]:
    """(mean, standard error) of the paired differences a - b along ``axis``."""
    diff = a - b
    return diff.mean(axis=axis), diff.std(axis=axis, ddof=1) / math.sqrt(diff.shape[axis])


def mean_std(values, digits: int) -> str:
    """``mean +- std`` of ``values`` with ``digits`` decimals."""
    values = np.asarray(values)
    return f"{values.mean():.{digits}f} +- {values.std():.{digits}f}"


def change(a: float, b: float) -> float:
    """The relative change a / b - 1 (of means: ``a`` against ``b``)."""
    return a / b - 1.0
