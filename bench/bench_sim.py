"""Benchmark of the offline simulation (not a test: it prints, it never fails).

    .venv/bin/python bench/bench_sim.py [--repeat 5] [--runs 1000 10000]

Measures, side by side in one process, the paper's Case III (200 s
simulated, adaptation from 100 s, the facts-sheet setup) with
:func:`simulate` (one run, floats) and with :func:`simulate_batch` (the same
loop over numpy arrays of N runs, one noise seed each). Each figure is the
best of ``--repeat`` timings (wall clock, ``time.perf_counter``), the usual
way to take the noise of other processes out of a timing; the process CPU
time of the same best run is printed too (with other jobs on the cores,
wall time punishes the long batch more than the short single run; CPU
time does not). The batch is timed once at 10,000 runs (about ten
seconds a timing), best of ``--repeat`` below.

Targets: one run at least 4000x real time (200 s in under
0.05 s); the batch's per-run cost reported at 1,000 and 10,000 runs, at
10,000 runs at most 1/30 of one single run's time.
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

from unicycle_control.core.noise import MeasurementNoiseBatch  # noqa: E402
from unicycle_control.core.simulation import Experiment, simulate, simulate_batch  # noqa: E402

TARGET_SPEEDUP = 4000.0  # simulated seconds per wall second, one run
TARGET_PER_RUN = 1.0 / 30.0  # batch per-run time / one run's time, at 10,000 runs
TARGET_RUNS = 10_000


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
    parser.add_argument("--repeat", type=int, default=5, help="timings per figure; the best is reported (default 5)")
    parser.add_argument("--runs", type=int, nargs="+", default=[1000, TARGET_RUNS], help="batch sizes (default 1000 10000)")
    args = parser.parse_args(argv)

    exp = Experiment(case=3)  # facts sheet: 200 s, sinatan, no noise, substeps 1
    print(f"python {platform.python_version()}, numpy {__import__('numpy').__version__}, "
          f"{os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}")
    print(f"Case III, {exp.duration:g} s simulated, period {exp.period:g} s ({exp.steps} steps), best of {args.repeat}")
    for substeps in (exp.substeps, 2):
        e = replace(exp, substeps=substeps)
        simulate(e)  # warm-up (imports, caches)
        wall, cpu = best_of(args.repeat, lambda: simulate(e))
        speed = e.duration / wall
        note = (f"{'meets' if speed >= TARGET_SPEEDUP else 'misses'} the {TARGET_SPEEDUP:.0f}x target"
                if substeps == exp.substeps else "for information")
        print(f"  simulate, substeps={substeps}: {wall * 1e3:7.1f} ms wall ({cpu * 1e3:.1f} ms cpu), "
              f"{speed:8.0f}x real time ({note})")
    noisy = replace(exp, noise=True)
    simulate_batch(noisy, seeds=range(10))  # warm-up
    for runs in args.runs:
        seeds = list(range(runs))
        one, one_cpu = best_of(args.repeat, lambda: simulate(noisy))  # side by side with the batch
        repeat = 1 if runs >= TARGET_RUNS else args.repeat
        wall, cpu = best_of(repeat, lambda: simulate_batch(noisy, seeds=seeds))
        per_run, per_run_cpu = wall / runs / one, cpu / runs / one_cpu
        verdict = ""
        if runs == TARGET_RUNS:
            verdict = (f" (wall {'meets' if per_run <= TARGET_PER_RUN else 'misses'}, cpu "
                       f"{'meets' if per_run_cpu <= TARGET_PER_RUN else 'misses'} the <= 1/{1 / TARGET_PER_RUN:.0f} target)")
        print(f"  simulate_batch, {runs} noise seeds: {wall:6.3f} s wall ({cpu:.3f} s cpu), "
              f"{wall / runs * 1e3:.3f} ms per run = 1/{1 / per_run:.1f} of one run with noise in wall time, "
              f"1/{1 / per_run_cpu:.1f} in cpu time (one run: {one * 1e3:.1f} ms wall, {one_cpu * 1e3:.1f} ms cpu){verdict}")

        def noise_only():
            blocks = MeasurementNoiseBatch(seeds, noisy.noise_std_xy, noisy.noise_std_uw)
            for _ in range(noisy.steps):
                blocks.draw()

        wall_noise, _ = best_of(1, noise_only)
        print(f"    of which drawing the runs' noise (the normals MeasurementNoise draws): {wall_noise:.3f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
