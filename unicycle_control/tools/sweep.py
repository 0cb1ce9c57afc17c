"""``unicycle-sweep``: many closed-loop runs (grid, random sweep, Monte Carlo) on Dask.

    unicycle-sweep --case 3 --noise --seeds 0:100 --json
    unicycle-sweep --case 3 --seeds 0:20 --set kinematic_controller.kx=0.1:0.8:8:log --set '*.saturation=tanh,sinatan'
    unicycle-sweep --case 3 --noise --seeds 0:1000 --set 'robot_sim.theta*=uniform:0.7:1.3' --samples 10
    unicycle-sweep ... --scheduler tcp://HOST:8786      # a running `dask scheduler` with its workers

Each run equals ``unicycle-sim`` with the same options, the values ``--set``
chose (as a parameters file) and its seed (``--seed``). The syntax of
``--seeds`` and ``--set`` is in :mod:`unicycle_control.tools.plan`.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, replace
from typing import Any, Sequence

import numpy as np

from .. import params as P
from .options import ArgumentParser, add_cluster_args, add_experiment_args, check_durations, experiment_params, fail
from .batch import RESULT_KEYS, make_tasks, structure_key, summaries
from .cluster import ClusterError, concat, open_client, run_tasks
from .plan import Axis, Params, Run, describe, expand, parse_seeds, parse_set

#: Runs per Dask task: a Case III 200 s run costs ~1 ms in a batch, so a task
#: of 5000 runs takes ~5 s, far above Dask's ~1 ms per task.
DEFAULT_BATCH = 5000


@dataclass
class SweepResult:
    """The runs, their per-run results (arrays in run order) and timings."""

    case: int
    runs: list[Run]
    results: dict[str, np.ndarray]
    wall_s: float  # whole sweep, cluster start-up included
    compute_s: float  # from the first task sent to the last result
    workers: int
    batches: int

    def summaries(self) -> list[dict[str, Any]]:
        return summaries(self.case, self.runs, self.results)


def sweep(case: int, runs: Sequence[Run], *, scheduler: str | None = None, workers: int | None = None,
          batch_size: int = DEFAULT_BATCH, progress: bool = True, client=None) -> SweepResult:
    """Run ``runs`` on Dask (``client``, or one opened by :func:`open_client`)."""
    start = time.perf_counter()
    tasks = make_tasks(case, runs, batch_size)
    if client is None:
        with open_client(scheduler, workers=workers) as own:
            return _run(case, runs, tasks, own, start, progress)
    return _run(case, runs, tasks, client, start, progress)



def sweep_together(client, case: int, groups: Sequence[Sequence[Run]]) -> list[np.ndarray]:
    """The IAE of each list of runs in ``groups`` (in its order), from one sweep:
    the runs of one structure of all the lists in one batch, not one batch per
    list and structure. A batch (e.g. of Case II or III) costs little more than
    one of its runs, so the lists together cost about what one of them does
    alone. A run's figures do not depend on the other runs of its batch (the
    batch is the single run's arithmetic on arrays)."""
    # A point of its own for each run: make_tasks looks the structure up once a point.
    runs = [replace(run, point=i) for i, run in enumerate(r for group in groups for r in group)]
    first: dict[str, int] = {}
    rank = [first.setdefault(structure_key(run.params), len(first)) for run in runs]
    order = sorted(range(len(runs)), key=rank.__getitem__)
    iae = np.empty(len(runs))
    iae[order] = sweep(case, [runs[i] for i in order], client=client, batch_size=max(1, len(runs)),
                       progress=False).results["iae"]
    bounds = np.cumsum([0] + [len(group) for group in groups])
    return [iae[a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def _run(case, runs, tasks, client, start, progress) -> SweepResult:
    t0 = time.perf_counter()
    results = concat(run_tasks(client, tasks, progress=progress))
    done = time.perf_counter()
    return SweepResult(case, list(runs), results, done - start, done - t0, len(client.scheduler_info()["workers"]), len(tasks))


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="unicycle-sweep", description=__doc__.split("\n\n")[0].replace("``", ""))
    add_experiment_args(parser)
    parser.add_argument("--seeds", metavar="A:B", default=None,
                        help="noise seeds A, A+1, ..., B-1 (one run per seed and point; default: --seed, or 0)")
    parser.add_argument("--set", metavar="NODE.PARAM=SPEC", action="append", default=[],
                        help="a value, a grid (a,b,c or A:B:N[:log]) or a distribution (uniform:A:B, loguniform:A:B); "
                             "NODE.PARAM*=SPEC multiplies; NODE '*' = every node with PARAM; PARAM[i] = one element")
    parser.add_argument("--samples", type=int, default=1, help="random draws of the uniform/loguniform --set (default 1)")
    parser.add_argument("--sample-seed", type=int, default=0, help="seed of those draws (default 0)")
    add_cluster_args(parser)
    parser.add_argument("--batch-size", type=int, default=DEFAULT_BATCH,
                        help=f"runs per Dask task (default {DEFAULT_BATCH}; the results do not depend on the workers)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    return parser


def plan_from_args(parser: ArgumentParser, args) -> tuple[Params, list[Axis], list[int]]:
    """Base parameters, the --set axes and the seeds, or a one-line error (exit 2)."""
    try:
        base = experiment_params(args)
        seeds = parse_seeds(args.seeds) if args.seeds is not None else [args.seed or 0]
        axes = [parse_set(text) for text in args.set]
        if args.batch_size < 1:
            raise P.ParamError(f"--batch-size must be >= 1, got {args.batch_size}")
        if args.workers is not None and args.workers < 1:
            raise P.ParamError(f"--workers must be >= 1, got {args.workers}")
    except (P.ParamError, ValueError) as exc:
        fail(parser.prog, str(exc))
    return base, axes, seeds


def print_table(result: SweepResult, file=None) -> None:
    """Mean and standard deviation of the indexes at each point of the sweep."""
    file = file or sys.stdout
    groups: dict[int, list[int]] = {}
    for i, run in enumerate(result.runs):
        groups.setdefault(run.point, []).append(i)
    print(f"Case {result.case}: {len(result.runs)} runs in {result.batches} batches on {result.workers} workers, "
          f"{result.wall_s:.2f} s", file=file)
    print(f"  {'point':40s} {'runs':>5s} {'iae mean':>10s} {'iae std':>9s} {'energy':>9s}", file=file)
    for rows in groups.values():
        values = result.runs[rows[0]].values
        iae, energy = result.results["iae"][rows], result.results["energy"][rows]
        print(f"  {describe(values) or '(base)':40s} {len(rows):5d} {iae.mean():10.4f} {iae.std():9.4f} {energy.mean():9.3f}", file=file)


def main(argv: list[str] | None = None) -> int:
    import json

    parser = build_parser()
    args = parser.parse_args(argv)
    base, axes, seeds = plan_from_args(parser, args)
    try:
        runs = expand(base, axes, seeds, samples=args.samples, sample_seed=args.sample_seed)
        for run in runs:  # --set may change either duration
            check_durations(run.params, option="--duration or --set '*.duration=S'")
        from ..core.simulation import Experiment

        Experiment.from_params(args.case, runs[0].params)  # one clear line for a bad combination, before the cluster
    except (P.ParamError, ValueError) as exc:
        fail(parser.prog, str(exc))
    try:
        result = sweep(args.case, runs, scheduler=args.scheduler, workers=args.workers, batch_size=args.batch_size,
                       progress=not args.no_progress)
    except ClusterError as exc:
        fail(parser.prog, str(exc))
    if args.json:
        print(json.dumps({"runs": result.summaries(), "wall_s": result.wall_s, "compute_s": result.compute_s,
                          "workers": result.workers, "batches": result.batches}))
    else:
        print_table(result)
    return 0


__all__ = ["sweep", "SweepResult", "main", "RESULT_KEYS"]

if __name__ == "__main__":
    sys.exit(main())
