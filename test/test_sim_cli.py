"""unicycle-sim as a user runs it: a real process, its stdout and exit code."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
KEYS = ("iae", "ise", "itae", "itse", "energy", "iae_before_adaptation", "iae_after_adaptation", "theta_hat_final")


def run_sim(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "unicycle_control.tools.simulate", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env=os.environ.copy())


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
