"""``unicycle-tune``: the controller's gains searched for a case, a path and a robot.

    unicycle-tune --case 3 --trials 300 --seeds 0:20 --out tuned.yaml
    unicycle-tune --case 2 --objective iae+0.05*energy --trials 200 --seeds 0:10 --out tuned.yaml --json
    unicycle-tune --case 3 --params my_robot.yaml --tune-gamma ...   # theta of your robot (identified) in robot_sim.theta
    unicycle-tune --case 3 --law kanayama --trials 300 --seeds 0:10 --out kanayama.yaml

Search (Optuna ask-and-tell): each generation's candidates are asked at
once, evaluated together as batches on Dask (every candidate on every
training run: the noise seeds of ``--seeds``, each with the robot's theta
times an independent factor in [1 - spread, 1 + spread] per element, drawn
from the seed), then told. The gains (log scale, each within a factor 20 of
the base value, the defaults of params.py unless ``--params`` says otherwise): the gains of
the law kinematic_controller runs (``--law``; :data:`LAW_GAINS`: kx, ky,
lx, ly of eq. 7, Kanayama's K_x, K_y, K_theta, or pure pursuit's lookahead
and curvature regulation); in Case III also ku, kw, lu, lw of T() and the
six gamma_i of eq. 13 on their own (``--tune-gamma each``, the default:
this is what finds better gains within the limits, docs/tuning.md), or one
factor on gamma (``scale``), or not gamma (``none``). The objective is the mean over the
training runs of an index or a weighted sum (``iae``, ``0.5*iae+0.5*itae``).
Constraint: the clipped steps (per step, the number of the plant's limits
|u|, |w|, |u'|, |w'| that bind, summed over the limits: ``--clip-rule
total``) must not exceed the published gains' on the same runs (times
``--clip-factor``, default 1: the Pareto front of docs/tuning.md varies it); with
``--clip-rule each`` every limit's share on its own (stricter); ``none``
drops the constraint (to see what the limits cost). CMA-ES:
infeasible candidates score worse than the published gains, by the excess;
TPE: Optuna's constraints.

Output: ``--out`` (a ROS 2 parameters file for every node, loadable by
``unicycle-sim --params`` and the nodes: the parameters of the options with
the tuned gains, the time mode and the noise as the options leave them), beside it ``<stem>.md`` (tables)
and ``<stem>_convergence.png``; and the indexes of the tuned and published
gains on held-out seeds (``--holdout``; the nominal robot, as in the paper).
"""
from __future__ import annotations

import math
import re
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import params as P
from ..extras import pyplot, require
from .options import ArgumentParser, add_cluster_args, add_experiment_args, check_durations, experiment_params, fail
from .batch import GAINS, RESULT_KEYS, make_tasks  # GAINS: the searched gains, name -> (node, parameter)
from .cluster import ClusterError, concat, open_client, run_tasks
from .plan import Params, Run, parse_seeds

#: Each gain is searched in [g / SPAN, g * SPAN] around its base value g (log
#: scale, so CMA-ES starts at the base gains), within the parameter table's range.
SPAN = 20.0
LIMITS_KEY = "limited_"  # per-run outputs 'limited_<limit>': share of steps the limit binds


GAMMA_MODES = ("scale", "each")
#: ``unicycle-tune``'s gamma in Case III: each gamma_i searched. A smaller
#: gamma_1 removes the drift the velocity noise gives theta_hat1, which
#: drives the clipped steps after the adaptation; without it the search
#: finds no gains clearly better than the published ones within the
#: published gains' clipping (docs/tuning.md).
DEFAULT_GAMMA_MODE = "each"


def gamma_mode(tune_gamma) -> str | None:
    """``tune_gamma`` as None (gamma not searched), "scale" or "each" (True means "scale")."""
    if tune_gamma in (None, False, "none"):
        return None
    mode = "scale" if tune_gamma is True else tune_gamma
    if mode not in GAMMA_MODES:
        raise P.ParamError(f"--tune-gamma must be {' or '.join(GAMMA_MODES)}, got {tune_gamma!r}")
    return mode


#: The gains of each law (kinematic_controller's parameters) that the search
#: varies: eq. 7's four; Kanayama's three; pure pursuit's lookahead (time and
#: bounds) and its curvature regulation (the approach and goal parameters act
#: only at a path's end, the search distance only on crossing paths).
LAW_GAINS = {
    "point_h": ("kx", "ky", "lx", "ly"),
    "kanayama": ("kanayama_kx", "kanayama_ky", "kanayama_ktheta"),
    "pure_pursuit": ("pp_lookahead_time", "pp_min_lookahead", "pp_max_lookahead", "pp_min_radius", "pp_min_speed"),
}
COMPENSATOR_GAINS = tuple(k for k in GAINS if GAINS[k][0] == "dynamic_compensator")  # ku, kw, lu, lw of T()


def gain_param(name: str) -> tuple[str, str]:
    """(node, parameter) of a searched gain other than gamma."""
    return GAINS.get(name, ("kinematic_controller", name))


def search_space(case: int, tune_gamma, base: Params) -> dict[str, tuple[float, float]]:
    """Name -> (low, high) of the searched values for ``case`` and the base's
    law (:data:`LAW_GAINS`; Case III adds T()'s gains), centred (log scale)
    on the base gains; ``gamma_scale`` multiplies every gamma, ``gamma_1``
    .. ``gamma_6`` are the elements of gamma (``tune_gamma``: see
    :func:`gamma_mode`)."""
    names = list(LAW_GAINS[base["kinematic_controller"]["law"]]) + (list(COMPENSATOR_GAINS) if case == 3 else [])
    space = {}
    for name in names:
        node, param = gain_param(name)
        spec, g = P.spec(node, param), float(base[node][param])
        low, high = g / SPAN, g * SPAN
        if spec.max is not None:
            high = min(high, float(spec.max))
        space[name] = (low, high)
    mode = gamma_mode(tune_gamma) if case == 3 else None
    if mode == "scale":
        space["gamma_scale"] = (1.0 / SPAN, SPAN)
    elif mode == "each":
        for i, g in enumerate(base["dynamic_compensator"]["gamma"]):
            space[f"gamma_{i + 1}"] = (float(g) / SPAN, float(g) * SPAN)
    return space


def parse_objective(text: str) -> dict[str, float]:
    """``iae`` or ``0.5*iae+2*energy`` -> {index: weight}. Raises ParamError."""
    weights: dict[str, float] = {}
    for term in text.replace(" ", "").split("+"):
        m = re.fullmatch(r"(?:([0-9.eE-]+)\*)?([a-z_]+)", term)
        if not m or m[2] not in RESULT_KEYS:
            raise P.ParamError(f"--objective must be an index ({', '.join(RESULT_KEYS)}) or a weighted sum like "
                               f"0.5*iae+2*energy, got {text!r}")
        try:
            weights[m[2]] = weights.get(m[2], 0.0) + (float(m[1]) if m[1] else 1.0)
        except ValueError:
            raise P.ParamError(f"--objective: bad weight in {term!r}") from None
    return weights


def apply_gains(base: Params, gains: dict[str, float]) -> Params:
    """``base`` with the searched values set (a copy)."""
    out = {node: dict(values) for node, values in base.items()}
    gamma = out["dynamic_compensator"]["gamma"] = list(base["dynamic_compensator"]["gamma"])
    for name, value in gains.items():
        if name == "gamma_scale":
            gamma[:] = [g * value for g in gamma]
            continue
        if name.startswith("gamma_"):
            gamma[int(name[len("gamma_"):]) - 1] = float(value)
            continue
        node, param = gain_param(name)
        out[node][param] = float(value)
    kin = out["kinematic_controller"]
    if "pp_min_lookahead" in gains or "pp_max_lookahead" in gains:  # a longest lookahead below the shortest is the shortest
        kin["pp_max_lookahead"] = max(kin["pp_max_lookahead"], kin["pp_min_lookahead"])
    return out


def published_gains(base: Params, space: Sequence[str]) -> dict[str, float]:
    """The base parameters' values of the searched gains (gamma factor 1)."""
    def value(k: str) -> float:
        if k == "gamma_scale":
            return 1.0
        if k.startswith("gamma_"):
            return float(base["dynamic_compensator"]["gamma"][int(k[len("gamma_"):]) - 1])
        node, param = gain_param(k)
        return float(base[node][param])

    return {k: value(k) for k in space}


def training_thetas(theta: Sequence[float], seeds: Sequence[int], spread: float) -> np.ndarray:
    """(len(seeds), 6): theta times U(1 - spread, 1 + spread) per element, drawn from each seed."""
    out = np.empty((len(seeds), 6))
    for i, seed in enumerate(seeds):
        rng = np.random.default_rng([int(seed), 0x7E7A])  # apart from the noise generator of the same seed
        out[i] = np.asarray(theta, dtype=float) * rng.uniform(1.0 - spread, 1.0 + spread, 6)
    return out


@dataclass
class Evaluation:
    """Mean indexes over the runs of each candidate, and per-run values."""

    mean: list[dict[str, float]]  # per candidate: RESULT_KEYS and limited_* means
    per_run: list[dict[str, np.ndarray]] = field(default_factory=list)


def evaluate(client, case: int, candidates: Sequence[Params], seeds: Sequence[int], thetas: np.ndarray | None,
             workers: int) -> Evaluation:
    """Every candidate on every (seed, theta) run, as batches on the cluster
    (about one batch per worker for the whole generation)."""
    runs: list[Run] = []
    for c, params in enumerate(candidates):
        for i, seed in enumerate(seeds):
            run_params = params
            if thetas is not None:
                run_params = {node: dict(v) for node, v in params.items()}
                run_params["robot_sim"]["theta"] = [float(v) for v in thetas[i]]
            runs.append(Run(run_params, int(seed), (), c))
    batch = max(1, math.ceil(len(runs) / max(1, workers)))
    results = concat(run_tasks(client, make_tasks(case, runs, batch), progress=False))
    n = len(seeds)
    out = Evaluation([])
    for c in range(len(candidates)):
        rows = {k: v[c * n:(c + 1) * n] for k, v in results.items()}
        out.per_run.append(rows)
        out.mean.append({k: float(np.mean(v)) for k, v in rows.items() if v.ndim == 1})
    return out


def score(mean: dict[str, float], weights: dict[str, float]) -> float:
    return sum(w * mean[k] for k, w in weights.items())


CLIP_RULES = ("total", "each", "none")


def clipped(per_run: dict[str, np.ndarray]) -> np.ndarray:
    """Clipped steps per run: the limits' shares of bound steps, summed (the ``total`` rule)."""
    return sum(v for k, v in per_run.items() if k.startswith(LIMITS_KEY))


def clip_shares(mean: dict[str, float], rule: str) -> dict[str, float]:
    """The constrained shares of a candidate: ``total`` = the sum of the
    limits' shares of bound steps (clipped steps, a step counted once per
    limit that binds), ``each`` = every limit's share."""
    shares = {k: v for k, v in mean.items() if k.startswith(LIMITS_KEY)}
    if rule == "none":
        return {}
    return {"limited_total": sum(shares.values())} if rule == "total" else shares


def violation(shares: dict[str, float], limit: dict[str, float]) -> float:
    """How far the shares exceed their bounds (0 = feasible)."""
    return sum(max(0.0, shares[k] - bound) for k, bound in limit.items())


@dataclass
class TuneResult:
    best: dict[str, float]
    published: dict[str, float]
    history: list[dict[str, Any]]  # per trial: number, gains, objective, violation, feasible
    objective_published: float
    limit: dict[str, float]
    holdout_tuned: dict[str, np.ndarray]
    holdout_published: dict[str, np.ndarray]
    holdout_seeds: list[int]
    robust_tuned: dict[str, np.ndarray]
    robust_published: dict[str, np.ndarray]
    wall_s: float
    workers: int
    #: a trial within the bound (beating the published gains when clip_factor >= 1) was found; else best = published
    found: bool = True
    clip_factor: float = 1.0


def tune(case: int, base: Params, *, trials: int, seeds: Sequence[int], holdout: Sequence[int],
         objective: dict[str, float], spread: float = 0.3, sampler: str = "cmaes", sampler_seed: int = 0,
         tune_gamma=None, clip_rule: str = "total", clip_factor: float = 1.0, popsize: int | None = None,
         scheduler: str | None = None,
         workers: int | None = None, log=None, client=None) -> TuneResult:
    """The search of the module docstring, on ``client`` or a cluster of its
    own; ``log(text)`` gets one line per generation. ``tune_gamma``: None,
    "scale" or "each" (:func:`gamma_mode`); the clipping bound is
    ``clip_factor`` times the published gains' shares; ``popsize``: the
    candidates of a generation (default: CMA-ES' 4 + 3 ln(dimensions); TPE
    8 per worker)."""
    if client is None:
        with open_client(scheduler, workers=workers) as own:
            return tune(case, base, trials=trials, seeds=seeds, holdout=holdout, objective=objective, spread=spread,
                        sampler=sampler, sampler_seed=sampler_seed, tune_gamma=tune_gamma, clip_rule=clip_rule,
                        clip_factor=clip_factor, popsize=popsize, log=log, client=own)
    optuna = require("optuna")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    start = time.perf_counter()
    space = search_space(case, tune_gamma, base)
    published = published_gains(base, space)
    distributions = {k: optuna.distributions.FloatDistribution(lo, hi, log=True) for k, (lo, hi) in space.items()}
    thetas = training_thetas(base["robot_sim"]["theta"], seeds, spread) if spread > 0.0 else None
    nworkers = max(1, len(client.scheduler_info()["workers"]))
    reference = evaluate(client, case, [base], seeds, thetas, nworkers).mean[0]
    limit = {k: clip_factor * v for k, v in clip_shares(reference, clip_rule).items()}
    objective_published = score(reference, objective)
    if sampler == "cmaes":
        require("cmaes")  # optuna's CmaEsSampler imports it
        popsize = popsize or 4 + int(3 * math.log(len(space)))
        opt_sampler = optuna.samplers.CmaEsSampler(seed=sampler_seed, popsize=popsize)
    else:
        popsize = popsize or 2 * nworkers * 4
        opt_sampler = optuna.samplers.TPESampler(seed=sampler_seed, multivariate=True,
                                                 constraints_func=lambda t: t.user_attrs["constraint"])
    study = optuna.create_study(direction="minimize", sampler=opt_sampler)
    study.enqueue_trial(published)  # the first trial: the published gains (CMA-ES' start-up trial)
    history: list[dict[str, Any]] = []
    while len(history) < trials:
        batch = [study.ask(distributions) for _ in range(min(popsize, trials - len(history)))]
        gains = [dict(t.params) for t in batch]
        result = evaluate(client, case, [apply_gains(base, g) for g in gains], seeds, thetas, nworkers)
        values = [score(mean, objective) for mean in result.mean]
        excesses = [violation(clip_shares(mean, clip_rule), limit) for mean in result.mean]
        # CMA-ES ranks a generation: every infeasible candidate below every feasible one, by its excess.
        floor = max([objective_published] + [v for v, e in zip(values, excesses) if e == 0.0])
        for trial, g, value, excess in zip(batch, gains, values, excesses):
            trial.set_user_attr("constraint", [excess])
            penalised = value if excess == 0.0 or sampler != "cmaes" else max(value, floor) * (1.0 + 100.0 * excess)
            study.tell(trial, penalised)
            history.append({"trial": trial.number, "gains": g, "objective": value, "violation": excess,
                            "feasible": excess == 0.0})
        if log:
            feasible = [h["objective"] for h in history if h["feasible"]]
            log(f"trial {len(history)}/{trials}: best feasible {min(feasible) if feasible else math.nan:.4f} "
                f"(published {objective_published:.4f}), {time.perf_counter() - start:.1f} s")
    feasible = [h for h in history if h["feasible"]]
    best = min(feasible, key=lambda h: h["objective"])["gains"] if feasible else dict(published)
    found = bool(feasible)
    if clip_factor >= 1.0 and (not feasible or min(h["objective"] for h in feasible) >= objective_published):
        best, found = dict(published), False  # nothing beat the published gains within the limits
    nominal = evaluate(client, case, [apply_gains(base, best), base], holdout, None, nworkers).per_run
    held_thetas = training_thetas(base["robot_sim"]["theta"], holdout, spread) if spread > 0.0 else None
    robust = nominal if held_thetas is None else \
        evaluate(client, case, [apply_gains(base, best), base], holdout, held_thetas, nworkers).per_run
    return TuneResult(best, published, history, objective_published, limit, nominal[0], nominal[1], list(holdout),
                      robust[0], robust[1], time.perf_counter() - start, nworkers, found, clip_factor)


def render_report(result: TuneResult, *, case: int, objective: str, seeds: Sequence[int], spread: float,
                  png_name: str) -> str:
    """Markdown: settings, gains (tuned, published), held-out indexes of both."""
    def row(name: str, a: np.ndarray, b: np.ndarray) -> str:
        change = f"{(np.mean(a) / np.mean(b) - 1.0) * 100.0:+.1f} %" if np.mean(b) else "n/a"
        return f"| {name} | {np.mean(a):.4g} +- {np.std(a):.2g} | {np.mean(b):.4g} +- {np.std(b):.2g} | {change} |"

    lines = [
        f"# Tuned gains, Case {case}",
        "",
        f"Objective: mean `{objective}` over {len(seeds)} training runs (noise seeds {seeds[0]}..{seeds[-1]}, "
        f"theta x U({1 - spread:g}, {1 + spread:g}) per element); {len(result.history)} trials, "
        f"{result.wall_s:.1f} s on {result.workers} workers. Constraint: clipped steps "
        f"<= {'' if result.clip_factor == 1.0 else f'{result.clip_factor:g} x '}the published gains' on the same runs ({', '.join(f'{k[len(LIMITS_KEY):]} {v:.4f}' for k, v in result.limit.items()) or 'not available'}; clipped steps = the limits' shares of bound steps, summed).",
        "",
        "| gain | tuned | published |",
        "|---|---|---|",
        *[f"| {k} | {result.best[k]:.4g} | {result.published[k]:.4g} |" for k in result.best],
        "",
        f"Held-out seeds {result.holdout_seeds[0]}..{result.holdout_seeds[-1]} ({len(result.holdout_seeds)} runs), "
        "the nominal robot (paper's setup):",
        "",
        "| index | tuned (mean +- std) | published | change |",
        "|---|---|---|---|",
        *[row(k, result.holdout_tuned[k], result.holdout_published[k]) for k in result.holdout_tuned
          if result.holdout_tuned[k].ndim == 1],
        row("clipped steps (limits' shares summed)", clipped(result.holdout_tuned), clipped(result.holdout_published)),
        "",
        f"The same seeds with theta x U({1 - spread:g}, {1 + spread:g}) (robustness):",
        "",
        "| index | tuned (mean +- std) | published | change |",
        "|---|---|---|---|",
        *[row(k, result.robust_tuned[k], result.robust_published[k]) for k in ("iae", "energy")],
        "",
        f"![convergence]({png_name})",
        "",
    ]
    return "\n".join(lines)


def plot_convergence(result: TuneResult, path: Path, objective: str) -> None:
    """Each trial's objective (feasible / not), the best so far and the published gains'."""
    plt = pyplot()

    n = np.arange(1, len(result.history) + 1)
    value = np.array([h["objective"] for h in result.history])
    ok = np.array([h["feasible"] for h in result.history])
    best = np.minimum.accumulate(np.where(ok, value, np.inf))
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.scatter(n[ok], value[ok], s=10, color="tab:blue", label="trial within the limits")
    ax.scatter(n[~ok], value[~ok], s=10, color="tab:red", marker="x", label="trial over the limits")
    ax.plot(n, best, color="black", label="best within the limits")
    ax.axhline(result.objective_published, color="tab:green", linestyle="--", label="published gains")
    ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel(f"mean {objective} (training runs)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="unicycle-tune", description=__doc__.split("\n\n")[0].replace("``", ""))
    add_experiment_args(parser)
    parser.add_argument("--trials", type=int, required=True, help="candidates to evaluate")
    parser.add_argument("--seeds", metavar="A:B", required=True, help="training noise seeds A..B-1")
    parser.add_argument("--holdout", metavar="C:D", default=None,
                        help="held-out seeds for the final comparison (default: 20 seeds from 10000 + A)")
    parser.add_argument("--out", metavar="FILE", required=True, help="parameters YAML to write (and FILE's stem .md, _convergence.png)")
    parser.add_argument("--objective", default="iae", help="index or weighted sum: iae, ise, itae, energy, 0.5*iae+0.5*itae (default iae)")
    parser.add_argument("--spread", type=float, default=0.3, help="theta perturbation of the training runs, +- share (default 0.3)")
    parser.add_argument("--sampler", choices=("cmaes", "tpe"), default="cmaes", help="Optuna sampler (default cmaes)")
    parser.add_argument("--sampler-seed", type=int, default=0, help="seed of the sampler (default 0)")
    parser.add_argument("--clip-rule", choices=CLIP_RULES, default="total",
                        help="constraint: total clipped steps (summed over the limits, default) or each limit's share <= the published gains', or none")
    parser.add_argument("--tune-gamma", nargs="?", const="scale", default=None, choices=("none",) + GAMMA_MODES,
                        help="Case III: also search gamma: each gamma_i on its own (each, the default in Case III), "
                             "one factor on all six (scale, the bare option) or not at all (none)")
    parser.add_argument("--clip-factor", type=float, default=1.0,
                        help="the bound on the clipped steps: this times the published gains' (default 1)")
    parser.add_argument("--popsize", type=int, default=None,
                        help="candidates per generation (default CMA-ES: 4 + 3 ln(dimensions); TPE: 8 per worker)")
    add_cluster_args(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    import json

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        file_base = experiment_params(args)  # what the parameters file is written over
        if args.noise is None:
            args.noise = True  # averaged over noise seeds unless --no-noise
        base = experiment_params(args)
        check_durations(base)
        seeds = parse_seeds(args.seeds)
        holdout = parse_seeds(args.holdout) if args.holdout else list(range(10000 + seeds[0], 10020 + seeds[0]))
        if set(holdout) & set(seeds):
            raise P.ParamError("--holdout seeds must not be training seeds")
        weights = parse_objective(args.objective)
        if args.trials < 1:
            raise P.ParamError(f"--trials must be >= 1, got {args.trials}")
        if not 0.0 <= args.spread < 1.0:
            raise P.ParamError(f"--spread must be in [0, 1), got {args.spread}")
        if args.popsize is not None and args.popsize < 2:
            raise P.ParamError(f"--popsize must be >= 2, got {args.popsize}")
        if not (args.clip_factor > 0.0 and math.isfinite(args.clip_factor)):
            raise P.ParamError(f"--clip-factor must be a positive number, got {args.clip_factor}")
        if args.tune_gamma not in (None, "none") and args.case != 3:
            raise P.ParamError("--tune-gamma needs --case 3 (the adaptive compensator)")
        if args.tune_gamma is None:  # the adaptation gains are where Case III's gain is (docs/tuning.md)
            args.tune_gamma = DEFAULT_GAMMA_MODE if args.case == 3 else "none"
        if args.tune_gamma == "none":
            args.tune_gamma = None
        from ..core.simulation import Experiment

        Experiment.from_params(args.case, base)
        out = Path(args.out)
        if not out.parent.is_dir():
            raise P.ParamError(f"--out: no such directory {out.parent}")
    except (P.ParamError, ValueError) as exc:
        fail(parser.prog, str(exc))
    for module in ("distributed", "optuna", "matplotlib"):  # before the search, not after it
        require(module)
    try:
        result = tune(args.case, base, trials=args.trials, seeds=seeds, holdout=holdout, objective=weights,
                      spread=args.spread, sampler=args.sampler, sampler_seed=args.sampler_seed,
                      tune_gamma=args.tune_gamma, clip_rule=args.clip_rule, clip_factor=args.clip_factor, popsize=args.popsize,
                      scheduler=args.scheduler, workers=args.workers,
                      log=lambda text: print(text, file=sys.stderr, flush=True))
    except ClusterError as exc:
        fail(parser.prog, str(exc))
    iae_t, iae_p = float(np.mean(result.holdout_tuned["iae"])), float(np.mean(result.holdout_published["iae"]))
    header = (f"Gains tuned by unicycle-tune for Case {args.case} ({args.objective}, {len(result.history)} trials, "
              f"training seeds {args.seeds}).\nHeld-out IAE (seeds {holdout[0]}..{holdout[-1]}, nominal robot): "
              f"tuned {iae_t:.4f} m s, published {iae_p:.4f} m s.\nUse with: unicycle-sim --case {args.case} --params {out.name}")
    png = out.with_name(out.stem + "_convergence.png")
    try:
        out.write_text(P.render_params_yaml(apply_gains(file_base, result.best), header=header))
        plot_convergence(result, png, args.objective)
        out.with_suffix(".md").write_text(render_report(result, case=args.case, objective=args.objective, seeds=seeds,
                                                        spread=args.spread, png_name=png.name))
    except OSError as exc:
        fail(parser.prog, f"cannot write {out}: {exc.strerror}")
    summary = {"best": result.best, "published": result.published, "iae_tuned": iae_t, "iae_published": iae_p,
               "holdout_seeds": holdout, "trials": len(result.history), "wall_s": result.wall_s,
               "tuned": {k: float(np.mean(v)) for k, v in result.holdout_tuned.items() if v.ndim == 1},
               "published_indexes": {k: float(np.mean(v)) for k, v in result.holdout_published.items() if v.ndim == 1}}
    if args.json:
        print(json.dumps(summary))
    else:
        print(out.with_suffix(".md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
