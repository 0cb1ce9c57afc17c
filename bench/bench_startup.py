"""Start-up and lockstep speed of ``unicycle-run``, side by side
with another checkout of the package, next to the DDS floor of this machine.

Per run of Case III (200 s, lockstep; the command ``scripts/run-experiment``
runs, with ``--no-record`` and with the recorder):

* the timeline of every process, from the launch [s]: spawned (a node's
  interpreter started, or in lockstep since the forked start-up: the
  launcher's fork), imports done (rclpy.init; a forked node imported
  nothing of its own), node up (endpoints created), its last endpoint
  matched before step 0 (the launcher's own node runs no executor since it
  takes its messages itself: no matched events), step 0 (the plant's first
  /clock), end (process exit);
  recorded by the probe in bench/timeline/sitecustomize.py, which wraps
  creation calls only (the hot path is not touched);
* start-up = launch to step 0, the whole command's wall time, and the
  lockstep run's real-time factor (steps x period / wall time from step 0
  to the last step, as unicycle-run prints it);
* each process's CPU time per lockstep step (sampled from /proc every 50 ms
  between step 0 and the last step), next to the wall time per step: the
  per-hop and per-callback costs;
* the DDS floor, measured in the same run: two rclpy processes bounce a
  TwistStamped / an Odometry (RELIABLE, the nodes' executor), round trips
  per second; a lockstep step is three such hops (odom -> controller ->
  compensator -> plant), so the floor allows RT/s x 2/3 steps per second.

Medians of ``--repeat`` runs (default 5), the trees' runs interleaved so that
both see the same load; the load average is printed with the figures.

    .venv/bin/python bench/bench_startup.py                       # this tree
    .venv/bin/python bench/bench_startup.py --base /tmp/base      # and another checkout beside it
"""
from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROBE = ROOT / "bench" / "timeline"
PERIOD = 0.1  # [s] Case III's step
PINGS = 3000  # round trips per floor measurement
EVENTS = ("spawn", "imported", "node", "matched", "step0", "end")


# -- one run of the launcher ---------------------------------------------------------
def launcher_module(tree: Path) -> str:
    """unicycle-run's module in a tree (tools/run_graph.py, or unicycle_control/launcher.py in older trees)."""
    return "unicycle_control.tools.run_graph" if (tree / "unicycle_control/tools/run_graph.py").exists() \
        else "unicycle_control.launcher"


def process_cpu(pid: int) -> tuple[str, float] | None:
    """(name, CPU seconds so far) of a run's process: a node by its log file
    (its stdout), else 'launcher'; None once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        out = os.readlink(f"/proc/{pid}/fd/1")
    except OSError:
        return None
    name = Path(out).stem if out.endswith(".log") else "launcher"
    return name, (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run_launcher(tree: Path, args: list[str], env: dict[str, str], timeout: float = 900) -> dict:
    """One Case III run of ``tree``'s unicycle-run (``--case 3 --json`` and
    ``args``): ``whole`` (the command's wall time [s]), ``tail`` (from the
    line it prints at the last step to its exit [s]), ``steps`` and ``wall``
    (the lockstep's, as it prints them), ``startup`` (launch to step 0 as it
    prints it [s]), ``summary`` (its JSON) and ``cpu``: samples every 50 ms,
    ``(unix time [s], {process: CPU seconds})`` for the launcher and its children."""
    import threading

    cmd = [sys.executable, "-m", launcher_module(tree), "--case", "3", "--json", *args]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, cwd=tree, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err_lines: list[str] = []
    last_step: list[float] = []

    def read_stderr() -> None:
        for line in proc.stderr:
            if " steps in " in line and not last_step:
                last_step.append(time.perf_counter())
            err_lines.append(line)

    reader = threading.Thread(target=read_stderr, daemon=True)
    reader.start()
    samples = []
    while proc.poll() is None and time.perf_counter() - t0 < timeout:
        try:
            children = Path(f"/proc/{proc.pid}/task/{proc.pid}/children").read_text().split()
        except OSError:
            children = []
        now = time.time()
        cpu = dict(filter(None, (process_cpu(pid) for pid in [proc.pid, *map(int, children)])))
        samples.append((now, cpu))
        time.sleep(0.05)
    out = proc.stdout.read()
    proc.wait(timeout=max(1.0, timeout - (time.perf_counter() - t0)))
    t_exit = time.perf_counter()
    whole = t_exit - t0
    reader.join(timeout=5.0)
    err = "".join(err_lines)
    if proc.returncode != 0:
        raise SystemExit(f"{tree}: unicycle-run failed: {err.strip()[-500:]}")
    match = re.search(r"(\d+) steps in ([0-9.]+) s wall.*start-up ([0-9.]+) s", err)
    return {"whole": whole, "tail": t_exit - last_step[0], "steps": int(match.group(1)), "wall": float(match.group(2)),
            "startup": float(match.group(3)), "summary": json.loads(out), "cpu": samples}


def cpu_between(samples: list[tuple[float, dict[str, float]]], t_a: float, t_b: float) -> dict[str, float]:
    """CPU seconds each process used from unix time ``t_a`` to ``t_b`` (the samples nearest inside)."""
    inside = [cpu for t, cpu in samples if t_a <= t <= t_b]
    if len(inside) < 2:
        return {}
    return {name: inside[-1][name] - inside[0].get(name, 0.0) for name in inside[-1]}


def run_once(tree: Path, record: bool, env: dict[str, str]) -> dict:
    """One Case III run of ``tree``'s launcher with the timeline probe:
    whole-command wall time [s], start-up [s], real-time factor, the
    per-process timeline and each process's CPU per lockstep step [us]."""
    with tempfile.TemporaryDirectory(prefix="bench-startup-") as tmp:
        tl = Path(tmp) / "tl"
        tl.mkdir()
        run_env = dict(env, UNICYCLE_TIMELINE=str(tl), PYTHONPATH=f"{PROBE}:{tree}")
        args = ["--log-dir", f"{tmp}/log"] + (["--bag", f"{tmp}/bag"] if record else ["--no-record"])
        run = run_launcher(tree, args, run_env)
        launch, timeline = read_timeline(tl)
    step0 = launch + next(iter(timeline.values()))["step0"]
    cpu = cpu_between(run["cpu"], step0, step0 + run["wall"])
    per_step = {name: c / run["steps"] * 1e6 for name, c in cpu.items()}
    return {"whole": run["whole"], "tail": run["tail"], "rtf": run["steps"] * PERIOD / run["wall"],
            "startup": next(iter(timeline.values()))["step0"],
            "timeline": timeline, "iae": run["summary"]["iae"], "cpu_per_step": per_step,
            "wall_per_step": run["wall"] / run["steps"] * 1e6}


def read_timeline(tl: Path) -> tuple[float, dict[str, dict[str, float]]]:
    """The launch (unix time [s]) and per process (node name, 'launcher'):
    the times of EVENTS from the launch [s]."""
    raw: dict[int, list[tuple[float, str, list[str]]]] = {}
    for f in tl.glob("*.tl"):
        for line in f.read_text().splitlines():
            t, event, *detail = line.split()
            raw.setdefault(int(f.stem), []).append((float(t), event, detail))
    launcher = next(pid for pid, ev in raw.items() if any(e in ("spawn", "fork") for _, e, _ in ev))
    t0 = min(t for t, e, _ in raw[launcher] if e == "python")
    names = {int(d[1]): d[0] for _, e, d in raw[launcher] if e == "spawn"}
    spawned = {d[0]: t for t, e, d in raw[launcher] if e == "spawn"}
    for t, e, d in raw[launcher]:  # forked nodes: named by their own 'node' event (several: the lockstep chain's)
        if e == "fork" and int(d[0]) in raw:
            made = [dd[0] for _, ee, dd in raw[int(d[0])] if ee == "node"]
            name = "lockstep_nodes" if len(made) > 1 else made[0] if made else d[0]
            names[int(d[0])], spawned[name] = name, t
    step0 = min(t for ev in raw.values() if ["robot_sim"] in [d for _, e, d in ev if e == "node"] for t, e, d in ev
                if e == "publish" and d == ["/clock"])
    out = {}
    for pid, ev in raw.items():
        name = names.get(pid, "launcher")
        first = lambda what: min((t for t, e, _ in ev if e == what), default=float("nan"))  # noqa: E731
        matched = [t for t, e, d in ev if e == "matched" and d[-1] != "0" and t <= step0 + 0.5]
        out[name] = {"spawn": spawned.get(name, t0) - t0, "imported": first("imported") - t0,
                     "node": first("node") - t0, "matched": (max(matched) - t0) if matched else float("nan"),
                     "step0": step0 - t0, "end": max(t for t, e, _ in ev if e == "exit") - t0}
    return t0, out


# -- the DDS floor ---------------------------------------------------------------------
def pong() -> int:
    """The echo process: answers each TwistStamped on ``ping`` with an Odometry on ``pong``."""
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry

    from unicycle_control.nodes.common import RELIABLE_DEEP, make_executor

    rclpy.init()
    node = rclpy.create_node("bench_pong")
    pub = node.create_publisher(Odometry, "pong", RELIABLE_DEEP)
    answer = Odometry()

    def on_ping(msg) -> None:
        answer.header.stamp = msg.header.stamp
        pub.publish(answer)

    node.create_subscription(TwistStamped, "ping", on_ping, RELIABLE_DEEP)
    executor = make_executor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    return 0


def ping_pong(env: dict[str, str]) -> float:
    """Round trips per second between this process and a ``pong`` process."""
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry

    from unicycle_control.nodes.common import RELIABLE_DEEP, make_executor
    from unicycle_control.nodes.middleware import middleware_environment
    from unicycle_control.tools.run_graph import MONITOR_ENV

    env = middleware_environment(dict(env))  # what the launchers' nodes run with
    os.environ.update({k: env[k] for k in MONITOR_ENV if k in env})
    child = subprocess.Popen([sys.executable, __file__, "--pong"], env=env, stdout=subprocess.DEVNULL)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("bench_ping", context=context)
        pub = node.create_publisher(TwistStamped, "ping", RELIABLE_DEEP)
        state = {"n": 0, "done": None}  # n: the round trip under way (the ping's stamp)
        msg = TwistStamped()

        def on_pong(answer) -> None:
            if answer.header.stamp.sec != state["n"]:
                return  # the answer to a ping sent again
            state["n"] += 1
            if state["n"] == 1:
                state["t0"] = time.perf_counter()  # the first round trip only warms up
            if state["n"] > PINGS:
                state["done"] = time.perf_counter()
                return
            msg.header.stamp.sec = state["n"]
            pub.publish(msg)

        sub = node.create_subscription(Odometry, "pong", on_pong, RELIABLE_DEEP)
        executor = make_executor(context)
        executor.add_node(node)
        deadline = time.monotonic() + 120
        while (pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        # Until the first answer comes, the ping is sent again (the pong's
        # writer may not have matched this reader yet).
        while state["n"] == 0 and time.monotonic() < deadline:
            pub.publish(msg)
            executor.spin_once(timeout_sec=0.2)
        while state["done"] is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        if state["done"] is None:
            raise SystemExit("the DDS ping-pong did not finish")
        return PINGS / (state["done"] - state["t0"])
    finally:
        child.terminate()
        try:
            child.wait(10)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()
        rclpy.try_shutdown(context=context)


# -- report ------------------------------------------------------------------------------
def median(values) -> float:
    return statistics.median(values)


def print_timeline(label: str, runs: list[dict]) -> None:
    """The median timeline of the runs: one row per process."""
    print(f"\n  timeline, {label} (median of {len(runs)}; s from the launch)")
    print("    " + f"{'process':22}" + "".join(f"{e:>10}" for e in EVENTS))
    for name in runs[0]["timeline"]:
        cells = [median([r["timeline"][name][e] for r in runs if name in r["timeline"]]) for e in EVENTS]
        print("    " + f"{name:22}" + "".join(f"{c:10.2f}" for c in cells))


def print_cpu(label: str, runs: list[dict]) -> None:
    """The median CPU per lockstep step of each process, next to the wall time per step [us]."""
    names = sorted({n for r in runs for n in r["cpu_per_step"]})
    if not names:
        return
    cells = {n: median([r["cpu_per_step"][n] for r in runs if n in r["cpu_per_step"]]) for n in names}
    print(f"  CPU per lockstep step, {label} [us; median of {len(runs)}]: "
          + ", ".join(f"{n} {cells[n]:.0f}" for n in names)
          + f"; sum {sum(cells.values()):.0f} on {os.cpu_count()} cores; wall {median([r['wall_per_step'] for r in runs]):.0f}")


def main() -> int:
    if sys.argv[1:] == ["--pong"]:
        return pong()
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--base", type=Path, default=None, help="another checkout to measure beside this tree")
    parser.add_argument("--no-timeline", action="store_true", help="figures only")
    args = parser.parse_args()
    from unicycle_control.tools.isolation import reserved_domain

    trees = [("this tree", ROOT)] + ([("base " + args.base.name, args.base.resolve())] if args.base else [])
    # The user's environment: each tree's launcher adds what it adds (this one a Fast DDS profile).
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    load0 = os.getloadavg()
    results: dict[tuple[str, bool], list[dict]] = {}
    floors = []
    with reserved_domain(env):
        for i in range(args.repeat):
            floors.append(ping_pong(env))
            for record in (False, True):
                for label, tree in trees:
                    results.setdefault((label, record), []).append(run_once(tree, record, env))
            print(f"run {i + 1}/{args.repeat} done (load average {os.getloadavg()[0]:.1f})", file=sys.stderr)
    load1 = os.getloadavg()
    floor_rt = median(floors)
    floor_rtf = floor_rt * 2 / 3 * PERIOD
    print(f"load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end ({os.cpu_count()} cores)")
    print(f"DDS floor: {floor_rt:.0f} round trips/s (median of {len(floors)}: "
          f"{', '.join(f'{f:.0f}' for f in floors)}) -> three hops a step allow {floor_rtf:.0f}x real time")
    for record in (False, True):
        print(f"\n{'with the recorder' if record else 'no recording (--no-record)'}:")
        for label, _ in trees:
            runs = results[(label, record)]
            rtf = median([r["rtf"] for r in runs])
            print(f"  {label:16} start-up {median([r['startup'] for r in runs]):5.2f} s, whole command "
                  f"{median([r['whole'] for r in runs]):5.2f} s (tail after the last step "
                  f"{median([r['tail'] for r in runs]):4.2f} s), lockstep {rtf:4.0f}x real time "
                  f"({rtf / floor_rtf:.0%} of the DDS floor); iae {runs[0]['iae']:.4f}")
            listed = {key: ", ".join(f"{r[key]:.{digits}f}" for r in runs)
                      for key, digits in (("startup", 2), ("whole", 2), ("tail", 2), ("rtf", 0))}
            print(f"  {'':16} runs: start-up {listed['startup']}; whole {listed['whole']}; tail {listed['tail']}; "
                  f"x {listed['rtf']}")
        for label, _ in trees:
            print_cpu(label, results[(label, record)])
        if not args.no_timeline:
            for label, _ in trees:
                print_timeline(f"{label}, {'recorder' if record else 'no recording'}", results[(label, record)])
    print("\ntargets (idle machine): start-up < 1 s; whole command <= 0.7x f685d1b's; tail after the last step "
          "< 0.5 s; lockstep >= 80x without recording, >= 65x with")
    return 0


if __name__ == "__main__":
    sys.exit(main())
