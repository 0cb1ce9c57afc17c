"""Pieces shared by the command-line tools: one-line errors, the experiment
options of ``unicycle-sim`` and ``unicycle-run``, and their parameters."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path
from typing import Any, NoReturn

from .. import params as P
from ..extras import require
from ..core.laws import LAWS
from ..core.saturation import SATURATIONS
from ..core.simulation import CASE_MODEL, CASES
from ..core.trajectory import TRAJECTORIES


class ArgumentParser(argparse.ArgumentParser):
    """argparse with a one-line error message (no usage dump)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def fail(prog: str, message: str, status: int = 2) -> NoReturn:
    print(f"{prog}: error: {message}", file=sys.stderr)
    sys.exit(status)


def duration_seconds(text: str) -> float:
    """--duration: a number of seconds in the parameter table's range of
    ``duration`` (the nodes refuse the same values)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    spec = P.spec("robot_sim", "duration")
    if not spec.min <= value <= spec.max:
        raise argparse.ArgumentTypeError(f"must be between {spec.min:g} and {spec.max:g} seconds, got {text}")
    return value


def add_cluster_args(parser: argparse.ArgumentParser) -> None:
    """--scheduler and --workers: where the batches run (tools/cluster.py's open_client)."""
    parser.add_argument("--scheduler", metavar="ADDR", default=None,
                        help="address of a Dask scheduler (tcp://HOST:8786); default: a local cluster of processes")
    parser.add_argument("--workers", type=int, default=None, help="local cluster: worker processes (default: one per core)")


def add_experiment_args(parser: argparse.ArgumentParser) -> None:
    """The options ``unicycle-sim`` and ``unicycle-run`` share."""
    parser.add_argument("--case", type=int, choices=CASES, default=3,
                        help="paper case: 1 kinematic model only, 2 with dynamics, 3 with adaptive compensation (default 3)")
    parser.add_argument("--saturation", choices=SATURATIONS, default=None,
                        help="saturation of eq. 7 and of T(): sinatan (the paper's, default) or tanh ([16])")
    parser.add_argument("--law", choices=LAWS, default=None,
                        help="tracking law of kinematic_controller: point_h (the paper's eq. 7, default), kanayama "
                             "(Kanayama et al. 1990) or pure_pursuit (Nav2's Regulated Pure Pursuit); see core/laws.py")
    noise = parser.add_mutually_exclusive_group()
    noise.add_argument("--noise", dest="noise", action="store_true", default=None,
                       help="add the reference model's measurement noise (seeded)")
    noise.add_argument("--no-noise", dest="noise", action="store_false", help="no measurement noise (default)")
    parser.add_argument("--seed", type=int, default=None, help="noise seed (default 0)")
    parser.add_argument("--duration", type=duration_seconds, default=None, help="simulated seconds (default 200)")
    parser.add_argument("--plant", choices=("model", "physics"), default=None,
                        help="plant: the paper's model of the case (default) or the MuJoCo base (physics)")
    parser.add_argument("--physics-preset", choices=P.PHYSICS_PRESETS, default=None,
                        help="physics base: light (default), heavy or slow_servo (implies --plant physics)")
    parser.add_argument("--trajectory", choices=TRAJECTORIES, default=None,
                        help="reference of h: a built-in curve (default figure_eight) or waypoints (with --waypoints)")
    parser.add_argument("--waypoints", metavar="FILE", default=None,
                        help="CSV (header x,y or t,x,y) or YAML path of h; untimed points are timed within the robot's limits "
                             "(implies --trajectory waypoints; see config/paths/)")
    parser.add_argument("--params", metavar="FILE", default=None,
                        help="ROS 2 parameters YAML (as under config/); options given here override it")
    parser.add_argument("--json", action="store_true", help="print exactly one JSON object with the indexes on stdout")


def experiment_params(args: argparse.Namespace) -> dict[str, dict[str, Any]]:
    """Node parameters for the options: file (or defaults), then the case and
    the explicit options on top. Raises ParamError for a bad file."""
    params = P.load_params_file(args.params) if args.params else P.all_defaults()
    params = apply_reference(params, args.waypoints, args.trajectory)
    return apply_case(params, args.case, saturation=args.saturation, noise=args.noise, seed=args.seed, duration=args.duration,
                      plant=args.plant, physics_preset=args.physics_preset, law=getattr(args, "law", None))


def apply_reference(params: dict[str, dict[str, Any]], waypoints: str | None, trajectory: str | None
                    ) -> dict[str, dict[str, Any]]:
    """The reference options on top of ``params``: a waypoints file (its
    absolute path, and ``trajectory: waypoints``), then a trajectory name."""
    params = dict(params)
    ref = params["reference_trajectory"] = dict(params["reference_trajectory"])
    if waypoints:
        ref["waypoints"], ref["trajectory"] = str(Path(waypoints).absolute()), "waypoints"
    if trajectory:
        ref["trajectory"] = trajectory
    return params


def paper_theta(theta_source: str, plant: str) -> str:
    """The compensator's theta_source on ``plant`` ('model' or 'physics'):
    the paper's theta belongs to the paper's model, so the model plant's
    compensator starts from it ('none' becomes 'paper': the paper's Case
    III) and the physics plant's does not ('paper' becomes 'none': pass the
    command through until an identified theta is given); 'identified' (a
    theta of the robot, e.g. ``--params robot_theta.yaml``) is kept."""
    if theta_source == "identified":
        return theta_source
    return "paper" if plant == "model" else "none"


def apply_case(
    params: dict[str, dict[str, Any]], case: int, *, saturation: str | None = None, noise: bool | None = None,
    seed: int | None = None, duration: float | None = None, plant: str | None = None, physics_preset: str | None = None,
    law: str | None = None,
) -> dict[str, dict[str, Any]]:
    """Set what the case decides (the plant model) and the given overrides.

    The plant is the case's model unless ``plant`` is "physics", a
    ``physics_preset`` is given, or (``plant`` None) the parameters already
    say ``model: physics``; the compensator's theta_source follows the
    plant (:func:`paper_theta`)."""
    params = {node: dict(values) for node, values in params.items()}
    sim = params["robot_sim"]
    if physics_preset is not None:
        if plant == "model":
            raise P.ParamError("--physics-preset needs the physics plant, not --plant model")
        sim["physics_preset"] = physics_preset
        plant = "physics"
    if plant is None:
        plant = "physics" if sim["model"] == "physics" else "model"
    sim["model"] = "physics" if plant == "physics" else CASE_MODEL[case]
    params["dynamic_compensator"]["theta_source"] = paper_theta(params["dynamic_compensator"]["theta_source"], plant)
    if saturation is not None:
        params["kinematic_controller"]["saturation"] = saturation
        params["dynamic_compensator"]["saturation"] = saturation
    if law is not None:
        params["kinematic_controller"]["law"] = law
    if noise is not None:
        params["robot_sim"]["noise"] = noise
    if seed is not None:
        if seed < 0:
            raise P.ParamError(f"seed must not be negative, got {seed}")
        params["robot_sim"]["noise_seed"] = seed
    if duration is not None:
        params["robot_sim"]["duration"] = duration
        params["reference_trajectory"]["duration"] = duration
    return params


def load_experiment(parser: argparse.ArgumentParser, args: argparse.Namespace):
    """(params, Experiment) for the options, or a one-line error and exit 2."""
    from ..core.simulation import Experiment

    try:
        params = experiment_params(args)
        check_durations(params)
        exp = Experiment.from_params(args.case, params)
    except (P.ParamError, ValueError) as exc:
        fail(parser.prog, str(exc))
    if exp.model == "physics":
        require("mujoco")  # before any node starts or any step is taken
    return params, exp


def check_durations(params: dict[str, dict[str, Any]], option: str = "--duration") -> None:
    """The plant and the reference must run equally long (:func:`params.duration_mismatch`):
    ParamError naming both and the ``option`` that sets both."""
    problem = P.duration_mismatch(params["robot_sim"]["duration"], params["reference_trajectory"]["duration"])
    if problem:
        raise P.ParamError(f"{problem}: give both the same value (or use {option})")


def print_summary(summary: dict[str, Any], as_json: bool = False, file=None) -> None:
    """The result of one run, for every tool: one JSON object (``--json``)
    or a table (a bag's summary also names the bag, its steps and the source
    of h)."""
    file = file or sys.stdout
    try:
        _print_summary(summary, as_json, file)
        file.flush()
    except BrokenPipeError:  # the reader went away (``| head``): nothing more to say, no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), file.fileno())
        sys.exit(1)


def _print_summary(summary: dict[str, Any], as_json: bool, file) -> None:
    import json

    from ..core.metrics import INDEX_KEYS

    if as_json:
        print(json.dumps(summary), file=file)
        return
    case = f"Case {summary['case']}" if summary.get("case") else "Case ?"
    sat = f"saturation {summary['saturation']}" if summary.get("saturation") else "saturation ?"
    noise = {True: "noise", False: "no noise"}.get(summary.get("noise"), "noise ?")
    head = f"{case}, {sat}, {noise}, {summary['duration']:g} s"
    if "bag" in summary:
        head = f"{summary['bag']}: {head} ({summary['steps']} steps, h from {summary['source']})"
    print(head, file=file)
    for key in INDEX_KEYS:
        print(f"  {key:24s} {summary[key]:12.6f}", file=file)
    print("  theta_hat_final          " + ", ".join(f"{v:.5f}" for v in summary["theta_hat_final"]), file=file)
