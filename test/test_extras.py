"""The extras of setup.py: a command or node that needs a missing one says
which in one line (no traceback) and exits with status 2. Each case runs in
a subprocess whose sys.modules entry for the extra's module is None, so that
importing it fails as if it were not installed."""
from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

from unicycle_control.extras import EXTRAS

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 120  # [s] a ceiling for a hung child, not a timing claim


def run_without(module: str, prog: str, call: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    """Run ``call`` (Python source that ends the process) as the command
    ``prog``, with ``module`` made unimportable."""
    code = f"import sys\nsys.modules[{module!r}] = None\nsys.argv = [{prog!r}]\n{call}\n"
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=TIMEOUT)


def assert_names_the_extra(proc: subprocess.CompletedProcess, prog: str, extra: str, module: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr  # nothing else said, nothing started
    line = lines[0]
    assert f"[{extra}] extra" in line, line
    assert line.startswith(f"{prog}: error: "), line
    assert f"'{module}" in line.partition(" pip install ")[2], line  # the extra's requirements, quoted for a shell


def test_every_module_of_an_extra_names_an_extra_of_setup_py():
    import importlib.metadata

    extras = set(importlib.metadata.metadata("unicycle_control").get_all("Provides-Extra") or [])
    assert {extra for extra, _ in EXTRAS.values()} <= extras


def test_unicycle_sim_on_the_physics_plant_without_mujoco_names_the_physics_extra():
    proc = run_without("mujoco", "unicycle-sim", "from unicycle_control.tools.simulate import main\n"
                       "sys.exit(main(['--plant', 'physics', '--duration', '1']))")
    assert_names_the_extra(proc, "unicycle-sim", "physics", "mujoco")
    assert proc.stdout == ""


NEEDS_RCLPY = pytest.mark.skipif(importlib.util.find_spec("rclpy") is None, reason="rclpy is not installed (the ros extra)")


@NEEDS_RCLPY
@pytest.mark.parametrize("prog, call", [
    ("unicycle-run", "from unicycle_control.tools.run_graph import main\n"
                     "main(['--plant', 'physics', '--duration', '1', '--no-record'])"),
    ("robot_sim", "from unicycle_control.nodes.robot_sim import main\n"
                  "sys.exit(main(['--ros-args', '-p', 'model:=physics']))"),
])
def test_the_graph_on_the_physics_plant_without_mujoco_names_the_physics_extra(prog, call):
    """unicycle-run before it starts any node; the robot_sim node itself."""
    proc = run_without("mujoco", prog, call)
    assert_names_the_extra(proc, prog, "physics", "mujoco")


def test_unicycle_sim_figures_without_matplotlib_name_the_analysis_extra(tmp_path):
    proc = run_without("matplotlib", "unicycle-sim", "from unicycle_control.tools.simulate import main\n"
                       f"sys.exit(main(['--duration', '1', '--out', {str(tmp_path / 'out')!r}]))")
    assert_names_the_extra(proc, "unicycle-sim", "analysis", "matplotlib")


def test_unicycle_sim_without_the_extras_runs():
    """The offline simulation needs none of them."""
    code = ("import sys\nfor m in ('mujoco', 'matplotlib', 'optuna', 'cmaes', 'dask', 'distributed'):\n"
            "    sys.modules[m] = None\nsys.argv = ['unicycle-sim']\n"
            "from unicycle_control.tools.simulate import main\nsys.exit(main(['--case', '3', '--duration', '2', '--json']))\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, proc.stderr
    assert '"case": 3' in proc.stdout


@pytest.mark.parametrize("module", ["optuna", "distributed", "matplotlib"])
def test_unicycle_tune_without_a_module_of_the_tune_extra_stops_before_the_search(tmp_path, module):
    proc = run_without(module, "unicycle-tune", "from unicycle_control.tools.tune import main\n"
                       f"sys.exit(main(['--case', '3', '--trials', '1', '--seeds', '0:1', '--duration', '1', "
                       f"'--out', {str(tmp_path / 'tuned.yaml')!r}]))")
    extra = EXTRAS[module][0]
    assert_names_the_extra(proc, "unicycle-tune", extra, "matplotlib" if extra == "analysis" else module)
    assert not (tmp_path / "tuned.yaml").exists()
