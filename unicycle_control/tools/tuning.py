"""``docs/tuning.md``: Case III tuned within the plant's limits, what clips and the trade-off.

    python -m unicycle_control.tools.tuning [--out docs] [--workers N] [--scheduler ADDR] [--render-only]

The target: Case III gains (paper's setup, noise, 20 held-out seeds) with
an IAE at least 30 % below the published gains' and no more clipped steps
(steps in which a plant limit binds, summed over |u|, |w|, |u'|, |w'|) than
the published gains have. This page says from the numbers whether and how
it is met:

* what clips with the published gains, and when: the limits' shares in the
  initial transient (0-5 s), before the adaptation (5-100 s) and after it
  (100-200 s), with and without noise (each phase is the difference of
  runs of 5, 100 and 200 s: a shorter run is the prefix of a longer one);
  the reference's own accelerations (perfect tracking of hd); the estimate
  theta_hat1 at the end, and the drift the noise gives it;
* a floor of the initial transient that no controller can beat
  (:func:`~unicycle_control.core.limits.transient_floor`);
* the Pareto front: ``unicycle-tune``'s best held-out IAE at clipping bounds
  of 0.5x to 3x the published gains' share, for the 8 gains alone, with one
  factor on gamma and with each gamma_i (``--tune-gamma scale|each``).

The tuning takes minutes (too long for CI): the numbers are kept in
``OUT/figures/tuning/tuning_data.json`` and a test re-renders the page from
them, checks the settings' checksum and re-evaluates the front's gains at
the published share on the held-out seeds.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import params as P
from ..core.compensator import noise_drift_rate
from ..core.limits import transient_floor
from ..core.path.feasibility import exact_tracking
from ..core.simulation import Experiment
from ..extras import pyplot
from .batch import make_tasks, run_task
from .options import add_cluster_args
from .cluster import concat, open_client
from .pages import Checksummed, base_params, change, figure, mean_std
from .plan import Params, Run
from .tune import LIMITS_KEY, apply_gains, clipped, training_thetas, tune

PHASES = ((0.0, 5.0), (5.0, 100.0), (100.0, 200.0))  # [s] transient, before and after the adaptation
MODES = {"none": "the 8 gains", "scale": "8 gains + one factor on gamma", "each": "8 gains + each gamma_i"}
TARGET = 0.30  # the target: IAE at least 30 % below the published gains'


@dataclass(frozen=True)
class Settings(Checksummed):
    """Everything the page's numbers depend on (its checksum is in the page)."""

    trials: int = 800
    seeds: tuple[int, ...] = tuple(range(10))  # training noise seeds
    holdout: tuple[int, ...] = tuple(range(10000, 10020))
    factors: tuple[float, ...] = (0.5, 1.0, 2.0, 3.0)  # clipping bound / the published gains' share
    modes: tuple[str, ...] = tuple(MODES)
    spread: float = 0.0  # the paper's robot (the target's setup); robustness is reported beside it
    sampler_seed: int = 0


def evaluate_local(candidates: Sequence[Params], seeds: Sequence[int]) -> list[dict[str, np.ndarray]]:
    """Per-run results (the batch's keys) of every candidate on every seed, in
    this process (the batch that unicycle-tune's workers run)."""
    runs = [Run(params, int(seed), (), c) for c, params in enumerate(candidates) for seed in seeds]
    results = run_local(runs)
    n = len(seeds)
    return [{k: v[c * n:(c + 1) * n] for k, v in results.items()} for c in range(len(candidates))]


def run_local(runs: Sequence[Run]) -> dict[str, np.ndarray]:
    """Per-run results of ``runs`` (Case III), as batches in this process."""
    return concat([run_task(task) for task in make_tasks(3, runs, 1000)])


ROBUST_SPREAD = 0.3  # theta x U(0.7, 1.3) per element, drawn from each held-out seed (unicycle-tune's)


def robust_iae(gains: dict[str, float], seeds: Sequence[int]) -> float:
    """Mean IAE of ``gains`` on ``seeds``, each with theta x U(1 - ROBUST_SPREAD, 1 + ROBUST_SPREAD)."""
    params = apply_gains(base_params(3), gains)
    runs = []
    for i, (seed, theta) in enumerate(zip(seeds, training_thetas(params["robot_sim"]["theta"], seeds, ROBUST_SPREAD))):
        p = {node: dict(v) for node, v in params.items()}
        p["robot_sim"]["theta"] = [float(v) for v in theta]
        runs.append(Run(p, int(seed), (), i))
    return float(np.mean(run_local(runs)["iae"]))


def phase_table(seeds: Sequence[int], gains: dict[str, float] | None = None) -> dict[str, Any]:
    """IAE [m s] and each limit's share of the 200 s run's steps per phase of
    :data:`PHASES`, with and without noise (means over ``seeds``), of the
    published gains or ``gains``; and theta_hat1 / theta1 at 200 s."""
    out: dict[str, Any] = {}
    ends = sorted({end for _, end in PHASES})
    for noise in (False, True):
        runs = evaluate_local([apply_gains(base_params(3, noise=noise, duration=end), gains or {}) for end in ends], seeds)
        total_steps = round(ends[-1] / base_params(3)["robot_sim"]["period"])
        steps = {end: round(end / base_params(3)["robot_sim"]["period"]) for end in ends}
        prefix = {end: {"iae": float(np.mean(r["iae"])),
                        **{k[len(LIMITS_KEY):]: float(np.mean(r[k])) * steps[end] for k in r if k.startswith(LIMITS_KEY)}}
                  for end, r in zip(ends, runs)}
        rows = []
        for start, end in PHASES:
            before = prefix.get(start, {k: 0.0 for k in prefix[end]})
            rows.append({k: (prefix[end][k] - before[k]) / (1.0 if k == "iae" else total_steps) for k in prefix[end]})
        theta1 = base_params(3)["robot_sim"]["theta"][0]
        out["noise" if noise else "no_noise"] = {
            "phases": rows, "theta_hat1_ratio": float(np.mean(runs[-1]["theta_hat_final"][:, 0]) / theta1)}
    return out


def noise_drift() -> dict[str, float]:
    """The drift the velocity noise gives theta_hat1 (:func:`~unicycle_control.core.compensator.noise_drift_rate`),
    per second and over the adaptation (t_f - t_a) as a share of theta1."""
    p = base_params(3)
    comp, sim = p["dynamic_compensator"], p["robot_sim"]
    rate = noise_drift_rate(comp["gamma"][0], comp["ku"], sim["noise_std_uw"])
    return {"rate": rate, "ratio": rate * (sim["duration"] - comp["adapt_start"]) / sim["theta"][0]}


def reference_demand() -> dict[str, float]:
    """The reference's own demands (:func:`~unicycle_control.core.path.feasibility.exact_tracking`
    of Case III's reference): peak |u'|, |w'| after 5 s, the share of that time
    |u'| > 0.25 m/s^2, peak |u| and |w|, against du_max, dw_max."""
    exp = Experiment.from_params(3, base_params(3))
    lim = exp.robot.limits
    run = exact_tracking(exp.trajectory.sample, exp.robot.a, exp.initial.psi, exp.duration)
    late = run["t"] >= 5.0
    du, dw = run["du"], run["dw"]
    return {"du_peak": float(np.abs(du[late]).max()), "dw_peak": float(np.abs(dw[late]).max()),
            "du_above_025": float(np.mean(np.abs(du[late]) > 0.25)), "du_max": lim.du_max, "dw_max": lim.dw_max,
            "u_peak": float(np.abs(run["u"]).max()), "w_peak": float(np.abs(run["w"][late]).max())}


def start_floor() -> float:
    """:func:`~unicycle_control.core.limits.transient_floor` of Case III: its start, reference and limits."""
    exp = Experiment.from_params(3, base_params(3))
    return transient_floor(exp.robot.limits, exp.robot.a, (exp.initial.x, exp.initial.y), exp.trajectory.sample)


@dataclass
class Point:
    """One front point: unicycle-tune at a clipping bound, on the held-out seeds."""

    mode: str
    factor: float
    found: bool
    gains: dict[str, float]
    iae: list[float]  # held-out, per seed
    clipped: list[float]
    iae_robust: float  # the same seeds, theta x U(0.7, 1.3)
    wall_s: float


def run_point(client, settings: Settings, mode: str, factor: float, log) -> Point:
    result = tune(3, base_params(3), trials=settings.trials, seeds=settings.seeds, holdout=settings.holdout,
                  objective={"iae": 1.0}, spread=settings.spread, sampler_seed=settings.sampler_seed,
                  tune_gamma=None if mode == "none" else mode, clip_factor=factor, client=client)
    log(f"{mode} x{factor:g}: held-out IAE {np.mean(result.holdout_tuned['iae']):.3f}, {result.wall_s:.0f} s")
    return Point(mode, factor, result.found, result.best, result.holdout_tuned["iae"].tolist(),
                 clipped(result.holdout_tuned).tolist(), robust_iae(result.best, settings.holdout), result.wall_s)


def published_holdout(settings: Settings) -> tuple[np.ndarray, np.ndarray, float]:
    """Held-out IAE and clipped steps per seed of the published gains, and their IAE at theta x U(0.7, 1.3)."""
    r = evaluate_local([base_params(3)], settings.holdout)[0]
    return r["iae"], clipped(r), robust_iae({}, settings.holdout)


def point_line(p: Point, pub_iae: float, pub_clip: float) -> str:
    """A row of the front's table (the test recomputes the rows at the published share)."""
    iae, clip = np.asarray(p.iae), np.asarray(p.clipped)
    return (f"| {p.mode} | {p.factor:g} | {mean_std(iae, 3)} | {figure(change(iae.mean(), pub_iae) * 100, '+.1f')} % | "
            f"{figure(clip.mean(), '.4f')} ({figure(clip.mean() / pub_clip, '.2f')}x) | {figure(p.iae_robust, '.3f')} | "
            f"{'yes' if p.found else 'no: published gains'} |")


def plot_front(points: Sequence[Point], pub_iae: float, pub_clip: float, path: Path) -> None:
    """Held-out IAE against held-out clipped steps, one line per mode."""
    plt = pyplot()

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for mode, marker in zip(MODES, "osD"):
        pts = sorted((p for p in points if p.mode == mode and p.found), key=lambda p: p.factor)
        if pts:
            ax.plot([np.mean(p.clipped) for p in pts], [np.mean(p.iae) for p in pts], marker=marker, label=MODES[mode])
    ax.plot([pub_clip], [pub_iae], "k*", markersize=12, label="published gains")
    ax.axhline((1 - TARGET) * pub_iae, color="tab:green", linestyle="--", label=f"target: {TARGET:.0%} below published")
    ax.axvline(pub_clip, color="gray", linestyle=":", label="published clipped share")
    ax.set_xlabel("clipped steps, held-out (limits' shares summed)")
    ax.set_ylabel("IAE, held-out [m s]")
    ax.set_title("Case III: unicycle-tune's best at clipping bounds 0.5x-3x the published share")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def render(settings: Settings, data: dict[str, Any]) -> str:
    """The page, from the numbers of :func:`compute` (as saved in the JSON)."""
    ph, ref, drift, floor = data["phases"], data["reference"], data["drift"], data["floor"]
    pub_iae, pub_clip = float(np.mean(data["published"]["iae"])), float(np.mean(data["published"]["clipped"]))
    points = [Point(**p) for p in data["points"]]
    at_one = {p.mode: p for p in points if p.factor == 1.0}
    lines = [
        "# Tuning Case III within the plant's limits",
        "",
        "Generated by `python -m unicycle_control.tools.tuning --out docs` (a test re-renders it from "
        f"figures/tuning/tuning_data.json and re-evaluates the gains at the published share). Settings checksum `{settings.checksum()}`.",
        "",
        "The target: tuned gains for Case III (paper's setup, noise, 20 held-out seeds) with an IAE at least "
        f"{TARGET:.0%} below the published gains', within the same limits and with no more clipped steps "
        "(steps in which a plant limit binds, summed over |u|, |w|, |u'|, |w'|; `--clip-rule total`) than the published gains have.",
        "",
        "## What clips with the published gains, and when",
        "",
        "Published gains, held-out seeds "
        f"{settings.holdout[0]}..{settings.holdout[-1]}; each limit's share of the 200 s run's 2000 steps, by phase "
        "(differences of runs of 5, 100 and 200 s):",
        "",
        "| noise | phase | IAE [m s] | u_max | w_max | du_max | dw_max |",
        "|---|---|---|---|---|---|---|",
    ]
    for key, label in (("no_noise", "no"), ("noise", "yes")):
        for (start, end), row in zip(PHASES, ph[key]["phases"]):
            shares = " | ".join(figure(row[k], ".4f") for k in ("u_max", "w_max", "du_max", "dw_max"))
            lines.append(f"| {label} | {start:g}-{end:g} s | {figure(row['iae'], '.2f')} | {shares} |")
    n, q = ph["noise"]["phases"], ph["no_noise"]["phases"]
    du_noise = sum(r["du_max"] for r in n)
    lines += [
        "",
        f"* Only the acceleration limit |u'| <= {ref['du_max']:g} m/s^2 binds ({figure(du_noise, '.4f')} of the steps with noise, "
        f"{figure(sum(r['du_max'] for r in q), '.4f')} without). The reference itself asks for up to {figure(ref['du_peak'], '.3f')} m/s^2 "
        f"(perfect tracking of hd by h; above 0.25 m/s^2 {figure(ref['du_above_025'], '.1%')} of the time) and |w'| up to "
        f"{figure(ref['dw_peak'], '.3f')} of {ref['dw_max']:g} rad/s^2: any correction or noise near the peaks of |u'| clips.",
        f"* The initial transient clips {figure(n[0]['du_max'], '.4f')} of the steps; {figure(n[1]['du_max'], '.4f')} before the "
        f"adaptation, {figure(n[2]['du_max'], '.4f')} after it. The noise adds {figure(n[1]['du_max'] - q[1]['du_max'], '.4f')} before the "
        f"adaptation and {figure(n[2]['du_max'] - q[2]['du_max'], '.4f')} after it: the noise on the measured u reaches u' through "
        "theta_hat1 ku (T()'s slope at 0), and the adaptation drives theta_hat1 up, to "
        f"{figure(ph['noise']['theta_hat1_ratio'], '.2f')} theta1 at 200 s with noise ({figure(ph['no_noise']['theta_hat1_ratio'], '.2f')} "
        "without; it starts at theta/1.5).",
        f"* Part of that rise is the noise itself: s1 and the velocity error of eq. 13 carry the same noise -n_u, so "
        f"theta_hat1 drifts by gamma1 ku sigma_u^2 = {figure(drift['rate'], '.2e')} per second, {figure(drift['ratio'], '.2f')} theta1 over "
        "the 100 s of adaptation. A smaller gamma1 removes it: this is what one factor on all of gamma cannot do.",
        f"* Before the adaptation (theta_hat = theta/1.5 held) the published gains lag: {figure(n[1]['iae'], '.2f')} of the "
        f"{figure(sum(r['iae'] for r in n), '.2f')} m s. Removing it takes a faster velocity loop (ku) and kinematic loop, "
        "which pass more noise to u'.",
        f"* The initial transient is not the floor: no controller within the limits can have an IAE below "
        f"{figure(floor, '.3f')} m s over the start (from rest, |h'| <= t sqrt(du_max^2 + a^2 dw_max^2), so d(t) >= |hd(t) - h(0)| - "
        f"the distance h can have covered); the published gains spend {figure(n[0]['iae'], '.2f')} m s in the first 5 s.",
        "",
        "## The trade-off: best held-out IAE against clipped steps",
        "",
        f"`unicycle-tune --case 3 --spread {settings.spread:g} --trials {settings.trials} --seeds "
        f"{settings.seeds[0]}:{settings.seeds[-1] + 1} --clip-factor F [--tune-gamma scale|each]` (CMA-ES, objective mean IAE "
        "over the training seeds, the paper's robot; bound: clipped steps <= F x the published gains' on the training runs), "
        f"then the held-out seeds {settings.holdout[0]}..{settings.holdout[-1]}. Published gains: IAE {figure(pub_iae, '.3f')}, "
        f"clipped steps {figure(pub_clip, '.4f')}; with theta x U(0.7, 1.3) IAE {figure(data['published']['iae_robust'], '.3f')}.",
        "",
        "![front](figures/tuning/front.png)",
        "",
        "| searched | bound F | IAE held-out | vs published | clipped steps (vs published) | IAE, theta x U(0.7, 1.3) | found |",
        "|---|---|---|---|---|---|---|",
        *[point_line(p, pub_iae, pub_clip) for p in sorted(points, key=lambda p: (list(MODES).index(p.mode), p.factor))],
        "",
        "Gains at the published share (F = 1; the test re-evaluates them on the held-out seeds):",
        "",
        "| searched | gains |",
        "|---|---|",
        *[f"| {m} | `{json.dumps(at_one[m].gains)}` |" for m in MODES if m in at_one],
        "",
        *tuned_phase_lines(data, at_one),
        "## The answer",
        "",
        *answer(at_one, pub_iae, pub_clip),
        "",
        *default_lines(data),
    ]
    return "\n".join(lines)


#: ``unicycle-tune`` as a user runs it, with its defaults, and the same without gamma searched.
DEFAULT_COMMAND = ("--case", "3", "--trials", "300", "--seeds", "0:10")
DEFAULT_RUNS = {"defaults": (), "gamma not searched": ("--tune-gamma", "none")}


def default_runs(log) -> dict[str, Any]:
    """``unicycle-tune`` with :data:`DEFAULT_COMMAND` and each of
    :data:`DEFAULT_RUNS`' extra flags, as a separate process (its own local
    cluster): held-out IAE and clipped steps of the tuned and published
    gains, wall time, and the date, machine and load it ran at."""
    import datetime
    import os
    import platform
    import subprocess
    import tempfile

    out: dict[str, Any] = {"date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
                           "machine": f"{platform.machine()}, {os.cpu_count()} cores", "runs": {}}
    for name, extra in DEFAULT_RUNS.items():
        with tempfile.TemporaryDirectory() as tmp:
            load = os.getloadavg()[0]
            start = time.perf_counter()
            done = subprocess.run([sys.executable, "-m", "unicycle_control.tools.tune", *DEFAULT_COMMAND, *extra,
                                   "--out", str(Path(tmp, "tuned.yaml")), "--json"],
                                  check=True, capture_output=True, text=True)
            wall = time.perf_counter() - start
        summary = json.loads(done.stdout)
        clip = {key: sum(v for k, v in summary[key].items() if k.startswith(LIMITS_KEY))
                for key in ("tuned", "published_indexes")}
        out["runs"][name] = {"flags": list(extra), "iae_tuned": summary["iae_tuned"],
                             "iae_published": summary["iae_published"], "clipped_tuned": clip["tuned"],
                             "clipped_published": clip["published_indexes"], "best": summary["best"],
                             "wall_s": wall, "load": [load, os.getloadavg()[0]]}
        log(f"unicycle-tune {' '.join(DEFAULT_COMMAND + extra)}: held-out IAE {summary['iae_tuned']:.3f}, {wall:.0f} s")
    return out


def default_lines(data: dict[str, Any]) -> list[str]:
    """What ``unicycle-tune``'s defaults find (``data["defaults"]``, :func:`default_runs`)."""
    if "defaults" not in data:
        return []
    d = data["defaults"]
    lines = ["## What `unicycle-tune`'s defaults find", "",
             f"`unicycle-tune {' '.join(DEFAULT_COMMAND)} --out tuned.yaml` (default flags otherwise: CMA-ES, theta x "
             "U(0.7, 1.3) on the training runs, in Case III each gamma_i searched), held-out seeds 10000..10019, the "
             f"nominal robot; measured {d['date']} on this project's machine ({d['machine']}, shared with other jobs):", "",
             "| flags | IAE tuned | IAE published | change | clipped steps tuned (published) | wall time | load average (1 min, before / after) |",
             "|---|---|---|---|---|---|---|"]
    for name, r in d["runs"].items():
        flags = " ".join(r["flags"]) or "(defaults)"
        lines.append(f"| `{flags}` | {figure(r['iae_tuned'], '.3f')} | {figure(r['iae_published'], '.3f')} | "
                     f"{figure(change(r['iae_tuned'], r['iae_published']) * 100, '+.1f')} % | "
                     f"{figure(r['clipped_tuned'], '.4f')} ({figure(r['clipped_published'], '.4f')}) | "
                     f"{r['wall_s']:.0f} s | {r['load'][0]:.1f} / {r['load'][1]:.1f} |")
    lines += ["", "Without gamma in the search (`--tune-gamma none`) CMA-ES has only the 8 gains of eq. 7 and T(), "
              "whose gain within the published clipping is small (the front above: 'none' at F = 1); the clipped steps "
              "after 100 s come from theta_hat1's noise drift, which only gamma_1 removes. This is why in Case III "
              "the defaults search each gamma_i.", ""]
    return lines


def tuned_phase_lines(data: dict[str, Any], at_one: dict[str, Point]) -> list[str]:
    """What the best gains at the published share change, by phase (noise)."""
    if "tuned_phases" not in data:
        return []
    mode = data["tuned_phases"]["mode"]
    pub, tuned = data["phases"]["noise"], data["tuned_phases"]["table"]["noise"]
    published = {**P.defaults("kinematic_controller"), **P.defaults("dynamic_compensator")}
    ratios = {}
    for name, value in at_one[mode].gains.items():
        base = published["gamma"][int(name[6:]) - 1] if name.startswith("gamma_") else published[name]
        ratios[name] = value / base
    order = sorted(ratios, key=lambda k: -abs(math.log(ratios[k])))
    lines = [f"## What the best gains at the published share change ({MODES[mode]})", "",
             "Noise, held-out seeds; clipped steps as shares of the 200 s run's steps:", "",
             "| phase | IAE published | IAE tuned | clipped published (du, dw) | clipped tuned (du, dw) |",
             "|---|---|---|---|---|"]
    for (start, end), a, b in zip(PHASES, pub["phases"], tuned["phases"]):
        lines.append(f"| {start:g}-{end:g} s | {figure(a['iae'], '.2f')} | {figure(b['iae'], '.2f')} | "
                     f"{figure(a['du_max'], '.4f')}, {figure(a['dw_max'], '.4f')} | "
                     f"{figure(b['du_max'], '.4f')}, {figure(b['dw_max'], '.4f')} |")
    lines += ["", "Tuned / published, largest changes first: "
              + ", ".join(f"{k} x{figure(ratios[k], '.3g')}" for k in order) + f". theta_hat1 at 200 s: "
              f"{figure(tuned['theta_hat1_ratio'], '.2f')} theta1 (published gains "
              f"{figure(pub['theta_hat1_ratio'], '.2f')}).", ""]
    return lines


def answer(at_one: dict[str, Point], pub_iae: float, pub_clip: float) -> list[str]:
    """The conclusion at the published share, from the numbers."""
    out = []
    for mode, p in at_one.items():
        iae, clip = float(np.mean(p.iae)), float(np.mean(p.clipped))
        gain = -change(iae, pub_iae)
        ok = gain >= TARGET and clip <= pub_clip
        out.append(f"* {MODES[mode]}: IAE {figure(iae, '.3f')} m s, {figure(gain, '.1%')} below the published gains', clipped steps "
                   f"{figure(clip, '.4f')} against {figure(pub_clip, '.4f')}: the target is {'met' if ok else 'not met'}"
                   + ("" if p.found else " (nothing within the bound beat the published gains)") + ".")
    return out


def compute(client, settings: Settings, log) -> dict[str, Any]:
    """Every number of the page."""
    iae, clip, robust = published_holdout(settings)
    data: dict[str, Any] = {
        "checksum": settings.checksum(), "phases": phase_table(settings.holdout), "reference": reference_demand(),
        "drift": noise_drift(), "floor": start_floor(),
        "published": {"iae": iae.tolist(), "clipped": clip.tolist(), "iae_robust": robust}}
    jobs = [(m, f) for m in settings.modes for f in settings.factors]
    with ThreadPoolExecutor(max_workers=2) as pool:  # two searches at once keep the workers busy between generations
        points = list(pool.map(lambda job: run_point(client, settings, job[0], job[1], log), jobs))
    data["points"] = [asdict(p) for p in points]
    add_tuned_phases(data, settings)
    return data


def add_tuned_phases(data: dict[str, Any], settings: Settings) -> None:
    """The phase table of the best gains at the published share (``data["tuned_phases"]``: mode, gains, table)."""
    ok = [p for p in data["points"] if p["factor"] == 1.0 and p["found"]]
    if ok:
        best = min(ok, key=lambda p: np.mean(p["iae"]))
        data["tuned_phases"] = {"mode": best["mode"], "table": phase_table(settings.holdout, best["gains"])}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("``", ""))
    parser.add_argument("--out", default="docs", help="docs directory (default docs)")
    add_cluster_args(parser)
    parser.add_argument("--render-only", action="store_true", help="re-render from OUT/figures/tuning/tuning_data.json")
    parser.add_argument("--defaults-only", action="store_true",
                        help="only rerun unicycle-tune with its defaults (the page's last section), into the saved numbers")
    args = parser.parse_args(argv)
    out = Path(args.out)
    figures = out / "figures" / "tuning"
    figures.mkdir(parents=True, exist_ok=True)
    path = figures / "tuning_data.json"
    settings = Settings()
    log = lambda text: print(text, file=sys.stderr, flush=True)  # noqa: E731
    if args.render_only or args.defaults_only:
        data = json.loads(path.read_text())
        if args.defaults_only:
            data["defaults"] = default_runs(log)
            path.write_text(json.dumps(data))
    else:
        with open_client(args.scheduler, workers=args.workers) as client:
            data = compute(client, settings, log)
        data["defaults"] = default_runs(log)
        path.write_text(json.dumps(data))
    pub_iae, pub_clip = float(np.mean(data["published"]["iae"])), float(np.mean(data["published"]["clipped"]))
    plot_front([Point(**p) for p in data["points"]], pub_iae, pub_clip, figures / "front.png")
    (out / "tuning.md").write_text(render(settings, data))
    print(out / "tuning.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
