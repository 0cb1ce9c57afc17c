"""Lockstep Case III, 200 s simulated, over the real node processes.

Prints the start-up time (process start to step 0), the run time (step 0 to
the last step, as unicycle-run reports it) and the speed factor, with and
without recording, next to the offline simulation. Target: at least 50x real
time for the run itself (under 4 s wall), process start excluded.

    .venv/bin/python bench/bench_graph.py [--repeat 3]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from bench_startup import run_launcher

ROOT = Path(__file__).resolve().parents[1]


def run_once(record: bool) -> tuple[float, float, float, dict]:
    """(whole command [s], lockstep run [s], start-up [s], summary) of one run.
    unicycle-run reserves a free ROS_DOMAIN_ID and keeps discovery on
    localhost unless they are set (tools/run_graph.py)."""
    with tempfile.TemporaryDirectory() as tmp:
        run = run_launcher(ROOT, ["--bag", str(Path(tmp) / "bag")] if record else ["--no-record"], os.environ.copy(),
                           timeout=600)
    return run["whole"], run["wall"], run["startup"], run["summary"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    from unicycle_control.core.simulation import Experiment, simulate

    t0 = time.perf_counter()
    simulate(Experiment(case=3))
    offline = time.perf_counter() - t0
    print(f"offline simulate(), Case III 200 s: {offline:.3f} s ({200.0 / offline:,.0f}x real time)")
    for record in (False, True):
        runs = [run_once(record) for _ in range(args.repeat)]
        best = min(runs, key=lambda r: r[1])
        total, run, startup, _ = best
        label = "with bag_recorder" if record else "no recording     "
        print(f"graph lockstep {label}: run {run:.2f} s ({200.0 / run:.0f}x real time), "
              f"start-up {startup:.2f} s, whole command {total:.2f} s "
              f"(best of {args.repeat}; runs: {', '.join(f'{r[1]:.2f}' for r in runs)})")
    print("target: run under 4 s (50x real time)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
