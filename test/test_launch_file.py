"""launch/tracking.launch.py runs what unicycle-run runs.

The ROS `launch` packages are not on PyPI, so the launch file cannot run
here. What it decides without them (arguments, validation, parameters, start
order, gates, end) is in unicycle_control.tools.launch_plan and is tested
directly; the launch file itself is loaded with stand-ins for the launch
classes (they record their arguments) and its event callbacks are driven by
hand: the nodes of graph.py start at once with the run's parameters (each
gates its own output; in real time the reference once the plant has started
stepping), the end of the experiment
stops the nodes, then the recorder, then the summary runs. The real launch
was checked by hand with the Jazzy launch/ros2cli sources (docs/workspace.md)."""
from __future__ import annotations

import importlib.util
import re
import signal
import sys
import tempfile
import types
from pathlib import Path

import pytest

from unicycle_control import graph as G
from unicycle_control import params as P
from unicycle_control.core.simulation import Experiment
from unicycle_control.tools import launch_plan as L
from unicycle_control.tools.options import apply_case

ROOT = Path(__file__).resolve().parents[1]


# --- launch_plan: arguments and the run they describe -------------------------------------------

@pytest.mark.parametrize("name, text, allowed", [
    ("case", "4", "1, 2 or 3"), ("case", "x", "1, 2 or 3"), ("saturation", "foo", "sinatan or tanh"),
    ("noise", "maybe", "true or false"), ("seed", "-1", "an integer >= 0"), ("seed", "1.5", "an integer >= 0"),
    ("duration", "0", "(0, 1e+06]"), ("duration", "nan", "(0, 1e+06]"), ("duration", "1e7", "(0, 1e+06]"),
    ("duration", "x", "(0, 1e+06]"), ("realtime", "yes", "true or false"), ("record", "no", "true or false"),
    ("json", "1", "true or false"), ("case", "", "1, 2 or 3"), ("plant", "mujoco", "model or physics"), ("physics_preset", "x", "light"), ("params_file", "/no/such/file.yaml", "an existing parameters file"),
])
def test_a_bad_argument_is_one_line_naming_it_and_its_values(name, text, allowed):
    with pytest.raises(L.LaunchArgumentError) as err:
        L.parse_arguments({name: text})
    message = str(err.value)
    assert message.startswith(f"{name}:={text} is not valid: {name} takes ") and allowed in message
    assert "\n" not in message


def test_arguments_convert_and_empty_means_the_parameters_files(tmp_path):
    values = L.parse_arguments({"case": "1", "saturation": "tanh", "noise": "True", "seed": "7", "duration": "12.5",
                                "realtime": "false", "record": "FALSE", "bag": str(tmp_path / "new"), "json": "true"})
    assert values == {"case": 1, "saturation": "tanh", "noise": True, "seed": 7, "duration": 12.5, "realtime": False,
                      "record": False, "bag": str(tmp_path / "new"), "params_file": None, "json": True,
                      "plant": None, "physics_preset": None, "trajectory": None, "waypoints": None, "view": False,
                      "law": None}
    assert L.parse_arguments({})["saturation"] is None and L.parse_arguments({})["case"] == 3


def test_every_argument_has_a_description_and_unicycle_runs_options_are_there():
    names = [a.name for a in L.ARGUMENTS]
    assert len(set(names)) == len(names)
    assert {"case", "saturation", "noise", "seed", "duration", "realtime", "record", "bag", "params_file", "plant",
            "physics_preset"} <= set(names)
    for arg in L.ARGUMENTS:
        assert arg.description and arg.allowed
        assert arg.default == "" or L.parse_arguments({arg.name: arg.default})[arg.name] is not None


def test_an_existing_bag_and_a_bad_parameters_file_are_refused(tmp_path):
    with pytest.raises(L.LaunchArgumentError, match=r"^bag:=.* takes a path that does not exist yet$"):
        L.plan({"bag": str(tmp_path)}, ROOT, tmp_path)
    bad = tmp_path / "bad.yaml"
    bad.write_text("kinematic_controller:\n  ros__parameters:\n    kx: -1.0\n")
    with pytest.raises(L.LaunchArgumentError, match=rf"^params_file:={bad}: .*kx"):
        L.plan({"params_file": str(bad)}, ROOT, tmp_path)
    with pytest.raises(L.LaunchArgumentError, match="^bag:=.*record:=false"):
        L.plan({"record": "false", "bag": str(tmp_path / "b")}, ROOT, tmp_path)
    with pytest.raises(L.LaunchArgumentError, match="^physics_preset:=heavy is not valid with plant:=model"):
        L.plan({"plant": "model", "physics_preset": "heavy"}, ROOT, tmp_path)
    short = tmp_path / "short.yaml"
    short.write_text("robot_sim:\n  ros__parameters:\n    duration: 3.0\n")
    with pytest.raises(L.LaunchArgumentError, match=r"^the experiment of these arguments and .*: robot_sim.duration \(3 s\) "
                                                    r"and reference_trajectory.duration \(200 s\) differ: give both the same "
                                                    r"value \(or use duration:=S\)$"):
        L.plan({"params_file": str(short), "record": "false"}, ROOT, tmp_path)
    L.plan({"params_file": str(short), "duration": "3", "record": "false"}, ROOT, tmp_path)  # duration:= sets both


def test_the_physics_plant_is_chosen_by_argument(tmp_path):
    run = L.plan({"physics_preset": "heavy", "record": "false"}, ROOT, tmp_path)
    assert run.params["robot_sim"]["model"] == "physics" and run.params["robot_sim"]["physics_preset"] == "heavy"
    assert L.plan({"case": "1", "record": "false"}, ROOT, tmp_path).params["robot_sim"]["model"] == "kinematic"


def test_the_law_is_chosen_by_argument(tmp_path):
    run = L.plan({"law": "kanayama", "record": "false"}, ROOT, tmp_path)
    assert run.params["kinematic_controller"]["law"] == "kanayama"
    assert L.plan({"record": "false"}, ROOT, tmp_path).params["kinematic_controller"]["law"] == "point_h"
    with pytest.raises(L.LaunchArgumentError, match="^law:=stanley is not valid: law takes "):
        L.parse_arguments({"law": "stanley"})


def test_a_waypoints_file_is_chosen_by_argument(tmp_path):
    run = L.plan({"case": "1", "waypoints": str(ROOT / "config/paths/hairpin.csv"), "record": "false"}, ROOT, tmp_path)
    ref = run.params["reference_trajectory"]
    assert ref["trajectory"] == "waypoints" and ref["waypoints"] == str((ROOT / "config/paths/hairpin.csv").absolute())
    with pytest.raises(L.LaunchArgumentError, match="waypoints takes an existing file"):
        L.plan({"waypoints": str(tmp_path / "missing.csv")}, ROOT, tmp_path)


@pytest.mark.parametrize("case", [1, 2, 3])
@pytest.mark.parametrize("saturation", ["", "tanh"])
def test_the_launched_experiment_is_unicycle_runs(case, saturation, tmp_path):
    """The case's config file plus the arguments give the experiment that
    unicycle-run (and unicycle-sim) build from the parameter table."""
    run = L.plan({"case": str(case), "saturation": saturation, "bag": str(tmp_path / "bag")}, ROOT, tmp_path)
    pip_world = apply_case(P.all_defaults(), case, saturation=saturation or None)
    assert Experiment.from_params(case, run.params) == Experiment.from_params(case, pip_world)
    assert run.bag == (tmp_path / "bag").resolve() and run.keep_bag
    assert run.params["bag_recorder"]["bag"] == str(run.bag)


@pytest.mark.parametrize("case", [1, 2, 3])
def test_lockstep_plan_starts_every_node_at_once_behind_the_nodes_own_gates(case, tmp_path):
    run = L.plan({"case": str(case), "record": "false"}, ROOT, tmp_path)
    assert [n.executable for n in run.nodes] == ["bag_recorder"] + [
        n.executable for n in G.graph_nodes(case) if n.executable != "robot_sim"] + ["robot_sim"]
    assert [n.remappings for n in run.nodes[1:]] == [
        n.remappings for n in G.graph_nodes(case) if n.executable != "robot_sim"] + [()]
    assert run.gated is None and run.end_node == "robot_sim"
    sim = run.params["robot_sim"]
    assert sim["wait_for_subscribers"] == G.odom_subscribers(case) + 1  # the controllers and the recorder
    assert sim["wait_for_truth_subscribers"] == 1
    # /clock: every node's time source (all use sim time here), the reference's own and the recorder's
    assert sim["wait_for_clock_subscribers"] == len(G.graph_nodes(case)) + 1 + 1 + 1
    assert run.params["reference_trajectory"]["wait_for_subscribers"] == 2  # the controller and the recorder
    assert run.params["kinematic_controller"]["wait_for_subscribers"] == 2  # the plant or the compensator, the recorder
    if case == 3:
        assert run.params["dynamic_compensator"]["wait_for_subscribers"] == 2
        assert run.params["dynamic_compensator"]["wait_for_theta_subscribers"] == 1
    names = set(run.params["robot_sim"]["run_nodes"].split())
    assert names == {n.name for n in G.graph_nodes(case)} | {"bag_recorder"}
    assert all(values["use_sim_time"] for values in run.params.values())
    assert run.params["bag_recorder"]["log_time"] == "header"
    assert not run.keep_bag and run.bag == tmp_path.resolve() / "bag"


def test_view_true_adds_the_view_node_and_records_its_topics(tmp_path):
    from unicycle_control.graph import VIEW_TOPICS

    run = L.plan({"case": "3", "view": "true", "record": "false"}, ROOT, tmp_path)
    names = [n.name for n in run.nodes]
    assert names[:2] == ["bag_recorder", "view_publisher"]
    assert all(f"{name}:{kind}" in run.params["bag_recorder"]["topics"] for name, kind in VIEW_TOPICS.items())
    assert run.params["view_publisher"]["wait_for_subscribers"] == 1
    assert "view_publisher" in run.params["robot_sim"]["run_nodes"].split()
    assert "view_publisher" not in [n.name for n in L.plan({"case": "3", "record": "false"}, ROOT, tmp_path).nodes]


def test_realtime_plan_starts_the_reference_last_and_ends_with_it(tmp_path):
    run = L.plan({"case": "3", "realtime": "true", "duration": "20", "record": "false"}, ROOT, tmp_path)
    assert run.gated.executable == "reference_trajectory" and run.end_node == "reference_trajectory"
    assert run.end_line == G.TRAJECTORY_ENDED
    assert not any(values["use_sim_time"] for values in run.params.values())
    assert run.params["robot_sim"]["duration"] == 0.0 and run.params["reference_trajectory"]["duration"] == 20.0


def test_the_log_lines_the_launch_waits_for_are_the_nodes():
    nodes = ROOT / "unicycle_control" / "nodes"
    assert G.PLANT_FINISHED.split(" t = ")[0] in (nodes / "robot_sim.py").read_text()
    assert G.TRAJECTORY_ENDED.split(" t = ")[0] in (nodes / "reference_trajectory.py").read_text()
    assert G.PLANT_STARTED in (nodes / "robot_sim.py").read_text()


# --- the launch file, with stand-ins for the launch classes -------------------------------------

class _Recorder:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class _Config(_Recorder):
    """LaunchConfiguration: the given value, else the declared default."""

    def perform(self, context):
        declared = {a.name: a.default for a in L.ARGUMENTS + L.ROBOT_ARGUMENTS}
        return context.get(self.args[0], declared[self.args[0]])


class _Event:
    def __init__(self, action=None, text="", returncode=0):
        self.action, self.text, self.returncode = action, text.encode(), returncode


class _Context:
    is_shutdown = False


@pytest.fixture
def launch_module(monkeypatch, tmp_path):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # the run's directory
    fakes = {
        "launch": types.SimpleNamespace(LaunchDescription=_Recorder),
        "launch.actions": types.SimpleNamespace(**{n: type(n, (_Recorder,), {}) for n in (
            "DeclareLaunchArgument", "EmitEvent", "ExecuteProcess", "LogInfo", "OpaqueFunction",
            "RegisterEventHandler", "SetEnvironmentVariable")}),
        "launch.event_handlers": types.SimpleNamespace(OnProcessExit=_Recorder, OnProcessIO=_Recorder),
        "launch.events": types.SimpleNamespace(matches_action=lambda action: ("matches", action)),
        "launch.events.process": types.SimpleNamespace(SignalProcess=_Recorder),
        "launch.substitutions": types.SimpleNamespace(LaunchConfiguration=_Config),
        "launch_ros": types.SimpleNamespace(),
        "launch_ros.actions": types.SimpleNamespace(Node=type("Node", (_Recorder,), {})),
        "launch_ros.substitutions": types.SimpleNamespace(ExecutableInPackage=_Recorder),
        "ament_index_python.packages": types.SimpleNamespace(get_package_share_directory=lambda pkg: str(ROOT)),
    }
    for name, module in fakes.items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("tracking_launch", ROOT / "launch" / "tracking.launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _of(actions, kind):
    return [a for a in actions if type(a).__name__ == kind]


def test_launch_file_declares_every_argument_with_its_values(launch_module):
    description = launch_module.generate_launch_description()
    declared = _of(description.args[0], "DeclareLaunchArgument")
    assert [(d.args[0], d.kwargs["default_value"]) for d in declared] == [(a.name, a.default) for a in L.ARGUMENTS]
    for d, arg in zip(declared, L.ARGUMENTS):
        assert arg.description in d.kwargs["description"] and arg.allowed in d.kwargs["description"]


def test_a_bad_argument_ends_the_launch_before_any_node(launch_module):
    opaque = launch_module.generate_launch_description().args[0][-1]
    with pytest.raises(L.LaunchArgumentError, match="^case:=4 is not valid: case takes 1, 2 or 3$"):
        opaque.kwargs["function"]({"case": "4"})


@pytest.mark.parametrize("case", [1, 3])
def test_launch_file_runs_the_experiment_to_its_end(launch_module, case, tmp_path):
    opaque = launch_module.generate_launch_description().args[0][-1]
    actions = opaque.kwargs["function"]({"case": str(case), "bag": str(tmp_path / "bag"), "json": "true"})
    handlers = [r.args[0] for r in _of(actions, "RegisterEventHandler")]
    started = _of(actions, "Node")
    expected = G.start_order(case, realtime=False, recorder=True)
    assert [n.kwargs["executable"] for n in started] == [s.executable for s in expected]  # all at once
    assert [n.kwargs["name"] for n in started] == [s.name for s in expected]
    assert [n.kwargs["remappings"] for n in started] == [list(s.remappings) for s in expected]
    params_file = Path(started[0].kwargs["parameters"][0])
    assert all(n.kwargs["parameters"] == [str(params_file)] for n in started)
    params = P.load_params_file(params_file)
    assert params["robot_sim"]["wait_for_subscribers"] == G.odom_subscribers(case) + 1
    assert params["bag_recorder"]["bag"] == str((tmp_path / "bag").resolve())

    def handler(kind, executable):
        return [h for h in handlers if h.kwargs["target_action"].kwargs.get("executable", h.kwargs[
            "target_action"].kwargs.get("name")) == executable and kind in h.kwargs][0].kwargs[kind]

    recorder, plant = started[0], started[-1:]
    assert not [h for h in handlers if h.kwargs["target_action"] is recorder and "on_stderr" in h.kwargs]  # no log read

    on_plant = handler("on_stderr", "robot_sim")
    assert on_plant(_Event(plant[0], "[robot_sim]: step 5")) is None
    # One at a time (graph.stop_order): the plant first, each next once the one before has gone, the recorder last.
    order = G.stop_order(started)
    assert order[0] is plant[0] and order[-1] is recorder
    stops = on_plant(_Event(plant[0], "[robot_sim]: experiment finished at t = 200 s (2000 steps)\n"))
    on_exit = handler("on_exit", "robot_sim")
    for node in order[:-1]:
        assert [s.kwargs["event"].kwargs["signal_number"] for s in stops] == [signal.SIGINT]
        assert [s.kwargs["event"].kwargs["process_matcher"][1] for s in stops] == [node]
        stops = on_exit(_Event(node), _Context())
    assert [s.kwargs["event"].kwargs["process_matcher"][1] for s in stops] == [recorder]  # last down

    (tmp_path / "bag").mkdir()  # as the recorder leaves it
    summary = _of(handler("on_exit", "bag_recorder")(_Event(recorder), _Context()), "ExecuteProcess")
    assert (tmp_path / "bag" / "params.yaml").read_text() == params_file.read_text()
    cmd = summary[0].kwargs["cmd"]
    assert cmd[0].kwargs == {"executable": "unicycle-analyze", "package": "unicycle_control"}
    assert cmd[1:] == [str((tmp_path / "bag").resolve()), "--json"]


def test_realtime_launch_starts_the_reference_once_the_plant_steps(launch_module, tmp_path):
    opaque = launch_module.generate_launch_description().args[0][-1]
    actions = opaque.kwargs["function"]({"case": "3", "realtime": "true", "duration": "5", "record": "false"})
    started = _of(actions, "Node")
    assert "reference_trajectory" not in [n.kwargs["executable"] for n in started]
    plant = [n for n in started if n.kwargs["executable"] == "robot_sim"][0]
    on_plant = [r.args[0].kwargs["on_stderr"] for r in _of(actions, "RegisterEventHandler")
                if r.args[0].kwargs["target_action"] is plant and "on_stderr" in r.args[0].kwargs][0]
    assert on_plant(_Event(plant, "[robot_sim]: real time: stepping every 0.1 s\n")) is None
    assert on_plant(_Event(plant, "[robot_sim]: all subscribers matched (/odom 3")) is None  # a line in pieces
    reference = _of(on_plant(_Event(plant, ", /ground_truth 1): starting step 0\n")), "Node")
    assert [n.kwargs["executable"] for n in reference] == ["reference_trajectory"]
    assert on_plant(_Event(plant, "anything")) is None  # started once


def test_a_node_that_fails_ends_the_launch_with_an_error(launch_module, tmp_path):
    opaque = launch_module.generate_launch_description().args[0][-1]
    actions = opaque.kwargs["function"]({"case": "2", "record": "false"})
    exits = [r.args[0].kwargs["on_exit"] for r in _of(actions, "RegisterEventHandler")
             if "on_exit" in r.args[0].kwargs and r.args[0].kwargs["target_action"].kwargs.get("executable") == "kinematic_controller"]
    node = [n for n in _of(actions, "Node") if n.kwargs["executable"] == "kinematic_controller"][0]
    with pytest.raises(RuntimeError, match="^kinematic_controller exited with status 1 before the end"):
        exits[0](_Event(node, returncode=1), _Context())
    stopping = _Context()
    stopping.is_shutdown = True  # Ctrl-C: launch stops everything, no error of ours
    assert exits[0](_Event(node, returncode=0), stopping) is None


# --- robot.launch.py ----------------------------------------------------------------------------

@pytest.fixture
def robot_module(launch_module):  # the same stand-ins
    spec = importlib.util.spec_from_file_location("robot_launch", ROOT / "launch" / "robot.launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("compensator", ["false", "true"])
def test_robot_launch_starts_the_controllers_on_the_bases_topics_in_real_time(robot_module, compensator, tmp_path):
    description = robot_module.generate_launch_description()
    declared = _of(description.args[0], "DeclareLaunchArgument")
    assert [d.args[0] for d in declared] == [a.name for a in L.ROBOT_ARGUMENTS]
    user = tmp_path / "robot.yaml"
    user.write_text("kinematic_controller:\n  ros__parameters:\n    u_max: 0.5\n"  # the compensator from the paper's theta
                    "dynamic_compensator:\n  ros__parameters:\n    theta_source: paper\n")
    nodes = description.args[0][-1].kwargs["function"]({
        "params_file": str(user), "compensator": compensator, "odom": "/diff_drive_controller/odom",
        "cmd_vel": "/diff_drive_controller/cmd_vel", "namespace": "robot1"})
    remaps = {n.kwargs["executable"]: dict(n.kwargs["remappings"]) for n in nodes}
    if compensator == "true":
        assert list(remaps) == ["reference_trajectory", "kinematic_controller", "dynamic_compensator"]
        assert remaps["kinematic_controller"] == {"cmd_vel": "cmd_vel_desired", "odom": "/diff_drive_controller/odom"}
        assert remaps["dynamic_compensator"] == {"cmd_vel": "/diff_drive_controller/cmd_vel",
                                                 "odom": "/diff_drive_controller/odom"}
    else:
        assert list(remaps) == ["reference_trajectory", "kinematic_controller"]
        assert remaps["kinematic_controller"] == {"cmd_vel": "/diff_drive_controller/cmd_vel",
                                                  "odom": "/diff_drive_controller/odom"}
    assert remaps["reference_trajectory"] == {}
    names = " ".join(remaps)
    for node in nodes:  # the user's file, then real time on top of it, then the reference's start gate
        start = [{"wait_for_subscribers": 1, "run_nodes": names}] if node.kwargs["name"] == "reference_trajectory" else []
        assert node.kwargs["parameters"] == [str(user), {"lockstep": False, "use_sim_time": False}] + start
        assert node.kwargs["namespace"] == "robot1"


@pytest.mark.parametrize("values, nodes, readers", [
    ({}, "reference_trajectory kinematic_controller", 1),
    ({"view": "true"}, "reference_trajectory kinematic_controller view_publisher", 2),
])
def test_robot_plan_starts_the_reference_once_the_launch_s_readers_listen(values, nodes, readers, tmp_path):
    """The reference's t = 0 waits for the kinematic controller (which
    subscribes once it holds odometry) and the view, the launch's own
    readers (run_nodes: any other reader is foreign to the gate); the
    other nodes get nothing beyond real time."""
    run = L.robot_plan(values)
    assert run.node_parameters == {"reference_trajectory": {"wait_for_subscribers": readers, "run_nodes": nodes}}
    assert run.parameters("reference_trajectory") == [dict(L.REAL_TIME), run.node_parameters["reference_trajectory"]]
    assert run.parameters("kinematic_controller") == [dict(L.REAL_TIME)]
    theta = tmp_path / "robot_theta.yaml"
    theta.write_text(P.render_params_yaml({"dynamic_compensator": {"theta_hat0": [0.2, 0.2, 0.0, 1.0, 0.0, 1.0],
                                                                   "theta_source": "identified"}}))
    with_compensator = L.robot_plan({"compensator": "true", "theta_file": str(theta)})
    assert with_compensator.node_parameters["reference_trajectory"]["run_nodes"] == (
        "reference_trajectory kinematic_controller dynamic_compensator")


def test_robot_launch_without_a_theta_does_not_start_the_compensator_and_says_so(robot_module, tmp_path):
    """compensator:=true with no theta of the robot (theta_source none), or
    with an identified file that recommends off: the compensator would only
    pass the command through, so the kinematic controller drives the base
    directly (one process fewer in the loop) and the launch says why in one line."""
    user, off = tmp_path / "robot.yaml", tmp_path / "robot_theta.yaml"
    user.write_text("dynamic_compensator:\n  ros__parameters:\n    u_max: 0.5\n")
    off.write_text(P.render_params_yaml({"dynamic_compensator": {"theta_hat0": [0.2, 0.2, 0.0, 1.0, 0.0, 1.0],
                                                                 "theta_source": "identified", "compensate": False}}))
    function = robot_module.generate_launch_description().args[0][-1].kwargs["function"]
    for values, cause in (({"params_file": str(user)}, "no theta of this base was given"),
                          ({"params_file": str(user), "theta_file": str(off)}, "recommends no compensation")):
        actions = function({**values, "compensator": "true", "cmd_vel": "/base/cmd_vel"})
        (log,) = _of(actions, "LogInfo")
        assert cause in log.kwargs["msg"] and "not started" in log.kwargs["msg"] and "\n" not in log.kwargs["msg"]
        remaps = {n.kwargs["executable"]: dict(n.kwargs["remappings"]) for n in _of(actions, "Node")}
        assert list(remaps) == ["reference_trajectory", "kinematic_controller"]
        assert remaps["kinematic_controller"]["cmd_vel"] == "/base/cmd_vel"
    assert not _of(function({"params_file": str(user), "compensator": "false"}), "LogInfo")
    # without a theta the launch is compensator:=false's, node for node (what a real-time pair then differs by is
    # the machine, docs/identify.md)
    def started(values):
        return [(n.kwargs["executable"], n.kwargs["name"], n.kwargs["namespace"], n.kwargs["parameters"],
                 list(n.kwargs["remappings"])) for n in _of(function(values), "Node")]
    assert started({"params_file": str(user), "compensator": "true"}) == started({"params_file": str(user),
                                                                                   "compensator": "false"})


def test_robot_launch_view_adds_the_view_publisher_on_the_bases_odometry(robot_module):
    function = robot_module.generate_launch_description().args[0][-1].kwargs["function"]
    nodes = _of(function({"view": "true", "odom": "/base/odom"}), "Node")
    assert [n.kwargs["executable"] for n in nodes] == ["reference_trajectory", "kinematic_controller", "view_publisher"]
    assert dict(nodes[-1].kwargs["remappings"]) == {"odom": "/base/odom"}
    assert "view_publisher" not in [n.kwargs["executable"] for n in _of(function({}), "Node")]


def test_robot_launch_gives_the_identified_theta_after_the_users_file(robot_module, tmp_path):
    user, theta = tmp_path / "robot.yaml", tmp_path / "robot_theta.yaml"
    user.write_text("dynamic_compensator:\n  ros__parameters:\n    u_max: 0.5\n")
    theta.write_text(P.render_params_yaml({"robot_sim": {"theta": [0.2, 0.2, 0.0, 1.0, 0.0, 1.0]},
                                           "dynamic_compensator": {"theta_hat0": [0.2, 0.2, 0.0, 1.0, 0.0, 1.0],
                                                                   "theta_source": "identified", "adapt": False}}))
    function = robot_module.generate_launch_description().args[0][-1].kwargs["function"]
    nodes = function({"params_file": str(user), "compensator": "true", "theta_file": str(theta)})
    for node in nodes:  # the user's file, the identified theta over it, real time on top
        assert node.kwargs["parameters"][:3] == [str(user), str(theta), {"lockstep": False, "use_sim_time": False}]
    with pytest.raises(L.LaunchArgumentError, match=r"^theta_file:=.* is not valid with compensator:=false"):
        function({"theta_file": str(theta)})
    bad = tmp_path / "bad.yaml"
    bad.write_text("dynamic_compensator:\n  ros__parameters:\n    theta_source: robot\n")
    with pytest.raises(L.LaunchArgumentError, match=r"^theta_file:=.*bad.yaml: .*theta_source"):
        function({"compensator": "true", "theta_file": str(bad)})


def test_the_paper_s_theta_goes_with_the_paper_s_model_and_an_identified_one_is_kept(tmp_path):
    """Case III on the paper's model starts from the paper's theta (its
    config file says so); on the physics plant, whose theta nobody gave, the
    compensator passes the command through, as unicycle-run's does."""
    assert L.plan({"record": "false"}, ROOT, tmp_path).params["dynamic_compensator"]["theta_source"] == "paper"
    assert "theta_source: paper" in (ROOT / "config" / "case3_sinatan.yaml").read_text()
    physics = L.plan({"physics_preset": "light", "record": "false"}, ROOT, tmp_path).params
    assert physics["dynamic_compensator"]["theta_source"] == "none"
    assert apply_case(P.all_defaults(), 3, physics_preset="light")["dynamic_compensator"]["theta_source"] == "none"
    identified = P.all_defaults()
    identified["dynamic_compensator"]["theta_source"] = "identified"
    for plant in ("model", "physics"):
        assert apply_case(identified, 3, plant=plant)["dynamic_compensator"]["theta_source"] == "identified"


@pytest.mark.parametrize("name, text", [("compensator", "maybe"), ("odom", "not a topic"), ("cmd_vel", ""),
                                        ("params_file", "/no/such.yaml"), ("theta_file", "/no/such.yaml"),
                                        ("namespace", "~x")])
def test_robot_launch_refuses_a_bad_argument_in_one_line(robot_module, name, text):
    function = robot_module.generate_launch_description().args[0][-1].kwargs["function"]
    allowed = {a.name: a.allowed for a in L.ROBOT_ARGUMENTS}[name]
    with pytest.raises(L.LaunchArgumentError, match=rf"^{name}:={re.escape(text)} is not valid: {name} takes {allowed}$"):
        function({name: text})


def test_after_ctrl_c_the_bag_gets_its_parameters_and_no_summary_runs(launch_module, tmp_path):
    opaque = launch_module.generate_launch_description().args[0][-1]
    actions = opaque.kwargs["function"]({"case": "1", "bag": str(tmp_path / "bag")})
    on_exit = [r.args[0].kwargs["on_exit"] for r in _of(actions, "RegisterEventHandler")
               if "on_exit" in r.args[0].kwargs and r.args[0].kwargs["target_action"].kwargs.get("executable") == "bag_recorder"][0]
    (tmp_path / "bag").mkdir()  # the recorder closed it on SIGINT
    stopping = _Context()
    stopping.is_shutdown = True
    assert on_exit(_Event(returncode=0), stopping) is None
    assert P.load_params_file(tmp_path / "bag" / "params.yaml")["robot_sim"]["model"] == "kinematic"
