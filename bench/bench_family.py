"""The owner's identify-then-compensate flow on a family of physics bases (not a test: it prints, it never fails).

    .venv/bin/python bench/bench_family.py [--bases N] [--first S] [--workers 2] [--out results.jsonl]
    .venv/bin/python bench/bench_family.py --write-base SEED base.yaml   # one base, for robot_sim physics_file

Per base of core.physics_family (seed S, S+1, ...; the envelope is in its
docstring), offline in lockstep, on a Dask LocalCluster (one base per task):

1. The excitation run of docs/identify.md's excitation.yaml: Case II (the
   kinematic controller alone), trajectory excitation, offset (2, 0),
   size 4 m x 2 m, speed 0.1 - 0.4 m/s, 180 s, odometry noise on.
2. Identification with the docs' options: the rolling mean's delay
   N / (2 f) taken out (``--delay``; the base's extra odometry delay, which
   the owner does not know, left in), the delay estimated and reported; and
   the same without ``--delay``, for the held-out VAF with and without it.
   With ``--rate odometry`` the owner's fit then takes its lags from the
   odometry's own rate (core.identification.lag.refine_lags: output error,
   sample by sample within each held command) where they are determined.
3. The recommendation (adaptive | fixed | off) at the 0.1 s control period.
4. The figure eights of bench_physics (r 0.5 m W 0.2 rad/s, r 1 m W 0.25
   rad/s, 60 s, noise), mean distance error after 20 s: the kinematic
   controller alone, and the compensator as recommended, from the
   recommended theta_hat0 (an ``off`` recommendation is the command passed
   through: run too, its ratio is what the owner gets).

Prints a line per base as it finishes, then the distribution: refusals and
their causes, the compensated / alone ratio (median, worst and which bases),
and the identified time constants against the base's design servo time
constant. ``--out`` keeps one JSON object per base.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CONTROL_PERIOD = 0.1  # [s]
EXCITATION = {"trajectory": "excitation", "offset": [2.0, 0.0], "excitation_size": [4.0, 2.0],
              "excitation_speed": [0.1, 0.4], "duration": 180.0}
FIGURE_EIGHTS = ((0.5, 0.2), (1.0, 0.25))  # (r [m], W [rad/s])
RUN, SETTLE = 60.0, 20.0  # [s]


def _experiment(case: int, physics, seed: int, duration: float, trajectory: dict, theta=None):
    from unicycle_control import params as P
    from unicycle_control.core.simulation import Experiment
    from unicycle_control.tools.options import apply_case

    params = apply_case(P.all_defaults(), case, plant="physics", noise=True, seed=seed, duration=duration)
    params["reference_trajectory"].update(trajectory)
    params["dynamic_compensator"]["adapt_start"] = 0.0
    if theta is not None:
        params["dynamic_compensator"].update(theta_hat0=list(theta), theta_source="identified")
    return replace(Experiment.from_params(case, params), physics=physics), params


def _error(result) -> float:
    t, d = result.series["t"], result.series["d"]
    return float(np.mean(d[t >= SETTLE]))


def _compensated(physics, seed: int, traj: dict, fit: dict) -> float:
    """The mean error of the compensator as ``fit`` recommends it on one figure eight."""
    from unicycle_control.core.simulation import simulate

    a = fit["params"]
    exp = _experiment(3, physics, seed, RUN, traj, a["theta_hat0"])[0]
    exp = replace(exp, compensate=a["compensate"], adapt=a["adapt"], measurement_delay=a["measurement_delay"])
    return _error(simulate(exp))


def run_base(seed: int, rate: str = "period", excitation: float = EXCITATION["duration"], track: bool = True) -> dict:
    """The owner's flow on base ``seed`` (module docstring; ``rate``: "period" or "odometry"); a JSON-ready dict.
    ``excitation``: the excitation run's length [s] (what a too-short refusal asks for); ``track``: false
    stops after the recommendation (no figure eights)."""
    from unicycle_control.core import identification as I
    from unicycle_control.core.identification.lag import refine_lags
    from unicycle_control.core.model import Limits
    from unicycle_control.core.physics_family import LEVEL_PITCH, largest_pitch, sample
    from unicycle_control.core.simulation import simulate

    start = time.perf_counter()
    physics, design = sample(seed)
    out: dict = {"seed": seed, "design": design, "pitch": largest_pitch(physics), "rate": rate}
    if out["pitch"] > LEVEL_PITCH:  # outside the envelope: no diff-drive base to identify
        out["seconds"] = time.perf_counter() - start
        return out
    exp, params = _experiment(2, physics, seed, excitation, dict(EXCITATION, duration=excitation))
    excitation = simulate(exp, odometry=rate == "odometry")
    rec = I.record_from_simulation(excitation)
    sim = params["robot_sim"]
    limits = Limits(float(sim["u_max"]), float(sim["w_max"]), 1e9, 1e9)  # the physics plant: no acceleration limit
    delay = round(design["rolling_mean_delay"], 4)
    fits = {}
    labels = (("delay", delay), ("plain", 0.0)) + ((("period", delay),) if rate == "odometry" else ())
    for label, d in labels:
        try:
            got = I.identify([rec], limits=limits, delay=d, max_delay=I.MAX_DELAY)
            if rate == "odometry" and label == "delay":
                got = refine_lags(got, [I.record_at_odometry_rate(excitation)], limits.u_max, limits.w_max)
        except I.IdentificationError as exc:
            fits[label] = {"refused": str(exc)}
            continue
        advice = I.recommend(got.theta, got.theta_std, CONTROL_PERIOD, got.delay)
        fits[label] = {"theta": list(got.theta), "theta_std": [v if math.isfinite(v) else None for v in got.theta_std],
                       "vaf": got.vaf, "delay": got.delay, "delay_estimate": got.delay_estimate,
                       "notes": got.notes, "mode": advice.mode, "params": advice.params(),
                       "tau": list(advice.time_constants)}
    out["fits"] = fits
    chosen = fits["delay"]
    if track and "refused" not in chosen:
        runs = []
        for r, w in FIGURE_EIGHTS:
            traj = {"radius": r, "omega": w}
            kin = _error(simulate(_experiment(2, physics, seed, RUN, traj)[0]))
            runs.append({"r": r, "W": w, "alone": kin, "compensated": _compensated(physics, seed, traj, chosen)})
            if "params" in fits.get("period", {}):  # the same base with the lags of the period's fit, to compare
                runs[-1]["compensated_period"] = _compensated(physics, seed, traj, fits["period"])
        out["runs"] = runs
        if all("compensated_period" in x for x in runs):
            out["worst_ratio_period"] = float(max(x["compensated_period"] / x["alone"] for x in runs))
        out["ratio"] = float(np.mean([x["compensated"] / x["alone"] for x in runs]))
        out["worst_ratio"] = float(max(x["compensated"] / x["alone"] for x in runs))
    out["seconds"] = time.perf_counter() - start
    return out


def cause(message: str) -> str:
    return message.split(":", 1)[0]


def outside(res: dict) -> bool:
    """A base that does not stay level (core.physics_family: outside the envelope; not run)."""
    from unicycle_control.core.physics_family import LEVEL_PITCH

    return res.get("pitch", 0.0) > LEVEL_PITCH


def line(res: dict) -> str:
    d = res["design"]
    head = (f"base {res['seed']:3d}: m {d['chassis_mass']:4.1f} kg, a {d['acceleration']:.2f} m/s^2, servo "
            f"{1000 * d['servo_tau']:3.0f} ms, odom {d['odom_rate']:g} Hz x {d['odom_window']} (+{1000 * d['odom_delay_s']:.0f} ms)")
    if outside(res):
        return f"{head}: OUTSIDE the envelope (pitches {res['pitch']:.1f} deg: not on its caster)"
    f = res["fits"]["delay"]
    if "refused" in f:
        return f"{head}: REFUSED ({f['refused']})  [{res['seconds']:.0f} s]"
    plain = res["fits"]["plain"]
    period = f"; the period's lags: {res['worst_ratio_period']:.2f}" if "worst_ratio_period" in res else ""
    pv = "refused" if "refused" in plain else f"VAF u {plain['vaf']['u']:.1f} w {plain['vaf']['w']:.1f}"
    return (f"{head}: tau {1000 * f['tau'][0]:.0f}/{1000 * f['tau'][1]:.0f} ms, VAF u {f['vaf']['u']:.1f} w "
            f"{f['vaf']['w']:.1f} (without --delay: {pv}), {f['mode']}, ratio {res['ratio']:.2f} "
            f"(worst {res['worst_ratio']:.2f}{period})  [{res['seconds']:.0f} s]")


def summary(results: list[dict]) -> None:
    from unicycle_control.core.physics_family import LEVEL_PITCH

    out = sorted(r["seed"] for r in results if outside(r))
    results = [r for r in results if not outside(r)]
    refused = [r for r in results if "refused" in r["fits"]["delay"]]
    print(f"\n{len(results)} bases; refused {len(refused)}")
    if out:
        print(f"outside the envelope (pitch over {LEVEL_PITCH:g} deg: not on its caster; not counted): "
              f"{len(out)} (bases {', '.join(map(str, out))})")
    if not results:
        return
    pitch = max(results, key=lambda r: r.get("pitch", 0.0))
    print(f"largest chassis pitch (core.physics_family.largest_pitch): {pitch.get('pitch', math.nan):.2f} deg "
          f"(base {pitch['seed']})")
    causes: dict[str, list[int]] = {}
    for r in refused:
        causes.setdefault(cause(r["fits"]["delay"]["refused"]), []).append(r["seed"])
    for c, seeds in sorted(causes.items()):
        print(f"  {c}: {len(seeds)} (bases {', '.join(map(str, seeds))})")
    ok = [r for r in results if "ratio" in r]
    if ok:
        worst = sorted(ok, key=lambda r: -r["worst_ratio"])
        ratios = np.array([r["worst_ratio"] for r in ok])
        means = np.array([r["ratio"] for r in ok])
        print(f"compensated / alone (per base the worse of the two figure eights): median {np.median(ratios):.2f}x, "
              f"worst {ratios.max():.2f}x; mean of the two: median {np.median(means):.2f}x")
        print("  worst bases: " + ", ".join(f"{r['seed']} ({r['worst_ratio']:.2f}x, {r['fits']['delay']['mode']})"
                                             for r in worst[:5]))
        print(f"  above 1.05x: {int(np.sum(ratios > 1.05))} of {len(ok)}")
        paired = [r for r in ok if "worst_ratio_period" in r]
        if paired:
            before = np.array([r["worst_ratio_period"] for r in paired])
            after = np.array([r["worst_ratio"] for r in paired])
            print(f"  the same bases with the lags of the period's fit: median {np.median(before):.3f}x, worst "
                  f"{before.max():.3f}x; lags at the odometry's rate: median {np.median(after):.3f}x, worst "
                  f"{after.max():.3f}x; better on {int(np.sum(after < before - 0.005))}, worse on "
                  f"{int(np.sum(after > before + 0.005))} of {len(paired)}")
        for mode in ("fixed", "off", "adaptive"):
            sel = [r["worst_ratio"] for r in ok if r["fits"]["delay"]["mode"] == mode]
            if sel:
                print(f"  {mode}: {len(sel)} bases, median {np.median(sel):.2f}x, worst {max(sel):.2f}x")
        vaf = [(r["fits"]["delay"]["vaf"]["u"], r["fits"]["plain"].get("vaf", {}).get("u", math.nan)) for r in ok]
        better = sum(1 for a, b in vaf if a > b + 0.1)
        worse = sum(1 for a, b in vaf if b > a + 0.1)
        print(f"held-out VAF u with --delay vs without: better by > 0.1 pt on {better}, worse on {worse}, "
              f"within 0.1 pt on {len(vaf) - better - worse}")
        err = [r["fits"]["plain"]["tau"][0] / r["design"]["servo_tau"] for r in ok if "tau" in r["fits"]["plain"]]
        if err:
            print(f"identified tau_u (without --delay) / design servo time constant: median {np.median(err):.2f}, "
                  f"range {min(err):.2f} - {max(err):.2f} (the fitted lag also holds the odometry's delay)")
    secs = [r["seconds"] for r in results]
    print(f"seconds per base (one worker): median {np.median(secs):.0f}, max {max(secs):.0f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bases", type=int, default=100, help="how many bases (default 100)")
    parser.add_argument("--first", type=int, default=0, help="seed of the first base (default 0)")
    parser.add_argument("--workers", type=int, default=2, help="Dask LocalCluster worker processes (default 2)")
    parser.add_argument("--rate", choices=("period", "odometry"), default="odometry",
                        help="odometry (default, as unicycle-identify on one bag): the lags from the odometry's own rate; "
                             "period: the regression's only")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, metavar="S",
                        help="only these bases (instead of --first, --bases)")
    parser.add_argument("--out", metavar="FILE.jsonl", default=None, help="append one JSON object per base here")
    parser.add_argument("--summary", metavar="FILE.jsonl", default=None, help="only summarise a file --out wrote")
    parser.add_argument("--write-base", nargs=2, metavar=("SEED", "FILE.yaml"), default=None,
                        help="only write base SEED as a physics file (robot_sim physics_file) and stop")
    args = parser.parse_args(argv)
    if args.write_base:
        from unicycle_control.core.physics_family import sample, to_yaml

        seed = int(args.write_base[0])
        physics, design = sample(seed)
        about = ", ".join(f"{k} {v:.4g}" for k, v in design.items())
        Path(args.write_base[1]).write_text(to_yaml(physics, f"base {seed} of core.physics_family: {about}"))
        return 0
    if args.summary:
        summary([json.loads(x) for x in Path(args.summary).read_text().splitlines() if x.strip()])
        return 0
    from distributed import as_completed

    from unicycle_control.tools.cluster import open_client

    seeds = args.seeds if args.seeds else list(range(args.first, args.first + args.bases))
    print(f"python {platform.python_version()}, {os.cpu_count()} cpus, load average {os.getloadavg()[0]:.2f}; "
          f"{len(seeds)} bases (seeds {seeds[0]}-{seeds[-1]}) on {args.workers} workers, rate {args.rate}", flush=True)
    start = time.perf_counter()
    results = []
    with open_client(None, workers=args.workers) as client:
        futures = [client.submit(run_base, s, args.rate, pure=False) for s in seeds]
        for i, fut in enumerate(as_completed(futures), 1):
            res = fut.result()
            results.append(res)
            print(f"[{i}/{len(seeds)} {time.perf_counter() - start:.0f} s] {line(res)}", flush=True)
            if args.out:
                with open(args.out, "a") as fh:
                    fh.write(json.dumps(res) + "\n")
    summary(results)
    print(f"wall time {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
