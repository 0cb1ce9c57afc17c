"""Benchmark of the MuJoCo physics plant (not a test: it prints, it never fails).

    .venv/bin/python bench/bench_physics.py [--noise] [--seed N]

1. Speed: physics steps per second of the plant alone (1 kHz physics, wheel
   servos, odometry) and the real-time factor of a 60 s closed-loop run
   (Case II offline), best of 3 timings.
2. Each preset's wheel servo: the 63 % rise time of u after a 0.1 m/s step
   and of w after a 0.3 rad/s step (true velocities), and the overshoot.
3. Tracking on the physics plant, offline lockstep (``unicycle-sim --plant
   physics``): mean distance error after 20 s of 60 s figure eights (r = 0.5
   m, W = 0.2 rad/s and the default r = 1, W = 0.25), the kinematic
   controller alone (Case II config) and with the adaptive compensator (Case
   III, theta_hat0 default = Pioneer theta / 1.5, adapt_start 0), for each
   preset: the paper's Case II/III comparison on the package's own physics plant.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from unicycle_control import params as P  # noqa: E402
from unicycle_control.core.model import PlantState, RobotParams  # noqa: E402
from unicycle_control.core.physics import PRESETS, PhysicsPlant  # noqa: E402
from unicycle_control.core.simulation import Experiment, simulate  # noqa: E402
from unicycle_control.tools.options import apply_case  # noqa: E402

FIGURE_EIGHTS = ((0.5, 0.2), (1.0, 0.25))  # (r [m], W [rad/s])
SETTLE = 20.0  # [s] the mean distance error is taken after this


def experiment(case: int, preset: str, radius: float, omega: float, *, noise: bool, seed: int,
               duration: float = 60.0, theta_hat0=None) -> Experiment:
    """Case II/III on the physics preset, figure eight (r, W), adaptation from 0 s."""
    params = apply_case(P.all_defaults(), case, plant="physics", physics_preset=preset, noise=noise, seed=seed,
                        duration=duration)
    params["reference_trajectory"].update(radius=radius, omega=omega)
    params["dynamic_compensator"]["adapt_start"] = 0.0
    # Started from the paper's estimate (the table's default; apply_case leaves the physics plant's compensator
    # without one) or from the identified theta.
    params["dynamic_compensator"]["theta_source"] = "paper" if theta_hat0 is None else "identified"
    if theta_hat0 is not None:
        params["dynamic_compensator"]["theta_hat0"] = list(theta_hat0)
    return Experiment.from_params(case, params)


def mean_error_after(result, start: float = SETTLE) -> float:
    """Mean of the distance error d [m] over t >= start."""
    t, d = result.series["t"], result.series["d"]
    return float(np.mean(d[t >= start]))


def rise(values: list[float], target: float, dt: float) -> tuple[float, float]:
    """(63 % rise time [s], overshoot [%]) of a step response sampled every dt."""
    t63 = next((i + 1) * dt for i, v in enumerate(values) if v >= 0.632 * target)
    return t63, 100.0 * (max(values) / target - 1.0)


def servo_figures(name: str) -> str:
    out = []
    for u, w in ((0.1, 0.0), (0.0, 0.3)):
        plant = PhysicsPlant(RobotParams(), PlantState(0.2, 0.0, 0.0), PRESETS[name])
        seq = [plant.step(u, w, 0.001)[3 if u else 4] for _ in range(2000)]
        t63, over = rise(seq, u or w, 0.001)
        out.append(f"{'u' if u else 'w'}: {1000 * t63:5.0f} ms, overshoot {over:4.1f} %")
    return "; ".join(out)


def speed() -> tuple[float, float]:
    """(physics steps/s of the plant alone, real-time factor of a 60 s Case II run)."""
    plant = PhysicsPlant(RobotParams(), PlantState(0.2, 0.0, 0.0), PRESETS["light"])
    best_plant = best_run = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for k in range(600):
            plant.step(0.3, 0.3 * np.sin(0.05 * k), 0.1)
        best_plant = min(best_plant, time.perf_counter() - t0)
        exp = experiment(2, "light", 1.0, 0.25, noise=False, seed=0)
        t0 = time.perf_counter()
        simulate(exp)
        best_run = min(best_run, time.perf_counter() - t0)
    return 60000 / best_plant, 60.0 / best_run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--noise", action="store_true", help="the reference model's odometry noise on top (seeded)")
    parser.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0]
    print(f"python {platform.python_version()}, {os.cpu_count()} cpus, load average {load:.2f}")
    steps, factor = speed()
    print(f"speed: {steps:,.0f} physics steps/s (plant alone, 1 kHz physics); "
          f"60 s Case II closed loop at {factor:.0f}x real time")
    print("wheel servos (63 % rise of the true velocity after a step):")
    for name in PRESETS:
        print(f"  {name:10s} {servo_figures(name)}")
    print(f"\nmean distance error after {SETTLE:g} s, 60 s figure eights, lockstep offline, "
          f"{'noise seed ' + str(args.seed) if args.noise else 'no noise'}; "
          "compensator: theta_hat0 default (Pioneer theta / 1.5), adapt_start 0")
    print(f"{'preset':10s} {'r, W':>10s} {'kinematic alone':>16s} {'+ compensator':>14s} {'ratio':>6s}")
    for name in PRESETS:
        for r, w in FIGURE_EIGHTS:
            kin = mean_error_after(simulate(experiment(2, name, r, w, noise=args.noise, seed=args.seed)))
            comp = mean_error_after(simulate(experiment(3, name, r, w, noise=args.noise, seed=args.seed)))
            print(f"{name:10s} {f'{r:g}, {w:g}':>10s} {100 * kin:13.2f} cm {100 * comp:11.2f} cm {comp / kin:6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
