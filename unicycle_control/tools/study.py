"""``docs/saturation_study.md``: where, if anywhere, sin(arctan) beats tanh.

    python -m unicycle_control.tools.study [--out docs] [--workers N] [--scheduler ADDR] [--render-only | --keep-tuned]

The seed paper's headline claim is that S(x) = sin(arctan(x)) tracks better
than tanh (reference [16]). With the published gains the two differ by
< 1 % (docs/results.md): at k/l = 1 they agree up to x^3/6. This study asks
the question over the gain space, with measurement noise (the same noise
seeds for both saturations, so each difference is paired):

* Cases I and II: the IAE ratio sin(arctan)/tanh over a grid of (k, l) of
  eq. 7 (kx = ky = k, lx = ly = l); the compensator (Case III) over a grid of
  (ku, lu) of T() (kw = ku, lw = lu), the kinematic gains the published ones.
* each saturation at its own tuned gains (``unicycle-tune``'s search, the
  same budget for both), compared on held-out seeds.

Every run goes through ``unicycle-sweep``'s batches on Dask. The markdown
and heat maps (``OUT/figures/study/``) are written from the numbers; a test
recomputes a few cells and the tuned comparison and holds them equal to the
doc to the digits it prints (the whole study takes minutes, too long for CI).
Every cell is also run with k (ku) x (1 + 1e-9): a cell whose IAE moves by
more than 1e-6 of itself is near instability; the page marks it, leaves it
out of its counts, and the test compares its mark rather than its digits.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from ..extras import pyplot
from .batch import RESULT_KEYS
from .options import add_cluster_args
from .cluster import open_client
from .pages import PERTURBATION, SENSITIVE, Checksummed, base_params, change, figure, mean_std, paired, perturbed_gains
from .plan import Params, Run
from .sweep import sweep, sweep_together
from .tune import apply_gains, tune

SATURATIONS = ("sinatan", "tanh")
PRACTICAL = 0.01  # a difference below 1 % of the IAE is reported as no practical difference
ROMAN = {1: "I", 2: "II", 3: "III"}


@dataclass(frozen=True)
class Settings(Checksummed):
    """Everything the study's numbers depend on (its checksum is in the doc)."""

    duration: float = 200.0  # [s]
    seeds: tuple[int, ...] = tuple(range(10))  # noise seeds of every grid cell
    # The grids are the decimal values they mean (factors of 2), written out:
    # computed ones (np.geomspace) differ in their last bits between numpy
    # releases, and a cell near instability turns the last bit into percent.
    k_grid: tuple[float, ...] = (0.05, 0.1, 0.2, 0.4, 0.8, 1.6, 3.2)  # [1/s] eq. 7
    l_grid: tuple[float, ...] = (0.025, 0.05, 0.1, 0.2, 0.4, 0.8, 1.6)  # [m/s]
    ku_grid: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)  # [1/s] T()
    lu_grid: tuple[float, ...] = (0.125, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)  # [m/s^2]
    # A cell is near instability when a seed's IAE moves by more than
    # `sensitive` of itself with k (ku) x (1 + perturbation) (pages.SENSITIVE).
    perturbation: float = PERTURBATION
    sensitive: float = SENSITIVE
    tune_trials: int = 120
    tune_seeds: tuple[int, ...] = tuple(range(10))
    tune_spread: float = 0.0  # the nominal robot: the saturation question, not robustness
    holdout: tuple[int, ...] = tuple(range(10000, 10020))


def cell_params(case: int, saturation: str, duration: float, gains: tuple[float, float]) -> Params:
    """One grid cell: (k, l) of eq. 7 for Cases I, II; (ku, lu) of T() for Case III."""
    params = base_params(case, saturation=saturation, duration=duration)
    a, b = gains
    if case == 3:
        params["dynamic_compensator"].update(ku=a, kw=a, lu=b, lw=b)
    else:
        params["kinematic_controller"].update(kx=a, ky=a, lx=b, ly=b)
    return params


def perturbed(cells: Sequence[tuple[float, float]], perturbation: float) -> list[tuple[float, float]]:
    """``cells`` with the gain k (ku) times 1 + ``perturbation``."""
    return [(a * (1.0 + perturbation), b) for a, b in cells]


@dataclass
class Grid:
    """IAE of every seed in every cell, per saturation: iae[sat] has shape (len(a), len(b), seeds);
    ``iae_perturbed`` the same with k (ku) x (1 + :data:`~.pages.PERTURBATION`)."""

    case: int
    a: tuple[float, ...]
    b: tuple[float, ...]
    iae: dict[str, np.ndarray]
    iae_perturbed: dict[str, np.ndarray]
    sensitive: float = SENSITIVE

    def unstable(self) -> np.ndarray:
        """Cells near instability: a seed's IAE (either saturation) moves by more
        than ``sensitive`` of itself when the gain moves by the perturbation. Their
        last digits depend on the last bits of the arithmetic: the page marks them
        and leaves them out of its counts."""
        moved = np.zeros((len(self.a), len(self.b)))
        for sat in SATURATIONS:
            iae = self.iae[sat]
            change = np.abs(self.iae_perturbed[sat] - iae) / np.where(iae != 0.0, np.abs(iae), 1.0)
            moved = np.maximum(moved, change.max(axis=2))
        return moved > self.sensitive

    def ratio(self) -> np.ndarray:
        return self.iae["sinatan"].mean(axis=2) / self.iae["tanh"].mean(axis=2)

    def significant(self) -> np.ndarray:
        """Cells where the paired difference (sinatan - tanh) is more than 2 standard errors from 0."""
        mean, se = paired(self.iae["sinatan"], self.iae["tanh"], axis=2)
        return np.abs(mean) > 2.0 * np.maximum(se, 1e-12)

    def best(self) -> float:
        """The grid's best IAE [m s]: the lowest mean over the seeds of either saturation in any cell
        not near instability."""
        lowest = np.minimum(self.iae["tanh"].mean(axis=2), self.iae["sinatan"].mean(axis=2))
        return float(np.where(self.unstable(), np.inf, lowest).min())

    def extreme(self, mask: np.ndarray, lowest: bool) -> tuple[int, int]:
        """The cell of ``mask`` with the lowest (or highest) ratio :meth:`ratio`."""
        ratio = self.ratio()
        pick = np.where(mask, ratio, np.inf).argmin() if lowest else np.where(mask, ratio, -np.inf).argmax()
        return np.unravel_index(pick, ratio.shape)


def grid_runs(case: int, settings: Settings, cells: Sequence[tuple[float, float]]) -> list[Run]:
    """Runs of ``cells`` for both saturations: saturation, cell, seed."""
    runs = []
    for s, sat in enumerate(SATURATIONS):
        for c, gains in enumerate(cells):
            params = cell_params(case, sat, settings.duration, gains)
            runs.extend(Run(params, seed, (), s * len(cells) + c) for seed in settings.seeds)
    return runs


def run_cells(client, case: int, settings: Settings, cells: Sequence[tuple[float, float]]) -> dict[str, np.ndarray]:
    """IAE (len(cells), seeds) per saturation."""
    result = sweep(case, grid_runs(case, settings, cells), client=client, batch_size=max(1, 2000), progress=False)
    return by_saturation(result.results["iae"], len(cells), len(settings.seeds))


def run_grid(client, case: int, settings: Settings) -> Grid:
    """Every cell of ``case``'s grid, and every cell with the gain perturbed (a sweep of its own,
    so that the cells' batches are those of the grid alone)."""
    a, b = (settings.ku_grid, settings.lu_grid) if case == 3 else (settings.k_grid, settings.l_grid)
    cells = [(x, y) for x in a for y in b]
    iae = run_cells(client, case, settings, cells)
    moved = run_cells(client, case, settings, perturbed(cells, settings.perturbation))
    shape = (len(a), len(b), -1)
    return Grid(case, a, b, {sat: v.reshape(shape) for sat, v in iae.items()},
                {sat: v.reshape(shape) for sat, v in moved.items()}, settings.sensitive)


@dataclass
class Tuned:
    """Each saturation at its own tuned gains, on the held-out seeds."""

    case: int
    gains: dict[str, dict[str, float]]  # saturation -> gains
    iae: dict[str, np.ndarray]  # saturation -> held-out IAE per seed (its own gains)
    iae_published: dict[str, np.ndarray]  # saturation -> held-out IAE at the published gains


def run_tuned(client, case: int, settings: Settings, log=None) -> Tuned:
    """Tune each saturation's gains (the same search and budget), then evaluate
    both, and the published gains, on the held-out seeds (:func:`evaluate_tuned`,
    as the doc's test does)."""
    gains = {}
    for sat in SATURATIONS:
        base = base_params(case, saturation=sat, duration=settings.duration)
        gains[sat] = tune(case, base, trials=settings.tune_trials, seeds=settings.tune_seeds, holdout=settings.holdout,
                          objective={"iae": 1.0}, spread=settings.tune_spread, client=client, log=log).best
    return Tuned(case, gains, evaluate_tuned(client, case, settings, gains),
                 evaluate_tuned(client, case, settings, {sat: {} for sat in SATURATIONS}))


def tuned_runs(case: int, settings: Settings, gains: dict[str, dict[str, float]]) -> list[Run]:
    """Runs of each saturation at its gains on the held-out seeds: saturation, seed."""
    runs = []
    for s, sat in enumerate(SATURATIONS):
        params = apply_gains(base_params(case, saturation=sat, duration=settings.duration), gains[sat])
        runs.extend(Run(params, seed, (), s) for seed in settings.holdout)
    return runs


def evaluate_tuned(client, case: int, settings: Settings, gains: dict[str, dict[str, float]]) -> dict[str, np.ndarray]:
    """Held-out IAE of each saturation at the given gains (the doc's check)."""
    iae = sweep(case, tuned_runs(case, settings, gains), client=client, progress=False).results["iae"]
    return by_saturation(iae)


def by_saturation(iae: np.ndarray, *shape: int) -> dict[str, np.ndarray]:
    """The IAE of :func:`grid_runs` or :func:`tuned_runs` per saturation, each of ``shape``."""
    iae = iae.reshape(len(SATURATIONS), *(shape or (-1,)))
    return {sat: iae[s] for s, sat in enumerate(SATURATIONS)}


def plot_grid(grid: Grid, path: Path) -> None:
    """Two heat maps: the ratio sin(arctan)/tanh (blue: sin(arctan) better) and tanh's IAE."""
    plt = pyplot()
    from matplotlib.colors import LogNorm, TwoSlopeNorm

    ratio, sig, unstable = grid.ratio(), grid.significant(), grid.unstable()
    names = ("ku = kw [1/s]", "lu = lw [m/s^2]") if grid.case == 3 else ("k = kx = ky [1/s]", "l = lx = ly [m/s]")
    fig, axes = plt.subplots(1, 2, figsize=(12, 5))
    span = max(abs(ratio.max() - 1.0), abs(1.0 - ratio.min()), 1e-3)
    im = axes[0].imshow(ratio.T, origin="lower", cmap="RdBu_r", norm=TwoSlopeNorm(1.0, 1.0 - span, 1.0 + span))
    for i in range(len(grid.a)):
        for j in range(len(grid.b)):
            text = f"{(ratio[i, j] - 1.0) * 100:+.1f}%" + ("\n(near inst.)" if unstable[i, j] else "" if sig[i, j] else "\n(n.s.)")
            axes[0].text(i, j, text, ha="center", va="center", fontsize=7)
    fig.colorbar(im, ax=axes[0], label="IAE sin(arctan) / IAE tanh")
    axes[0].set_title(f"Case {ROMAN[grid.case]}: IAE ratio (blue: sin(arctan) better)")
    tanh_iae = grid.iae["tanh"].mean(axis=2)
    im2 = axes[1].imshow(tanh_iae.T, origin="lower", cmap="viridis", norm=LogNorm())
    for i in range(len(grid.a)):
        for j in range(len(grid.b)):
            axes[1].text(i, j, f"{tanh_iae[i, j]:.3g}", ha="center", va="center", fontsize=7, color="white")
    fig.colorbar(im2, ax=axes[1], label="IAE tanh [m s]")
    axes[1].set_title(f"Case {ROMAN[grid.case]}: IAE with tanh (mean of {grid.iae['tanh'].shape[2]} seeds)")
    for ax in axes:
        ax.set_xticks(range(len(grid.a)), [f"{v:.3g}" for v in grid.a])
        ax.set_yticks(range(len(grid.b)), [f"{v:.3g}" for v in grid.b])
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def cell_line(grid: Grid, i: int, j: int) -> str:
    """A table row of one cell (the test recomputes some of these rows). A cell
    near instability says so in its last column; its figures are this run's, and
    the test compares the mark, not their digits."""
    s, t = grid.iae["sinatan"][i, j], grid.iae["tanh"][i, j]
    diff, se = paired(s, t)
    unstable = bool(grid.unstable()[i, j])

    def f(value, spec):
        return figure(value, spec, unstable=unstable)

    return (f"| {ROMAN[grid.case]} | {grid.a[i]:.4g} | {grid.b[j]:.4g} | {f(t.mean(), '.4f')} | {f(s.mean(), '.4f')} | "
            f"{f(change(s.mean(), t.mean()) * 100, '+.2f')} % | {f(diff, '+.4f')} +- {f(se, '.4f')} | "
            f"{'yes' if unstable else 'no'} |")


def classify(grid: Grid) -> tuple[np.ndarray, np.ndarray]:
    """(win, loss) masks: sin(arctan) significantly better (worse) by more than PRACTICAL, in a cell
    not near instability."""
    ratio, sig, steady = grid.ratio(), grid.significant(), ~grid.unstable()
    return steady & sig & (ratio < 1.0 - PRACTICAL), steady & sig & (ratio > 1.0 + PRACTICAL)


def unstable_text(grid: Grid) -> str:
    """Which cells are near instability, what that means, and that the counts leave them out."""
    unstable = grid.unstable()
    a, b = ("ku", "lu") if grid.case == 3 else ("k", "l")
    cells = ", ".join(f"({grid.a[i]:.3g}, {grid.b[j]:.3g})" for i, j in zip(*np.nonzero(unstable)))
    if not cells:
        return f"No cell is near instability (none moves by more than {grid.sensitive:g} with {a} x (1 + {PERTURBATION:g}))."
    count = int(unstable.sum())
    return (f"{count} of {unstable.size} cells {'is' if count == 1 else 'are'} near instability: ({a}, {b}) = "
            f"{cells} (a seed's IAE moves by more than {grid.sensitive:g} of itself when {a} moves by "
            f"{PERTURBATION:g} of itself, so their last digits depend on the last bits of the arithmetic); the counts "
            "that follow leave them out.")


def verdict(grid: Grid) -> str:
    """Where sin(arctan) wins, by how much, and how good those cells are (cells near instability left out)."""
    ratio = grid.ratio()
    win, loss = classify(grid)
    steady = int((~grid.unstable()).sum())
    tanh_iae = grid.iae["tanh"].mean(axis=2)
    best = grid.best()
    a, b = ("ku", "lu") if grid.case == 3 else ("k", "l")
    text = (f"{unstable_text(grid)} Of the other {steady}, sin(arctan) is better by more than {PRACTICAL:.0%} (and by "
            f"more than 2 standard errors) in {int(win.sum())}, worse by more than {PRACTICAL:.0%} in "
            f"{int(loss.sum())}, within {PRACTICAL:.0%} or indistinguishable in {steady - int(win.sum()) - int(loss.sum())}.")
    if win.any():
        i, j = grid.extreme(win, lowest=True)
        good = win & (tanh_iae <= 2.0 * best)
        text += (f" Its largest win: {figure((1 - ratio[i, j]) * 100, '.1f')} % lower IAE at {a} = {grid.a[i]:.3g}, "
                 f"{b} = {grid.b[j]:.3g} (IAE {figure(tanh_iae[i, j], '.3g')} m s with tanh; the grid's best cell: "
                 f"{figure(best, '.3g')} m s).")
        if good.any():
            text += (f" Among the cells within 2x of the grid's best IAE, {int(good.sum())} are wins, the largest "
                     f"{figure((1 - ratio[good].min()) * 100, '.1f')} %.")
        else:
            text += " None of its wins is in a cell within 2x of the grid's best IAE."
    if loss.any():
        i, j = grid.extreme(loss, lowest=False)
        text += (f" Its largest loss: {figure((ratio[i, j] - 1) * 100, '.1f')} % higher IAE at {a} = {grid.a[i]:.3g}, "
                 f"{b} = {grid.b[j]:.3g}.")
    return text


def render(settings: Settings, grids: Sequence[Grid], tuned: Sequence[Tuned]) -> str:
    lines = [
        "# Saturation study: where, if anywhere, does sin(arctan) beat tanh?",
        "",
        "Generated by `python -m unicycle_control.tools.study --out docs` (a test recomputes some cells",
        "and the tuned comparison and holds them equal to this page to the digits it prints; a cell near",
        f"instability by its mark). Settings checksum `{settings.checksum()}`.",
        "",
        f"Setup: the facts-sheet experiment of each case (docs/results.md), {settings.duration:g} s, measurement noise,",
        f"{len(settings.seeds)} noise seeds per cell, the same seeds for both saturations (paired differences:",
        "a cell is *significant* when the mean difference is more than 2 standard errors from 0).",
        "Cases I and II vary the kinematic controller (eq. 7) with kx = ky = k and lx = ly = l; Case III",
        "varies the compensator T() with ku = kw and lu = lw, the kinematic gains the published 0.1.",
        "",
        "Why the answer is expected to be small: both saturations have slope 1 at 0, and",
        "sin(arctan(x)) = x / sqrt(1 + x^2) = x - x^3/2 + ... against tanh(x) = x - x^3/3 + ...: for the",
        "same (k, l), sin(arctan) gives a smaller correction to every error, approaching l more slowly",
        "(at k e / l = 1 it gives 0.707 l, tanh 0.762 l). They part only where k e / l is of order 1 or more.",
        "",
    ]
    for grid in grids:
        lines += [f"## Case {ROMAN[grid.case]}", "", f"Case {ROMAN[grid.case]}: {verdict(grid)}", "",
                  f"![Case {ROMAN[grid.case]}](figures/study/case{grid.case}_ratio.png)", ""]
    lines += [
        "## Each saturation at its own tuned gains",
        "",
        f"`unicycle-tune`'s search (CMA-ES, {settings.tune_trials} trials each, objective mean IAE over noise seeds "
        f"{settings.tune_seeds[0]}..{settings.tune_seeds[-1]}, the nominal robot, constraint: no more clipped steps",
        "(the shares of steps in which each plant limit binds, summed) than with the published gains), then both compared on held-out seeds "
        f"{settings.holdout[0]}..{settings.holdout[-1]}:",
        "",
        "| case | IAE tanh, own tuned gains | IAE sin(arctan), own tuned gains | sin(arctan) vs tanh | paired difference [m s] | published gains: tanh, sin(arctan) |",
        "|---|---|---|---|---|---|",
    ]
    lines += [tuned_line(t) for t in tuned]
    lines += ["", "Tuned gains (the test re-evaluates them on the held-out seeds):", "",
              "| case | saturation | gains |", "|---|---|---|"]
    for t in tuned:
        for sat in SATURATIONS:
            lines.append(f"| {ROMAN[t.case]} | {sat} | `{json.dumps(t.gains[sat])}` |")
    lines += ["", "## The answer", "", *answer(grids, tuned), "", "## Every cell", "",
              f"Near instability: a seed's IAE moves by more than {settings.sensitive:g} of itself when k (ku) moves by "
              f"{settings.perturbation:g} of itself. The figures of such a cell are this run's; their last digits "
              "depend on the last bits of the arithmetic (a numpy release, a batch's length).", "",
              "| case | k or ku | l or lu | IAE tanh | IAE sin(arctan) | ratio - 1 | paired difference [m s] | near instability |",
              "|---|---|---|---|---|---|---|---|"]
    for grid in grids:
        lines += [cell_line(grid, i, j) for i in range(len(grid.a)) for j in range(len(grid.b))]
    return "\n".join(lines) + "\n"


def tuned_line(t: Tuned) -> str:
    """A row of the tuned comparison (the test recomputes these rows)."""
    s, h = t.iae["sinatan"], t.iae["tanh"]
    diff, se = paired(s, h)
    return (f"| {ROMAN[t.case]} | {mean_std(h, 4)} | {mean_std(s, 4)} | "
            f"{figure(change(s.mean(), h.mean()) * 100, '+.2f')} % | {figure(diff, '+.4f')} +- {figure(se, '.4f')} | "
            f"{figure(t.iae_published['tanh'].mean(), '.4f')}, {figure(t.iae_published['sinatan'].mean(), '.4f')} |")


def answer(grids: Sequence[Grid], tuned: Sequence[Tuned]) -> list[str]:
    """The conclusion, from the numbers."""
    out = []
    for t in tuned:
        s, h = t.iae["sinatan"].mean(), t.iae["tanh"].mean()
        better = "sin(arctan)" if s < h else "tanh"
        same = all(np.array_equal(t.iae[sat], t.iae_published[sat]) for sat in SATURATIONS)  # tune kept the published gains
        out.append(f"* Case {ROMAN[t.case]}, each at its own tuned gains: {better} is better by "
                   f"{figure(abs(change(s, h)) * 100, '.2f')} % (IAE {figure(h, '.4f')} tanh, {figure(s, '.4f')} "
                   "sin(arctan) m s)"
                   + (": the search found nothing better than the published gains within the clipping constraint."
                      if same else "."))
    big_w = big_l = 0.0
    wins_total = wins_useful = unstable_total = 0
    for g in grids:
        ratio, (win, loss), unstable = g.ratio(), classify(g), g.unstable()
        tanh_iae, sin_iae = g.iae["tanh"].mean(axis=2), g.iae["sinatan"].mean(axis=2)
        best = g.best()
        useful = ~unstable & (np.minimum(tanh_iae, sin_iae) <= 2.0 * best)
        text = (f"* Case {ROMAN[g.case]} grid: sin(arctan) better by more than {PRACTICAL:.0%} in {int(win.sum())} "
                f"of the {int((~unstable).sum())} cells not near instability")
        if win.any():
            i, j = g.extreme(win, lowest=True)
            text += (f", by up to {figure((1 - ratio[i, j]) * 100, '.1f')} % where tanh's IAE is "
                     f"{figure(tanh_iae[i, j], '.3g')} m s ({figure(tanh_iae[i, j] / best, '.1f')}x the grid's best)")
        uw, ul = win & useful, loss & useful
        text += (f"; of the {int(useful.sum())} cells within 2x of the grid's best IAE, sin(arctan) is better in "
                 f"{int(uw.sum())}" + (f" (at most {figure((1 - ratio[uw].min()) * 100, '.1f')} %)" if uw.any() else "")
                 + f" and worse in {int(ul.sum())}"
                 + (f" (at most {figure((ratio[ul].max() - 1) * 100, '.1f')} %)" if ul.any() else "")
                 + f" (by more than {PRACTICAL:.0%} and 2 standard errors).")
        out.append(text)
        unstable_total += int(unstable.sum())
        wins_total, wins_useful = wins_total + int(win.sum()), wins_useful + int(uw.sum())
        big_w = max(big_w, float(1 - ratio[uw].min()) if uw.any() else 0.0)
        big_l = max(big_l, float(ratio[ul].max() - 1) if ul.any() else 0.0)
    worst = max(abs(change(t.iae["sinatan"].mean(), t.iae["tanh"].mean())) for t in tuned)
    out.append(f"* In short: over the three grids, leaving out the {unstable_total} cells near instability (where the "
               f"loop amplifies the last bits of its gains and neither saturation's IAE is reproducible), sin(arctan) "
               f"wins (by more than {PRACTICAL:.0%}, significantly) in {wins_total} cells, "
               f"{wins_total - wins_useful} of them at gains where the loop is far from its best (IAE more than 2x the "
               f"grid's best); at gains within 2x of the best its largest win is {figure(big_w * 100, '.1f')} % and its "
               f"largest loss {figure(big_l * 100, '.1f')} % (it corrects less than tanh for the same k and l, and "
               f"loses where k e / l is large). Each at its own tuned gains, within the clipping constraint, the two "
               f"differ by at most {figure(worst * 100, '.2f')} %. "
               + ("The paper's claim that sin(arctan) greatly improves accuracy is not supported anywhere a user "
                  "would set the gains." if big_w < 0.10 else
                  f"Near the best gains sin(arctan) does improve IAE, by up to {figure(big_w * 100, '.1f')} %."))
    return out


def save(path: Path, settings: Settings, grids: Sequence[Grid], tuned: Sequence[Tuned]) -> None:
    """The raw numbers (every seed of every cell, the tuned gains and their
    held-out IAE) as JSON, so the page can be re-rendered without rerunning."""
    data = {"checksum": settings.checksum(),
            "grids": [{"case": g.case, "a": g.a, "b": g.b, "iae": {k: v.tolist() for k, v in g.iae.items()},
                       "iae_perturbed": {k: v.tolist() for k, v in g.iae_perturbed.items()}, "sensitive": g.sensitive}
                      for g in grids],
            "tuned": [{"case": t.case, "gains": t.gains, "iae": {k: v.tolist() for k, v in t.iae.items()},
                       "iae_published": {k: v.tolist() for k, v in t.iae_published.items()}} for t in tuned]}
    path.write_text(json.dumps(data))


def load_tuned(path: Path) -> list[Tuned]:
    """The tuned comparison of a data file of :func:`save` (whatever its grids)."""
    data = json.loads(path.read_text())
    return [Tuned(t["case"], t["gains"], {k: np.array(v) for k, v in t["iae"].items()},
                  {k: np.array(v) for k, v in t["iae_published"].items()}) for t in data["tuned"]]


def load(path: Path) -> tuple[list[Grid], list[Tuned]]:
    data = json.loads(path.read_text())
    grids = [Grid(g["case"], tuple(g["a"]), tuple(g["b"]), {k: np.array(v) for k, v in g["iae"].items()},
                  {k: np.array(v) for k, v in g["iae_perturbed"].items()}, g["sensitive"]) for g in data["grids"]]
    return grids, load_tuned(path)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m unicycle_control.tools.study", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs", help="directory of saturation_study.md (figures under figures/study/)")
    add_cluster_args(parser)
    parser.add_argument("--render-only", action="store_true",
                        help="re-render the page and heat maps from OUT/figures/study/study_data.json (no runs)")
    parser.add_argument("--keep-tuned", action="store_true",
                        help="run the grids again but keep the tuned comparison of OUT/figures/study/study_data.json "
                             "(for a change that leaves the tuning and its settings alone)")
    args = parser.parse_args(argv)
    settings = Settings()
    out = Path(args.out)
    (out / "figures" / "study").mkdir(parents=True, exist_ok=True)

    def log(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    data = out / "figures" / "study" / "study_data.json"
    if args.render_only:
        grids, tuned = load(data)
    else:
        kept = load_tuned(data) if args.keep_tuned else None
        with open_client(args.scheduler, workers=args.workers) as client:
            grids = []
            for case in (1, 2, 3):
                log(f"grid, Case {ROMAN[case]} ...")
                grids.append(run_grid(client, case, settings))
            tuned = kept or []
            for case in () if kept else (1, 2, 3):
                log(f"tuning, Case {ROMAN[case]} ...")
                tuned.append(run_tuned(client, case, settings))
        save(data, settings, grids, tuned)
    for grid in grids:
        plot_grid(grid, out / "figures" / "study" / f"case{grid.case}_ratio.png")
    (out / "saturation_study.md").write_text(render(settings, grids, tuned))
    log(f"wrote {out / 'saturation_study.md'}")
    return 0


__all__ = ["Settings", "main", "render", "run_cells", "evaluate_tuned", "cell_line", "RESULT_KEYS"]

if __name__ == "__main__":
    sys.exit(main())
