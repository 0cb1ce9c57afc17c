"""unicycle-sim as a user runs it: a real process, its stdout and exit code."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from graphutil import run_tool

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("iae", "ise", "itae", "itse", "energy", "iae_before_adaptation", "iae_after_adaptation", "theta_hat_final")


def run_sim(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return run_tool("tools.simulate", *args, timeout=timeout)


def test_json_prints_exactly_one_object_with_the_indexes():
    proc = run_sim("--case", "3", "--duration", "20", "--json")
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    for key in KEYS:
        assert key in data, key
    assert len(data["theta_hat_final"]) == 6
    assert data["iae"] == pytest.approx(data["iae_before_adaptation"] + data["iae_after_adaptation"])


def test_same_seed_same_result_and_noise_changes_it():
    a = json.loads(run_sim("--duration", "20", "--noise", "--seed", "4", "--json").stdout)
    b = json.loads(run_sim("--duration", "20", "--noise", "--seed", "4", "--json").stdout)
    c = json.loads(run_sim("--duration", "20", "--json").stdout)
    assert a == b
    assert a["iae"] != c["iae"]


def test_params_file_from_config_reproduces_defaults():
    a = json.loads(run_sim("--case", "2", "--duration", "10", "--json").stdout)
    b = json.loads(run_sim("--case", "2", "--duration", "10", "--json", "--params", str(ROOT / "config/case2_sinatan.yaml")).stdout)
    assert a == b


@pytest.mark.parametrize(
    "args, needle",
    [
        (("--case", "4"), "--case"),
        (("--duration", "-1"), "--duration"),
        (("--saturation", "atan"), "--saturation"),
        (("--params", "/nonexistent/params.yaml"), "not found"),
    ],
)
def test_bad_arguments_give_one_line_error(args, needle):
    proc = run_sim(*args)
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0]
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    "text, needle",
    [
        ("kinematic_controller:\n  ros__parameters:\n    a: -0.2\n", "'a'"),
        ("kinematic_controller:\n  ros__parameters:\n    a: 0.0\n", "'a'"),
        ("robot_sim:\n  ros__parameters:\n    nonsense: 1.0\n", "nonsense"),
        ("no_such_node:\n  ros__parameters:\n    a: 1.0\n", "no_such_node"),
        ("robot_sim: [1, 2\n", "YAML"),
        ("robot_sim:\n  ros__parameters:\n    theta: [1.0, 2.0]\n", "theta"),
    ],
)
def test_bad_params_file_gives_one_line_error(tmp_path, text, needle):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    proc = run_sim("--params", str(path))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0]


def test_out_writes_csv_and_pngs(tmp_path):
    proc = run_sim("--case", "3", "--duration", "120", "--out", str(tmp_path))
    assert proc.returncode == 0, proc.stderr
    names = {p.name for p in tmp_path.iterdir()}
    assert {"series.csv", "path.png", "distance_error.png", "xy_tracking.png", "velocities.png", "parameters.png"} <= names
    for png in tmp_path.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    header = (tmp_path / "series.csv").read_text().splitlines()[0]
    assert header.startswith("t,x,y")


def _one_line(proc: subprocess.CompletedProcess, *needles: str) -> str:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


@pytest.mark.parametrize("tool", ["simulate", "run_graph"])
def test_a_duration_beyond_the_tables_cap_is_refused_by_both_tools(tool):
    proc = run_tool(f"tools.{tool}", "--duration", "1e7", *(["--no-record"] if tool == "run_graph" else []), timeout=60)
    _one_line(proc, "--duration", "1e+06")


def test_params_that_are_not_a_regular_text_file_are_one_line_naming_it(tmp_path):
    fifo = tmp_path / "params.fifo"
    os.mkfifo(fifo)
    binary = tmp_path / "params.bin"
    binary.write_bytes(bytes(range(256)) * 4)
    _one_line(run_sim("--params", "/dev/zero", timeout=30), "/dev/zero", "device")
    _one_line(run_sim("--params", str(fifo), timeout=30), str(fifo), "FIFO")  # no hang
    _one_line(run_sim("--params", str(binary), timeout=30), str(binary), "not a text file")


@pytest.mark.parametrize("kind", ["fifo", "binary"])
def test_a_node_given_such_a_params_file_says_so_in_one_line(tmp_path, kind):
    pytest.importorskip("rclpy", reason="the nodes need rclpy")
    path = tmp_path / "params"
    if kind == "fifo":
        os.mkfifo(path)
    else:
        path.write_bytes(b"\xff\xfe\x00binary" * 50)
    proc = run_tool("nodes.kinematic_controller", "--ros-args", "--params-file", path, timeout=60)
    _one_line(proc, str(path))


def test_plant_and_reference_of_different_lengths_are_refused_at_once(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("robot_sim:\n  ros__parameters:\n    duration: 3.0\n"
                      "reference_trajectory:\n  ros__parameters:\n    duration: 10.0\n")
    for tool in ("simulate", "run_graph"):
        proc = run_tool(f"tools.{tool}", "--params", params, timeout=60)
        _one_line(proc, "robot_sim.duration", "reference_trajectory.duration")


def test_json_into_a_closed_pipe_is_no_traceback():
    """``unicycle-sim --json | head -c 100`` when head is gone before the write."""
    proc = subprocess.Popen([sys.executable, "-m", "unicycle_control.tools.simulate", "--duration", "5", "--json"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=os.environ.copy())
    proc.stdout.close()  # the reader is gone
    _, err = proc.communicate(timeout=60)
    assert b"Traceback" not in err and b"BrokenPipeError" not in err, err
    assert proc.returncode == 1
