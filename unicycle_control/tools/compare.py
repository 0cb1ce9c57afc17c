"""The three tracking laws side by side: ``docs/comparison.md``.

    python -m unicycle_control.tools.compare --out docs            # the page (about 30 min on one core)
    python -m unicycle_control.tools.compare --seeds 2 --jobs 2    # a quick look, printed
    python -m unicycle_control.tools.compare --out docs --seeds 0:5 --render-only  # the page from its data

Each law (core/laws.py) at its default gains, on the paper's model (Case
III: the compensator adapting from the paper's start) and on the physics
presets light, heavy and slow_servo (Case III parameters, no theta of the
base: the compensator passes the command through), the default figure eight
for 200 s with measurement noise, the same noise seeds for every law.
Figures, after the start-up (t >= ``--settle``):

    mean / max d      distance of h to the timed reference hd(t)
    cross-track       distance of h to the reference's path (the curve, no time)
    energy            sum (u^2 + w^2) T of the robot's true velocities, the whole run
    on a limit        share of steps whose command to the base is at a
                      velocity limit or changes faster than an acceleration limit
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from .. import params as P
from ..core.laws import LAWS
from ..core.simulation import Experiment, simulate
from .options import apply_case

PLANTS = (("model", None), ("physics", "light"), ("physics", "heavy"), ("physics", "slow_servo"))
PLANT_NAMES = {None: "paper's model (Case III, adapting)"}
FIGURES = ("mean_d", "max_d", "cross_track", "energy", "on_limit")


def experiment(law: str, plant: str, preset: str | None, seed: int, duration: float) -> Experiment:
    params = apply_case(P.all_defaults(), 3, noise=True, seed=seed, duration=duration, plant=plant,
                        physics_preset=preset, law=law)
    return Experiment.from_params(3, params)


def path_distance(x: np.ndarray, y: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance of each point (x, y) to the polyline ``path`` (M, 2) [m]."""
    a, b = path[:-1], path[1:]
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=1), 1e-300)
    out = np.empty(len(x))
    for start in range(0, len(x), 200):
        px, py = x[start:start + 200, None], y[start:start + 200, None]
        f = np.clip(((px - a[:, 0]) * ab[:, 0] + (py - a[:, 1]) * ab[:, 1]) / length2, 0.0, 1.0)
        dx, dy = a[:, 0] + f * ab[:, 0] - px, a[:, 1] + f * ab[:, 1] - py
        out[start:start + 200] = np.sqrt(dx * dx + dy * dy).min(axis=1)
    return out


def run_cell(job: tuple[str, str, str | None, int, float, float]) -> dict[str, float]:
    """The figures of one run (module docstring)."""
    law, plant, preset, seed, duration, settle = job
    exp = experiment(law, plant, preset, seed, duration)
    s = simulate(exp).series
    after = s["t"] >= settle
    traj = exp.trajectory
    loop = 2.0 * math.pi / abs(traj.omega)  # the figure eight repeats after one period of W
    path = np.array([traj.sample(traj.start_time + tau)[:2] for tau in np.linspace(0.0, loop, 20001)])
    cross = path_distance(s["x"][after], s["y"][after], path)
    lim, T = exp.robot.limits, exp.period
    u, w = s["u_ref"], s["w_ref"]
    du, dw = np.diff(u, prepend=0.0), np.diff(w, prepend=0.0)
    on = ((np.abs(u) >= lim.u_max) | (np.abs(w) >= lim.w_max)
          | (np.abs(du) > lim.du_max * T * (1 + 1e-9)) | (np.abs(dw) > lim.dw_max * T * (1 + 1e-9)))
    d = s["d"][after]
    return {"mean_d": float(d.mean()), "max_d": float(d.max()), "cross_track": float(cross.mean()),
            "energy": float(np.sum(s["u"] ** 2 + s["w"] ** 2) * T), "on_limit": float(on[after].mean())}


def compare(seeds: range, duration: float, settle: float, jobs: int) -> dict:
    """{(plant, preset): {law: {figure: array over seeds}}}."""
    cells = [(law, plant, preset, seed, duration, settle) for plant, preset in PLANTS for law in LAWS for seed in seeds]
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as pool:
            results = list(pool.map(run_cell, cells))
    else:
        results = [run_cell(c) for c in cells]
    out: dict = {}
    for cell, figures in zip(cells, results):
        law, plant, preset = cell[:3]
        per = out.setdefault((plant, preset), {}).setdefault(law, {k: [] for k in FIGURES})
        for k in FIGURES:
            per[k].append(figures[k])
    return {plant: {law: {k: np.array(v) for k, v in per.items()} for law, per in laws.items()}
            for plant, laws in out.items()}


def paired_text(a: np.ndarray, b: np.ndarray, unit: str = "m") -> str:
    diff = a - b
    se = diff.std(ddof=1) / math.sqrt(len(diff)) if len(diff) > 1 else float("nan")
    return f"{diff.mean():+.4f} +- {se:.4f} {unit}"


def verdict(laws: dict, figure: str) -> str:
    """The law with the lowest mean ``figure``, and whether the runner-up is
    within 2 standard errors of the paired difference (then a tie)."""
    ranked = sorted(LAWS, key=lambda law: laws[law][figure].mean())
    best, second = ranked[0], ranked[1]
    diff = laws[second][figure] - laws[best][figure]
    se = diff.std(ddof=1) / math.sqrt(len(diff)) if len(diff) > 1 else float("inf")
    if diff.mean() <= 2.0 * se:
        return f"**{best}**, tied with {second} (paired difference {diff.mean():.4f} +- {se:.4f} m, within 2 standard errors)"
    return f"**{best}**"


def load(path: Path) -> dict:
    """The results :func:`main` wrote to figures/comparison.json, as :func:`compare` returns them."""
    data = json.loads(path.read_text())
    out = {}
    for key, laws in data.items():
        plant, preset = key.split(":")
        out[plant, None if preset == "None" else preset] = {
            law: {k: np.array(v) for k, v in figures.items()} for law, figures in laws.items()}
    return out


def render(results: dict, seeds: range, duration: float, settle: float) -> str:
    lines = [
        "# The three tracking laws compared",
        "",
        f"Generated by `python -m unicycle_control.tools.compare --out docs --seeds {seeds.start}:{seeds.stop}` "
        "(module docstring: the setup and the figures; the per-seed figures in figures/comparison.json; "
        "a test recomputes the paper's model's rows).",
        "",
        f"Each law at its **default gains** (params.py; no law tuned), the default figure eight "
        f"for {duration:g} s with measurement noise, noise seeds {seeds.start}..{seeds.stop - 1} "
        f"(the same for every law), figures after t = {settle:g} s. Plants: the paper's model in Case III "
        "(the compensator adapting from the paper's start), and the physics presets with Case III's "
        "parameters but no theta of the base (the compensator passes the command through). "
        "point_h and kanayama track the timed reference; pure_pursuit follows the path at the speed the "
        "reference asks for, slowed by its regulation, and never catches up on the time index: its "
        "time-indexed error grows with every slowed curve. Its natural figure is the cross-track distance.",
        "",
        "The default gains are not equally aggressive, and no law was tuned here: point_h has the paper's "
        "published gains (kx = ky = 0.1 1/s, corrections at most lx = ly = 0.1 m/s); kanayama's defaults "
        "were set before any run, critically damped (K_theta = 4 1/m, K_y = K_theta^2 / 4 = 4 1/m^2: a "
        "lateral natural frequency of 1 rad/s at 0.5 m/s; K_x = 1 1/s); pure_pursuit has Nav2's defaults. "
        "The stiffer kanayama reacts more to the measurement noise, which shows in the share of commands "
        "on a limit (mostly the acceleration limit du_max). The figure eight's lobe tips have a radius of "
        "0.125 m, below pure pursuit's shortest lookahead (0.3 m): it cuts them.",
        "",
        "Values: mean +- standard deviation over the seeds; differences are paired (same seed) "
        "with their standard error.",
        "",
    ]
    for (plant, preset), laws in results.items():
        name = PLANT_NAMES.get(preset, f"physics preset {preset}")
        lines += [f"## {name}", "",
                  "| law | mean d [m] | max d [m] | cross-track [m] | energy [m^2/s] | on a limit |",
                  "|---|---|---|---|---|---|"]
        for law in LAWS:
            f = laws[law]
            lines.append(f"| {law} | {f['mean_d'].mean():.4f} +- {f['mean_d'].std():.4f} | "
                         f"{f['max_d'].mean():.3f} +- {f['max_d'].std():.3f} | "
                         f"{f['cross_track'].mean():.4f} +- {f['cross_track'].std():.4f} | "
                         f"{f['energy'].mean():.2f} | {100 * f['on_limit'].mean():.1f} % |")
        lines += ["", f"Lowest mean time-indexed error: {verdict(laws, 'mean_d')}; "
                      f"lowest cross-track error: {verdict(laws, 'cross_track')}.",
                  "Paired differences against point_h (other minus point_h): "
                  + "; ".join(f"{law}: mean d {paired_text(laws[law]['mean_d'], laws['point_h']['mean_d'])}, "
                              f"cross-track {paired_text(laws[law]['cross_track'], laws['point_h']['cross_track'])}"
                              for law in LAWS if law != "point_h") + ".", ""]
    return "\n".join(lines)


def seed_range(text: str) -> range:
    lo, _, hi = text.partition(":")
    return range(int(lo), int(hi)) if hi else range(int(lo))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m unicycle_control.tools.compare", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=seed_range, default=range(10), help="noise seeds, N or A:B (default 10: 0:10)")
    parser.add_argument("--duration", type=float, default=200.0, help="simulated seconds (default 200)")
    parser.add_argument("--settle", type=float, default=20.0, help="start-up left out of the figures [s] (default 20)")
    parser.add_argument("--jobs", type=int, default=1, help="processes (default 1)")
    parser.add_argument("--out", metavar="DIR", default=None, help="write comparison.md here (default: print it)")
    parser.add_argument("--render-only", action="store_true",
                        help="render the page from DIR/figures/comparison.json (with --out; no runs)")
    args = parser.parse_args(argv)
    if args.render_only and not args.out:
        parser.error("--render-only needs --out")
    if args.render_only:
        results = load(Path(args.out, "figures", "comparison.json"))
    else:
        results = compare(args.seeds, args.duration, args.settle, args.jobs)
    text = render(results, args.seeds, args.duration, args.settle)
    if args.out:
        Path(args.out, "comparison.md").write_text(text)
    if args.out and not args.render_only:
        Path(args.out, "figures").mkdir(exist_ok=True)
        Path(args.out, "figures", "comparison.json").write_text(json.dumps(
            {f"{plant}:{preset}": {law: {k: v.tolist() for k, v in figures.items()} for law, figures in laws.items()}
             for (plant, preset), laws in results.items()}, indent=1) + "\n")
    if args.out:
        print(f"wrote {Path(args.out, 'comparison.md')}", file=sys.stderr)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
