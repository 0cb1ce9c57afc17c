"""What the view costs a lockstep run: Case III, 200 s simulated, recorded,
with the view off and on (``unicycle-run --view``), the runs interleaved
(off, on, off, on, ...) so that both see the same load.

Prints, for each, the lockstep run's wall time (step 0 to the last step, as
unicycle-run reports it) and the whole command's, median and best of
``--repeat``, the ratio on / off, the view node's CPU per step and how
many views it still had to make when it was asked to stop (its log's
last line: 0 or a few when it keeps up with the run). The target: the
view adds at most 10 % to the lockstep run; off, it adds nothing (no node
runs).

    .venv/bin/python bench/bench_view.py [--repeat 5] [--nice N] [--param NAME=VALUE ...]

``--param`` sets a view_publisher parameter (e.g. ``lockstep_view_period=0``:
a view of every step).
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import sys
import tempfile
from pathlib import Path

from bench_startup import cpu_between, run_launcher

ROOT = Path(__file__).resolve().parents[1]


def run_once(view: bool, nice: int | None = None, params: list[str] = ()) -> dict:
    """One recorded Case III run: lockstep wall [s], whole command [s], the view's CPU [s] (its whole
    life, start-up included), the CPU [s] of the view and of every process of the run from step 0
    to the last step, the views it made after its stop request, its indexes."""
    with tempfile.TemporaryDirectory(prefix="bench-view-") as tmp:
        args = ["--bag", f"{tmp}/bag", "--log-dir", f"{tmp}/log"] + (["--view"] if view else [])
        values = [f"nice: {nice}"] * (nice is not None) + [p.replace("=", ": ", 1) for p in params]
        if view and values:
            Path(tmp, "view.yaml").write_text("view_publisher:\n  ros__parameters:\n"
                                              + "".join(f"    {v}\n" for v in values))
            args += ["--params", f"{tmp}/view.yaml"]
        run = run_launcher(ROOT, args, os.environ.copy(), timeout=900)
        log = Path(tmp, "log", "view_publisher.log")
        behind = re.findall(r"(\d+) of them after the stop request", log.read_text()) if log.is_file() else []
    last = run["cpu"][-1][1] if run["cpu"] else {}
    cpu = max((cpu.get("view_publisher", 0.0) for _, cpu in run["cpu"]), default=0.0)
    # step 0 to the last step in the samples' (unix) time: the last sample is at the exit, `tail` after the last step
    end = run["cpu"][-1][0] - run["tail"] if run["cpu"] else 0.0
    during = cpu_between(run["cpu"], end - run["wall"], end)
    return {"wall": run["wall"], "whole": run["whole"], "steps": run["steps"], "view_cpu": cpu,
            "view_run_cpu": during.get("view_publisher", 0.0), "run_cpu": sum(during.values()),
            "behind": int(behind[-1]) if behind else None, "iae": run["summary"]["iae"], "processes": sorted(last)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--nice", type=int, help="view_publisher's nice parameter (default: its default)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="a view_publisher parameter (repeatable)")
    args = parser.parse_args()
    start = os.getloadavg()
    runs: dict[bool, list[dict]] = {False: [], True: []}
    for _ in range(args.repeat):
        for view in (False, True):
            runs[view].append(run_once(view, args.nice, args.param))
    load = os.getloadavg()
    for view in (False, True):
        walls = [r["wall"] for r in runs[view]]
        wholes = [r["whole"] for r in runs[view]]
        run_cpu = statistics.median(r["run_cpu"] / r["steps"] for r in runs[view]) * 1e6
        extra = f", every process's CPU from step 0 to the last {run_cpu:.0f} us a step"
        if view:
            per_step = statistics.median(r["view_cpu"] / r["steps"] for r in runs[view]) * 1e6
            in_run = statistics.median(r["view_run_cpu"] / r["steps"] for r in runs[view]) * 1e6
            behind = [r["behind"] for r in runs[view]]
            extra += (f", view_publisher {per_step:.0f} us CPU a step (its start-up included; {in_run:.0f} from step 0"
                      f" to the last), views left at its stop: {behind}")
        print(f"view {'on ' if view else 'off'}: lockstep median {statistics.median(walls):.2f} s, best {min(walls):.2f} s; "
              f"whole command median {statistics.median(wholes):.2f} s{extra} "
              f"(runs: {', '.join(f'{w:.2f}' for w in walls)})")
    ratio = statistics.median(r["wall"] for r in runs[True]) / statistics.median(r["wall"] for r in runs[False])
    best = min(r["wall"] for r in runs[True]) / min(r["wall"] for r in runs[False])
    same = {r["iae"] for r in runs[False] + runs[True]}
    print(f"on / off: lockstep median {ratio:.3f}, best {best:.3f} (target <= 1.10); iae {'equal' if len(same) == 1 else same}")
    print(f"load average (1, 5, 15 min) at the start: {start[0]:.1f} {start[1]:.1f} {start[2]:.1f}, "
          f"at the end: {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}; {os.cpu_count()} cores")
    return 0


if __name__ == "__main__":
    sys.exit(main())
