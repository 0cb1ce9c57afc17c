"""Benchmark of unicycle-sweep and unicycle-tune on the local Dask cluster (prints, never fails).

    .venv/bin/python bench/bench_sweep.py [--runs 100000] [--batch-size 5000] [--skip-one-worker]
                                          [--tune-trials 1200] [--skip-sweep] [--skip-tune] [--tune-target-only]

A Monte Carlo of Case III (paper's setup, 200 s, measurement noise): noise
seeds 0..999 times --runs/1000 robots, theta times an independent uniform
factor in [0.7, 1.3] per element. The sweep runs once on a LocalCluster of 2
worker processes (wall time, cluster start-up included) and once on 1
worker; the two sets of per-run results must be identical (bit for bit).
The load average is printed beside the figures: the machine is shared.

Then the gains of Case III tuned as ``unicycle-tune --case 3 --tune-gamma
each --spread 0 --trials 1200 --seeds 0:10`` does (noise, the paper's
robot, clipped steps <= the published gains'), compared on 20 held-out seeds
in the paper's setup (nominal robot, noise): the tuning target. Then, unless
``--tune-target-only``: the 8 gains alone and with one factor on gamma
(``--tune-gamma scale``), the same search trained with theta +-30 %
(``--spread 0.3``, robustness), and the 8 gains without the clipping
constraint (``--clip-rule none``), to show what it costs. docs/tuning.md
has the whole trade-off.

Targets: 100,000 runs in under 3 minutes on 2 cores; tuned IAE at
least 30 % below the published gains' with no more clipped steps.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from unicycle_control import params as P  # noqa: E402
from unicycle_control.tools.options import apply_case  # noqa: E402
from unicycle_control.tools.plan import expand, parse_set  # noqa: E402
from unicycle_control.tools.cluster import open_client  # noqa: E402
from unicycle_control.tools.sweep import DEFAULT_BATCH, sweep  # noqa: E402
from unicycle_control.tools.tune import LIMITS_KEY, clipped, tune  # noqa: E402
from unicycle_control.tools.tuning import robust_iae  # noqa: E402

TARGET_S = 180.0  # 100,000 runs
TARGET_GAIN = 0.30  # tuned IAE at least 30 % below the published gains'


def bench_tune(trials: int, clip_rule: str, tune_gamma: str | None, spread: float) -> None:
    """Case III tuned (training seeds 0..9), then tuned vs published on 20 held-out seeds (paper's setup)."""
    base = apply_case(P.all_defaults(), 3, noise=True)
    t0 = time.perf_counter()
    result = tune(3, base, trials=trials, seeds=range(10), holdout=range(10000, 10020), objective={"iae": 1.0},
                  spread=spread, clip_rule=clip_rule, tune_gamma=tune_gamma, workers=2)
    tuned, pub = result.holdout_tuned, result.holdout_published
    clip_t, clip_p = clipped(tuned), clipped(pub)
    iae_t, iae_p = tuned["iae"].mean(), pub["iae"].mean()
    gain = 1.0 - iae_t / iae_p
    print(f"tune Case III, constraint {clip_rule!r}, gamma {tune_gamma or 'not searched'}, training theta +-{spread:.0%}: "
          f"{trials} trials, {time.perf_counter() - t0:.1f} s; best gains "
          + ", ".join(f"{k} {v:.4g}" for k, v in result.best.items()))
    print(f"   held-out seeds 10000..10019, nominal robot, noise: IAE tuned {iae_t:.4f} +- {tuned['iae'].std():.4f}, "
          f"published {iae_p:.4f} +- {pub['iae'].std():.4f} m s: {gain * 100:.1f} % lower "
          f"(target >= {TARGET_GAIN * 100:.0f} %: {'met' if gain >= TARGET_GAIN else 'NOT met'})")
    print(f"   clipped steps (limits' shares summed): tuned {clip_t.mean():.4f}, published {clip_p.mean():.4f} "
          f"({'no more' if clip_t.mean() <= clip_p.mean() else 'MORE'}); per limit tuned/published: "
          + ", ".join(f"{k[len(LIMITS_KEY):]} {tuned[k].mean():.4f}/{pub[k].mean():.4f}" for k in tuned if k.startswith(LIMITS_KEY)))
    holdout = result.holdout_seeds
    print(f"   robot theta x U(0.7, 1.3), same seeds: IAE tuned {robust_iae(result.best, holdout):.4f}, "
          f"published {robust_iae({}, holdout):.4f}; load average after: {load()}")


def worker_cpu(client) -> float:
    """CPU seconds the cluster's worker processes have used so far (all threads)."""
    return sum(client.run(time.process_time).values())


def timed_sweep(runs, workers: int, batch_size: int):
    """(SweepResult, worker CPU seconds) on a new local cluster of ``workers``."""
    t0 = time.perf_counter()
    with open_client(None, workers=workers) as client:
        cpu0 = worker_cpu(client)
        result = sweep(3, runs, client=client, batch_size=batch_size)
        cpu = worker_cpu(client) - cpu0
    result.wall_s = time.perf_counter() - t0  # cluster start-up and shut-down included
    return result, cpu


def load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=100_000, help="runs (a multiple of 1000; default 100000)")
    parser.add_argument("--batch-size", type=int, default=DEFAULT_BATCH, help=f"runs per task (default {DEFAULT_BATCH})")
    parser.add_argument("--skip-one-worker", action="store_true", help="no 1-worker run (no identity check)")
    parser.add_argument("--tune-trials", type=int, default=1200, help="trials of each Case III tuning (default 1200)")
    parser.add_argument("--tune-target-only", action="store_true", help="only the tuning of the target's figure")
    parser.add_argument("--skip-sweep", action="store_true", help="only the tuning")
    parser.add_argument("--skip-tune", action="store_true", help="only the sweep")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    if not args.skip_sweep:
        bench_sweep(args)
    if not args.skip_tune:
        bench_tune(args.tune_trials, "total", "each", 0.0)  # the target: no more clipped steps, each gamma_i
        if not args.tune_target_only:
            bench_tune(args.tune_trials, "total", None, 0.0)  # the 8 gains alone
            bench_tune(args.tune_trials, "total", "scale", 0.0)  # one factor on gamma
            bench_tune(args.tune_trials, "total", "each", 0.3)  # trained for robustness, compared on the paper's robot
            bench_tune(args.tune_trials, "none", None, 0.0)  # what the constraint costs: the 8 gains unconstrained
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


def bench_sweep(args) -> None:
    """The Monte Carlo of the module docstring on 2 workers, then on 1."""
    base = apply_case(P.all_defaults(), 3, noise=True)
    runs = expand(base, [parse_set("robot_sim.theta*=uniform:0.7:1.3")], range(1000),
                  samples=max(1, args.runs // 1000), sample_seed=0)
    print(f"{len(runs)} Case III runs of {base['robot_sim']['duration']:g} s (noise, theta x U(0.7, 1.3)), "
          f"batches of {args.batch_size}; {os.cpu_count()} cores; load average before: {load()}")
    two, cpu = timed_sweep(runs, 2, args.batch_size)
    print(f"2 workers: {two.wall_s:.1f} s wall ({two.compute_s:.1f} s computing, {two.batches} batches; "
          f"workers' CPU {cpu:.1f} s = {1e3 * cpu / len(runs):.3f} ms per run, i.e. {cpu / 2:.0f} s on 2 free cores), "
          f"{len(runs) / two.wall_s:,.0f} runs/s, {1e3 * two.wall_s / len(runs):.3f} ms/run; "
          f"target for 100,000: < {TARGET_S:.0f} s -> {'met' if two.wall_s * 100_000 / len(runs) < TARGET_S else 'NOT met'}; "
          f"load average after: {load()}")
    print(f"   IAE over the runs: mean {two.results['iae'].mean():.4f}, std {two.results['iae'].std():.4f}, "
          f"min {two.results['iae'].min():.4f}, max {two.results['iae'].max():.4f} m s")
    if not args.skip_one_worker:
        one, _ = timed_sweep(runs, 1, args.batch_size)
        same = all(np.array_equal(one.results[k], two.results[k]) for k in two.results)
        print(f"1 worker:  {one.wall_s:.1f} s wall; results identical to 2 workers: {'yes' if same else 'NO'} "
              f"({len(two.results)} outputs x {len(runs)} runs compared bit for bit); load average after: {load()}")


if __name__ == "__main__":
    sys.exit(main())
