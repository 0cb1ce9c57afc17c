"""The lockstep nodes in one process against one process per node, side by side.

``unicycle-run --case 3 --no-record`` as it runs (the four nodes of the step
chain, each its own rclpy node on its own topics, in one process forked from
the launcher, on one context and one executor: tools/one_process.py), next
to the same run with a process per node (each node forked from the launcher
on its own, as unicycle-run ran them before, and as real time runs them
exec'd). Everything else is unicycle-run's own: the monitor, the gates, the
end of the run, the stop and the summary. ``--executor single`` runs every
node on rclpy's SingleThreadedExecutor instead of the EventsExecutor.

Per run: the lockstep's wall time and real-time factor (as unicycle-run
prints them), the start-up, the whole run, the CPU time of all the run's
processes (the launcher's and its children's) and the IAE (equal in both: the
same messages). Medians of ``--repeat`` interleaved runs, each in a fresh
interpreter (as unicycle-run forks its nodes: before any DDS participant
exists in the process); the load average
is printed with the figures.

    .venv/bin/python bench/bench_one_process.py --repeat 3
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def one_run(one_process: bool, env: dict[str, str]) -> dict:
    """One Case III lockstep run without a bag, through unicycle-run's own phases."""
    from unicycle_control.tools import run_graph as RG
    from unicycle_control.tools.options import load_experiment
    from unicycle_control.tools.processes import StopSignals

    def start_per_node(run) -> None:
        """Every node forked on its own (the chain's too), as before the chain shared a process."""
        import gc
        import importlib

        for spec in run.specs:
            importlib.import_module(f"unicycle_control.nodes.{spec.executable}")
        RG.load_type_supports()
        gc.freeze()
        for spec in run.specs:
            RG.start_node(run, spec, fork=True)
        gc.unfreeze()

    with tempfile.TemporaryDirectory(prefix="bench-one-") as tmp:
        t0 = time.perf_counter()
        parser = RG.build_parser()
        params, _ = load_experiment(parser, parser.parse_args(["--case", "3", "--no-record"]))
        run = RG.setup(3, params, Path(tmp), dict(env), realtime=False, bag=None, signals=StopSignals())
        saved, wait_for_end = RG.start_lockstep_nodes, RG.wait_for_end
        marks: dict[str, float] = {}

        def timed_wait_for_end(run, monitor) -> None:
            wait_for_end(run, monitor)
            marks["end"] = time.monotonic()  # (the print of the last step, and the reference's last message)

        if not one_process:
            RG.start_lockstep_nodes = start_per_node
        RG.wait_for_end = timed_wait_for_end
        try:
            status, monitor = RG.run_graph(run)
            summary = run.summary
            if status == 0:
                RG.last_foreign_check(run, monitor)
        finally:
            RG.start_lockstep_nodes, RG.wait_for_end = saved, wait_for_end
        whole = time.perf_counter() - t0
        if status != 0 or not isinstance(summary, dict):
            raise SystemExit(f"run failed ({status}); logs in {tmp}")
        wall = marks["end"] - run.t_start
        startup = run.t_start - run.t_launch
        return {"wall": wall, "rtf": run.steps * run.period / wall, "startup": startup, "whole": whole,
                "iae": summary["iae"]}


def run_in_fresh_process(one_process: bool, env: dict[str, str]) -> dict:
    """:func:`one_run` in a fresh interpreter: unicycle-run forks its nodes
    before any DDS participant exists in the process, which a second run in
    this one would not give."""
    import json

    proc = subprocess.run([sys.executable, __file__, "--one-run", str(int(one_process))],
                          env=dict(env, PYTHONPATH=str(ROOT)), capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise SystemExit(f"run failed: {proc.stderr.strip()[-800:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> int:
    if sys.argv[1:2] == ["--one-run"]:
        import json

        import resource

        result = one_run(sys.argv[2] == "1", dict(os.environ))
        result["cpu"] = sum(r.ru_utime + r.ru_stime for r in (resource.getrusage(resource.RUSAGE_SELF),
                                                                 resource.getrusage(resource.RUSAGE_CHILDREN)))
        print(json.dumps(result))
        sys.stdout.flush()
        os._exit(0)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--executor", choices=("events", "single"), default="events")
    args = parser.parse_args()
    from unicycle_control.tools.isolation import reserved_domain, ros_environment

    env = ros_environment()
    if args.executor == "single":
        env["UNICYCLE_EXECUTOR"] = "single"  # nodes/common.make_executor
    load0 = os.getloadavg()[0]
    results: dict[str, list[dict]] = {"a process per node": [], "one process": []}
    with reserved_domain(env):
        for i in range(args.repeat):
            for label, one in (("a process per node", False), ("one process", True)):
                results[label].append(run_in_fresh_process(one, env))
            print(f"run {i + 1}/{args.repeat} done (load average {os.getloadavg()[0]:.1f})", file=sys.stderr)
    print(f"load average {load0:.1f} at the start, {os.getloadavg()[0]:.1f} at the end ({os.cpu_count()} cores); "
          f"the {args.executor} executor")
    for label, runs in results.items():
        med = {k: statistics.median(r[k] for r in runs) for k in ("wall", "rtf", "startup", "whole", "cpu")}
        print(f"  {label:20} lockstep {med['wall']:5.2f} s ({med['rtf']:4.0f}x real time), start-up "
              f"{med['startup']:4.2f} s, whole run {med['whole']:5.2f} s, CPU of all its processes "
              f"{med['cpu']:5.2f} s; iae {runs[0]['iae']:.4f}; "
              "runs x " + ", ".join(f"{r['rtf']:.0f}" for r in runs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
