"""launch/tracking.launch.py starts what unicycle-run starts.

The ROS `launch` packages are not on PyPI, so the file cannot run here; this
test loads it with small stand-ins for the four launch classes it uses
(they only record their arguments) and compares the nodes, remappings and
parameters files it would start with the launcher's graph."""
from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest

from unicycle_control.graph import graph_nodes, odom_subscribers

ROOT = Path(__file__).resolve().parents[1]


class _Recorder:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Config(_Recorder):
    def perform(self, context):
        return context[self.args[0]]


@pytest.fixture
def launch_module(monkeypatch):
    fakes = {
        "launch": types.SimpleNamespace(LaunchDescription=_Recorder),
        "launch.actions": types.SimpleNamespace(DeclareLaunchArgument=_Recorder, OpaqueFunction=_Recorder),
        "launch.substitutions": types.SimpleNamespace(LaunchConfiguration=_Config),
        "launch_ros": types.SimpleNamespace(),
        "launch_ros.actions": types.SimpleNamespace(Node=_Recorder),
        "ament_index_python.packages": types.SimpleNamespace(get_package_share_directory=lambda pkg: f"/share/{pkg}"),
    }
    for name, module in fakes.items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("tracking_launch", ROOT / "launch" / "tracking.launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("case", [1, 2, 3])
def test_launch_file_starts_the_launchers_nodes_with_the_cases_params(launch_module, case):
    description = launch_module.generate_launch_description()
    declared = {a.args[0]: a.kwargs["default_value"] for a in description.args[0] if "default_value" in a.kwargs}
    assert declared == {"case": "3", "saturation": "sinatan", "params_file": ""}
    opaque = description.args[0][-1]
    nodes = opaque.kwargs["function"]({"case": str(case), "saturation": "tanh", "params_file": ""})
    expected = graph_nodes(case)
    assert [n.kwargs["executable"] for n in nodes] == [s.executable for s in expected]
    assert [n.kwargs["name"] for n in nodes] == [s.name for s in expected]
    assert [n.kwargs["remappings"] for n in nodes] == [list(s.remappings) for s in expected]
    for node in nodes:
        assert node.kwargs["parameters"][0] == f"/share/unicycle_control/config/case{case}_tanh.yaml"
        assert (ROOT / "config" / f"case{case}_tanh.yaml").exists()
    sim = [n for n in nodes if n.kwargs["executable"] == "robot_sim"][0]
    assert sim.kwargs["parameters"][1] == {"wait_for_subscribers": odom_subscribers(case)}
