"""What the physics leaves to compensate on the family's bases (analysis, not the owner's flow; it prints, never fails).

    .venv/bin/python bench/bench_family.py --out family.jsonl            # first: the owner's flow per base
    .venv/bin/python bench/bench_family_bounds.py family.jsonl [--last 20] [--seeds 3]

Two figures against bench_family's "kinematic controller alone" per base:

1. The floor: the kinematic controller alone on an ideal base (the kinematic
   plant of Case I: velocity = command, no lag, rate limits out of reach),
   on bench_family's figure eights with noise, over ``--seeds`` noise seeds.
   A perfect compensator makes a base no better than that.
2. The lag known: on the bases up to seed ``--last`` whose fit holds both
   lags at T/10 (unresolved), the compensator held (fixed) at theta =
   (tau_s, tau_s, 0, 1, 0, 1), tau_s the base's design servo time constant
   J / kp, with the recommended measurement_delay. This uses the base's
   truth, which an owner does not have: it says what the fit misses, not
   what the rule could do.
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_family as B  # noqa: E402  (its ROOT on sys.path too)


def floor(seeds: int) -> dict[float, float]:
    """{figure eight radius: mean error [m]} of the kinematic controller alone on an ideal base."""
    from unicycle_control import params as P
    from unicycle_control.core.simulation import Experiment, simulate
    from unicycle_control.tools.options import apply_case

    out = {}
    for r, w in B.FIGURE_EIGHTS:
        errors = []
        for seed in range(seeds):
            p = apply_case(P.all_defaults(), 1, plant="model", noise=True, seed=seed, duration=B.RUN)
            p["reference_trajectory"].update({"radius": r, "omega": w})
            p["robot_sim"].update(du_max=100.0, dw_max=100.0)
            errors.append(B._error(simulate(Experiment.from_params(1, p))))
        out[r] = float(np.mean(errors))
        print(f"ideal base, r {r:g} m W {w:g} rad/s: {100 * out[r]:.2f} cm "
              f"({100 * min(errors):.2f}-{100 * max(errors):.2f} over {seeds} seeds)", flush=True)
    return out


def lag_known(res: dict) -> float:
    """The worse of the two figure eights' compensated / alone with the design servo lag as theta."""
    from unicycle_control.core.physics_family import sample
    from unicycle_control.core.simulation import simulate

    physics, design = sample(res["seed"])
    tau = design["servo_tau"]
    delay = res["fits"]["delay"]["params"]["measurement_delay"]
    ratios = []
    for run, (r, w) in zip(res["runs"], B.FIGURE_EIGHTS):
        theta = [tau, tau, 0.0, 1.0, 0.0, 1.0]
        exp = B._experiment(3, physics, res["seed"], B.RUN, {"radius": r, "omega": w}, theta)[0]
        exp = replace(exp, compensate=True, adapt=False, measurement_delay=delay)
        ratios.append(B._error(simulate(exp)) / run["alone"])
    return max(ratios)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("results", help="the JSON lines bench_family.py --out wrote")
    parser.add_argument("--last", type=int, default=20, help="the lag known on bases up to this seed (default 20)")
    parser.add_argument("--seeds", type=int, default=3, help="noise seeds of the ideal base (default 3)")
    args = parser.parse_args(argv)
    results = [json.loads(x) for x in Path(args.results).read_text().splitlines() if x.strip()]
    ok = sorted((r for r in results if "runs" in r), key=lambda r: r["seed"])
    ideal = floor(args.seeds)
    best = [max(ideal[run["r"]] / run["alone"] for run in r["runs"]) for r in ok]
    print(f"ideal base / alone (the worse figure eight): median {np.median(best):.2f}x, "
          f"range {min(best):.2f}x-{max(best):.2f}x over {len(ok)} bases", flush=True)
    fast = [r for r in ok if r["seed"] <= args.last and r["fits"]["delay"]["theta_std"][0] is None
            and r["fits"]["delay"]["theta_std"][1] is None]
    known = []
    for r in fast:
        known.append(lag_known(r))
        print(f"base {r['seed']:3d}: servo {1000 * r['design']['servo_tau']:.0f} ms, from its fit "
              f"{r['worst_ratio']:.2f}x, with the design lag {known[-1]:.2f}x", flush=True)
    if known:
        fits = np.median([r["worst_ratio"] for r in fast])
        print(f"lag known on {len(fast)} bases with both lags unresolved: median {np.median(known):.2f}x "
              f"({min(known):.2f}x-{max(known):.2f}x), from their fits {fits:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
