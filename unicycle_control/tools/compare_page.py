"""``docs/comparison.md`` from the numbers of ``unicycle-compare --out docs``.

The page's verdicts, per plant: for each law its best configuration (gains
default or tuned, compensator on or off: the lowest mean of the figure),
then the law with the lowest mean time-indexed error (mean d) and the one
with the lowest cross-track error, with the paired differences (same noise
seed) to every other law and their standard errors; a difference within 2
standard errors is a tie.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..core.laws import LAWS

PLANT_NAMES = {"model": "the paper's model (Case III's dynamics)", "light": "physics preset light",
               "heavy": "physics preset heavy", "slow_servo": "physics preset slow_servo"}
HEADLINE = "figure_eight"


def save(data: dict[str, Any], path: Path) -> dict[str, Any]:
    """Write ``data`` to ``path``; return it as stored (keys sorted, JSON types): what a page renders from, so
    that a page written now and one rendered from the file later are the same text."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(data, indent=None, sort_keys=True)
    path.write_text(text + "\n")
    return json.loads(text)


def load(path: Path) -> dict[str, Any]:
    return json.loads(path.read_text())


def _cells(data: dict[str, Any]) -> dict[tuple[str, ...], dict[str, np.ndarray]]:
    return _ordered({tuple(key.split("/")): {k: np.asarray(v) for k, v in figures.items()}
                     for key, figures in data["cells"].items()})


def _axis(cells, i: int) -> list[str]:
    """The values of key element ``i`` (law, plant, reference, gains, compensator) in the tool's order."""
    from .compare import COMPENSATOR, GAINS_SETS, PLANTS, REFERENCES

    order = (LAWS, PLANTS, tuple(REFERENCES), GAINS_SETS, COMPENSATOR)[i]
    return sorted({key[i] for key in cells}, key=lambda v: (order.index(v) if v in order else len(order), v))


def _by_plant(per_plant: dict[str, Any]) -> list[tuple[str, Any]]:
    """``per_plant``'s items in the tool's order of the plants (the stored JSON sorts its keys)."""
    from .compare import PLANTS

    return sorted(per_plant.items(), key=lambda kv: (PLANTS.index(kv[0]) if kv[0] in PLANTS else len(PLANTS), kv[0]))


def _ordered(cells) -> dict:
    """``cells`` in the tool's order of each key element."""
    axes = [_axis(cells, i) for i in range(5)]
    return dict(sorted(cells.items(), key=lambda kv: tuple(axes[i].index(kv[0][i]) for i in range(5))))


def paired(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(mean, standard error) of a - b, the same seeds."""
    diff = a - b
    return float(diff.mean()), float(diff.std(ddof=1) / math.sqrt(len(diff))) if len(diff) > 1 else math.nan


def best_config(cells, law: str, plant: str, reference: str, figure: str) -> tuple[str, str] | None:
    """(gains, compensator) of ``law``'s lowest mean ``figure`` in that plant and reference."""
    options = [(key[3], key[4]) for key in cells if key[:3] == (law, plant, reference)]
    if not options:
        return None
    return min(options, key=lambda gc: cells[(law, plant, reference, *gc)][figure].mean())


def _ranked(values: dict[str, np.ndarray], unit: str) -> tuple[str, list[str], list[str]]:
    """The law of the lowest mean of ``values`` (per seed, by law), each
    other's paired difference to it as text, and the others within two
    standard errors of it (ties)."""
    ranked = sorted(values, key=lambda law: values[law].mean())
    best = ranked[0]
    parts, ties = [], []
    for other in ranked[1:]:
        mean, se = paired(values[other], values[best])
        parts.append(f"{other} {mean:+.4f} +- {se:.4f} {unit}")
        if mean <= 2.0 * se:
            ties.append(other)
    return best, parts, ties


def verdict(cells, plant: str, reference: str, figure: str, unit: str) -> str:
    """The law of the lowest ``figure`` (each in its best configuration), the
    paired differences of the others to it, and ties."""
    laws = [law for law in LAWS if best_config(cells, law, plant, reference, figure)]
    values = {law: cells[(law, plant, reference, *best_config(cells, law, plant, reference, figure))][figure]
              for law in laws}
    best, parts, ties = _ranked(values, unit)
    config = "/".join(best_config(cells, best, plant, reference, figure))
    tie = f", tied with {' and '.join(ties)} (within 2 standard errors)" if ties else ""
    return f"**{best}** ({config}){tie}; the others, paired, minus {best}: " + "; ".join(parts)


def _row(label: str, f: dict[str, np.ndarray]) -> str:
    return (f"| {label} | {f['mean_d'].mean():.4f} +- {f['mean_d'].std():.4f} | {f['max_d'].mean():.3f} | "
            f"{f['cross_track'].mean():.4f} +- {f['cross_track'].std():.4f} | {f['lag'].mean():.2f} | "
            f"{f['energy'].mean():.2f} | {100 * f['on_limit'].mean():.1f} % |")


def render(data: dict[str, Any]) -> str:
    cells = _cells(data)
    seeds = data["seeds"]
    plants, references = _axis(cells, 1), _axis(cells, 2)
    lines = ["# The tracking laws compared", "", *_provenance(data), "",
        f"Each cell over the noise seeds {seeds[0]}..{seeds[-1]} (measurement noise; the same seeds for every law), "
        f"figures after the first {data['settle']:.0%} of each run. point_h and kanayama track the timed reference; "
        "pure_pursuit follows the path at the speed the reference asks for, slowed by its regulation, and never "
        "catches up on the time index: its time-indexed error grows with every slowed curve, which the lag shows. "
        "Its natural figure is the cross-track distance.",
        "",
        "Gains: `default` are params.py's (point_h the paper's published gains; kanayama critically damped, K_theta "
        "= 4 1/m, K_y = 4 1/m^2, K_x = 1 1/s; pure_pursuit Nav2's defaults); `tuned` are each law's from "
        "`unicycle-tune --law LAW --case 3` on the paper's model (objective IAE, no more clipped steps than the "
        "law's defaults: the same objective and limits for every law; " + _budget(data) + "; then used unchanged "
        "on the physics bases, which no law was tuned on). Compensator `on`: the paper's adaptive compensator from "
        "its start on the model, on a physics base the one identified offline from an excitation run of that base "
        "as the identification recommends it (the table below; the regression at the control period, without "
        "--delay and without the lags refitted at the odometry's rate, `unicycle-identify --rate period`); `off`: "
        "the law's command passed through.",
        "",
    ]
    if data.get("identified"):
        lines += ["Identified theta of the physics bases (180 s excitation, noise, seed 0) and the "
                  "recommendation the `on` cells run:", "",
                  "| base | theta | adapt | measurement delay [s] |", "|---|---|---|---|"]
        lines += [f"| {p} | {', '.join(f'{v:.4g}' for v in c['theta_hat0'])} | {c['adapt']} | "
                  f"{c.get('measurement_delay', 0.0):g} |" for p, c in _by_plant(data["identified"])]
        lines.append("")
    if data.get("tuned"):
        lines += ["Tuned gains (unicycle-tune's parameters files):", "", "| law | gains |", "|---|---|"]
        for law, nodes in data["tuned"].items():
            values = {k: v for node in nodes.values() for k, v in node.items()}
            lines.append(f"| {law} ({data.get('tuned_from', {}).get(law, '')}) | " + ", ".join(
                f"{k} {', '.join(f'{x:.3g}' for x in v) if isinstance(v, list) else f'{v:.3g}'}"
                for k, v in values.items()) + " |")
        lines.append("")
    per_plant = {plant: [r for r in references if any(k[1] == plant and k[2] == r for k in cells)] for plant in plants}
    lines += ["Cells on this page: " + "; ".join(
        f"{plant}: {', '.join(refs)}" for plant, refs in per_plant.items())
        + f" (each with the laws {', '.join(_axis(cells, 0))}, gains {', '.join(_axis(cells, 3))}, compensator "
        f"{', '.join(_axis(cells, 4))}: {len(cells)} cells)." + _missing(per_plant, data), ""]
    lines += ["Values: mean +- standard deviation over the seeds; paired differences (same seed) with their "
              "standard error. Lag: seconds behind hd(t) of the path point h is at.", ""]
    for plant in plants:
        lines += [f"## {PLANT_NAMES.get(plant, plant)}", "", f"![{plant}]({figure_name(plant)})", ""]
        for reference in references:
            keys = [k for k in cells if k[1] == plant and k[2] == reference]
            if not keys:
                continue
            lines += [f"### {reference}", "",
                      "| law / gains / compensator | mean d [m] | max d [m] | cross-track [m] | lag [s] | energy [m^2/s] | on a limit |",
                      "|---|---|---|---|---|---|---|"]
            lines += [_row("/".join((k[0], k[3], k[4])), cells[k]) for k in keys]
            lines.append("")
        lines += ["Per reference, each law at its best configuration (gains/compensator):", "",
                  "| reference | lowest mean d | lowest cross-track |", "|---|---|---|"]
        for reference in references:
            if any(k[1] == plant and k[2] == reference for k in cells):
                lines.append(f"| {reference} | {verdict(cells, plant, reference, 'mean_d', 'm')} | "
                             f"{verdict(cells, plant, reference, 'cross_track', 'm')} |")
        lines.append("")
        lines += _plant_summary(cells, plant, references)
    lines += _answer(cells, plants, references)
    return "\n".join(lines)


def _missing(per_plant: dict[str, list[str]], data: dict[str, Any]) -> str:
    """The tool's references a plant of the page has no cells on, and why, as a sentence ('' if none)."""
    from .compare import REFERENCES

    gaps = {plant: [r for r in REFERENCES if r not in refs] for plant, refs in per_plant.items()}
    gaps = {plant: refs for plant, refs in gaps.items() if refs}
    if not gaps:
        return ""
    why = next((r["why"] for r in reversed(data.get("bench", [])) if r.get("why")), "")
    return (" **Not run here**: " + "; ".join(f"{plant} on {', '.join(refs)}" for plant, refs in gaps.items())
            + (f". Why: {why}" if why else "")
            + " (`python bench/bench_compare.py --run` runs the cells the page lacks and keeps the others).")


def _provenance(data: dict[str, Any]) -> list[str]:
    """Which commands made the numbers: the benchmark's runs (date, host, commit, load, CPU) and earlier ones."""
    runs = data.get("bench", [])
    out = []
    for r in runs:
        out.append(f"* `nice -n 19 .venv/bin/python {r['command']}` on {r['date']}, {r['host']}, commit "
                   f"{r['commit']}, load average {r['load']:.2f} (shared machine): {r['cells_run']} cells, "
                   f"{r['runs']} runs ({r['physics_runs']} on physics) in {r['cpu_seconds'] / 60:.1f} min of CPU "
                   f"({r['wall_seconds'] / 60:.0f} min wall).")
    if data.get("commands"):
        out.append("* kept from earlier runs (recomputed in part by the benchmark and by the page's test, equal to "
                   "1e-9): " + ", then ".join(f"`unicycle-compare --out docs{' --add' if i else ''} {c}`"
                                             for i, c in enumerate(data["commands"])) + ".")
    return ["Numbers from (the per-seed values in figures/comparison.json; the cells and figures in "
            "tools/compare.py's docstring; `python bench/bench_compare.py` prints them; a test re-renders this "
            "page from them and recomputes some of them):", "", *out]


def _budget(data: dict[str, Any]) -> str:
    """The tuning budgets of the laws, from the tuned files' first lines: equal or not."""
    import re

    budgets = {}
    for law, text in data.get("tuned_from", {}).items():
        m = re.search(r"\((.*)\)", text)
        budgets[law] = m[1] if m else text
    if not budgets:
        return "no tuned gains on this page"
    if len(set(budgets.values())) == 1:
        return f"the same search budget for every law ({next(iter(budgets.values()))}; unicycle-tune's defaults " \
               "otherwise: CMA-ES, each gamma_i searched)"
    return "**unequal search budgets**: " + ", ".join(f"{law} {b}" for law, b in budgets.items())


def figure_name(plant: str) -> str:
    return f"figures/comparison_{plant}.png"


def plot(data: dict[str, Any], out: Path) -> None:
    """One figure per plant (``out``/figures/comparison_<plant>.png): per
    reference, each law's mean d and cross-track distance at its best
    configuration, with the standard deviation over the seeds."""
    from ..extras import pyplot

    plt = pyplot()
    cells = _cells(data)
    references = _axis(cells, 2)
    for plant in _axis(cells, 1):
        refs = [r for r in references if any(k[1] == plant and k[2] == r for k in cells)]
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
        width = 0.8 / len(LAWS)
        for ax, (figure, label) in zip(axes, (("mean_d", "mean d to hd(t) [m]"), ("cross_track", "cross-track [m]"))):
            for i, law in enumerate(LAWS):
                values = [cells[(law, plant, r, *best_config(cells, law, plant, r, figure))][figure]
                          if best_config(cells, law, plant, r, figure) else np.full(1, np.nan) for r in refs]
                ax.bar(np.arange(len(refs)) + (i - 1) * width, [v.mean() for v in values], width,
                       yerr=[v.std() for v in values], label=law)
            ax.set_xticks(np.arange(len(refs)), refs, rotation=20, ha="right")
            ax.set_yscale("log")
            ax.set_ylabel(label)
            ax.grid(True, axis="y", which="both", alpha=0.3)
        axes[0].legend(fontsize=8)
        fig.suptitle(f"{PLANT_NAMES.get(plant, plant)}: each law at its best gains / compensator")
        fig.tight_layout()
        fig.savefig(out / figure_name(plant), dpi=100)
        plt.close(fig)


def _winner(cells, plant: str, reference: str, figure: str) -> str:
    laws = [law for law in LAWS if best_config(cells, law, plant, reference, figure)]
    return min(laws, key=lambda law: cells[(law, plant, reference,
                                             *best_config(cells, law, plant, reference, figure))][figure].mean())


def _plant_summary(cells, plant: str, references) -> list[str]:
    """Per figure: references won per law, then the plant's verdict over all its references: per seed the mean
    of the figure over the references (each law at its best configuration per reference), the law of the
    lowest mean and the paired differences of the others to it."""
    refs = [r for r in references if any(k[1] == plant and k[2] == r for k in cells)]
    out = []
    for figure, name in (("mean_d", "time-indexed error (mean d)"), ("cross_track", "cross-track error")):
        wins = [_winner(cells, plant, r, figure) for r in refs]
        counts = ", ".join(f"{law} {wins.count(law)}" for law in LAWS if wins.count(law))
        laws = [law for law in LAWS if all(best_config(cells, law, plant, r, figure) for r in refs)]
        per_seed = {law: np.mean([cells[(law, plant, r, *best_config(cells, law, plant, r, figure))][figure]
                                  for r in refs], axis=0) for law in laws}
        best, parts, ties = _ranked(per_seed, "m")
        tie = f" (tied with {' and '.join(ties)}: within 2 standard errors)" if ties else ""
        out.append(f"**Lowest mean {name} on {plant}: {best}**{tie}, {per_seed[best].mean():.4f} m averaged over "
                   f"the {len(refs)} references; the others, paired, minus {best}: " + "; ".join(parts)
                   + f". References won: {counts}.")
        out.append("")
    return out


def figures_text(data: dict[str, Any]) -> str:
    """The page's figures (the tables and verdicts per plant, the verdict), without its preamble and images."""
    text = render(data)
    body = text[text.index("\n## ") + 1:]
    return "\n".join(line for line in body.replace("\n\n![", "\n![").splitlines() if not line.startswith("!["))


def _answer(cells, plants, references) -> list[str]:
    """The honest verdict: where the paper's chain wins, where not, by how much (headline reference)."""
    lines = ["## The verdict", ""]
    for plant in plants:
        here = [r for r in references if any(k[1] == plant and k[2] == r for k in cells)]
        ref = HEADLINE if HEADLINE in here else here[0]
        parts = []
        for figure, name in (("mean_d", "mean d"), ("cross_track", "cross-track")):
            if best_config(cells, "point_h", plant, ref, figure) is None:
                continue
            mine = cells[("point_h", plant, ref, *best_config(cells, "point_h", plant, ref, figure))][figure]
            others = []
            for law in LAWS[1:]:
                config = best_config(cells, law, plant, ref, figure)
                if config is None:
                    continue
                mean, se = paired(mine, cells[(law, plant, ref, *config)][figure])
                rel = mean / cells[(law, plant, ref, *config)][figure].mean()
                word = "beats" if mean < -2 * se else ("loses to" if mean > 2 * se else "ties with")
                others.append(f"{word} {law} (point_h minus {law}: {mean:+.4f} +- {se:.4f} m, {rel:+.0%})")
            parts.append(f"{name}: point_h " + ", ".join(others))
        shares = ", ".join(
            f"{law} {100 * cells[(law, plant, ref, *best_config(cells, law, plant, ref, 'mean_d'))]['on_limit'].mean():.0f} %"
            for law in LAWS if best_config(cells, law, plant, ref, "mean_d"))
        lines.append(f"* {PLANT_NAMES.get(plant, plant)}, {ref}, each law at its best configuration: "
                     + "; ".join(parts) + f". Commands on a limit in the configurations of lowest mean d: {shares}.")
    lines += ["", "A law's lower errors may be bought with more commands on a limit (at a velocity limit or changing "
              "faster than an acceleration limit; the column `on a limit`): the tuning's constraint bounds the clipped "
              "steps only against each law's own defaults. The tuned gains come from the paper's model on the "
              "default figure eight; on the other references and on the physics bases they can lose to the defaults, "
              "which the tables show cell by cell. pure_pursuit at its defaults is the path follower of the tables, "
              "never the tracker of the clock.", ""]
    return lines
