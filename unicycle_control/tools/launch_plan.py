"""What ``launch/tracking.launch.py`` runs, without the launch packages.

The launch file declares :data:`ARGUMENTS`, hands their values to
:func:`plan`, and turns the :class:`Plan` into launch actions; everything
that can be decided without ``launch`` is decided here, so that it is
tested directly (the launch packages are not on PyPI) and is the same as
``unicycle-run``: the options, their validation, the parameters of the run
(:func:`unicycle_control.graph.run_parameters`), the start order, the
start of the reference in real time and the end of the experiment.

A bad value raises :class:`LaunchArgumentError` with one line that names the
argument and the values it takes; launch prints it as ``Caught exception in
launch (see debug for traceback): <line>`` and exits with status 1.
"""
from __future__ import annotations

import math
import re
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Collection, Mapping

from .. import graph as G
from .. import params as P
from ..core.compensator import compensates
from ..core.laws import LAWS
from ..core.saturation import SATURATIONS
from ..core.simulation import CASES
from ..core.trajectory import TRAJECTORIES
from .options import apply_case, apply_reference, check_durations

MAX_DURATION = P.spec("robot_sim", "duration").max  # [s] the parameter table's bound on duration


class LaunchArgumentError(ValueError):
    """A launch argument with a value it does not take (one-line message)."""


def _bool(text: str) -> bool:
    if text.lower() in ("true", "false"):
        return text.lower() == "true"
    raise ValueError


def _one_of(choices: Collection[str]) -> Callable[[str], str]:
    """A parser of an argument that takes one of ``choices`` (ValueError otherwise)."""
    def parse(text: str) -> str:
        if text in choices:
            return text
        raise ValueError
    return parse


_saturation = _one_of(SATURATIONS)
_law = _one_of(LAWS)
_plant = _one_of(("model", "physics"))
_physics_preset = _one_of(P.PHYSICS_PRESETS)
_trajectory = _one_of(TRAJECTORIES)


def _case(text: str) -> int:
    if text in {str(c) for c in CASES}:
        return int(text)
    raise ValueError


def _seed(text: str) -> int:
    if text.isdigit():
        return int(text)
    raise ValueError


def _duration(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and 0.0 < value <= MAX_DURATION):
        raise ValueError
    return value


def _params_file(text: str) -> str:
    if Path(text).is_file():
        return text
    raise ValueError


def _waypoints(text: str) -> str:
    if Path(text).is_file():
        return str(Path(text).absolute())
    raise ValueError


def _bag(text: str) -> str:
    if not Path(text).exists():
        return text
    raise ValueError


@dataclass(frozen=True)
class Argument:
    """One launch argument: ``''`` as a value means "not given" (the
    parameters file decides), otherwise ``parse`` converts the text or raises
    ValueError, and the error names ``allowed``."""

    name: str
    default: str
    description: str
    allowed: str
    parse: Callable[[str], Any]


ARGUMENTS: tuple[Argument, ...] = (
    Argument("case", "3", "paper case: 1 kinematic model only, 2 with dynamics, 3 with adaptive compensation",
             "1, 2 or 3", _case),
    Argument("saturation", "", "saturation of eq. 7 and of T(), the paper's sinatan = sin(arctan) or "
             "[16]'s tanh; empty: the parameters file's (sinatan in config/)", "sinatan or tanh", _saturation),
    Argument("law", "", "tracking law of kinematic_controller: the paper's point_h (eq. 7), kanayama (Kanayama "
             "et al. 1990) or pure_pursuit (Nav2's Regulated Pure Pursuit); empty: the parameters file's (point_h "
             "in config/)", " or ".join(LAWS), _law),
    Argument("noise", "", "add the reference model's measurement noise (seeded); empty: the parameters "
             "file's (false in config/)", "true or false", _bool),
    Argument("seed", "", "noise seed; empty: the parameters file's (0 in config/)", "an integer >= 0", _seed),
    Argument("duration", "", "simulated seconds; empty: the parameters file's (200 in config/)",
             f"a number of seconds in (0, {MAX_DURATION:g}]", _duration),
    Argument("plant", "", "the plant: the paper's model of the case, or the MuJoCo differential-drive base; "
             "empty: the parameters file's (the model in config/)", "model or physics", _plant),
    Argument("physics_preset", "", "the physics base (implies plant:=physics); empty: the parameters file's "
             "(light)", " or ".join(P.PHYSICS_PRESETS), _physics_preset),
    Argument("trajectory", "", "reference of h: a built-in curve or waypoints (with waypoints:=FILE); empty: the "
             "parameters file's (figure_eight in config/)", ", ".join(TRAJECTORIES), _trajectory),
    Argument("waypoints", "", "CSV (header x,y or t,x,y) or YAML path of h, untimed points timed within the "
             "robot's limits (implies trajectory:=waypoints; see config/paths/)", "an existing file", _waypoints),
    Argument("realtime", "false", "wall clock as on a robot (true), or lockstep simulated time, which "
             "reproduces unicycle-sim (false)", "true or false", _bool),
    Argument("record", "true", "keep the run's bag (false: it is recorded to a temporary directory for the "
             "summary and removed)", "true or false", _bool),
    Argument("bag", "", "bag directory to create (default bags/<date-time>); never overwritten",
             "a path that does not exist yet", _bag),
    Argument("view", "false", "also run view_publisher: the footprint, h, the path ahead and the trails on view/* "
             "in the odom frame, recorded, for RViz or Foxglove (docs/view.md)", "true or false", _bool),
    Argument("params_file", "", "ROS 2 parameters YAML (default: config/case<case>_<saturation>.yaml of the "
             "package); the arguments above override it", "an existing parameters file", _params_file),
    Argument("json", "false", "print the summary as one JSON object (as unicycle-analyze --json) instead of "
             "the table", "true or false", _bool),
)


def parse_arguments(values: Mapping[str, str], arguments: tuple[Argument, ...] = ARGUMENTS) -> dict[str, Any]:
    """The launch arguments' text (``{name: text}``; a missing one takes its
    default) converted; ``None`` for one left empty where its default is
    empty. Raises LaunchArgumentError naming the first bad one and what it
    takes."""
    out: dict[str, Any] = {}
    for arg in arguments:
        text = values.get(arg.name, arg.default).strip()
        try:
            if text == "" and arg.default != "":
                raise ValueError
            out[arg.name] = arg.parse(text) if text else None
        except ValueError:
            raise LaunchArgumentError(f"{arg.name}:={text} is not valid: {arg.name} takes {arg.allowed}") from None
    return out


@dataclass
class Plan:
    """A run of the experiment as the launch file starts it."""

    case: int
    realtime: bool
    params: dict[str, dict[str, Any]]  # every node's parameters: the run's params.yaml
    nodes: list[G.NodeSpec]  # start order
    #: Real time: the reference, started once the plant logs G.PLANT_STARTED (its t = 0 the robot's start);
    #: lockstep: None, every node starts at once (each gates its own output, graph.run_parameters).
    gated: G.NodeSpec | None
    end_node: str  # whose log line ``end_line`` means the experiment is over
    end_line: str
    bag: Path  # where the recorder writes (a temporary directory when not kept)
    keep_bag: bool
    json: bool

    def analyze_arguments(self) -> list[str]:
        """Arguments of ``unicycle-analyze`` for the summary at the end."""
        return [str(self.bag)] + (["--json"] if self.json else [])


def default_params_file(share_dir: str | Path, case: int, saturation: str | None) -> Path:
    """The package's parameters file of the case (``config/case3_sinatan.yaml``)."""
    return Path(share_dir) / "config" / f"case{case}_{saturation or 'sinatan'}.yaml"


def plan(values: Mapping[str, str], share_dir: str | Path, run_dir: str | Path, *, now: float | None = None) -> Plan:
    """The run the launch arguments ``values`` describe (``share_dir``: the
    package's share directory, for its config files; ``run_dir``: a directory
    of this run, for the bag that is not kept). Raises
    LaunchArgumentError with one line for a bad value or parameters file."""
    args = parse_arguments(values)
    case, realtime = args["case"], bool(args["realtime"])
    if args["physics_preset"] and args["plant"] == "model":
        raise LaunchArgumentError(f"physics_preset:={args['physics_preset']} is not valid with plant:=model: "
                                  "physics_preset takes a value only with the physics plant")
    source = args["params_file"] or default_params_file(share_dir, case, args["saturation"])
    try:
        params = P.load_params_file(source)
    except P.ParamError as exc:
        raise LaunchArgumentError(f"params_file:={source}: {exc}") from None
    params = apply_reference(params, args["waypoints"], args["trajectory"])
    try:
        params = apply_case(params, case, saturation=args["saturation"], noise=args["noise"], seed=args["seed"],
                            duration=args["duration"], plant=args["plant"], physics_preset=args["physics_preset"],
                            law=args["law"] or None)
        from ..core.simulation import Experiment

        check_durations(params, option="duration:=S")
        Experiment.from_params(case, params)  # the checks of unicycle-sim and unicycle-run
    except (P.ParamError, ValueError) as exc:
        raise LaunchArgumentError(f"the experiment of these arguments and {source}: {exc}") from None
    if realtime and params["robot_sim"]["duration"] <= 0:
        raise LaunchArgumentError("duration: realtime:=true takes a duration > 0 s")
    keep = args["record"] is not False
    if not keep and args["bag"]:
        raise LaunchArgumentError(f"bag:={args['bag']} is not valid with record:=false: bag takes a path only "
                                  "when the bag is kept")
    if keep:
        bag = Path(args["bag"] or Path("bags") / time.strftime("%Y%m%d-%H%M%S", time.localtime(now))).resolve()
        if bag.exists():  # the default name of a run in the same second
            raise LaunchArgumentError(f"bag:={bag} is not valid: bag takes a path that does not exist yet")
    else:
        bag = Path(run_dir).resolve() / "bag"
    view = bool(args["view"])
    G.run_parameters(params, case, realtime=realtime, recorder=True, monitor=(), view=view)
    params["bag_recorder"]["bag"] = str(bag)
    if view:
        params["bag_recorder"]["topics"] += G.view_recorder_topics()
    nodes = G.start_order(case, realtime=realtime, recorder=True, view=view)
    return Plan(case=case, realtime=realtime, params=params, nodes=nodes, gated=nodes[-1] if realtime else None,
                end_node="reference_trajectory" if realtime else "robot_sim",
                end_line=G.TRAJECTORY_ENDED if realtime else G.PLANT_FINISHED,
                bag=bag, keep_bag=keep, json=bool(args["json"]))


def write_params(run: Plan, directory: str | Path) -> Path:
    """The run's parameters file ``params.yaml`` (every node's section), as
    unicycle-run writes it; copied into the bag once the recorder closed it."""
    path = Path(directory) / "params.yaml"
    path.write_text(P.render_params_yaml({n: run.params[n] for n in P.NODES if n in run.params},
                                         header="Parameters of this run, written by tracking.launch.py."))
    return path


# --- robot.launch.py: the controllers on a real base -------------------------------------------

_TOPIC = re.compile(r"^[~/]?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*$")


def _topic(text: str) -> str:
    if _TOPIC.match(text):
        return text
    raise ValueError


def _namespace(text: str) -> str:
    if _TOPIC.match(text) and not text.startswith("~"):
        return text
    raise ValueError


ROBOT_ARGUMENTS: tuple[Argument, ...] = (
    Argument("view", "false", "also run view_publisher: the footprint, h, the path ahead and the trails on view/* "
             "in the odom frame, recorded, for RViz or Foxglove (docs/view.md)", "true or false", _bool),
    Argument("params_file", "", "your parameters YAML (gains, limits, reference; docs/real_robot.md); "
             "empty: the nodes' defaults", "an existing parameters file", _params_file),
    Argument("compensator", "false", "put the adaptive dynamic compensator between the kinematic controller and "
             "the base (without a theta_file to compensate from it is not started, and the launch says so)",
             "true or false", _bool),
    Argument("theta_file", "", "the parameters file unicycle-identify --out wrote for this base (its theta and "
             "the recommended compensation; docs/identify.md); needs compensator:=true",
             "an existing parameters file", _params_file),
    Argument("odom", "odom", "the base's odometry topic (nav_msgs/Odometry)", "a ROS topic name", _topic),
    Argument("cmd_vel", "cmd_vel", "the base's velocity command topic (TwistStamped, or Twist with "
             "enable_stamped_cmd_vel: false)", "a ROS topic name", _topic),
    Argument("namespace", "", "namespace of the nodes (their other topics are relative to it)",
             "a ROS namespace", _namespace),
)

# Real time on the wall clock, whatever the file says: lockstep is the simulation's.
REAL_TIME = {"lockstep": False, "use_sim_time": False}


@dataclass
class RobotPlan:
    nodes: list[G.NodeSpec]
    params_file: str | None
    namespace: str
    theta_file: str | None = None
    #: What the launch says at start-up about the nodes it chose (one line), or "".
    note: str = ""

    @property
    def node_parameters(self) -> dict[str, dict[str, Any]]:
        """Node name -> the parameters the launch sets on top of the files (:func:`start_parameters`)."""
        return start_parameters(self.nodes)

    @property
    def parameters_files(self) -> list[str]:
        """The nodes' parameters files in order: the user's, then the identified theta's."""
        return [f for f in (self.params_file, self.theta_file) if f]

    def parameters(self, name: str) -> list[Any]:
        """The ``parameters`` of node ``name``: the files, real time over
        them, then what the launch sets for that node."""
        own = self.node_parameters.get(name)
        return self.parameters_files + [dict(REAL_TIME)] + ([dict(own)] if own else [])


def start_parameters(nodes: list[G.NodeSpec]) -> dict[str, dict[str, Any]]:
    """What robot.launch.py sets for its ``nodes`` on top of the user's file:
    the reference's t = 0 waits for the kinematic controller, which
    subscribes ``reference`` once it holds odometry (nodes/kinematic_controller.py),
    so the robot does not start behind the reference by however long DDS
    discovery takes. ``run_nodes`` names the launch's nodes: another reader of
    ``reference`` (a bag_recorder, ``ros2 topic echo``) neither opens the
    gate nor misses the first reference (nodes/gate.py); the view, one of
    the launch's readers, is counted with the controller."""
    names = [n.name for n in nodes]
    readers = 1 + (G.VIEW_NODE in names)
    return {"reference_trajectory": {"wait_for_subscribers": readers, "run_nodes": " ".join(names)}}


def _load(argument: str, path: str, nodes: tuple[str, ...] = P.NODES) -> dict[str, dict[str, Any]]:
    try:
        return P.load_params_file(path, nodes)
    except P.ParamError as exc:
        raise LaunchArgumentError(f"{argument}:={path}: {exc}") from None


def compensator_values(files: list[dict[str, dict[str, Any]]]) -> dict[str, Any]:
    """dynamic_compensator's parameters from the loaded ``files`` in order,
    each setting what it gives over the ones before (a value equal to the
    default counts as not given)."""
    default = P.defaults("dynamic_compensator")
    merged = dict(default)
    for values in files:
        merged.update({k: v for k, v in values["dynamic_compensator"].items() if v != default[k]})
    return merged


def robot_plan(values: Mapping[str, str]) -> RobotPlan:
    """The nodes ``robot.launch.py`` starts for the arguments ``values``;
    LaunchArgumentError (one line) for a bad value or parameters file.

    With ``compensator:=true`` but no theta to compensate from (the files
    leave ``theta_source: none``, or the identified file recommends off),
    the compensator would only pass the command through, one more process
    in the loop: it is not started, the kinematic controller drives the base
    directly, and :attr:`RobotPlan.note` says so and what to do."""
    args = parse_arguments(values, ROBOT_ARGUMENTS)
    loaded = []
    if args["params_file"]:
        nodes = tuple(n.executable for n in G.robot_nodes(compensator=True)) + (G.VIEW_NODE,)
        loaded.append(_load("params_file", args["params_file"], nodes))
    if args["theta_file"]:
        if not args["compensator"]:
            raise LaunchArgumentError(f"theta_file:={args['theta_file']} is not valid with compensator:=false: "
                                      "theta_file takes a file only with the compensator")
        # unicycle-identify's file also holds robot_sim's theta (a simulated twin), which no node here reads.
        loaded.append(_load("theta_file", args["theta_file"]))
    compensator, note = bool(args["compensator"]), ""
    if compensator:
        comp = compensator_values(loaded)
        if not compensates(comp["compensate"], comp["theta_source"]):
            compensator = False
            note = ("compensator:=true, but " + (
                f"{args['theta_file']} recommends no compensation" if comp["theta_source"] != "none" else
                "no theta of this base was given (theta_file:=, from unicycle-identify --out; docs/identify.md)")
                + ": the compensator would pass the command through, so it is not started and the kinematic "
                "controller drives the base directly")
    nodes = G.robot_nodes(compensator=compensator, odom=args["odom"], cmd_vel=args["cmd_vel"])
    if args["view"]:
        nodes.append(G.NodeSpec(G.VIEW_NODE, (("odom", args["odom"]),) if args["odom"] != "odom" else ()))
    return RobotPlan(nodes=nodes, params_file=args["params_file"], namespace=args["namespace"] or "",
                     theta_file=args["theta_file"], note=note)


def middleware_variables(env: Mapping[str, str], *, local: bool) -> dict[str, str]:
    """The environment variables a launch file sets for its nodes, so that
    no node of it uses Fast DDS's shared-memory transport (whose files a
    killed node leaves in /dev/shm): none when the user chose the transports,
    a discovery range or a profile (``middleware.TRANSPORT_CHOICES``, their
    own profile file) or another RMW. ``local`` (tracking.launch.py): the
    nodes run as unicycle-run's (``middleware.middleware_environment``: UDPv4
    only, discovery on localhost). Otherwise (robot.launch.py: the base may
    be another host) ROS's discovery stays and only the transports are
    UDPv4's (``FASTDDS_BUILTIN_TRANSPORTS``; rmw_fastrtps replaces them
    under the LOCALHOST range)."""
    from ..nodes.middleware import TRANSPORT_CHOICES, middleware_environment, uses_default_fastdds_profile

    if not uses_default_fastdds_profile(dict(env)) or any(env.get(name) for name in TRANSPORT_CHOICES):
        return {}
    if not local:
        return {"FASTDDS_BUILTIN_TRANSPORTS": "UDPv4"}
    wanted = middleware_environment(dict(env))
    return {name: value for name, value in wanted.items() if env.get(name) != value}
