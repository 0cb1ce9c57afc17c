"""What the generated pages ``docs/saturation_study.md`` (:mod:`.study`) and
``docs/tuning.md`` (:mod:`.tuning`) share: the checksum of their settings,
the base parameters of their runs, and the statistics of their verdicts; and
what they share with ``docs/results.md``: their figures (:func:`figure`), held
to what the code computes to the digits they print (:func:`differences`), and
the perturbation that tells a figure near instability.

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
import re
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import asdict, dataclass
from typing import Iterator, Sequence

import numpy as np

from .. import params as P
from .options import apply_case
from .plan import Params
from .tune import apply_gains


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
    return f"{figure(values.mean(), f'.{digits}f')} +- {figure(values.std(), f'.{digits}f')}"


def change(a: float, b: float) -> float:
    """The relative change a / b - 1 (of means: ``a`` against ``b``)."""
    return a / b - 1.0


# Figures of a page, and a page against what the code computes.
#
# Every number a page prints goes through :func:`figure`. The test renders the
# page again from recomputed numbers under :func:`recording`: each figure is
# then a placeholder that keeps the unrounded value and its format, and
# :func:`differences` holds the page to it: the text between the figures is
# equal, and each printed figure is the computed value rounded to the digits it
# shows. A rounding boundary cannot fail the test (the value is compared, not
# its rounding), and a change of ours that moves a printed figure does.

#: A relative perturbation of the gains k [-] (:func:`perturbed_gains`) whose
#: effect on a figure measures how near the loop is to instability.
PERTURBATION = 1e-9
#: A figure that moves by more than this share of itself when the gains move by
#: :data:`PERTURBATION` is *near instability*: it amplifies the gain's last
#: digits more than 1000-fold, so its own last printed digits depend on the
#: last bits of the arithmetic (a library release, a batch's length). The page
#: marks it and the test compares what it concludes, not its digits.
SENSITIVE = 1e-6

_FIGURE = re.compile(r"[-+]?(?:inf|nan|(?:\d+\.?\d*|\.\d+)(?:e[-+]?\d+)?)%?")
_PLACEHOLDER = re.compile("\x00(\\d+)\x00")
_recording: ContextVar[list[Figure] | None] = ContextVar("recording", default=None)


@dataclass(frozen=True)
class Figure:
    """One recorded figure: the value, its format and whether it is near instability."""

    value: float
    spec: str
    unstable: bool = False

    def half_unit(self, printed: float) -> float:
        """Half a unit of the last digit that ``spec`` shows of ``printed``."""
        match = re.fullmatch(r"[-+ ]?(?:\.(\d+))?([fFeEgG%])", self.spec)
        if match is None:
            return 0.0  # an integer or an exact format: no rounding
        digits = 6 if match.group(1) is None else int(match.group(1))
        kind = match.group(2).lower()
        if kind in "f%":
            return 0.5 * 10.0 ** -digits
        exponent = math.floor(math.log10(abs(printed))) if printed != 0.0 else 0
        return 0.5 * 10.0 ** (exponent - (digits if kind == "e" else max(digits, 1) - 1))

    def agrees(self, text: str) -> bool:
        """Whether ``text`` (as the page prints it) is :attr:`value` rounded to the digits it shows."""
        if self.unstable:
            return _FIGURE.fullmatch(text) is not None
        value = float(self.value) * (100.0 if self.spec.endswith("%") else 1.0)
        try:
            printed = float(text.rstrip("%"))
        except ValueError:
            return False
        if not (math.isfinite(value) and math.isfinite(printed)):
            return text.rstrip("%") == format(float(self.value), self.spec).rstrip("%")
        half = self.half_unit(printed)
        return abs(value - printed) <= half * (1.0 + 1e-6) + 1e-12 * abs(value)


def figure(value: float, spec: str, *, unstable: bool = False) -> str:
    """``value`` as a page prints it (``format(value, spec)``); under
    :func:`recording`, a placeholder that records the figure. ``unstable``:
    the figure is near instability (the test compares the text around it only)."""
    recorded = _recording.get()
    if recorded is None:
        return format(value, spec)
    recorded.append(Figure(float(value), spec, unstable))
    return f"\x00{len(recorded) - 1}\x00"


@contextmanager
def recording() -> Iterator[list[Figure]]:
    """Within the block, :func:`figure` records each figure and returns a placeholder."""
    figures: list[Figure] = []
    token = _recording.set(figures)
    try:
        yield figures
    finally:
        _recording.reset(token)


def differences(page: str, template: str, figures: Sequence[Figure]) -> list[str]:
    """Where ``page`` is not what the code computes: ``template`` (rendered under
    :func:`recording`, its figures ``figures``). One message per differing line:
    the text between the figures must be equal, and each figure the computed
    value to the digits the page prints (any number, where near instability)."""
    lines, expected = page.splitlines(), template.splitlines()
    if len(lines) != len(expected):
        return [f"the page has {len(lines)} lines, the code renders {len(expected)}"]
    out = []
    for n, (line, want) in enumerate(zip(lines, expected), 1):
        parts = _PLACEHOLDER.split(want)  # text, index, text, index, ..., text
        pattern = "".join(re.escape(p) if i % 2 == 0 else f"({_FIGURE.pattern})" for i, p in enumerate(parts))
        match = re.fullmatch(pattern, line)
        wanted = [figures[int(i)] for i in parts[1::2]]
        if match is None:
            out.append(f"line {n}: the text differs:\n  page: {line}\n  code: {fill(want, figures)}")
            continue
        wrong = [(text, f) for text, f in zip(match.groups(), wanted) if not f.agrees(text)]
        if wrong:
            out.append(f"line {n}: " + "; ".join(f"{text} printed, {f.value!r} computed" for text, f in wrong)
                       + f"\n  page: {line}")
    return out


def fill(template: str, figures: Sequence[Figure]) -> str:
    """``template`` with its figures printed (what the page would say)."""
    return _PLACEHOLDER.sub(lambda m: format(figures[int(m.group(1))].value, figures[int(m.group(1))].spec), template)


def relative_change(a, b) -> float:
    """The largest |a - b| / |b| over the elements (0 where both are 0)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = np.where(b != 0.0, np.abs(b), 1.0)
    return float(np.max(np.abs(a - b) / scale)) if a.size else 0.0


def perturbed_gains(case: int, gains: dict[str, float], perturbation: float = PERTURBATION) -> dict[str, float]:
    """``gains`` (``unicycle-tune``'s names) over the case's base gains, with the
    gains k (kx, ky; in Case III also ku, kw) times 1 + ``perturbation``."""
    params = apply_gains(base_params(case), gains)
    names = [("kinematic_controller", "kx"), ("kinematic_controller", "ky")]
    if case == 3:
        names += [("dynamic_compensator", "ku"), ("dynamic_compensator", "kw")]
    return {**gains, **{name: float(params[node][name]) * (1.0 + perturbation) for node, name in names}}
