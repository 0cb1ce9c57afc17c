"""``docs/results.md``: the paper's three cases x two saturations, with the
facts-sheet setup, their indexes, and each claim of the paper beside the
numbers with a plain verdict.

    python -m unicycle_control.analysis.results [--out docs]

Writes ``OUT/results.md`` and the figures under ``OUT/figures/``. Nothing is
tuned here: every run is :class:`Experiment` with its defaults (the facts
sheet), changed only in the case, the saturation and, for the noise
ensemble, the noise switch and seed. How each claim is turned into a test on
the numbers is written next to its verdict. Every figure goes through
:func:`~unicycle_control.tools.pages.figure`, so that the test holds the page
to the digits it prints.
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

import numpy as np

from ..core.compensator import CompensatorGains
from ..core.kinematic import KinematicGains
from ..core.metrics import INDEX_KEYS
from ..core.model import PIONEER_3DX_THETA
from ..core.saturation import SATURATIONS, sinatan, tanh
from ..core.simulation import CASES, Experiment, SimResult, simulate, simulate_batch
from ..tools.pages import figure

ROMAN = {1: "I", 2: "II", 3: "III"}
CASE_TEXT = {
    1: "kinematic controller, kinematic model only",
    2: "kinematic controller, kinematic + dynamic model, no compensation",
    3: "kinematic controller + adaptive dynamic compensation",
}
TRANSIENT = 30.0  # [s] start of the 'steady' window before adaptation
NEAR_ZERO = 0.01  # [m] "about zero": 5 % of the initial 0.2 m error


def experiment(case: int, saturation: str, *, duration: float, adapt_start: float, period: float = 0.1) -> Experiment:
    """The facts-sheet experiment of a case, with ``saturation`` in eq. 7 and in T()."""
    return Experiment(case=case, duration=duration, adapt_start=adapt_start, period=period,
                      kinematic=KinematicGains(saturation=saturation),
                      compensator=CompensatorGains(saturation=saturation))


def window(result: SimResult, t0: float, t1: float = math.inf) -> np.ndarray:
    t = result.series["t"]
    return result.series["d"][(t >= t0) & (t < t1)]


def stat(values: np.ndarray, fn) -> float:
    return float(fn(values)) if len(values) else math.nan


def fmt(value: float, digits: int = 4) -> str:
    """A figure of the page to ``digits`` significant digits ("n/a" for None or NaN)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return figure(value, f".{digits}g")


@dataclass
class Claim:
    """One claim of the paper, how it is tested, the numbers, the verdict."""

    label: str  # a few words, for the summary
    text: str
    test: str
    numbers: str
    verdict: str  # "supported", "not supported" or "n/a (...)"


def verdict(ok: bool | None, why_na: str = "run too short") -> str:
    if ok is None:
        return f"n/a ({why_na})"
    return "supported" if ok else "not supported"


@dataclass
class Runs:
    """Everything the report needs."""

    duration: float
    adapt_start: float
    results: dict[tuple[int, str], SimResult]
    case1_half_period: SimResult
    noise_seeds: list[int]
    noise: dict[str, dict[str, np.ndarray]]  # saturation -> index -> (N,)

    @property
    def after_window(self) -> tuple[float, float]:
        """The last half of the time with adaptation on (150-200 s by default)."""
        return (self.adapt_start + 0.5 * (self.duration - self.adapt_start), math.inf)

    @property
    def before_window(self) -> tuple[float, float]:
        return (min(TRANSIENT, self.adapt_start / 3.0), self.adapt_start)


def run_all(*, duration: float = 200.0, adapt_start: float = 100.0, seeds: int = 20) -> Runs:
    results = {(case, sat): simulate(experiment(case, sat, duration=duration, adapt_start=adapt_start))
               for case in CASES for sat in SATURATIONS}
    half = simulate(experiment(1, "sinatan", duration=duration, adapt_start=adapt_start, period=0.05))
    noise: dict[str, dict[str, np.ndarray]] = {}
    seed_list = list(range(seeds))
    if seeds > 0:
        for sat in SATURATIONS:
            exp = replace(experiment(3, sat, duration=duration, adapt_start=adapt_start), noise=True)
            noise[sat] = simulate_batch(exp, seeds=seed_list).indexes
    return Runs(duration, adapt_start, results, half, seed_list, noise)


def settling_time(result: SimResult, level: float) -> float:
    """First time from which d stays below ``level`` to the end (inf: never)."""
    t, d = result.series["t"], result.series["d"]
    above = np.nonzero(d >= level)[0]
    if len(above) == 0:
        return 0.0
    last = above[-1]
    return float(t[last + 1]) if last + 1 < len(t) else math.inf


def d_at(result: SimResult, time: float) -> float:
    t = result.series["t"]
    i = int(np.searchsorted(t, time - 1e-9))
    return float(result.series["d"][i]) if i < len(t) else math.nan


def claims(runs: Runs) -> list[Claim]:
    r = runs.results
    out: list[Claim] = []
    b0, b1 = runs.before_window
    a0, a1 = runs.after_window
    steady = (TRANSIENT, math.inf)

    # Case I: error about zero within about 3 s.
    c1 = r[(1, "sinatan")]
    c1_mean = stat(window(c1, *steady), np.mean)
    c1_half = stat(window(runs.case1_half_period, *steady), np.mean)
    ts = settling_time(c1, NEAR_ZERO)
    factor1 = 0.2 / c1_mean if c1_mean else math.nan
    settle = f"never stays below {NEAR_ZERO} m" if math.isinf(ts) else f"stays below {NEAR_ZERO} m from {fmt(ts, 3)} s"
    out.append(Claim(
        "Case I error about zero within 3 s",
        "Case I: the distance error tends to zero in only about 3 s.",
        f"d below {NEAR_ZERO} m (5 % of the initial 0.2 m) from t = 3 s on.",
        f"d(3 s) = {fmt(d_at(c1, 3.0), 3)} m; d {settle}; mean d after {TRANSIENT:g} s = {fmt(c1_mean, 3)} m "
        f"(period 0.1 s) and {fmt(c1_half, 3)} m (period 0.05 s).",
        verdict(None if math.isnan(d_at(c1, 3.0)) else ts <= 3.0),
    ))
    out.append(Claim(
        "Case I error well below the initial 0.2 m",
        "Case I: the error falls well below its initial 0.2 m.",
        f"mean d after {TRANSIENT:g} s below 0.2 / 5 m.",
        f"mean d after {TRANSIENT:g} s = {fmt(c1_mean, 3)} m, i.e. {fmt(factor1, 2)}x below 0.2 m"
        f"{' (not an order of magnitude)' if factor1 < 10 else ''}. The residual is a sampling effect "
        "(commands held over each period while the reference moves): at half the period it is "
        f"{fmt(c1_half / c1_mean if c1_mean else math.nan, 2)}x as large.",
        verdict(None if math.isnan(c1_mean) else c1_mean < 0.2 / 5),
    ))

    # Case II: oscillates around 0.05 m.
    c2 = r[(2, "sinatan")]
    c2_d = window(c2, *steady)
    c2_mean = stat(c2_d, np.mean)
    out.append(Claim(
        "Case II error around 0.05 m",
        "Case II: the distance error does not go to zero and oscillates around 0.05 m.",
        "mean d after 30 s within 0.025-0.075 m (0.05 m +- 50 %).",
        f"mean d after {TRANSIENT:g} s = {fmt(c2_mean, 3)} m (between {fmt(stat(c2_d, np.min), 2)} and "
        f"{fmt(stat(c2_d, np.max), 2)} m): it does not go to zero, but it is about "
        f"{fmt(c2_mean / 0.05 if c2_mean else math.nan, 2)}x the paper's 0.05 m.",
        verdict(None if math.isnan(c2_mean) else 0.025 <= c2_mean <= 0.075),
    ))
    out.append(Claim(
        "the dynamics matter (Case II vs I)",
        "Cases I and II: considering the dynamic model matters for the controller's performance.",
        "Case II's mean d after 30 s more than twice Case I's.",
        f"{fmt(c2_mean, 3)} m vs {fmt(c1_mean, 3)} m ({fmt(c2_mean / c1_mean if c1_mean else math.nan, 2)}x).",
        verdict(None if math.isnan(c1_mean) or math.isnan(c2_mean) else c2_mean > 2.0 * c1_mean),
    ))

    # Case III: about 0.1 m before adaptation, nearly zero after.
    c3 = r[(3, "sinatan")]
    before = stat(window(c3, b0, b1), np.mean)
    after_d = window(c3, a0, a1)
    after = stat(after_d, np.mean)
    ix = c3.indexes
    out.append(Claim(
        "Case III error around 0.1 m before adaptation",
        "Case III: before the parameter update the distance error oscillates around 0.1 m.",
        f"mean d over [{b0:g}, {b1:g}) s within 0.05-0.15 m (0.1 m +- 50 %).",
        f"mean d = {fmt(before, 3)} m, about {fmt(before / 0.1 if before else math.nan, 2)}x the paper's 0.1 m "
        f"({'worse' if before > c2_mean else 'better'} than Case II's {fmt(c2_mean, 3)} m: with theta_hat = "
        "theta / 1.5 the compensator asks for too little).",
        verdict(None if math.isnan(before) else 0.05 <= before <= 0.15),
    ))
    ratio = ix["iae_after_adaptation"] / ix["iae_before_adaptation"] if ix["iae_before_adaptation"] else math.nan
    span_after = runs.duration - runs.adapt_start
    out.append(Claim(
        "Case III error after adaptation well below before",
        "Case III: after the update the tracking is much better than before it.",
        "IAE after adaptation below half the IAE before (both windows are 100 s by default).",
        f"IAE before = {fmt(ix['iae_before_adaptation'])}, after = {fmt(ix['iae_after_adaptation'])} m s "
        f"(ratio {fmt(ratio, 2)}).",
        verdict(None if span_after <= 0 or math.isnan(ratio) else ratio < 0.5),
    ))
    out.append(Claim(
        "Case III error about zero after adaptation",
        "Case III: after the update the distance error is infinitely close to zero.",
        f"mean d over the last half of the adaptation period ([{a0:g}, end] s) below {NEAR_ZERO} m.",
        f"mean d = {fmt(after, 3)} m, max {fmt(stat(after_d, np.max), 3)} m: about "
        f"{fmt(before / after if after else math.nan, 2)}x below the error before adaptation"
        f"{', but not zero' if after >= NEAR_ZERO else ''}.",
        verdict(None if math.isnan(after) else after < NEAR_ZERO),
    ))

    # sin(arctan) vs tanh.
    rel = {case: (r[(case, "sinatan")].indexes["iae"] - r[(case, "tanh")].indexes["iae"]) / r[(case, "tanh")].indexes["iae"]
           for case in CASES if r[(case, "tanh")].indexes["iae"] > 0}
    kin = r[(1, "sinatan")].experiment.kinematic
    slope = kin.kx / kin.lx
    x = slope * 0.2  # the argument of S at the largest error here, 0.2 m
    part = float((tanh(x) - sinatan(x)) / tanh(x))
    rel_text = "; ".join(f"Case {ROMAN[c]} {figure(100 * v, '+.2f')} %" for c, v in rel.items())
    out.append(Claim(
        "sin(arctan) much more accurate than tanh",
        "sin(arctan(x)) instead of tanh(x) 'significantly' reduces the distance error and 'greatly' improves "
        "the tracking accuracy (Cases I-III).",
        "IAE with sinatan at least 10 % below IAE with tanh in every case.",
        f"IAE change sinatan vs tanh: {rel_text}. With the published gains kx = {figure(kin.kx, 'g')}, lx = {figure(kin.lx, 'g')} "
        f"(k/l = {slope:g}) the corrections l S(k/l e) of both have slope k at zero; tanh(x) - sin(arctan(x)) is about x^3 / 6, "
        f"so at the largest error here (0.2 m) the two corrections differ by {figure(100 * part, '.1f')} %; they part "
        f"noticeably only for errors of the order of l/k = {1 / slope:g} m.",
        verdict(all(v <= -0.10 for v in rel.values()) if rel else None),
    ))
    if runs.noise:
        n = len(runs.noise_seeds)
        diff = runs.noise["sinatan"]["iae"] - runs.noise["tanh"]["iae"]
        out.append(Claim(
            "sin(arctan) more robust to noise than tanh",
            "The paper's controller is more robust and rejects disturbances better (Case III with the "
            "reference model's measurement noise).",
            f"over {n} noise seeds, IAE with sinatan below IAE with tanh by more than the seed-to-seed spread.",
            f"IAE sinatan {fmt(float(np.mean(runs.noise['sinatan']['iae'])))} +- "
            f"{fmt(float(np.std(runs.noise['sinatan']['iae'])), 2)}, tanh {fmt(float(np.mean(runs.noise['tanh']['iae'])))} +- "
            f"{fmt(float(np.std(runs.noise['tanh']['iae'])), 2)}; paired difference "
            f"{fmt(float(np.mean(diff)), 3)} +- {fmt(float(np.std(diff)), 2)} m s.",
            verdict(bool(np.mean(diff) < -max(np.std(runs.noise['tanh']['iae']), 1e-12))),
        ))
    return out


def index_table(runs: Runs) -> list[str]:
    head = ["case", "saturation", *INDEX_KEYS]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (case, sat), res in runs.results.items():
        lines.append("| " + " | ".join([ROMAN[case], sat, *(fmt(res.indexes[k], 6) for k in INDEX_KEYS)]) + " |")
    return lines


def error_table(runs: Runs) -> list[str]:
    b0, b1 = runs.before_window
    a0, _ = runs.after_window
    head = ["case", "saturation", "d(0) [m]", "d(3 s) [m]", f"mean d, {TRANSIENT:g} s-end [m]",
            f"mean d, {b0:g}-{b1:g} s [m]", f"mean d, {a0:g} s-end [m]", f"max d, {a0:g} s-end [m]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (case, sat), res in runs.results.items():
        cells = [res.series["d"][0] if len(res.series["d"]) else math.nan, d_at(res, 3.0),
                 stat(window(res, TRANSIENT), np.mean), stat(window(res, b0, b1), np.mean),
                 stat(window(res, a0), np.mean), stat(window(res, a0), np.max)]
        lines.append("| " + " | ".join([ROMAN[case], sat, *(fmt(c, 3) for c in cells)]) + " |")
    return lines


def theta_table(runs: Runs) -> list[str]:
    theta = np.array(PIONEER_3DX_THETA)
    head = ["", *(f"theta{i + 1}" for i in range(6))]
    rows = [("true theta (Pioneer 3-DX)", theta), ("theta_hat(0) = theta / 1.5", theta / 1.5)]
    for sat in SATURATIONS:
        rows.append((f"theta_hat_final, {sat}", np.array(runs.results[(3, sat)].theta_hat_final)))
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, values in rows:
        lines.append("| " + " | ".join([name, *(figure(v, ".5g") for v in values)]) + " |")
    final = np.array(runs.results[(3, "sinatan")].theta_hat_final)
    rel = np.abs(final - theta) / np.abs(theta)
    lines.append("| relative error of theta_hat_final, sinatan (start: 0.333) | "
                 + " | ".join(figure(v, ".3g") for v in rel) + " |")
    return lines


def noise_table(runs: Runs) -> list[str]:
    if not runs.noise:
        return ["(no noise runs)"]
    head = ["saturation", *(f"{k} mean +- std" for k in ("iae", "iae_before_adaptation", "iae_after_adaptation"))]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for sat, ix in runs.noise.items():
        cells = [f"{fmt(float(np.mean(ix[k])))} +- {fmt(float(np.std(ix[k])), 2)}"
                 for k in ("iae", "iae_before_adaptation", "iae_after_adaptation")]
        lines.append("| " + " | ".join([sat, *cells]) + " |")
    return lines


def write_figures(runs: Runs, figures: Path) -> list[Path]:
    """The paper's figures for its controller (sinatan), Case III with tanh too,
    and tanh vs sinatan overlays; returns the paths written."""
    from .plots import plot_overlay, plot_run

    written: list[Path] = []
    for (case, sat), res in runs.results.items():
        if sat == "sinatan" or case == 3:
            written += plot_run(res.series, figures / f"case{case}_{sat}", title=f"Case {ROMAN[case]}, {sat}",
                                adapt_start=runs.adapt_start if case == 3 else None, with_theta=case == 3)
    for case in CASES:
        written += plot_overlay([(f"Case {ROMAN[case]}, {sat}", runs.results[(case, sat)].series) for sat in SATURATIONS],
                                figures / f"case{case}_tanh_vs_sinatan")
    written += plot_overlay([("Case I, period 0.1 s", runs.results[(1, "sinatan")].series),
                             ("Case I, period 0.05 s", runs.case1_half_period.series)], figures / "case1_period")
    return written


def render(runs: Runs, figures_rel: str = "figures") -> str:
    exp = experiment(3, "sinatan", duration=runs.duration, adapt_start=runs.adapt_start)
    kin, comp = exp.kinematic, exp.compensator
    found = claims(runs)
    lines = [
        "# Results: the seed paper's three cases, reproduced",
        "",
        "Generated by `python -m unicycle_control.analysis.results --out docs` (do not edit by hand).",
        "",
        "Setup: the facts sheet (`../shared/reference/REFERENCE-MODEL.md`), nothing tuned: Pioneer 3-DX "
        f"theta = {list(PIONEER_3DX_THETA)}, a = {exp.robot.a} m, start (0.2, 0) m heading 0, figure-eight reference "
        f"(r = 1 m, W = 0.25 rad/s), period {exp.period} s, {fmt(runs.duration)} s, adaptation from "
        f"{fmt(runs.adapt_start)} s, kx = ky = {kin.kx}, lx = ly = {kin.lx}, ku = kw = {comp.ku}, lu = lw = {comp.lu}, "
        f"gamma = {list(comp.gamma)}, Gamma = {list(comp.gamma_sigma)}, theta_hat(0) = theta / 1.5, "
        f"RK4 with {exp.substeps} step per period, no noise unless stated. "
        "The saturation S is the same in eq. 7 and in T(). Indexes: rectangle sums of the distance error "
        "d = |hd - h| (true position) at the control period.",
        "",
        "## The paper's claims against the numbers",
        "",
        "| claim (paper) | tested as | numbers here | verdict |",
        "|---|---|---|---|",
    ]
    for c in found:
        lines.append(f"| {c.text} | {c.test} | {c.numbers} | **{c.verdict}** |")
    def labels(kind: str) -> str:
        chosen = [c.label for c in found if c.verdict.startswith(kind)]
        return "; ".join(chosen) if chosen else "none"

    supported = sum(c.verdict == "supported" for c in found)
    gap = max(abs(r.indexes["iae"] / runs.results[(case, "tanh")].indexes["iae"] - 1.0)
              for (case, sat), r in runs.results.items() if sat == "sinatan" and runs.results[(case, "tanh")].indexes["iae"] > 0)
    lines += [
        "",
        f"{supported} of {len(found)} claims are supported.",
        "",
        f"- Supported: {labels('supported')}.",
        f"- Not supported: {labels('not supported')}.",
        f"- Not decided (run too short): {labels('n/a')}.",
        f"- tanh vs sin(arctan): the IAE of the two differs by at most {figure(100 * gap, '.2f')} % in any case.",
        "",
        "## Performance indexes (no noise)",
        "",
        *index_table(runs),
        "",
        "## Distance error in windows",
        "",
        *error_table(runs),
        "",
        "## Parameter estimates, Case III",
        "",
        *theta_table(runs),
        "",
        "Of the six estimates, theta2, theta4 and theta6 end closer to the truth than they started; theta1 and "
        "theta5 overshoot and theta3 (tiny in the truth) drifts: the adaptive law guarantees bounded estimates "
        "and a small tracking error, not parameter convergence (no persistent excitation, and the "
        "sigma-modification biases the estimates).",
        "",
        f"## Case III with measurement noise ({len(runs.noise_seeds)} seeds, `simulate_batch`)",
        "",
        "Noise of the reference model on the measured x, y (std 0.01 m) and u, w (std 0.0141); indexes on "
        "the true position.",
        "",
        *noise_table(runs),
        "",
        "## Figures",
        "",
    ]
    for case in CASES:
        lines.append(f"Case {ROMAN[case]} ({CASE_TEXT[case]}), sin(arctan): "
                     f"![path]({figures_rel}/case{case}_sinatan/path.png) "
                     f"![distance error]({figures_rel}/case{case}_sinatan/distance_error.png)")
        lines.append("")
        lines.append(f"tanh vs sin(arctan): ![distance error]({figures_rel}/case{case}_tanh_vs_sinatan/compare_distance_error.png)")
        lines.append("")
    lines += [
        f"Case III parameter estimates: ![parameters]({figures_rel}/case3_sinatan/parameters.png)",
        "",
        f"Case I at periods 0.1 s and 0.05 s (the residual error is a sampling effect): "
        f"![period]({figures_rel}/case1_period/compare_distance_error.png)",
        "",
        f"All figures, also x/y and u/w tracking, are under `{figures_rel}/`.",
        "",
    ]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m unicycle_control.analysis.results", description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="docs", help="folder for results.md and figures/ (default docs)")
    parser.add_argument("--duration", type=float, default=200.0, help="simulated seconds (default 200, the facts sheet)")
    parser.add_argument("--adapt-start", type=float, default=100.0, help="adaptation on from (default 100 s)")
    parser.add_argument("--seeds", type=int, default=20, help="noise seeds of the Case III ensemble (0: none; default 20)")
    args = parser.parse_args(argv)
    if not (args.duration > 0.0 and math.isfinite(args.duration)) or args.adapt_start < 0.0 or args.seeds < 0:
        parser.error("--duration must be positive, --adapt-start and --seeds not negative")
    out = Path(args.out)
    runs = run_all(duration=args.duration, adapt_start=args.adapt_start, seeds=args.seeds)
    out.mkdir(parents=True, exist_ok=True)
    figures = write_figures(runs, out / "figures")
    (out / "results.md").write_text(render(runs, "figures"))
    print(f"wrote {out / 'results.md'} and {len(figures)} figures under {out / 'figures'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
