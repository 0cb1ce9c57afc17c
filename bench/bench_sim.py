"""Benchmark of the offline simulation (not a test: it prints, it never fails).

    .venv/bin/python bench/bench_sim.py [--repeat 7] [--runs 1000]

Measures the paper's Case III (200 s simulated, adaptation from 100 s, the
facts-sheet setup) with :func:`simulate` at the default substeps and at
substeps=2, and the batch entry point :func:`simulate_batch` over ``--runs``
noise seeds. Each figure is the best of ``--repeat`` timings (wall clock,
``time.perf_counter``), the usual way to take the noise of other processes
out of a timing; the process CPU time of the same best run is printed too.

Targets (issue 2): one run at least 4000x real time (200 s in under 0.05 s);
1000 batched runs in less than 20x the time of one run.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from unicycle_control.core.simulation import Experiment, _NoiseBlocks, simulate, simulate_batch  # noqa: E402

TARGET_SPEEDUP = 4000.0  # simulated seconds per wall second, one run
TARGET_BATCH_RATIO = 20.0  # 1000 batched runs / one run


def best_of(repeat: int, fn) -> tuple[float, float]:
    """(wall, cpu) seconds of the fastest of ``repeat`` calls of ``fn``."""
    best = (float("inf"), float("inf"))
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        fn()
        w1, c1 = time.perf_counter(), time.process_time()
        if w1 - w0 < best[0]:
            best = (w1 - w0, c1 - c0)
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=7, help="timings per figure; the best is reported (default 7)")
    parser.add_argument("--runs", type=int, default=1000, help="runs in the batch (default 1000)")
    args = parser.parse_args(argv)

    exp = Experiment(case=3)  # facts sheet: 200 s, sinatan, no noise, substeps 1
    print(f"python {platform.python_version()}, numpy {__import__('numpy').__version__}, "
          f"{os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}")
    print(f"Case III, {exp.duration:g} s simulated, period {exp.period:g} s ({exp.steps} steps), best of {args.repeat}")
    one = None
    for substeps in (exp.substeps, 2):
        e = replace(exp, substeps=substeps)
        simulate(e)  # warm-up (imports, caches)
        wall, cpu = best_of(args.repeat, lambda: simulate(e))
        speed = e.duration / wall
        if one is None:  # the target is for the default substeps
            one = wall
            note = f"{'meets' if speed >= TARGET_SPEEDUP else 'misses'} the {TARGET_SPEEDUP:.0f}x target"
        else:
            note = "for information"
        print(f"  simulate, substeps={substeps}: {wall * 1e3:7.1f} ms wall ({cpu * 1e3:.1f} ms cpu), "
              f"{speed:8.0f}x real time ({note})")
    noisy = replace(exp, noise=True)
    wall_noisy, cpu_noisy = best_of(args.repeat, lambda: simulate(noisy))
    print(f"  simulate with noise (seed 0):  {wall_noisy * 1e3:7.1f} ms wall ({cpu_noisy * 1e3:.1f} ms cpu)")
    seeds = list(range(args.runs))
    simulate_batch(noisy, seeds=seeds[:10])  # warm-up
    wall, cpu = best_of(args.repeat, lambda: simulate_batch(noisy, seeds=seeds))
    ratio = wall / wall_noisy
    verdict = "meets" if ratio < TARGET_BATCH_RATIO else "misses"
    print(f"  simulate_batch, {args.runs} noise seeds: {wall:6.3f} s wall ({cpu:.3f} s cpu), "
          f"{wall / args.runs * 1e3:.2f} ms per run")
    print(f"    = {ratio:.1f}x one run with noise, wall ({verdict} the < {TARGET_BATCH_RATIO:.0f}x target); "
          f"{cpu / cpu_noisy:.1f}x in cpu time; {wall / one:.1f}x the noise-free run")

    def noise_only():
        blocks = _NoiseBlocks(seeds, noisy, noisy.steps)
        for k in range(noisy.steps):
            blocks.row(k)

    wall_noise, _ = best_of(max(1, args.repeat // 2), noise_only)
    print(f"    of which drawing the {args.runs} runs' noise (the normals MeasurementNoise draws): "
          f"{wall_noise:.3f} s = {wall_noise / wall_noisy:.1f}x one run")
    return 0


if __name__ == "__main__":
    sys.exit(main())
