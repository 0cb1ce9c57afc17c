"""unicycle-sweep: the --set syntax, each run equal to unicycle-sim, and the
same numbers on a real `dask scheduler` with two `dask worker` processes as on
a local cluster of one worker."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from graphutil import run_tool
from unicycle_control import params as P
from unicycle_control.tools import simulate as sim
from unicycle_control.tools import sweep
from unicycle_control.tools.options import check_durations
from unicycle_control.tools.plan import expand, parse_seeds, parse_set

ROOT = Path(__file__).resolve().parents[1]
INDEXES = ("iae", "ise", "itae", "itse", "energy", "iae_before_adaptation", "iae_after_adaptation")


def sweep_json(capsys, *args: str) -> dict:
    assert sweep.main([*args, "--json", "--no-progress"]) == 0
    return json.loads(capsys.readouterr().out)


def sim_json(capsys, *args: str) -> dict:
    assert sim.main([*args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_set_syntax_grids_lists_ranges_and_distributions():
    assert parse_set("kinematic_controller.kx=0.1:0.4:4").values == pytest.approx((0.1, 0.2, 0.3, 0.4))
    assert parse_set("kinematic_controller.kx=0.1:0.4:3:log").values == pytest.approx((0.1, 0.2, 0.4))
    assert parse_set("kinematic_controller.kx=0.1,0.3").values == (0.1, 0.3)
    assert parse_set("*.saturation=tanh,sinatan").target.nodes == ("kinematic_controller", "dynamic_compensator")
    assert parse_set("robot_sim.theta=[1, 1, 0, 1, 0, 1]").values == ([1, 1, 0, 1, 0, 1],)
    assert parse_set("dynamic_compensator.ku=loguniform:1:10").random == ("loguniform", 1.0, 10.0)
    scaled = parse_set("robot_sim.theta[0]*=2")
    assert (scaled.target.index, scaled.target.scale, scaled.values) == (0, True, (2,))
    assert parse_seeds("3:6") == [3, 4, 5] and parse_seeds("7") == [7]


@pytest.mark.parametrize("text, needle", [
    ("kx=0.1", "NODE.PARAM"),
    ("robot.kx=0.1", "unknown node"),
    ("kinematic_controller.kz=0.1", "unknown parameter"),
    ("kinematic_controller.kx[0]=0.1", "not an array"),
    ("robot_sim.theta[6]=0.1", "out of range"),
    ("kinematic_controller.saturation*=2", "floating-point"),
    ("kinematic_controller.kx=uniform:2:1", "A < B"),
    ("kinematic_controller.kx=0:1:3:log", "positive"),
])
def test_bad_set_names_the_problem(text, needle):
    with pytest.raises(P.ParamError, match=needle):
        parse_set(text)


def test_expand_is_the_product_of_axes_samples_and_seeds_with_checked_values():
    base = P.all_defaults()
    axes = [parse_set("kinematic_controller.kx=0.1,0.2"), parse_set("robot_sim.theta*=uniform:0.7:1.3")]
    runs = expand(base, axes, [5, 6], samples=3, sample_seed=1)
    assert len(runs) == 2 * 3 * 2
    assert [r.seed for r in runs[:4]] == [5, 6, 5, 6]
    assert {r.params["kinematic_controller"]["kx"] for r in runs} == {0.1, 0.2}
    factors = [r.values[1][1] for r in runs]
    assert factors[0:6] == factors[6:12], "the same draws at every grid point"
    theta = runs[0].params["robot_sim"]["theta"]
    assert theta == pytest.approx([t * f for t, f in zip(P.defaults("robot_sim")["theta"], factors[0])])
    assert all(0.7 <= f <= 1.3 for f in factors[0])
    with pytest.raises(P.ParamError, match="must be > 0.0"):
        expand(base, [parse_set("kinematic_controller.kx=-0.1,0.1")], [0])
    with pytest.raises(P.ParamError, match="given twice"):
        expand(base, [parse_set("kinematic_controller.kx=1"), parse_set("kinematic_controller.kx=2")], [0])


@pytest.mark.parametrize("case", [1, 3])
def test_each_run_equals_unicycle_sim_with_the_same_options_and_seed(capsys, tmp_path, case):
    options = ["--case", str(case), "--noise", "--duration", "30", "--saturation", "tanh"]
    out = sweep_json(capsys, *options, "--seeds", "2:4", "--workers", "1",
                     "--set", "kinematic_controller.kx=0.1,0.3", "--set", "dynamic_compensator.lu=2.0")
    assert len(out["runs"]) == 4 and out["wall_s"] > 0.0
    for run in out["runs"]:
        values = dict(run["set"])
        params = {"kinematic_controller": {"ros__parameters": {"kx": values["kinematic_controller.kx"]}},
                  "dynamic_compensator": {"ros__parameters": {"lu": values["dynamic_compensator.lu"]}}}
        path = tmp_path / "run.yaml"
        path.write_text(json.dumps(params))  # JSON is YAML
        single = sim_json(capsys, *options, "--seed", str(run["seed"]), "--params", str(path))
        for key in INDEXES:
            assert run[key] == pytest.approx(single[key], rel=1e-9, abs=1e-12), (run["seed"], values, key)
        assert run["theta_hat_final"] == pytest.approx(single["theta_hat_final"], rel=1e-9, abs=1e-12)
        for key in ("case", "saturation", "noise", "duration", "steps"):
            assert run[key] == single[key], key


def test_bad_options_give_one_line_and_status_2():
    proc = run_tool("tools.sweep", "--set", "robot_sim.substeps=0", timeout=60)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip().splitlines() == ["unicycle-sweep: error: --set robot_sim.substeps: parameter 'substeps' must be >= 1, got 0"]


def test_a_set_that_makes_plant_and_reference_differ_in_duration_is_one_line(capsys):
    """options.check_durations on every run, as unicycle-sim on its one run; '*.duration' sets both."""
    with pytest.raises(SystemExit) as exc:
        sweep.main(["--set", "robot_sim.duration=5,10", "--no-progress"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["unicycle-sweep: error: robot_sim.duration (5 s) and reference_trajectory.duration (200 s) differ: "
                   "give both the same value (or use --duration or --set '*.duration=S')"], err
    runs = expand(P.all_defaults(), [parse_set("*.duration=5,10")], [0])
    for run in runs:
        check_durations(run.params)


def _dask_cli() -> str:
    local = Path(sys.executable).with_name("dask")
    found = str(local) if local.exists() else shutil.which("dask")
    if not found:
        pytest.skip("the `dask` command (package distributed) is not installed")
    return found


@pytest.fixture
def dask_cluster(tmp_path):
    """A `dask scheduler` and two `dask worker` processes on 127.0.0.1 (free ports); yields the address."""
    from distributed import Client

    dask = _dask_cli()
    file = tmp_path / "scheduler.json"
    env = dict(os.environ, DASK_DISTRIBUTED__WORKER__DAEMON="False")
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, cwd=ROOT)
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address", "127.0.0.1:0",
                               "--scheduler-file", str(file)], **quiet)]
    try:
        deadline = time.monotonic() + 60.0
        while not file.exists() or not file.read_text().strip():
            assert procs[0].poll() is None, "the scheduler exited"
            assert time.monotonic() < deadline, "no scheduler file after 60 s"
            time.sleep(0.05)
        for _ in range(2):
            procs.append(subprocess.Popen([dask, "worker", "--scheduler-file", str(file), "--host", "127.0.0.1",
                                           "--nthreads", "1", "--nworkers", "1", "--dashboard-address", "127.0.0.1:0", "--no-nanny"], **quiet))
        address = json.loads(file.read_text())["address"]
        client = Client(address, timeout="30s")
        client.wait_for_workers(2, timeout=60)
        client.close()
        yield address
    finally:
        # The workers first, each leaving the scheduler it is still connected to; a worker
        # whose scheduler went first keeps trying to reach it until it is killed.
        for group in (procs[1:], procs[:1]):
            for proc in group:
                proc.terminate()
            for proc in group:
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()


def test_two_dask_workers_give_exactly_what_one_local_worker_gives(capsys, dask_cluster):
    options = ["--case", "3", "--noise", "--duration", "20", "--seeds", "0:12", "--batch-size", "6",
               "--set", "dynamic_compensator.ku=2,4", "--set", "robot_sim.theta*=uniform:0.7:1.3", "--samples", "2"]
    proc = run_tool("tools.sweep", *options, "--scheduler", dask_cluster, "--json", timeout=120)
    assert proc.returncode == 0, proc.stderr
    remote = json.loads(proc.stdout)
    assert remote["workers"] == 2 and remote["batches"] == 8
    assert "8/8 batches" in proc.stderr, "the progress bar reached the end"
    local = sweep_json(capsys, *options, "--workers", "1")
    assert local["workers"] == 1
    assert len(remote["runs"]) == 48
    assert remote["runs"] == local["runs"]


def test_unreachable_scheduler_is_one_line():
    proc = run_tool("tools.sweep", "--duration", "1", "--scheduler", "tcp://127.0.0.1:9", timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("unicycle-sweep: error: cannot reach the Dask scheduler at tcp://127.0.0.1:9")
