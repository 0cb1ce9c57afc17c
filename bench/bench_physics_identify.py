"""Identify-then-compensate evaluated on the physics plant (not a test: it prints, it never fails).

    .venv/bin/python bench/bench_physics_identify.py [--realtime] [--long] [--seed N] [--keep DIR]

For each preset (light, heavy, slow_servo):

1. Excitation: ``unicycle-run --case 2 --trajectory excitation --duration 180
   --noise --physics-preset P`` (the ROS graph in lockstep, recorded), then
   ``unicycle-identify BAG --json``: theta, or the tool's one-line refusal.
   From the same bag: the odometry's delay against the physics' true
   velocity (the lag that best aligns odom's u with ground_truth's u).
2. What the identified model says: the time constants theta1/theta4 and
   theta2/theta6 against the control period T and that delay, and the
   configuration ``unicycle-identify`` recommends from them (compensation
   ``adaptive``, ``fixed`` or ``off``; core.identification.recommend).
3. Tracking, 60 s figure eights r = 0.5 m W = 0.2 rad/s and r = 1 m W = 0.25
   rad/s, odometry noise on (seed ``--seed``), mean distance error after 20 s:
   kinematic_controller alone (Case II config) against kinematic_controller
   + dynamic_compensator started from the identified theta (adapt_start 0;
   with adaptation, the default, with adaptation off, and as recommended:
   the Done-when's verdict is on the recommended one). Lockstep offline
   (``unicycle-sim``, equal to the graph to 1e-9); ``--realtime`` also runs
   each as the ROS graph in real time (``unicycle-run --realtime``, 60 s of
   wall clock per run, kinematic alone and the recommended configuration)
   and reads the error from its bag.
4. The measurement delay: what ``unicycle-identify`` estimates from the bag
   (cmd_vel and odom alone) against the lag behind the physics' true speed
   and the rolling mean's N / (2 f); then theta fitted with the delay
   taken out (``--delay estimate`` and ``--delay`` the rolling mean's) and
   the compensator predicting over it (``measurement_delay``), fixed and
   adapting, and the unchanged theta with the predictor: ratios to the
   kinematic controller alone, lockstep offline.
5. ``--long``: 600 s figure eights (both), noise on, lockstep offline,
   the compensator adapting from the identified theta with the projection
   box the tool writes (core.identification.projection_box): whether every
   estimate stayed in its box, and the share of steps whose command change
   reaches the output limits dw_max (and du_max) of dynamic_compensator
   (|w_ref_k - w_ref_k-1| >= 0.95 dw_max T: where a real-time limiter binds).
6. Diagnosis: light's identified theta, adaptation off, on the light base
   without the odometry's rolling mean and with P-only wheel servos; and
   the compensator's gains ku = kw from 0.25 to 16 on light.

The target: the compensator never worse than the kinematic
controller alone by more than 10 %, at least 30 % better on slow_servo. A
preset the tool refuses to identify has no identified theta to start from:
that is printed as such.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))

from bench_physics import FIGURE_EIGHTS, SETTLE, experiment, mean_error_after  # noqa: E402
from unicycle_control import params as P  # noqa: E402
from unicycle_control.core.physics import PRESETS  # noqa: E402
from unicycle_control.core.simulation import simulate  # noqa: E402

BIN = Path(sys.executable).parent
EXCITATION = 180.0  # [s]
RUN = 60.0  # [s]
LONG = 600.0  # [s]
LIMIT_MARGIN = 0.95  # a command change from this share of a limit counts as on it


def tool(name: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / name), *args], cwd=ROOT, capture_output=True, text=True, timeout=1800)


def excitation_bag(preset: str, where: Path, seed: int) -> Path:
    bag = where / f"excitation_{preset}"
    proc = tool("unicycle-run", "--case", "2", "--trajectory", "excitation", "--duration", f"{EXCITATION:g}", "--noise",
                "--seed", str(seed), "--physics-preset", preset, "--bag", str(bag), "--json")
    if proc.returncode != 0:
        raise RuntimeError(f"excitation run on {preset} failed: {proc.stderr.strip().splitlines()[-1:]}")
    return bag


def identify(bag: Path, *options: str) -> tuple[dict | None, str]:
    """(unicycle-identify's JSON, '') or (None, its error line)."""
    proc = tool("unicycle-identify", str(bag), "--json", *options)
    if proc.returncode != 0:
        return None, proc.stderr.strip()
    return json.loads(proc.stdout), ""


def bag_series(bag: Path) -> dict[str, np.ndarray]:
    """Per step of a lockstep bag: odom u, true u, commands (one value per stamp)."""
    from unicycle_control.analysis.bag import decode, first_by_stamp, read_topics

    topics, _ = read_topics(bag, ("odom", "ground_truth", "cmd_vel"))
    out = {}
    for key, kind in (("odom", "odometry"), ("ground_truth", "odometry"), ("cmd_vel", "twist_stamped")):
        out[key] = first_by_stamp(decode(topics[key], key, kind))
    stamps = sorted(set(out["odom"]) & set(out["ground_truth"]) & set(out["cmd_vel"]))
    return {  # odometry values: (x, y, psi, u, w); commands: (u, w)
        "u_odom": np.array([out["odom"][s][3] for s in stamps]), "w_odom": np.array([out["odom"][s][4] for s in stamps]),
        "u_true": np.array([out["ground_truth"][s][3] for s in stamps]),
        "u_cmd": np.array([out["cmd_vel"][s][0] for s in stamps]), "w_cmd": np.array([out["cmd_vel"][s][1] for s in stamps]),
    }


def odometry_delay(s: dict[str, np.ndarray], period: float = 0.1) -> float:
    """The lag [s] minimising the mean square of u_odom(t) - u_true(t - lag),
    u_true linearly interpolated between the steps (the noise-free truth vs the noisy odometry)."""
    t = np.arange(len(s["u_true"])) * period
    lags = np.arange(0.0, 0.2001, 0.001)
    cost = [np.mean((s["u_odom"][20:] - np.interp(t[20:] - lag, t, s["u_true"])) ** 2) for lag in lags]
    return float(lags[int(np.argmin(cost))])


def realtime_error(case: int, preset: str, r: float, w: float, seed: int, where: Path, theta=None, extra=None) -> float:
    """Mean distance error after SETTLE of a real-time graph run, from its bag
    (``extra``: more dynamic_compensator parameters, e.g. the recommended ones)."""
    from unicycle_control.analysis.bag import analyze

    params = {"reference_trajectory": {"radius": r, "omega": w}, "dynamic_compensator": {"adapt_start": 0.0, **(extra or {})}}
    if theta is not None:
        params["dynamic_compensator"].update(theta_hat0=list(theta), theta_source="identified")
    file = where / f"params_{case}_{preset}_{r:g}.yaml"
    file.write_text(P.render_params_yaml(params))
    bag = where / f"rt_{case}_{preset}_{r:g}_{'id' if theta is not None else 'default'}"
    proc = tool("unicycle-run", "--case", str(case), "--physics-preset", preset, "--realtime", "--duration", f"{RUN:g}",
                "--noise", "--seed", str(seed), "--params", str(file), "--bag", str(bag), "--json")
    if proc.returncode != 0:
        raise RuntimeError(f"real-time run failed: {proc.stderr.strip().splitlines()[-1:]}")
    series = analyze(bag).series
    return float(np.mean(series["d"][series["t"] >= SETTLE]))


def diagnose(theta, seed: int) -> None:
    """What makes the compensator hurt on ``light``: the same identified theta, adaptation off, on
    the light base with the odometry's rolling mean removed (window 1) and with P-only wheel servos
    (no integral action), lockstep offline with noise."""
    light = PRESETS["light"]
    variants = (("light", light), ("light, odom_window 1", replace(light, odom_window=1)),
                ("light, servo_ki 0 (P only)", replace(light, servo_ki=0.0)))
    print("\nwhat makes the difference (light's identified theta, adaptation off):")
    for label, physics in variants:
        for r, w in FIGURE_EIGHTS:
            kin = mean_error_after(simulate(replace(experiment(2, "light", r, w, noise=True, seed=seed), physics=physics)))
            comp = mean_error_after(simulate(replace(experiment(3, "light", r, w, noise=True, seed=seed, theta_hat0=theta),
                                                     physics=physics, adapt=False)))
            print(f"  {label:27s} r {r:g} W {w:g}: kinematic alone {100 * kin:.2f} cm, compensator {100 * comp:.2f} cm "
                  f"({comp / kin:.2f}x)")
    r, w = FIGURE_EIGHTS[0]
    kin = mean_error_after(simulate(experiment(2, "light", r, w, noise=True, seed=seed)))
    ratios = []
    for k in (0.25, 1.0, 4.0, 16.0):
        exp = experiment(3, "light", r, w, noise=True, seed=seed, theta_hat0=theta)
        exp = replace(exp, adapt=False, compensator=replace(exp.compensator, ku=k, kw=k))
        ratios.append(f"ku = kw = {k:g}: {mean_error_after(simulate(exp)) / kin:.2f}x")
    print(f"  light r {r:g} W {w:g}, the compensator's gains: " + ", ".join(ratios))


def recommended(exp, rec: dict):
    """``exp`` (Case III from the identified theta) run as unicycle-identify recommends."""
    return replace(exp, compensate=rec["compensate"], adapt=rec["adapt"], measurement_delay=rec.get("measurement_delay", 0.0))


def rolling_mean_delay(preset: str) -> float:
    """The mean delay of the preset's odometry twist [s]: a rolling mean of N velocities at f Hz, each the
    difference over one update (half an update late), so (N - 1) / (2 f) + 1 / (2 f) = N / (2 f)."""
    p = PRESETS[preset]
    return p.odom_window / (2.0 * p.odom_rate)


def predictor_runs(preset: str, bag: Path, plain: dict, seed: int) -> None:
    """The measurement delay taken out and predicted: theta fitted with the commands delayed by d
    (``unicycle-identify --delay``: the estimate, and the rolling mean's known delay), the compensator
    with ``measurement_delay: d``, fixed and adapting; and the unchanged theta with the predictor
    (the delay left in its lag). Lockstep offline, noise; ratio to the kinematic controller alone."""
    known = rolling_mean_delay(preset)
    fits = [("theta fitted without a delay, predictor off", plain, 0.0),
            (f"theta fitted without a delay, predictor {1000 * known:.0f} ms", plain, known)]
    for option, label in (("estimate", "the estimate"), (f"{known:g}", "the rolling mean's")):
        result, error = identify(bag, "--delay", option)
        if result is None:
            print(f"  --delay {option} ({label}): unicycle-identify refuses: {error.split(': ', 1)[-1]}")
            continue
        d = result["delay_s"]
        tau = (result["theta"][0] / result["theta"][3], result["theta"][1] / result["theta"][5])
        print(f"  --delay {option} ({label}, {1000 * d:.0f} ms): time constants {1000 * tau[0]:.0f}, {1000 * tau[1]:.0f} ms, "
              f"VAF u {result['vaf']['u']:.2f} %, w {result['vaf']['w']:.2f} %; recommended {result['recommendation']['mode']}"
              f" (measurement_delay {result['recommendation']['measurement_delay']:g})")
        fits.append((f"theta fitted with {1000 * d:.0f} ms, predictor {1000 * d:.0f} ms", result, d))
    for r, w in FIGURE_EIGHTS:
        kin = mean_error_after(simulate(experiment(2, preset, r, w, noise=True, seed=seed)))
        print(f"  r {r:g} W {w:g}: kinematic alone {100 * kin:.2f} cm")
        for label, result, d in fits:
            base = replace(experiment(3, preset, r, w, noise=True, seed=seed, theta_hat0=result["theta"]), measurement_delay=d)
            fixed = mean_error_after(simulate(replace(base, adapt=False)))
            adapting = mean_error_after(simulate(base))
            chosen = mean_error_after(simulate(recommended(base, result["recommendation"])))
            print(f"    {label:48s} fixed {fixed / kin:.2f}x, adapting {adapting / kin:.2f}x; "
                  f"recommended ({result['recommendation']['mode']}) {chosen / kin:.2f}x")


def long_run(preset: str, r: float, w: float, theta, rec: dict, seed: int) -> str:
    """LONG s adapting from ``theta`` within the recommended box: bounds kept, shares on dw_max, du_max."""
    exp = experiment(3, preset, r, w, noise=True, seed=seed, theta_hat0=theta, duration=LONG)
    exp = replace(exp, adapt=True, compensate=True,
                  compensator=replace(exp.compensator, theta_min=tuple(rec["theta_min"]), theta_max=tuple(rec["theta_max"])))
    res = simulate(exp)
    th = res.series["theta_hat"]
    lo, hi = np.array(rec["theta_min"]), np.array(rec["theta_max"])
    inside = bool(np.all((th >= lo) & (th <= hi)))
    on_box = int(np.sum(np.any((th <= lo) | (th >= hi), axis=1)))
    spec = {n: P.spec("dynamic_compensator", n).default for n in ("du_max", "dw_max")}
    dw = np.abs(np.diff(res.series["w_ref"])) / exp.period
    du = np.abs(np.diff(res.series["u_ref"])) / exp.period
    share_w = float(np.mean(dw >= LIMIT_MARGIN * spec["dw_max"]))
    share_u = float(np.mean(du >= LIMIT_MARGIN * spec["du_max"]))
    kin = mean_error_after(simulate(experiment(2, preset, r, w, noise=True, seed=seed, duration=LONG)))
    err = mean_error_after(res)
    return (f"  long {LONG:g} s r {r:g} W {w:g}: estimates within their bounds: {'yes' if inside else 'NO'} "
            f"(steps with an estimate on a bound {100 * on_box / len(th):.1f} %); on dw_max {100 * share_w:.2f} % "
            f"{'ok (< 5 %)' if share_w < 0.05 else 'NOT < 5 %'}, on du_max {100 * share_u:.2f} %; error after 20 s "
            f"{100 * err:.2f} cm vs kinematic alone {100 * kin:.2f} cm ({err / kin:.2f}x); final estimate "
            + ", ".join(f"{v:.4g}" for v in th[-1]))


def verdict(ratio: float, preset: str) -> str:
    if preset == "slow_servo":
        return "ok (>= 30 % better)" if ratio <= 0.7 else ("NOT 30 % better" if ratio <= 1.1 else "NOT: worse by > 10 %")
    return "ok (not worse by > 10 %)" if ratio <= 1.1 else "NOT: worse by > 10 %"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--realtime", action="store_true", help="also run each comparison as the real-time ROS graph")
    parser.add_argument("--preset", action="append", choices=tuple(PRESETS), default=None,
                        help="only this preset (repeatable; default all)")
    parser.add_argument("--long", action="store_true", help=f"also the {LONG:g} s adapting runs within the bounds")
    parser.add_argument("--seed", type=int, default=0, help="noise seed of the excitation and tracking runs (default 0)")
    parser.add_argument("--keep", metavar="DIR", default=None, help="keep the bags here (default: a temporary directory)")
    args = parser.parse_args(argv)
    where = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench-physics-identify-"))
    where.mkdir(parents=True, exist_ok=True)
    print(f"python {platform.python_version()}, {os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}; bags in {where}")
    identified = {}
    for preset in args.preset or PRESETS:
        print(f"\n== {preset}")
        bag = excitation_bag(preset, where, args.seed)
        s = bag_series(bag)
        delay = odometry_delay(s)
        result, error = identify(bag)
        print(f"odometry delay against the true speed: {1000 * delay:.0f} ms; its rolling mean's N / (2 f): "
              f"{1000 * rolling_mean_delay(preset):.0f} ms")
        if result is None:
            print(f"unicycle-identify refuses: {error.split(': ', 1)[-1]}; no identified theta to start from")
            continue
        theta = identified[preset] = result["theta"]
        print(f"identified measurement delay (unicycle-identify, from cmd_vel and odom alone): "
              f"{1000 * result['delay_estimate_s']:.1f} +- {1000 * result['delay_std_s']:.1f} ms (not taken out by default)")
        print("identified theta: " + ", ".join(f"{v:.4g} +- {e:.2g}" for v, e in zip(theta, result["theta_std"]))
              + f"; held-out VAF u {result['vaf']['u']:.1f} %, w {result['vaf']['w']:.1f} %")
        print(f"time constants theta1/theta4 = {1000 * theta[0] / theta[3]:.0f} ms, theta2/theta6 = "
              f"{1000 * theta[1] / theta[5]:.0f} ms; control period 100 ms, odometry delay {1000 * delay:.0f} ms")
        rec = result["recommendation"]
        print(f"recommended: compensation {rec['mode']} (compensate {str(rec['compensate']).lower()}, adapt "
              f"{str(rec['adapt']).lower()}); box theta_min " + ", ".join(f"{v:.4g}" for v in rec["theta_min"])
              + "; theta_max " + ", ".join(f"{v:.4g}" for v in rec["theta_max"]))
        mode = {"compensate": rec["compensate"], "adapt": rec["adapt"]}
        for r, w in FIGURE_EIGHTS:
            kin = mean_error_after(simulate(experiment(2, preset, r, w, noise=True, seed=args.seed)))
            base = experiment(3, preset, r, w, noise=True, seed=args.seed, theta_hat0=theta)
            comp = mean_error_after(simulate(base))
            fixed = mean_error_after(simulate(replace(base, adapt=False)))
            chosen = mean_error_after(simulate(recommended(base, rec)))
            print(f"  lockstep r {r:g} W {w:g}: kinematic alone {100 * kin:.2f} cm; from the identified theta: "
                  f"adapting {100 * comp:.2f} cm ({comp / kin:.2f}x), fixed {100 * fixed:.2f} cm ({fixed / kin:.2f}x); "
                  f"recommended ({rec['mode']}) {100 * chosen:.2f} cm ({chosen / kin:.2f}x) -> {verdict(chosen / kin, preset)}")
            if args.realtime:
                kin_rt = realtime_error(2, preset, r, w, args.seed, where)
                comp_rt = realtime_error(3, preset, r, w, args.seed, where, theta, mode)
                print(f"  real time r {r:g} W {w:g}: kinematic alone {100 * kin_rt:.2f} cm; recommended ({rec['mode']}) "
                      f"{100 * comp_rt:.2f} cm ({comp_rt / kin_rt:.2f}x) -> {verdict(comp_rt / kin_rt, preset)}")
            if args.long:
                print(long_run(preset, r, w, theta, rec, args.seed))
        print("the measurement delay taken out of the fit and predicted (lockstep offline, noise):")
        predictor_runs(preset, bag, result, args.seed)
    if "light" in identified:
        diagnose(identified["light"], args.seed)
    return 0


if __name__ == "__main__":
    sys.exit(main())
