"""Benchmark of unicycle-sweep on the local Dask cluster (prints, never fails).

    .venv/bin/python bench/bench_sweep.py [--runs 100000] [--batch-size 2000] [--skip-one-worker]

A Monte Carlo of Case III (paper's setup, 200 s, measurement noise): noise
seeds 0..999 times --runs/1000 robots, theta times an independent uniform
factor in [0.7, 1.3] per element. The sweep runs once on a LocalCluster of 2
worker processes (wall time, cluster start-up included) and once on 1
worker; the two sets of per-run results must be identical (bit for bit).
The load average is printed beside the figures: the machine is shared.

Target (issue 12): 100,000 runs in under 3 minutes on 2 cores.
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
from unicycle_control.tools.sweep import DEFAULT_BATCH, sweep  # noqa: E402

TARGET_S = 180.0  # 100,000 runs


def load() -> str:
    return " ".join(f"{v:.2f}" for v in os.getloadavg())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=100_000, help="runs (a multiple of 1000; default 100000)")
    parser.add_argument("--batch-size", type=int, default=DEFAULT_BATCH, help=f"runs per task (default {DEFAULT_BATCH})")
    parser.add_argument("--skip-one-worker", action="store_true", help="no 1-worker run (no identity check)")
    args = parser.parse_args(argv)

    base = apply_case(P.all_defaults(), 3, noise=True)
    runs = expand(base, [parse_set("robot_sim.theta*=uniform:0.7:1.3")], range(1000),
                  samples=max(1, args.runs // 1000), sample_seed=0)
    print(f"{len(runs)} Case III runs of {base['robot_sim']['duration']:g} s (noise, theta x U(0.7, 1.3)), "
          f"batches of {args.batch_size}; {os.cpu_count()} cores; load average before: {load()}")
    t0 = time.perf_counter()
    two = sweep(3, runs, workers=2, batch_size=args.batch_size)
    print(f"2 workers: {two.wall_s:.1f} s wall ({two.compute_s:.1f} s computing, {two.batches} batches), "
          f"{len(runs) / two.wall_s:,.0f} runs/s, {1e3 * two.wall_s / len(runs):.3f} ms/run; "
          f"target for 100,000: < {TARGET_S:.0f} s -> {'met' if two.wall_s * 100_000 / len(runs) < TARGET_S else 'NOT met'}; "
          f"load average after: {load()}")
    print(f"   IAE over the runs: mean {two.results['iae'].mean():.4f}, std {two.results['iae'].std():.4f}, "
          f"min {two.results['iae'].min():.4f}, max {two.results['iae'].max():.4f} m s")
    if not args.skip_one_worker:
        one = sweep(3, runs, workers=1, batch_size=args.batch_size)
        same = all(np.array_equal(one.results[k], two.results[k]) for k in two.results)
        print(f"1 worker:  {one.wall_s:.1f} s wall; results identical to 2 workers: {'yes' if same else 'NO'} "
              f"({len(two.results)} outputs x {len(runs)} runs compared bit for bit); load average after: {load()}")
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
