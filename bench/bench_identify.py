"""Benchmark of the identification of theta (not a test: it prints, it never fails).

    .venv/bin/python bench/bench_identify.py [--seeds N] [--no-graph]

The target: from a bag of a 180 s excitation run at 10 Hz with the
reference model's noise, theta1, theta2, theta4, theta6 within 5 % and
theta3, theta5 within 0.02 (absolute).

1. Through a real bag: ``unicycle-run --case 2 --trajectory excitation
   --duration 180 --noise`` (the ROS graph in lockstep, recorded), then
   ``unicycle-identify BAG --json``: theta, standard errors, held-out VAF,
   the error of each theta_i against its tolerance.
2. The discretisation, without noise (offline, the same excitation): the
   error of the exact (Tustin <-> zero-order hold) inversion used, and of
   reading the coefficient of the sampled derivative as theta1, theta2 as if
   the command were continuous.
3. Over many noise seeds (offline, the core with the simulated model, the
   samples robot_sim would publish): per theta_i the mean and spread of the
   error, the mean reported standard error (does it describe the spread?),
   the worst error, and the share of runs within tolerance, each theta and
   all six at once. Seeds 1001.. (not those the defaults were chosen on).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from unicycle_control.core import identification as I  # noqa: E402
from unicycle_control.core.identification.regression import window_samples  # noqa: E402
from unicycle_control.core.model import DynamicPlant, Limits, PlantState, RobotParams  # noqa: E402
from unicycle_control.core.noise import MeasurementNoise  # noqa: E402
from unicycle_control.core.simulation import Experiment, simulate  # noqa: E402
from unicycle_control.core.trajectory import Trajectory  # noqa: E402

TRUE = np.array(RobotParams().theta)
REL = (0, 1, 3, 5)  # theta1, 2, 4, 6: relative tolerance
ABS = (2, 4)  # theta3, 5: absolute tolerance
TOL = np.array([0.05 * TRUE[0], 0.05 * TRUE[1], 0.02, 0.05 * TRUE[3], 0.02, 0.05 * TRUE[5]])
DURATION = 180.0  # [s]


def errors_text(theta, std=None) -> list[str]:
    """One line per theta_i: value, error against its tolerance."""
    lines = []
    for i in range(6):
        err = theta[i] - TRUE[i]
        what = f"{100 * err / TRUE[i]:+6.2f} % (tol 5 %)" if i in REL else f"{err:+.4f} (tol 0.02)"
        sd = f" +- {std[i]:.2g}" if std is not None else ""
        ok = "ok" if abs(err) <= TOL[i] else "NOT within"
        lines.append(f"  theta{i + 1} = {theta[i]: .5f}{sd:12s} true {TRUE[i]: .6f}  error {what}  {ok}")
    return lines


def through_the_graph(workdir: Path) -> None:
    bag = workdir / "excitation"
    cmd = [sys.executable, "-m", "unicycle_control.tools.run_graph", "--case", "2", "--trajectory", "excitation",
           "--duration", str(DURATION), "--noise", "--bag", str(bag), "--json"]
    t0 = time.perf_counter()
    run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=os.environ.copy())
    t_run = time.perf_counter() - t0
    if run.returncode != 0:
        print(f"1. unicycle-run failed ({run.returncode}): {run.stderr.strip().splitlines()[-1:]}")
        return
    t0 = time.perf_counter()
    ident = subprocess.run([sys.executable, "-m", "unicycle_control.tools.identify", str(bag), "--json"],
                           cwd=ROOT, capture_output=True, text=True, env=os.environ.copy())
    t_id = time.perf_counter() - t0
    if ident.returncode != 0:
        print(f"1. unicycle-identify failed ({ident.returncode}): {ident.stderr.strip()}")
        return
    s = json.loads(ident.stdout)
    theta = np.array(s["theta"])
    print(f"1. Through a bag of the ROS graph: unicycle-run --case 2 --trajectory excitation --duration {DURATION:g} "
          f"--noise (lockstep, seed 0; {t_run:.0f} s), unicycle-identify --json ({t_id:.1f} s)")
    print(f"  periods used {s['periods_used']} of {s['periods_total']} ({s['periods_on_limit']} on a limit), "
          f"held out {s['periods_holdout']}; filter window {s['window']:.1f} s")
    for line in errors_text(theta, s["theta_std"]):
        print(line)
    ok = bool(np.all(np.abs(theta - TRUE) <= TOL))
    print(f"  held-out VAF: u {s['vaf']['u']:.2f} %, w {s['vaf']['w']:.2f} %;  all six within tolerance: {ok}")
    print(f"  measurement delay estimated {1000 * s['delay_estimate_s']:.1f} +- {1000 * s['delay_std_s']:.1f} ms "
          f"(the model's odometry has none; {1000 * s['delay_s']:.0f} ms taken out)")


def offline(seed: int, noise: bool = True):
    exp = Experiment(case=2, duration=DURATION, trajectory=Trajectory(kind="excitation"), noise=noise, noise_seed=seed)
    return I.record_from_simulation(simulate(exp))


def discretisation() -> None:
    rec = offline(0, noise=False)
    got = I.identify([rec], limits=Limits())
    # the coefficients of the sampled derivatives, read as theta1, theta2 (no Tustin inversion)
    window = window_samples(3.0, rec.period)
    xu, yu, xw, yw = I.regressors(rec.u, rec.w, rec.u_cmd, rec.w_cmd, rec.period)
    c1 = I.least_squares(I.smooth(xu, window), I.smooth(yu, window)).coef[0]
    c2 = I.least_squares(I.smooth(xw, window), I.smooth(yw, window)).coef[0]
    print("2. Discretisation, no noise (offline, the same excitation):")
    print("  exact inversion (used):    " + ", ".join(
        f"theta{i + 1} {100 * (got.theta[i] / TRUE[i] - 1):+.3f} %" for i in REL)
        + f"; theta3 {got.theta[2] - TRUE[2]:+.1e}, theta5 {got.theta[4] - TRUE[4]:+.1e}")
    print(f"  continuous reading:        theta1 {100 * (c1 / TRUE[0] - 1):+.3f} %, theta2 {100 * (c2 / TRUE[1] - 1):+.3f} %")


def monte_carlo(count: int) -> None:
    seeds = range(1001, 1001 + count)
    errs, stds, vafs, delays = [], [], [], []
    t0 = time.perf_counter()
    for seed in seeds:
        got = I.identify([offline(seed)], limits=Limits(), max_delay=I.MAX_DELAY)
        delays.append((got.delay_estimate, got.delay_std))
        errs.append(np.array(got.theta) - TRUE)
        stds.append(got.theta_std)
        vafs.append((got.vaf["u"], got.vaf["w"]))
    elapsed = time.perf_counter() - t0
    e, s, v = np.array(errs), np.array(stds), np.array(vafs)
    within = np.abs(e) <= TOL
    print(f"3. Over {count} noise seeds ({seeds[0]}..{seeds[-1]}), offline, {DURATION:g} s at 10 Hz each "
          f"({elapsed / count:.2f} s per run, simulation + identification):")
    print("           mean error    sd of error   mean reported std   worst |error|   within tolerance")
    for i in range(6):
        if i in REL:
            row = (f"{100 * e[:, i].mean() / TRUE[i]:+8.2f} %    {100 * e[:, i].std() / TRUE[i]:7.2f} %     "
                   f"{100 * s[:, i].mean() / TRUE[i]:7.2f} %          {100 * np.abs(e[:, i]).max() / TRUE[i]:6.2f} %")
        else:
            row = (f"{e[:, i].mean():+9.4f}     {e[:, i].std():8.4f}      {s[:, i].mean():8.4f}           "
                   f"{np.abs(e[:, i]).max():7.4f}  ")
        print(f"  theta{i + 1}  {row}        {within[:, i].sum():3d}/{count}")
    print(f"  all six within tolerance: {within.all(axis=1).sum()}/{count} runs;  held-out VAF mean u {v[:, 0].mean():.2f} %, "
          f"w {v[:, 1].mean():.2f} % (min {v[:, 0].min():.2f}, {v[:, 1].min():.2f})")
    print("  " + delay_text(np.array(delays), 0.0) + " (the model's odometry has none; reported, not taken out)")


def delay_text(d: np.ndarray, true: float) -> str:
    """Summary of (estimate, std) rows [s] of estimate_delay against the true delay."""
    z = (d[:, 0] - true) / d[:, 1]
    return (f"measurement delay estimate (true {1000 * true:.0f} ms): mean {1000 * d[:, 0].mean():.1f} ms, sd "
            f"{1000 * d[:, 0].std():.1f} ms, mean reported std {1000 * d[:, 1].mean():.1f} ms, at 0 in "
            f"{int(np.sum(d[:, 0] == 0.0))}/{len(d)}, beyond 2 std of the truth in {int(np.sum(np.abs(z) > 2))}/{len(d)}")


def late(rec: I.Record, delay: float, seed: int, sub: int = 10) -> I.Record:
    """The model driven by rec's held commands, measured ``delay`` [s] late (substeps of T/sub), with the model's noise."""
    T, h = rec.period, rec.period / sub
    plant = DynamicPlant(RobotParams(), PlantState(0.0, 0.0, 0.0, float(rec.u[0]), float(rec.w[0])))
    uw = np.empty((len(rec.u), 2))
    uw[0] = rec.u[0], rec.w[0]
    for k in range(len(rec.u) - 1):
        for j in range(sub):
            i = max(int(np.floor((k * T + (j + 0.5) * h - delay) / T)), 0)
            s = plant.step(rec.u_cmd[i], rec.w_cmd[i], h)
        uw[k + 1] = s.u, s.w
    noise = MeasurementNoise(seed, 0.0, math.sqrt(2e-4))
    draws = np.array([noise.draw()[2:] for _ in range(len(rec.u))])
    return I.Record(T, uw[:, 0] + draws[:, 0], uw[:, 1] + draws[:, 1], rec.u_cmd, rec.w_cmd)


def pure_delay(count: int, delay: float = 0.04) -> None:
    """estimate_delay on the model measured ``delay`` late (a pure delay, the model's noise), and theta with it taken out."""
    rows, errs = [], []
    for seed in range(1001, 1001 + count):
        rec = late(offline(seed, noise=False), delay, seed)
        got = I.identify([rec], limits=Limits(), delay="estimate", max_delay=I.MAX_DELAY)
        rows.append((got.delay_estimate, got.delay_std))
        errs.append(100 * (got.theta[0] / TRUE[0] - 1))
    print(f"4. A pure measurement delay of {1000 * delay:.0f} ms on the model ({count} seeds, offline):")
    print("  " + delay_text(np.array(rows), delay))
    print(f"  theta1 with the estimate taken out: error mean {np.mean(errs):+.2f} %, sd {np.std(errs):.2f} % "
          f"(without: the lag absorbs the delay)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=40, help="noise seeds of part 3 (default 40)")
    parser.add_argument("--no-graph", action="store_true", help="skip part 1 (the ROS graph run)")
    args = parser.parse_args()
    print(f"python {platform.python_version()}, {os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}")
    if not args.no_graph:
        with tempfile.TemporaryDirectory(prefix="bench-identify-") as tmp:
            through_the_graph(Path(tmp))
    discretisation()
    monte_carlo(args.seeds)
    pure_delay(min(args.seeds, 10))
    return 0


if __name__ == "__main__":
    sys.exit(main())
