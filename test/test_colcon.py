"""The ROS route: ``colcon build`` of this package in a fresh workspace
installs what ``ros2 run`` and ``ros2 launch`` look for, and the installed
tools run from the install space."""
from __future__ import annotations

import importlib.metadata
import importlib.util
import re
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = "unicycle_control"
# Every console script (nodes and tools): ``ros2 run`` finds them in lib/<package>.
EXECUTABLES = tuple(sorted(ep.name for ep in importlib.metadata.distribution(PKG).entry_points
                           if ep.group == "console_scripts"))
# Not part of the package source: environments, build products, caches, recordings.
IGNORE = shutil.ignore_patterns(".venv", ".venv-*", "venv", "build", "install", "log", ".git", "__pycache__", "*.egg-info",
                                ".pytest_cache", ".hypothesis", "out", "*.mcap", "*.db3", "figures")


def colcon_command() -> list[str] | None:
    if importlib.util.find_spec("colcon_core") is None:
        return None
    beside = Path(sys.executable).with_name("colcon")
    if beside.exists():
        return [str(beside)]
    found = shutil.which("colcon")
    return [found] if found else None


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    colcon = colcon_command()
    if colcon is None:
        pytest.skip("colcon is not installed (pip install colcon-common-extensions 'setuptools<80')")
    import setuptools

    if int(setuptools.__version__.split(".")[0]) >= 80:
        pytest.skip(f"colcon-core needs setuptools < 80, found {setuptools.__version__}")
    ws = tmp_path_factory.mktemp("colcon_ws")
    shutil.copytree(ROOT, ws / "src" / PKG, ignore=IGNORE)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH")}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env.get('PATH', '')}"
    proc = subprocess.run([*colcon, "build", "--event-handlers", "console_direct-"], cwd=ws, env=env,
                          capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, f"colcon build failed:\n{proc.stdout}\n{proc.stderr}"
    return ws


# The rosdep key of each runtime requirement of setup.py: upstream keys only
# (checked against ros/rosdistro's rosdep/base.yaml and python.yaml; docs/workspace.md). mcap has no key of its own: mcap-ros2-support brings it.
ROSDEP_KEYS = {
    "numpy": "python3-numpy", "scipy": "python3-scipy", "pyyaml": "python3-yaml",
    "matplotlib": "python3-matplotlib", "toppra": "python3-toppra-pip", "mcap": "mcap-ros2-support",
    "rosbags": "python3-rosbags-pip", "mujoco": "python3-mujoco-pip",
}


def test_every_runtime_requirement_has_its_rosdep_key_in_package_xml():
    import xml.etree.ElementTree as ET

    requirements = [re.match(r"[A-Za-z0-9_.-]+", r).group(0).lower()
                    for r in importlib.metadata.requires(PKG) or [] if "extra ==" not in r]
    assert requirements, "the package's metadata lists its requirements"
    missing = [r for r in requirements if r not in ROSDEP_KEYS]
    assert not missing, f"add the rosdep key of {missing} to ROSDEP_KEYS and package.xml"
    depends = {e.text for e in ET.parse(ROOT / "package.xml").getroot() if e.tag in ("exec_depend", "depend")}
    assert {ROSDEP_KEYS[r] for r in requirements} <= depends
    assert "python3-mcap-pip" not in depends  # not a rosdep key
    # The ROS wheels of the "ros" extra are ROS packages (keys of the Jazzy distribution).
    ros = [re.match(r"ros-jazzy-([a-z0-9-]+)", r).group(1).replace("-", "_")
           for r in importlib.metadata.requires(PKG) if r.startswith("ros-jazzy-")]
    assert {"rclpy", "domain_coordinator"} <= set(ros)
    assert {name for name in ros if name != "common_interfaces"} <= depends  # the messages are named one by one


def test_the_physics_and_analysis_extras_are_test_dependencies_in_package_xml():
    """package.xml follows setup.py's split: what an extra brings is not an
    exec_depend (a robot's runtime goes without it) but the tests need it."""
    import xml.etree.ElementTree as ET

    root = ET.parse(ROOT / "package.xml").getroot()
    exec_depends = {e.text for e in root if e.tag in ("exec_depend", "depend")}
    test_depends = {e.text for e in root if e.tag == "test_depend"}
    for extra in ("physics", "analysis"):
        names = [re.match(r"[A-Za-z0-9_.-]+", r).group(0).lower()
                 for r in importlib.metadata.requires(PKG) or [] if re.search(rf"extra == ['\"]{extra}['\"]", r)]
        assert names, f"setup.py has the {extra} extra"
        keys = {ROSDEP_KEYS[n] for n in names}
        assert keys <= test_depends and not keys & exec_depends, (extra, keys)


def test_executables_are_installed_where_ros2_run_looks(workspace):
    lib = workspace / "install" / PKG / "lib" / PKG
    assert {"kinematic_controller", "bag_player", "unicycle-run", "unicycle-analyze"} <= set(EXECUTABLES)
    for name in EXECUTABLES:
        exe = lib / name
        assert exe.is_file(), f"{name} missing from {lib}"
        assert os.access(exe, os.X_OK), f"{name} is not executable"


def test_ament_index_marker_and_package_xml_are_installed(workspace):
    prefix = workspace / "install" / PKG
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / PKG).is_file()
    assert (prefix / "share" / PKG / "package.xml").read_text() == (ROOT / "package.xml").read_text()


@pytest.mark.parametrize("folder, pattern", [("config", "*.yaml"), ("launch", "*.launch.py")])
def test_config_and_launch_files_are_installed_in_share(workspace, folder, pattern):
    source = sorted(p.name for p in (ROOT / folder).glob(pattern))
    installed = sorted(p.name for p in (workspace / "install" / PKG / "share" / PKG / folder).glob(pattern))
    assert installed == source
    if folder == "config":
        assert installed, "the parameters files of the cases"


def in_sourced_workspace(workspace: Path, *command: str) -> str:
    """Run ``command`` in a shell that has sourced ``install/setup.bash``; its stdout."""
    bash = shutil.which("bash")
    if bash is None:
        pytest.skip("bash is needed to source install/setup.bash")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH")}
    proc = subprocess.run([bash, "-c", 'set -e; source install/setup.bash; exec "$@"', "bash", *command],
                          cwd=workspace, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_installed_unicycle_sim_runs_from_the_install_space(workspace):
    """As a ROS user would: source the workspace, find the package prefix
    through the ament index (what ``ros2 run`` does), run the executable."""
    where = in_sourced_workspace(workspace, sys.executable, "-c", (
        "import unicycle_control, ament_index_python.packages as index; "
        f"print(unicycle_control.__file__); print(index.get_package_prefix({PKG!r}))"))
    module_file, prefix = where.split()
    install = (workspace / "install").resolve()
    assert Path(module_file).resolve().is_relative_to(install), f"imported {module_file}, not the installed package"
    assert Path(prefix).resolve() == install / PKG
    output = in_sourced_workspace(workspace, f"{prefix}/lib/{PKG}/unicycle-sim", "--case", "3", "--duration", "5", "--json")
    data = json.loads(output)
    assert data["steps"] == 50 and data["case"] == 3
    assert len(data["theta_hat_final"]) == 6
