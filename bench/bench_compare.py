"""The laws compared on every plant: the cells of docs/comparison.md (not a test: it prints, it never fails).

    .venv/bin/python bench/bench_compare.py                  # print the figures docs/comparison.md holds
    nice -n 19 .venv/bin/python bench/bench_compare.py --run --workers 1
    nice -n 19 .venv/bin/python bench/bench_compare.py --run --plants heavy --physics-references figure_eight,hairpin \\
        --why "the CPU time ..."                             # a documented cut of the physics grid, in steps

``--run``: the grid of ``unicycle-compare`` (tools/compare.py: laws x
plants x references x gains x compensator, noise seeds ``--seeds``), the
physics plants on ``--physics-references`` (default: every reference), the
tuned gains from docs/figures/comparison_tuned/LAW.yaml (``unicycle-tune
--law LAW``, the same budget for every law: the page says which). A cell
already in docs/figures/comparison.json with the same seeds, settle, tuned
gains and identified compensator is kept, after seed 0 of one kept cell per
plant is recomputed and found equal to 1e-9 (else the script stops:
``--fresh`` runs every cell again); the others run on Dask (``--workers``,
one by default: the machine is shared). The run's provenance (date, host,
CPUs, load average, commit, the workers' CPU seconds, the cells it ran) is
stored with the numbers and printed on the page; then the page and its
figures are written (docs/comparison.md, docs/figures/comparison_*.png).

Without ``--run``: the figures of the page, from its numbers.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

DOCS = ROOT / "docs"
DATA = DOCS / "figures" / "comparison.json"
TUNED = DOCS / "figures" / "comparison_tuned"


def commit() -> str:
    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "--untracked-files=no", "--",
                                "unicycle_control", "config"], capture_output=True, text=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return head + (" with changes to the code" if dirty else "")


def cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def tuned_files(laws) -> tuple[dict, dict]:
    """({law: gains}, {law: the file's first comment line}) of the tuned parameters files."""
    from unicycle_control import params as P
    from unicycle_control.tools.compare import tuned_gains

    tuned, tuned_from = {}, {}
    for law in laws:
        path = TUNED / f"{law}.yaml"
        tuned[law] = tuned_gains(law, P.load_params_file(path))
        tuned_from[law] = next(line.lstrip("# ").strip() for line in path.read_text().splitlines()
                               if line.startswith("#"))
    return tuned, tuned_from


def kept(old: dict, grid, tuned: dict, identified: dict, seeds, settle: float) -> dict:
    """The cells of ``old`` that this run would compute the same (module docstring)."""
    if not old or old["seeds"] != list(seeds) or old["settle"] != settle:
        return {}
    same_tuned = {law for law, g in tuned.items() if old.get("tuned", {}).get(law) == g}
    same_base = {p for p, c in identified.items() if old.get("identified", {}).get(p) == c}
    out = {}
    for key, figures in old["cells"].items():
        law, plant, _, gains, comp = key.split("/")
        if gains == "tuned" and law not in same_tuned:
            continue
        if plant != "model" and comp == "on" and plant not in same_base:
            continue
        out[key] = figures
    return out


def check_kept(cells: dict, tuned: dict, identified: dict, seeds, settle: float) -> list[str]:
    """Seed 0 of one kept cell per plant recomputed; the keys that differ from the stored numbers."""
    from unicycle_control.core.simulation import Experiment
    from unicycle_control.tools import compare

    bad, seen = [], set()
    for key, figures in cells.items():
        cell = compare.Cell(*key.split("/"))
        if cell.plant in seen:
            continue
        seen.add(cell.plant)
        got = compare.run_figures(Experiment.from_params(3, compare.cell_params(cell, seeds[0], tuned, identified)),
                                  settle)
        if any(not np.isclose(v, figures[k][0], rtol=1e-9, atol=1e-12) for k, v in got.items()):
            bad.append(key)
    return bad


def run(args) -> int:
    from unicycle_control.core.laws import LAWS
    from unicycle_control.tools import compare
    from unicycle_control.tools.cluster import open_client
    from unicycle_control.tools.compare_page import load, plot, render, save
    from unicycle_control.tools.plan import parse_seeds

    seeds = parse_seeds(args.seeds)
    physics_refs = None if args.physics_references == "all" else \
        compare.choices(args.physics_references, tuple(compare.REFERENCES), "--physics-references")
    plants = compare.choices(args.plants, compare.PLANTS, "--plants")
    grid = compare.cells(LAWS, plants, tuple(compare.REFERENCES), compare.GAINS_SETS, compare.COMPENSATOR,
                         physics_refs)
    tuned, tuned_from = tuned_files(LAWS)
    started, wall = time.process_time(), time.perf_counter()
    identified = {p: compare.identify_base(p) for p in compare.PLANTS if p != "model"}
    old = {} if args.fresh or not DATA.is_file() else load(DATA)
    keep = kept(old, grid, tuned, identified, seeds, args.settle)
    bad = check_kept(keep, tuned, identified, seeds, args.settle)
    if bad:
        print(f"kept cells that the code no longer computes the same: {', '.join(bad)}; run with --fresh",
              file=sys.stderr)
        return 1
    todo = [c for c in grid if c.key not in keep]
    print(f"python {platform.python_version()}, {os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}; "
          f"{len(grid)} cells of the grid, {len(keep)} kept, {len(todo)} to run x {len(seeds)} seeds on "
          f"{args.workers} worker(s)", flush=True)
    import psutil

    with open_client(None, workers=args.workers) as client:
        pids = list(client.run(os.getpid).values())
        before = sum(sum(psutil.Process(p).cpu_times()[:2]) for p in pids)
        results = compare.compare(todo, seeds, tuned=tuned, identified=identified, settle=args.settle,
                                  client=client, progress=sys.stderr.isatty()) if todo else {}
        worker_cpu = sum(sum(psutil.Process(p).cpu_times()[:2]) for p in pids) - before
    cells = {**{k: v for k, v in old.get("cells", {}).items() if k in keep},
             **{key: {k: v.tolist() for k, v in figures.items()} for key, figures in results.items()}}
    physics_runs = sum(1 for c in todo if c.plant != "model") * len(seeds)
    record = {"command": "bench/bench_compare.py --run"
                         + ("" if args.plants == ",".join(compare.PLANTS) else f" --plants {args.plants}")
                         + ("" if physics_refs is None else f" --physics-references {args.physics_references}")
                         + ("" if args.seeds == "0:10" else f" --seeds {args.seeds}"),
              "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
              "host": f"{platform.node()}, {os.cpu_count()} x {cpu_name()}",
              "load": round(os.getloadavg()[0], 2), "commit": commit(),
              "cpu_seconds": round(worker_cpu + time.process_time() - started, 1),
              "wall_seconds": round(time.perf_counter() - wall, 1),
              "cells_run": len(todo), "runs": len(todo) * len(seeds), "physics_runs": physics_runs,
              "physics_references": physics_refs, "why": args.why}
    data = {"seeds": list(seeds), "settle": args.settle, "tuned": tuned, "tuned_from": tuned_from,
            "identified": identified, "commands": old.get("commands", []) if keep else [],
            "bench": [*(old.get("bench", []) if keep else []), record], "cells": cells}
    data = save(data, DATA)
    (DOCS / "comparison.md").write_text(render(data))
    plot(data, DOCS)
    print(f"ran {record['runs']} runs ({physics_runs} on physics) in {record['cpu_seconds']:.0f} s of CPU, "
          f"{record['wall_seconds']:.0f} s wall; wrote {DOCS / 'comparison.md'}", flush=True)
    show(data)
    return 0


def show(data: dict) -> None:
    """The page's figures: per plant and reference, each cell's means, then the verdicts."""
    from unicycle_control.tools.compare_page import figures_text

    print(figures_text(data))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--run", action="store_true", help="run the grid's missing cells and write the page")
    parser.add_argument("--plants", default="model,light,heavy,slow_servo",
                        help="the plants whose missing cells run (default all; the others' cells are kept)")
    parser.add_argument("--physics-references", default="all", metavar="LIST",
                        help="the references on the physics plants (default all)")
    parser.add_argument("--why", default="", help="with a cut: why, in a sentence the page prints")
    parser.add_argument("--seeds", default="0:10", help="noise seeds A:B (default 0:10)")
    parser.add_argument("--settle", type=float, default=0.1, help="start-up left out, share (default 0.1)")
    parser.add_argument("--fresh", action="store_true", help="run every cell, keep none")
    parser.add_argument("--workers", type=int, default=1, help="Dask LocalCluster worker processes (default 1)")
    args = parser.parse_args(argv)
    if args.run:
        return run(args)
    from unicycle_control.tools.compare_page import load

    show(load(DATA))
    return 0


if __name__ == "__main__":
    sys.exit(main())
