"""``unicycle-identify``: theta of your robot from bags of an excitation run.

    unicycle-identify bags/excitation --out robot_theta.yaml --plots out/identify
    unicycle-identify bags/run1 bags/run2 --json

Reads the commands the base received (cmd_vel, geometry_msgs/TwistStamped)
and the velocities it measured (the twist of odom, nav_msgs/Odometry) and
fits the model of reference [16] by least squares
(:mod:`unicycle_control.core.identification`). Prints each theta_i with its
standard error and the variance accounted for on the held-out end of the
data, and the odometry's measurement delay (estimated and reported;
``--delay`` takes a known one, or the estimate, out of the fit); says
whether dynamic compensation helps this base
(:func:`~unicycle_control.core.identification.recommendation.recommend`:
its time constants and the delay taken out against the control period);
``--out`` writes a parameters file for robot_sim (theta) and dynamic_compensator
(the recommendation's theta_hat0: the identified theta with the lags at
LEAD_SHARE of theirs, the couplings theta3, theta5 at zero and the gains
near 1 at 1; with ``theta_source: identified``, which lets the
compensator run from it, and the recommended compensate, adapt,
measurement_delay, theta_min, theta_max).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from .. import params as P
from ..extras import pyplot
from ..analysis.bag import BagError, decode, first_by_stamp, load_run_params, read_topics
from .options import ArgumentParser, fail
from .progress import each
from ..core.identification.delay import MAX_DELAY, delayed
from ..core.identification.fit import THETA_NAMES, Identification, identify
from ..core.identification.lag import refine_lags
from ..core.identification.recommendation import Recommendation, recommend
from ..core.identification.record import IdentificationError, Record, resample
from ..core.identification.validation import replay
from ..core.model import Limits

PROG = "unicycle-identify"
UNITS = ("s", "s", "s m/rad^2", "", "s/m", "")
LIMIT_NAMES = ("u_max", "w_max", "du_max", "dw_max")
NO_LIMIT = 1e9  # an acceleration limit no base reaches: the check is off


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog=PROG, description=__doc__.split("\n\n")[0].replace("``", ""))
    parser.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 directory (or .mcap file) of an excitation run")
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object on stdout: theta (the six values in order), theta_std, vaf, ...")
    parser.add_argument("--out", metavar="FILE.yaml", default=None,
                        help="write a ROS 2 parameters file: robot_sim.theta and dynamic_compensator.theta_hat0")
    parser.add_argument("--plots", metavar="DIR", default=None,
                        help="write the measured and replayed velocities of each bag as PNG here")
    parser.add_argument("--cmd-topic", default="cmd_vel", metavar="NAME",
                        help="commands topic, matched by its last name component (default cmd_vel)")
    parser.add_argument("--odom-topic", default="odom", metavar="NAME",
                        help="odometry topic, matched by its last name component (default odom)")
    parser.add_argument("--window", type=float, default=3.0, metavar="S",
                        help="Savitzky-Golay filter window [s] (default 3)")
    parser.add_argument("--period", type=float, default=None, metavar="S",
                        help="the control period the compensator will run at [s] (default: the --params file's, "
                             "else dynamic_compensator's in the bag's params.yaml, else the odometry's period)")
    parser.add_argument("--params", metavar="FILE.yaml", default=None,
                        help="the parameters file the nodes run with (robot.yaml): the control period (period of "
                             "dynamic_compensator, else kinematic_controller, else /**) and, when the bag has no "
                             "params.yaml, the limits (u_max, w_max, du_max, dw_max of the same sections)")
    parser.add_argument("--max-delay", type=float, default=MAX_DELAY, metavar="S",
                        help=f"estimate the odometry's measurement delay in [0, S] s and report it (default {MAX_DELAY:g}; "
                             "0 = do not estimate)")
    parser.add_argument("--delay", default="0", metavar="S|estimate",
                        help="the odometry's measurement delay [s] to take out of the fit and write as the "
                             "compensator's measurement_delay: known (a rolling mean of N samples at f Hz: "
                             "N / (2 f): each velocity is a difference over one update) or 'estimate' (default 0: none)")
    parser.add_argument("--rate", choices=("period", "odometry"), default=None,
                        help="odometry: then fit the lags theta1, theta2 sample by sample at the odometry's own rate "
                             "(output error, the --delay taken as the odometry's rolling mean; one bag), where they "
                             "are determined; period: the regression's only (default: odometry for one bag, period "
                             "for several)")
    parser.add_argument("--holdout", type=float, default=0.25, metavar="F",
                        help="share of each bag (its end) held out of the fit to score the model (default 0.25; 0 = none)")
    for name in LIMIT_NAMES:
        parser.add_argument(f"--{name.replace('_', '-')}", type=float, default=None, metavar="V", dest=name,
                            help=f"the base's {name} (default: robot_sim's in the bag's params.yaml, else the "
                                 f"Pioneer's {P.spec('robot_sim', name).default:g})")
    return parser


def _check_args(parser: ArgumentParser, args: argparse.Namespace) -> None:
    if not (math.isfinite(args.window) and args.window > 0.0):
        parser.error(f"--window must be a positive number of seconds, got {args.window:g}")
    if args.period is not None and not (math.isfinite(args.period) and args.period > 0.0):
        parser.error(f"--period must be a positive number of seconds, got {args.period:g}")
    if not (math.isfinite(args.max_delay) and 0.0 <= args.max_delay <= 1.0):
        parser.error(f"--max-delay must be in [0, 1] s, got {args.max_delay:g}")
    if args.delay != "estimate":
        try:
            value = float(args.delay)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and 0.0 <= value <= 1.0):
            parser.error(f"--delay must be a number of seconds in [0, 1] or 'estimate', got {args.delay!r}")
        args.delay = value
    if args.rate == "odometry" and len(args.bags) != 1:
        parser.error(f"--rate odometry takes one bag, got {len(args.bags)}")
    if args.rate is None:
        args.rate = "odometry" if len(args.bags) == 1 else "period"
    if not 0.0 <= args.holdout < 1.0:
        parser.error(f"--holdout must be in [0, 1), got {args.holdout:g}")
    for name in LIMIT_NAMES:
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value > 0.0):
            parser.error(f"--{name.replace('_', '-')} must be a positive number, got {value:g}")


def _label(path: Path) -> str:
    return path.stem if path.suffix == ".mcap" else path.name


def _file_limits(path: str | None) -> Limits:
    """The limits the nodes' parameters file sets (:func:`file_setting`), the Pioneer's for the rest."""
    pioneer = Limits()
    if not path:
        return pioneer
    found = {n: file_setting(path, n) for n in LIMIT_NAMES}
    return Limits(*(found[n][0] if found[n] is not None else getattr(pioneer, n) for n in LIMIT_NAMES))


def read_record(path: str | Path, cmd_topic: str = "cmd_vel", odom_topic: str = "odom") -> Record:
    """The :class:`Record` of one bag: commands and odometry twist on one time grid.

    Times are the header stamps (lockstep: the step times; real time: the
    node clocks, which must agree); a resent message (same stamp) counts once.
    Raises BagError or IdentificationError with one line.
    """
    path = Path(path)
    cmd_key, odom_key = cmd_topic.rsplit("/", 1)[-1], odom_topic.rsplit("/", 1)[-1]
    topics, names = read_topics(path, (cmd_key, odom_key))
    listing = ", ".join(names) or "none"
    cmd_items = topics.get(cmd_key, [])
    if not cmd_items:
        raise BagError(f"bag {path} has no {cmd_key} (the commands to identify from); topics in it: {listing}")
    cmds = decode(cmd_items, cmd_key, "twist_stamped")
    if not cmds:
        raise BagError(f"bag {path}: {cmd_key} is {cmd_items[0][0]}, not geometry_msgs/msg/TwistStamped: "
                       "unstamped commands cannot be timed (record with enable_stamped_cmd_vel: true)")
    odoms = decode(topics.get(odom_key, []), odom_key, "odometry")
    if not odoms:
        raise BagError(f"bag {path} has no {odom_key} (nav_msgs/msg/Odometry, the measured velocities); topics in it: {listing}")
    cmd_by = first_by_stamp(cmds)
    odom_by = {stamp: value[3:5] for stamp, value in first_by_stamp(odoms).items()}  # (x, y, yaw, u, w) -> (u, w)
    origin = min(odom_by)
    tc = np.array(sorted(cmd_by), dtype=np.int64)
    to = np.array(sorted(odom_by), dtype=np.int64)
    c = np.array([cmd_by[s] for s in tc], dtype=float).reshape(-1, 2)
    o = np.array([odom_by[s] for s in to], dtype=float).reshape(-1, 2)
    period = float(np.median(np.diff(to))) / 1e9 if len(to) > 1 else None
    return resample((to - origin) / 1e9, o[:, 0], o[:, 1], (tc - origin) / 1e9, c[:, 0], c[:, 1],
                    period=period, label=_label(path))


def bag_limits(path: str | Path) -> Limits | None:
    """The plant's limits from the bag's params.yaml (robot_sim), or None.

    The physics plant (``model: physics``) clips only the commanded u, w; its
    accelerations are limited by torques, not by du_max, dw_max, so those
    checks are off (NO_LIMIT) for its bags."""
    path = Path(path)
    params = load_run_params(path) if path.exists() else None
    if params is None:
        return None
    sim = params["robot_sim"]
    if sim.get("model") == "physics":
        return Limits(float(sim["u_max"]), float(sim["w_max"]), NO_LIMIT, NO_LIMIT)
    return Limits(*(float(sim[n]) for n in LIMIT_NAMES))


def control_period(path: str | Path) -> float | None:
    """dynamic_compensator's period from the bag's params.yaml, or None."""
    path = Path(path)
    params = load_run_params(path) if path.exists() else None
    return float(params["dynamic_compensator"]["period"]) if params is not None else None


#: The sections of a nodes' parameters file that give the controller's period and limits, in order.
CONTROLLER_SECTIONS = ("dynamic_compensator", "kinematic_controller", "**")


def file_setting(path: str | Path, name: str) -> tuple[float, str] | None:
    """(value, where) of ``name`` in the nodes' parameters file ``path`` (the first of
    :data:`CONTROLLER_SECTIONS` that sets it; ``where`` e.g. "robot.yaml (dynamic_compensator.period)"),
    or None. The file may hold other packages' sections (a robot's controller_manager,
    diff_drive_controller): only these are read. Raises ParamError for an unreadable file or a bad value."""
    data = P.read_params_yaml(path)
    blocks = {str(k).lstrip("/"): v for k, v in data.items()}
    for section in CONTROLLER_SECTIONS:
        block = blocks.get(section) or blocks.get("*" if section == "**" else section)
        values = block.get("ros__parameters") if isinstance(block, dict) else None
        if isinstance(values, dict) and name in values:
            value = values[name]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                raise P.ParamError(f"parameters file {path}: {section}.{name} must be a positive number, got {value!r}")
            return float(value), f"{Path(path).name} ({'/**' if section == '**' else section}.{name})"
    return None


def choose_period(args: argparse.Namespace, bags: list[str], odom_period: float) -> tuple[float, str]:
    """The control period the recommendation compares the base with, and where it came from:
    --period, the --params file, the bag's params.yaml, else (last resort) the odometry's period."""
    if args.period is not None:
        return args.period, "--period"
    if args.params:
        found = file_setting(args.params, "period")
        if found is not None:
            return found
    for bag in bags:
        value = control_period(bag)
        if value is not None:
            return value, "the bag's params.yaml (dynamic_compensator.period)"
    return odom_period, ("the odometry's period, as no controller period was given (a last resort: pass the "
                         "parameters file the nodes run with, --params robot.yaml, or --period)")

def render_yaml(result: Identification, advice: Recommendation, bags: list[str], period_source: str = "") -> str:
    """The parameters file of ``--out`` (standard ROS 2 format)."""
    theta = [float(v) for v in result.theta]
    header = (f"theta identified by {PROG} from {', '.join(bags)}\n"
              "standard errors: " + ", ".join(f"{s:.3g}" for s in result.theta_std) + "\n"
              f"held-out VAF: u {result.vaf['u']:.2f} %, w {result.vaf['w']:.2f} %\n"
              f"measurement delay: {_delay_text(result)}\n"
              f"recommended compensation: {advice.mode}: {advice.reason}\n"
              + (f"control period: {1000 * advice.period:g} ms, from {period_source}\n" if period_source else "") +
              "Use: robot_sim --ros-args --params-file THIS (a simulated twin of the robot), or\n"
              "     dynamic_compensator --ros-args --params-file robot.yaml --params-file THIS")
    comp = {"theta_hat0": theta, "theta_source": "identified", **advice.params()}
    return P.render_params_yaml({"robot_sim": {"theta": theta}, "dynamic_compensator": comp}, header=header)


def _delay_text(result: Identification) -> str:
    """The delay line: the estimate (if any) and what the fit took out."""
    est = (f"estimated {1000 * result.delay_estimate:.0f} +- {1000 * result.delay_std:.0f} ms"
           if math.isfinite(result.delay_estimate) else "not estimated")
    return f"{est}; {1000 * result.delay:.0f} ms taken out of the fit"


def print_text(result: Identification, advice: Recommendation, records: list[Record], file=None,
               period_source: str = "") -> None:
    file = file or sys.stdout
    dur = sum(r.duration for r in records)
    print(f"{len(records)} bag(s), {dur:.1f} s at {result.period:g} s; filter window {result.window:g} s", file=file)
    print(f"periods used {result.periods_used} of {result.periods_total} "
          f"({result.periods_on_limit} on a limit, left out); held out for the VAF: {result.periods_holdout}", file=file)
    for name, value, std, unit in zip(THETA_NAMES, result.theta, result.theta_std, UNITS):
        if not math.isfinite(std):
            print(f"  {name} = {value: .5g} {unit}  (unresolved at this period, see the note)", file=file)
            continue
        rel = f"  ({100.0 * std / abs(value):.1f} %)" if value != 0.0 else ""
        print(f"  {name} = {value: .5g} +- {std:.2g} {unit}{rel}", file=file)
    print(f"held-out VAF: u {result.vaf['u']:.2f} %, w {result.vaf['w']:.2f} %", file=file)
    print(f"measurement delay: {_delay_text(result)}", file=file)
    if math.isfinite(result.vaf_without_delay["u"]):
        print(f"held-out VAF without the delay taken out: u {result.vaf_without_delay['u']:.2f} %, "
              f"w {result.vaf_without_delay['w']:.2f} %", file=file)
    for note in result.notes:
        print(f"note: {note}", file=file)
    if period_source:
        print(f"control period: {1000 * advice.period:g} ms, from {period_source}", file=file)
    print(f"compensation: {advice.mode} -- {advice.reason}", file=file)


def write_plots(result: Identification, records: list[Record], limits: Limits, holdout: float, directory: Path) -> list[Path]:
    """One PNG per record: measured u, w and the identified model replayed from the commands."""
    plt = pyplot()

    directory.mkdir(parents=True, exist_ok=True)
    out = []
    for rec in records:
        u_sim, w_sim = replay(result.theta, delayed(rec, result.delay), limits)
        t = rec.t0 + rec.period * np.arange(len(rec.u))
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(10, 6))
        for ax, meas, sim, cmd, label, unit in ((axes[0], rec.u, u_sim, rec.u_cmd, "u", "m/s"),
                                                (axes[1], rec.w, w_sim, rec.w_cmd, "w", "rad/s")):
            ax.plot(t, cmd, color="0.7", lw=0.8, label=f"{label} command")
            ax.plot(t, meas, lw=0.8, label=f"{label} measured (odom)")
            ax.plot(t, sim, lw=1.0, label=f"{label} of the identified model")
            if holdout > 0.0:
                ax.axvline(rec.t0 + rec.duration * (1.0 - holdout), color="k", ls=":", lw=1, label="held out from here")
            ax.set_ylabel(f"{label} [{unit}]")
            ax.legend(loc="upper right", fontsize=8)
        axes[1].set_xlabel("t [s]")
        axes[0].set_title(f"{rec.label}: held-out VAF u {result.vaf['u']:.1f} %, w {result.vaf['w']:.1f} %")
        fig.tight_layout()
        path = directory / f"identify_{rec.label or 'record'}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        out.append(path)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _check_args(parser, args)
    try:
        records = [read_record(b, args.cmd_topic, args.odom_topic)
                   for b in each(args.bags, "reading bag", prog=PROG, enabled=not args.json)]
        given = [bag_limits(b) for b in args.bags]
        base = next((lim for lim in given if lim is not None), None) or _file_limits(args.params)
        limits = Limits(*(getattr(args, n) if getattr(args, n) is not None else getattr(base, n) for n in LIMIT_NAMES))
        result = identify(records, limits=limits, window=args.window, holdout=args.holdout, delay=args.delay,
                          max_delay=args.max_delay)
        if args.rate == "odometry":
            result = refine_lags(result, records, limits.u_max, limits.w_max)
        period, period_source = choose_period(args, args.bags, result.period)
    except (BagError, IdentificationError, P.ParamError) as exc:
        fail(PROG, str(exc))
    advice = recommend(result.theta, result.theta_std, period, result.delay)
    if args.out:
        try:
            Path(args.out).write_text(render_yaml(result, advice, args.bags, period_source))
        except OSError as exc:
            fail(PROG, f"cannot write {args.out}: {exc.strerror}")
    if args.plots:
        try:
            written = write_plots(result, records, limits, args.holdout, Path(args.plots))
        except OSError as exc:
            fail(PROG, f"cannot write to {args.plots}: {exc.strerror}")
        print(f"wrote {len(written)} plot(s) to {args.plots}", file=sys.stderr)
    if args.json:
        summary = result.summary()
        summary["bags"] = list(args.bags)
        summary["rate"] = args.rate
        summary["recommendation"] = {"mode": advice.mode, **advice.params(), "period": period,
                                     "period_source": period_source,
                                     "time_constants": list(advice.time_constants), "reason": advice.reason}
        print(json.dumps(summary))
    else:
        print_text(result, advice, records, period_source=period_source)
    return 0


if __name__ == "__main__":
    sys.exit(main())
