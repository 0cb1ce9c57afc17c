"""Benchmark of paths from waypoints (not a test: it prints, it never fails).

    .venv/bin/python bench/bench_paths.py [--tolerance M] [--margin M] [--physics]

For each example under config/paths/ (untimed points, corners cut by at
most ``--tolerance``, timed by toppra within ``--margin`` x the Pioneer
3-DX's limits, as ``reference_trajectory`` and ``unicycle-sim --waypoints``
do):

1. the timing: duration, the minimum time the limits allow (the same curve
   timed with margin 1) and their ratio, toppra's time (after its import);
2. the largest fraction of each limit the published reference asks for,
   sampled every period (0.1 s): on h's path (|h'|, theta', |h'|', theta'')
   and for the base that follows h exactly (u, w, u', w'; see
   core.path.feasibility.limit_usage), and the same for a plain forward-backward pass
   (the alternative to toppra, see core/path/timing.py);
3. closed loop offline (the lockstep graph computes the same, see
   test_graph): Cases I, II, III (published gains, no noise; Case III's
   adaptation starts at the default 100 s, after these paths end, so it is
   the compensator with theta_hat0 = theta / 1.5; a second row adapts from
   0 s) and with ``--physics`` the
   kinematic controller on the MuJoCo base (preset light): steps whose
   command a limiter with the robot's limits would change (core.limits.
   limit_command, from the previous command), the mean distance error from
   10 s to the end of the path, its largest value, and the error 5 s after
   the end.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from unicycle_control import params as P  # noqa: E402
from unicycle_control.core.limits import limit_command  # noqa: E402
from unicycle_control.core.limits import Limits  # noqa: E402
from unicycle_control.core.path.curve import curvature, round_corners  # noqa: E402
from unicycle_control.core.path.feasibility import limit_usage  # noqa: E402
from unicycle_control.core.path.timing import CurveTiming, PathSettings, time_curve  # noqa: E402
from unicycle_control.core.path.waypoints import GRID_STEP, read_waypoints  # noqa: E402
from unicycle_control.core.simulation import Experiment, simulate  # noqa: E402
from unicycle_control.tools.options import apply_case  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ("warehouse_loop.csv", "lawn_mower.yaml", "hairpin.csv", "hairpin_sharp.csv")
SETTLE = 10.0  # [s] the mean error is taken from here to the end of the path
AFTER = 5.0  # [s] simulated beyond the end of the path
PERIOD = 0.1  # [s]
A = 0.2  # [m] the Pioneer's offset of h
H_KEYS = ("u_max", "w_max", "du_max", "dw_max")
BASE_KEYS = tuple("base_" + k for k in H_KEYS)


def forward_backward(curve, limits: Limits, margin: float) -> CurveTiming:
    """Speed caps min(m u_max, m w_max / |kappa|), then |v'| <= m du_max forwards and backwards."""
    n = int(math.ceil(curve.length / GRID_STEP))
    s = np.linspace(curve.s0, curve.s1, n + 1)
    _, kappa, _ = curvature(curve, s)
    v2 = np.minimum(margin * limits.u_max, margin * limits.w_max / np.maximum(np.abs(kappa), 1e-9)) ** 2
    v2[0] = v2[-1] = 0.0
    ds, acc = np.diff(s), margin * limits.du_max
    for i in range(n):
        v2[i + 1] = min(v2[i + 1], v2[i] + 2.0 * acc * ds[i])
    for i in range(n - 1, -1, -1):
        v2[i] = min(v2[i], v2[i + 1] + 2.0 * acc * ds[i])
    sd = np.sqrt(v2)
    dt = 2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-12)
    return CurveTiming(curve, s, np.concatenate([[0.0], np.cumsum(dt)]), sd, np.diff(sd) / dt)


def usage(path, limits: Limits) -> dict[str, float]:
    t = np.arange(0.0, path.duration + PERIOD, PERIOD)
    ref = np.array([path.sample(x) for x in t])
    return limit_usage(t, *ref[:, 2:].T, limits, 0.2)


def clipped_fraction(series, limits: Limits) -> float:
    """Fraction of steps whose command (u_ref, w_ref) a limiter would change."""
    u, w = series["u_ref"], series["w_ref"]
    prev, hits = (0.0, 0.0), 0
    for k in range(len(u)):
        out = limit_command(limits, float(u[k]), float(w[k]), prev[0], prev[1], PERIOD)
        hits += bool(out.bound)
        prev = (out.u, out.w)
    return hits / len(u)


def closed_loop(file: Path, case: int, duration: float, *, tolerance: float, margin: float, physics: bool,
                adapt_start: float | None = None) -> dict:
    params = apply_case(P.all_defaults(), case, duration=duration, plant="physics" if physics else None,
                        physics_preset="light" if physics else None)
    params["dynamic_compensator"]["theta_source"] = "paper"  # theta / 1.5 on the physics plant too (its docstring)
    if adapt_start is not None:
        params["dynamic_compensator"]["adapt_start"] = adapt_start
    params["reference_trajectory"].update(trajectory="waypoints", waypoints=str(file), corner_tolerance=tolerance,
                                          limit_margin=margin)
    s = simulate(Experiment.from_params(case, params)).series
    end = duration - AFTER
    window = (s["t"] >= SETTLE) & (s["t"] <= end)
    return {"clip": clipped_fraction(s, Limits()), "d_mean": float(s["d"][window].mean()),
            "d_max": float(s["d"][window].max()), "d_end": float(s["d"][-1])}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tolerance", type=float, default=P.spec("reference_trajectory", "corner_tolerance").default)
    parser.add_argument("--margin", type=float, default=P.spec("reference_trajectory", "limit_margin").default)
    parser.add_argument("--physics", action="store_true", help="also the kinematic controller on the MuJoCo base")
    args = parser.parse_args()
    limits = Limits()
    print(f"corner tolerance {args.tolerance} m, limit margin {args.margin}, limits {limits}")
    print("\n| path | length [m] | T [s] | T_min [s] | T / T_min | toppra [s] | h: u w du dw (max / limit) "
          "| base: u w du dw | forward-backward: T [s], dw |")
    print("|---|---|---|---|---|---|---|---|---|")
    timed = {}
    time_curve(round_corners(np.array([[0.0, 0.0], [1.0, 0.0]]), args.tolerance), PathSettings(limits))  # imports toppra
    for name in EXAMPLES:
        file = ROOT / "config" / "paths" / name
        _, xy = read_waypoints(file)
        curve = round_corners(xy, args.tolerance)
        start = time.perf_counter()
        path = time_curve(curve, PathSettings(limits, args.margin, args.tolerance, A))
        took = time.perf_counter() - start
        fastest = time_curve(curve, PathSettings(limits, 1.0, args.tolerance, A)).duration
        u = usage(path, limits)
        fb = forward_backward(curve, limits, args.margin)
        fbu = usage(fb, limits)
        timed[name] = path.duration
        print(f"| {name} | {curve.length:.2f} | {path.duration:.1f} | {fastest:.1f} | {path.duration / fastest:.3f} "
              f"| {took:.2f} | {' '.join(f'{u[k]:.2f}' for k in H_KEYS)} "
              f"| {' '.join(f'{u[b]:.2f}' for b in BASE_KEYS)} | {fb.duration:.1f}, {fbu['dw_max']:.2f} |")
    rows = [(1, False, None), (2, False, None), (3, False, None), (3, False, 0.0)] + ([(2, True, None)] if args.physics else [])
    print("\n| path | run | commands limited | mean d, 10 s to end [cm] | max d [cm] | d 5 s after the end [cm] |")
    print("|---|---|---|---|---|---|")
    for name in EXAMPLES:
        file = ROOT / "config" / "paths" / name
        duration = round(timed[name] + AFTER, 1)
        for case, physics, adapt_start in rows:
            r = closed_loop(file, case, duration, tolerance=args.tolerance, margin=args.margin, physics=physics,
                            adapt_start=adapt_start)
            run = "kinematic controller, physics (light)" if physics else f"Case {'I' * case if case < 3 else 'III'}"
            run += ", adaptation from 0 s" if adapt_start == 0.0 else ""
            print(f"| {name} | {run} | {100 * r['clip']:.1f} % | {100 * r['d_mean']:.2f} | {100 * r['d_max']:.1f} "
                  f"| {100 * r['d_end']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
