"""``unicycle-compare``: the tracking laws side by side on plants they were not built from.

    unicycle-compare --seeds 0:10                              # every cell, a table per plant
    unicycle-compare --laws point_h,kanayama --plants model --references figure_eight --seeds 0:3 --json
    unicycle-compare --tuned point_h=tuned.yaml --tuned kanayama=kanayama.yaml ...   # gains of unicycle-tune
    unicycle-compare --out docs --seeds 0:10 ...               # docs/comparison.md and its numbers

Cells: law (core/laws.py) x plant x reference x gains x compensator, each
over the same noise seeds, run as batches on Dask (:mod:`.cluster`, as
``unicycle-sweep``):

plant
    ``model``: the paper's dynamic model (Case III's parameters);
    ``light``, ``heavy``, ``slow_servo``: the MuJoCo presets (extra
    ``[physics]``), none of which is any law's model.
reference
    ``figure_eight`` (the default, r = 1 m, W = 0.25 rad/s, 200 s),
    ``small_eight`` (r = 0.5 m, W = 0.35 rad/s, 200 s: tighter and faster
    turning), and the waypoint examples of config/paths (timed within the
    limits; the run lasts the path's duration + 5 s).
gains
    ``default`` (params.py) or ``tuned``: the law's gains from the
    parameters file ``unicycle-tune --law LAW`` wrote (``--tuned
    LAW=FILE``: the law's own gains, T()'s and gamma), the same objective
    and limits for every law.
compensator
    ``on``: on the model the adaptive compensator from the paper's start
    (Case III); on a physics base the compensator from the theta identified
    offline from an excitation run of that base (180 s, noise;
    core.identification), adapting and predicting over the delay as
    ``unicycle-identify`` recommends; ``off``: the law's command passed
    through (compensate: false).

Figures of a run, after the start-up (t >= ``--settle`` x the run's duration):

    mean_d / max_d    distance of h to the timed reference hd(t) [m]
    cross_track       mean distance of h to the reference's path (the curve, no time) [m]
    lag               mean time lag of h along the path behind hd(t) [s] (core.metrics.path_lag),
                      while the reference moves
    energy            sum (u^2 + w^2) T of the base's true velocities over the whole run [m^2/s]
    on_limit          share of steps whose command to the base is at a velocity
                      limit or changes faster than an acceleration limit

``--json``: one JSON object per cell and line (its keys, the seeds, the
figures' means and per-seed values). A progress line goes to stderr on a
terminal (not with ``--json``).
"""
from __future__ import annotations

import itertools
import json
import math
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .. import params as P
from ..core.laws import LAWS, reference_path_window
from ..core.metrics import path_distance, path_lag
from ..core.simulation import Experiment, simulate
from .options import ArgumentParser, add_cluster_args, apply_case, fail
from .plan import Params, parse_seeds

PLANTS = ("model", "light", "heavy", "slow_servo")
PATHS = ("hairpin.csv", "hairpin_sharp.csv", "lawn_mower.yaml", "warehouse_loop.csv")
#: reference name -> reference_trajectory's parameters (figure eights) or a file of config/paths
REFERENCES: dict[str, dict[str, Any] | str] = {
    "figure_eight": {},
    "small_eight": {"radius": 0.5, "omega": 0.35},
    **{Path(name).stem: name for name in PATHS},
}
GAINS_SETS = ("default", "tuned")
COMPENSATOR = ("on", "off")
FIGURES = ("mean_d", "max_d", "cross_track", "lag", "energy", "on_limit")
EIGHT_DURATION = 200.0  # [s]
PATH_TAIL = 5.0  # [s] a waypoints run lasts the path's duration and this
#: T()'s and eq. 13's parameters a tuned file gives besides the law's own gains
COMPENSATOR_PARAMS = ("ku", "kw", "lu", "lw", "gamma")


def paths_dir() -> Path:
    """config/paths of the source tree, else of the installed package's share directory."""
    here = Path(__file__).resolve().parents[2] / "config" / "paths"
    if here.is_dir():
        return here
    return Path(sys.prefix) / "share" / "unicycle_control" / "config" / "paths"


@dataclass(frozen=True)
class Cell:
    law: str
    plant: str
    reference: str
    gains: str
    compensator: str

    @property
    def key(self) -> str:
        return "/".join(asdict(self).values())


def tuned_gains(law: str, params_file: Params) -> dict[str, dict[str, Any]]:
    """{node: {parameter: value}} of a parameters file that ``unicycle-tune
    --law LAW`` wrote: the law's gains and the compensator's."""
    from .tune import LAW_GAINS

    kin, comp = params_file.get("kinematic_controller", {}), params_file.get("dynamic_compensator", {})
    if kin.get("law", law) != law:
        raise P.ParamError(f"--tuned {law}=...: the file's gains are those of law {kin['law']}")
    return {"kinematic_controller": {k: kin[k] for k in LAW_GAINS[law] if k in kin},
            "dynamic_compensator": {k: comp[k] for k in COMPENSATOR_PARAMS if k in comp}}


def cell_params(cell: Cell, seed: int, tuned: dict[str, dict], identified: dict[str, dict]) -> Params:
    """The parameters of one run of ``cell`` (module docstring)."""
    preset = None if cell.plant == "model" else cell.plant
    params = apply_case(P.all_defaults(), 3, noise=True, seed=seed, plant="model" if preset is None else "physics",
                        physics_preset=preset, law=cell.law)
    ref = params["reference_trajectory"]
    spec = REFERENCES[cell.reference]
    if isinstance(spec, str):
        ref["trajectory"], ref["waypoints"] = "waypoints", str(paths_dir() / spec)
    else:
        ref.update(spec)
    if cell.gains == "tuned":
        for node, values in tuned[cell.law].items():
            params[node].update(values)
    comp = params["dynamic_compensator"]
    if cell.compensator == "off":
        comp["compensate"] = False
    elif preset is not None:
        comp.update(identified[preset])  # the theta is the base's own: adapting (if at all) from the start
        comp["theta_source"], comp["compensate"], comp["adapt_start"] = "identified", True, 0.0
    duration = EIGHT_DURATION
    if isinstance(spec, str):
        duration = Experiment.from_params(3, params).trajectory.path.duration + PATH_TAIL
    params["robot_sim"]["duration"] = params["reference_trajectory"]["duration"] = float(duration)
    return params


def run_figures(exp: Experiment, settle: float) -> dict[str, float]:
    """The figures of one run (module docstring); ``settle``: share of the run left out."""
    s = simulate(exp).series
    after = s["t"] >= settle * exp.duration
    traj = exp.trajectory
    hx, hy = s["x"], s["y"]  # point h
    if traj.kind == "waypoints":
        start, span, loop = traj.start_time, traj.path.duration, traj.path.duration
    else:
        start, span = reference_path_window(traj.kind, traj.start_time, exp.duration, traj.omega)
        loop = 2.0 * math.pi / abs(traj.omega)  # the figure eight repeats after one period of W
    tau = np.linspace(start, start + span, max(2, int(round(span / (0.1 * exp.period)))) + 1)  # the lag's path
    path = np.array([traj.sample(v)[:2] for v in tau])
    lag = path_lag(s["t"], hx, hy, tau, path)
    moving = after & (s["t"] <= start + span)  # once a path's reference holds its end, no lag is defined
    if traj.kind != "waypoints":  # a closed curve: the lag modulo its period, within half a period
        lag = (lag + 0.5 * loop) % loop - 0.5 * loop
    curve = np.array([traj.sample(v)[:2] for v in np.linspace(start, start + min(loop, span), 4001)])  # cross-track's
    lim, T = exp.robot.limits, exp.period
    u, w = s["u_ref"], s["w_ref"]
    du, dw = np.diff(u, prepend=0.0), np.diff(w, prepend=0.0)
    on = ((np.abs(u) >= lim.u_max) | (np.abs(w) >= lim.w_max)
          | (np.abs(du) > lim.du_max * T * (1 + 1e-9)) | (np.abs(dw) > lim.dw_max * T * (1 + 1e-9)))
    d = s["d"][after]
    return {"mean_d": float(d.mean()), "max_d": float(d.max()),
            "cross_track": float(path_distance(hx[after], hy[after], curve).mean()), "lag": float(lag[moving].mean()),
            "energy": float(np.sum(s["u"] ** 2 + s["w"] ** 2) * T), "on_limit": float(on[after].mean())}


@dataclass(frozen=True)
class CompareTask:
    """The runs of one cell over some seeds (a Dask task)."""

    cell: Cell
    params: tuple  # one Params per seed
    settle: float

    @property
    def count(self) -> int:
        return len(self.params)


def run_compare_task(task: CompareTask) -> dict[str, np.ndarray]:
    """The figures of the task's runs (on a Dask worker)."""
    rows = [run_figures(Experiment.from_params(3, p), task.settle) for p in task.params]
    return {k: np.array([r[k] for r in rows]) for k in FIGURES}


def identify_base(preset: str, seed: int = 0) -> dict[str, Any]:
    """dynamic_compensator's parameters for a physics preset: theta identified
    from a 180 s excitation run with noise (the kinematic controller alone,
    as ``unicycle-run --case 2 --trajectory excitation`` records it), and
    what :func:`~unicycle_control.core.identification.recommendation.recommend`
    gives: the estimate to start from, adapting or not, the delay. The fit is
    the regression at the control period alone (``unicycle-identify --rate
    period``, no ``--delay``), the recipe the comparison's figures were made with."""
    from ..core.identification.fit import identify
    from ..core.identification.recommendation import recommend
    from ..core.identification.record import record_from_simulation

    params = apply_case(P.all_defaults(), 2, noise=True, seed=seed, duration=180.0, physics_preset=preset)
    params["reference_trajectory"]["trajectory"] = "excitation"
    exp = Experiment.from_params(2, params)
    fit = identify([record_from_simulation(simulate(exp))], limits=exp.robot.limits)
    rec = recommend(fit.theta, fit.theta_std, exp.period, fit.delay)
    out = {k: v for k, v in rec.params().items() if k != "compensate"}  # theta_hat0 as unicycle-identify --out writes it
    out["theta_hat0"] = [float(v) for v in out["theta_hat0"]]
    return out


def cells(laws, plants, references, gains, compensator, physics_references=None) -> list[Cell]:
    """Every combination, the physics plants on ``physics_references`` (None: ``references``)."""
    out = []
    for law, plant, reference, g, c in itertools.product(laws, plants, references, gains, compensator):
        if plant == "model" or physics_references is None or reference in physics_references:
            out.append(Cell(law, plant, reference, g, c))
    return out


def compare(grid: Sequence[Cell], seeds: Sequence[int], *, tuned: dict[str, dict] | None = None,
            identified: dict[str, dict] | None = None, settle: float = 0.1, client=None, scheduler=None,
            workers=None, progress: bool = False, seeds_per_task: int = 5) -> dict[str, dict[str, np.ndarray]]:
    """{cell key: {figure: array over seeds}} of every cell of ``grid``."""
    from .cluster import open_client, run_tasks

    if client is None:
        with open_client(scheduler, workers=workers) as own:
            return compare(grid, seeds, tuned=tuned, identified=identified, settle=settle, client=own,
                           progress=progress, seeds_per_task=seeds_per_task)
    tasks = [CompareTask(cell, tuple(cell_params(cell, s, tuned or {}, identified or {})
                                     for s in seeds[i:i + seeds_per_task]), settle)
             for cell in grid for i in range(0, len(seeds), seeds_per_task)]
    results = run_tasks(client, tasks, progress=progress, fn=run_compare_task)
    out: dict[str, dict[str, list]] = {}
    for task, r in zip(tasks, results):
        per = out.setdefault(task.cell.key, {k: [] for k in FIGURES})
        for k in FIGURES:
            per[k].extend(r[k].tolist())
    return {key: {k: np.array(v) for k, v in per.items()} for key, per in out.items()}


def cell_object(key: str, figures: dict[str, np.ndarray], seeds: Sequence[int]) -> dict[str, Any]:
    """The ``--json`` object of one cell."""
    law, plant, reference, gains, compensator = key.split("/")
    return {"law": law, "plant": plant, "reference": reference, "gains": gains, "compensator": compensator,
            "seeds": list(seeds), **{k: float(v.mean()) for k, v in figures.items()},
            "per_seed": {k: v.tolist() for k, v in figures.items()}}


def choices(text: str, allowed: Sequence[str], option: str) -> list[str]:
    values = [v for v in text.split(",") if v]
    bad = [v for v in values if v not in allowed]
    if bad or not values:
        raise P.ParamError(f"{option} must be a comma-separated list of {', '.join(allowed)}, got {text!r}")
    return values


def added(old: dict[str, Any], new: dict[str, Any]) -> dict[str, Any]:
    """``new``'s cells added to (or replacing those of) ``old``, which must have the same seeds and settle."""
    if old["seeds"] != new["seeds"] or old["settle"] != new["settle"]:
        raise P.ParamError("--add: the saved cells have other seeds or another --settle")
    out = dict(old)
    out["cells"] = {**old["cells"], **new["cells"]}
    for key in ("tuned", "tuned_from", "identified"):
        out[key] = {**old.get(key, {}), **new.get(key, {})}
    out["commands"] = old.get("commands", []) + new["commands"]
    return out


def command_line(args) -> str:
    """The options that decide the cells, as the page names them."""
    out = [f"--seeds {args.seeds}", f"--references {args.references}"]
    if args.physics_references is not None:
        out.append(f"--physics-references {args.physics_references}")
    out += [f"--laws {args.laws}", f"--plants {args.plants}", f"--compensator {args.compensator}"]
    if args.gains:
        out.append(f"--gains {args.gains}")
    out += [f"--tuned {text}" for text in args.tuned]
    if args.settle != 0.1:
        out.append(f"--settle {args.settle:g}")
    return " ".join(out)


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="unicycle-compare", description=__doc__.split("\n\n")[0].replace("``", ""))
    parser.add_argument("--laws", default=",".join(LAWS), help=f"comma-separated (default {','.join(LAWS)})")
    parser.add_argument("--plants", default=",".join(PLANTS), help=f"comma-separated (default {','.join(PLANTS)})")
    parser.add_argument("--references", default=",".join(REFERENCES),
                        help=f"comma-separated (default {','.join(REFERENCES)})")
    parser.add_argument("--physics-references", default=None, metavar="LIST",
                        help="the references on the physics plants (default: --references; a physics run costs "
                             "about ten model runs)")
    parser.add_argument("--gains", default=None,
                        help="default, tuned or both (default: both when --tuned is given, else default)")
    parser.add_argument("--compensator", default=",".join(COMPENSATOR), help="on, off or both (default on,off)")
    parser.add_argument("--tuned", metavar="LAW=FILE", action="append", default=[],
                        help="a law's parameters file from unicycle-tune --law LAW (repeat for each law)")
    parser.add_argument("--seeds", metavar="A:B", default="0:10", help="noise seeds A..B-1 (default 0:10)")
    parser.add_argument("--settle", type=float, default=0.1,
                        help="start-up left out of the figures, share of each run's duration (default 0.1)")
    parser.add_argument("--json", action="store_true", help="one JSON object per cell and line on stdout")
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="write DIR/comparison.md and its numbers DIR/figures/comparison.json")
    parser.add_argument("--add", action="store_true",
                        help="with --out: add the cells to those of DIR/figures/comparison.json (the same seeds "
                             "and --settle), then write the page")
    parser.add_argument("--render-only", action="store_true", help="with --out: the page from its numbers, no runs")
    add_cluster_args(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    from .cluster import ClusterError
    from .compare_page import load, plot, render, save
    from ..extras import require

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.render_only:
        if not args.out:
            fail(parser.prog, "--render-only needs --out")
        data = load(Path(args.out, "figures", "comparison.json"))
        Path(args.out, "comparison.md").write_text(render(data))
        plot(data, Path(args.out))
        return 0
    try:
        laws = choices(args.laws, LAWS, "--laws")
        plants = choices(args.plants, PLANTS, "--plants")
        references = choices(args.references, tuple(REFERENCES), "--references")
        compensator = choices(args.compensator, COMPENSATOR, "--compensator")
        physics_references = None if args.physics_references is None else \
            choices(args.physics_references, tuple(REFERENCES), "--physics-references")
        seeds = parse_seeds(args.seeds)
        tuned, tuned_from = {}, {}
        for text in args.tuned:
            law, sep, file = text.partition("=")
            if not sep or law not in LAWS:
                raise P.ParamError(f"--tuned must be LAW=FILE with LAW one of {', '.join(LAWS)}, got {text!r}")
            tuned[law] = tuned_gains(law, P.load_params_file(Path(file)))
            tuned_from[law] = next((line.lstrip("# ").strip() for line in Path(file).read_text().splitlines()
                                    if line.startswith("#")), file)
        gains = choices(args.gains or ("default,tuned" if tuned else "default"), GAINS_SETS, "--gains")
        missing = [law for law in laws if "tuned" in gains and law not in tuned]
        if missing:
            raise P.ParamError(f"--gains tuned needs --tuned {missing[0]}=FILE (unicycle-tune --law {missing[0]})")
        if not 0.0 <= args.settle < 1.0:
            raise P.ParamError(f"--settle must be in [0, 1), got {args.settle}")
        if args.add and not (args.out and Path(args.out, "figures", "comparison.json").is_file()):
            raise P.ParamError("--add needs --out DIR with DIR/figures/comparison.json")
    except (P.ParamError, ValueError, OSError) as exc:
        fail(parser.prog, str(exc))
    require("distributed")
    if any(p != "model" for p in plants):
        require("mujoco")
    grid = cells(laws, plants, references, gains, compensator, physics_references)
    try:
        identified = {p: identify_base(p) for p in plants if p != "model" and "on" in compensator}
        results = compare(grid, seeds, tuned=tuned, identified=identified, settle=args.settle,
                          scheduler=args.scheduler, workers=args.workers,
                          progress=sys.stderr.isatty() and not args.json)
    except ClusterError as exc:
        fail(parser.prog, str(exc))
    if args.json:
        for key, figures in results.items():
            print(json.dumps(cell_object(key, figures, seeds)))
    data = {"seeds": list(seeds), "settle": args.settle, "tuned": tuned, "identified": identified,
            "commands": [command_line(args)], "tuned_from": tuned_from,
            "cells": {key: {k: v.tolist() for k, v in figures.items()} for key, figures in results.items()}}
    if args.out and args.add:
        data = added(load(Path(args.out, "figures", "comparison.json")), data)
    if args.out:
        data = save(data, Path(args.out, "figures", "comparison.json"))
        Path(args.out, "comparison.md").write_text(render(data))
        plot(data, Path(args.out))
        print(f"wrote {Path(args.out, 'comparison.md')}", file=sys.stderr)
    elif not args.json:
        print(render(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
