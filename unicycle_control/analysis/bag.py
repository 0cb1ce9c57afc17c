"""Bags of a run -> the time series and indexes of ``unicycle-sim``.

A bag (rosbag2 directory or a bare ``.mcap``) holding the topics of
docs/interfaces.md is read with the rosbags AnyReader and its CDR decoder
(no ROS needed) and turned, by :func:`.series.tracking_series`, into the rows of :func:`unicycle_control.core.simulation.simulate`,
with the same conventions:

* rows k = 0..N-1 are the ground-truth stamps t_k < duration (the final state
  at t_N is published but has no row), duplicates of a stamp (a lockstep
  resend) counted once;
* point h = B + a (cos psi, sin psi) from the pose of base_link
  (:func:`~unicycle_control.core.geometry.h_from_base`, ``a`` of the plant);
* d_k = |hd(t_k) - h(t_k)|, hd the reference with the same header stamp
  (a real-time run, stamped with wall clocks: the latest reference stamped
  at or before t_k, and the commands sent during the step); t = 0 at
  :func:`.series.time_origin`;
* energy from the true u, w (the twist of ``ground_truth``);
* indexes by :func:`~unicycle_control.core.metrics.performance_indexes`.

Without ``ground_truth`` the measured ``odom`` stands in (noisy when the
run had noise); the result says so (``source``). Parameters come from
``params.yaml`` next to the bag (the run's parameters file, standard ROS 2
format), else from the caller, else the defaults of the parameter table.

``theta_hat`` carries the estimate *used* at each step; the estimate after
the last step (``theta_hat_final`` of ``unicycle-sim``) is that estimate
moved by the last step of the adaptive law, which is replayed here with the
core's compensator from the recorded inputs.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass, field
from pathlib import Path
from functools import lru_cache
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .. import graph as G
from .. import params as P
from ..core.geometry import ns_to_seconds, quaternion_to_yaw, seconds_to_ns, step_time_ns
from .bagfile import bag_path_problem, reindex_hint
from .series import SeriesError, is_sim_time, series_indexes, step_period, time_origin, tracking_series

PARAMS_FILE = "params.yaml"
#: odom messages decoded from the end of a run with ground_truth: the final
#: state, the last two steps and room for resends (decoding all costs 1/6 of
#: the analysis).
ODOM_TAIL = 12
#: The topics the analysis reads: the run's (graph.TOPIC_TYPES) but /clock.
TOPICS = tuple(name for name in G.TOPIC_TYPES if name != "clock")


class BagError(Exception):
    """The bag cannot be analysed (message is one line naming what is wrong)."""


@dataclass
class BagRun:
    """One analysed bag: rows of the run, its indexes and what was assumed."""

    path: Path
    series: dict[str, np.ndarray]
    summary: dict[str, Any]
    notes: list[str] = field(default_factory=list)
    adapt_start: float = 100.0
    case: int | None = None

    @property
    def label(self) -> str:
        return self.path.stem if self.path.suffix == ".mcap" else self.path.name


# -- reading ---------------------------------------------------------------------
def _topic_key(topic: str) -> str:
    return topic.rsplit("/", 1)[-1]


def read_topics(path: Path, wanted: Iterable[str] = TOPICS) -> tuple[dict[str, list[tuple[str, bytes]]], list[str]]:
    """The raw CDR payloads of the ``wanted`` topics (matched by the last name
    component, so a namespaced run works too), in bag order.

    Returns ``({name: [(msgtype, payload), ...]}, all topic names in the
    bag)``; raises BagError for
    anything that is not a readable bag.
    """
    from rosbags.highlevel import AnyReader

    path = Path(path)
    problem = bag_path_problem(path)
    if problem:
        raise BagError(problem)
    wanted = set(wanted)
    out: dict[str, list[tuple[str, bytes]]] = {}
    try:
        with AnyReader([path]) as reader:
            names = sorted({c.topic for c in reader.connections})
            conns = [c for c in reader.connections if _topic_key(c.topic) in wanted]
            for conn, _, raw in reader.messages(connections=conns):
                out.setdefault(_topic_key(conn.topic), []).append((conn.msgtype, raw))
    except Exception as exc:  # rosbags raises many kinds for a damaged file
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise BagError(f"cannot read bag {path}: {text}; {reindex_hint(path)}") from None
    return out, names


# -- decoding --------------------------------------------------------------------
#: The message type of each kind the analysis decodes: that of the run's topic of the kind.
_KIND_TYPES = {"odometry": G.TOPIC_TYPES["odom"], "twist_stamped": G.TOPIC_TYPES["cmd_vel"],
               "reference": G.TOPIC_TYPES["reference"], "float64_array": G.TOPIC_TYPES["theta_hat"]}


@lru_cache(maxsize=1)
def typestore():
    """The rosbags Jazzy type store (it holds every type the analysis reads)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def load_decoders() -> None:
    """Make the decoders of every type :func:`decode` reads ahead (rosbags generates them at first use)."""
    store = typestore()
    for msgtype in _KIND_TYPES.values():
        store.get_msgdef(msgtype)


def _ns(t) -> int:
    """Integer nanoseconds of a decoded builtin_interfaces Time or Duration."""
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def _fields(msg, kind: str):
    """The fields the analysis needs of one decoded message."""
    if kind == "odometry":
        p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        return _ns(msg.header.stamp), (float(p.x), float(p.y), quaternion_to_yaw(q.x, q.y, q.z, q.w),
                             float(tw.linear.x), float(tw.angular.z))
    if kind == "twist_stamped":
        return _ns(msg.header.stamp), (float(msg.twist.linear.x), float(msg.twist.angular.z))
    if kind == "reference":
        if not msg.points or not msg.points[0].transforms:
            raise ValueError("no point with a transform")
        tr = msg.points[0].transforms[0].translation
        return _ns(msg.header.stamp), (float(tr.x), float(tr.y), _ns(msg.points[0].time_from_start))
    return tuple(float(v) for v in msg.data)


def decode(items: Sequence[tuple[str, bytes]], topic: str, kind: str, start: int = 0) -> list:
    """Decode the messages of one kind on ``topic`` (others are skipped) with
    the rosbags CDR decoder. A message that does not decode, or whose pose,
    twist or reference is not finite, is a BagError naming the topic and the
    message's index on it (NaN would make every index NaN); ``items`` start
    at message ``start`` of the topic."""
    msgtype = _KIND_TYPES[kind]
    deserialize = typestore().deserialize_cdr
    out = []
    for index, (t, raw) in enumerate(items, start):
        if t != msgtype:
            continue
        try:
            value = _fields(deserialize(bytes(raw), msgtype), kind)
        except Exception as exc:  # rosbags raises many kinds for a damaged payload
            text = " ".join(str(exc).split()) or type(exc).__name__
            raise BagError(f"cannot decode message {index} on {topic} ({msgtype}, {len(raw)} bytes): {text}") from None
        numbers = value[1] if kind != "float64_array" else ()
        if not all(math.isfinite(v) for v in numbers):
            raise BagError(f"message {index} on {topic} ({msgtype}) holds a non-finite value: {numbers}")
        out.append(value)
    return out


def first_by_stamp(items: Sequence[tuple[int, Any]]) -> dict[int, Any]:
    """{stamp: value} keeping the first message of each stamp (resends repeat it)."""
    out: dict[int, Any] = {}
    for stamp, value in items:
        out.setdefault(stamp, value)
    return out


def load_run_params(bag: Path) -> dict[str, dict[str, Any]] | None:
    """The run's parameters from ``params.yaml`` next to the bag, or None."""
    directory = bag if bag.is_dir() else bag.parent
    path = directory / PARAMS_FILE
    if not path.is_file():
        return None
    try:
        return P.load_params_file(path, recorded=True)
    except P.ParamError as exc:
        raise BagError(f"{exc}") from None


def run_duration(params: Mapping[str, Mapping[str, Any]]) -> float:
    """The experiment's length [s]: the plant's duration, or (real time, where
    the plant runs until stopped) the reference's; 0 = not known."""
    sim_d = float(params["robot_sim"]["duration"])
    return sim_d if sim_d > 0 else float(params["reference_trajectory"]["duration"])


# -- analysis --------------------------------------------------------------------
def analyze(path: str | Path, *, a: float | None = None, adapt_start: float | None = None,
            window: tuple[float, float] | None = None) -> BagRun:
    """Series and indexes of one bag. Explicit ``a``/``adapt_start`` override
    the bag's params.yaml, which overrides the parameter table's defaults;
    ``window = (start, end)`` keeps the rows with start <= t < end."""
    path = Path(path)
    topics, names = read_topics(path)
    return analyze_topics(topics, load_run_params(path), path=path, names=names, a=a, adapt_start=adapt_start,
                          window=window)


def analyze_topics(topics: Mapping[str, Sequence[tuple[str, bytes]]], run_params: Mapping | None, *,
                   path: Path, names: Sequence[str] = (), a: float | None = None, adapt_start: float | None = None,
                   window: tuple[float, float] | None = None) -> BagRun:
    """The analysis of :func:`analyze` on raw payloads ``{topic: [(msgtype,
    cdr), ...]}`` in arrival order: a bag's, or what ``unicycle-run``'s own
    subscriptions received (so the launcher and ``unicycle-analyze`` give one
    answer). ``run_params`` are the run's node parameters (None: defaults)."""
    notes: list[str] = []
    params = run_params or P.all_defaults()
    if run_params is None:
        notes.append(f"no {PARAMS_FILE} next to the bag: parameters not given as options are the defaults")
    sim, comp = params["robot_sim"], params["dynamic_compensator"]
    a = float(sim["a"] if a is None else a)
    adapt_start = float(comp["adapt_start"] if adapt_start is None else adapt_start)
    if not (a > 0.0 and math.isfinite(a)):
        raise BagError(f"a must be a positive number of metres, got {a}")

    def listing() -> str:
        return ", ".join(names) or "none"

    refs = first_by_stamp(decode(topics.get("reference", []), "reference", "reference"))
    if not refs:
        raise BagError(f"bag {path} has no messages on reference (needed for hd); topics in it: {listing()}")
    source = "ground_truth" if topics.get("ground_truth") else "odom"
    truth = first_by_stamp(decode(topics.get(source, []), source, "odometry"))
    if not truth:
        raise BagError(f"bag {path} has no messages on ground_truth or odom (needed for h); topics in it: {listing()}")
    if source == "odom":
        notes.append("no ground_truth in the bag: using the measured odom (noisy if the run had noise)")
    odom_items = topics.get("odom", [])
    if source == "odom":
        odom = truth
    elif run_params is None:  # all of it, to tell whether the run had noise
        odom = first_by_stamp(decode(odom_items, "odom", "odometry"))
    else:  # the last steps, for the last step of the adaptive law (_final_estimate)
        tail = max(0, len(odom_items) - ODOM_TAIL)
        odom = first_by_stamp(decode(odom_items[tail:], "odom", "odometry", tail))

    # Lockstep stamps are sim time from 0 and shared by the messages of a step;
    # real-time stamps are wall clock and each node stamps with its own
    # clock, so messages are matched in time (series.tracking_series).
    lockstep = is_sim_time(min(truth))
    try:
        origin = time_origin(truth, refs, [k - v[2] for k, v in refs.items() if v[2] > 0])  # stamp - trajectory time
    except SeriesError as exc:
        raise BagError(f"bag {path}: {exc}") from None
    duration = run_duration(params) if run_params is not None else 0.0
    if duration <= 0:  # the last ground-truth message is the final state, t_N
        duration = ns_to_seconds(max(truth) - origin)
        notes.append(f"duration taken from the last {source} stamp: {duration:g} s")
    candidates = [s_ for s_ in truth if 0.0 <= ns_to_seconds(s_ - origin) < duration - 1e-12]
    try:
        series = tracking_series(((k, v[0], v[1]) for k, v in refs.items()), ((k, *v) for k, v in truth.items()), a=a,
                                 duration=duration, exact=lockstep, start_ns=origin)
    except SeriesError:
        raise BagError(f"bag {path}: no step has both {source} and reference "
                       f"{'with the same stamp' if lockstep else 'before it'}") from None
    if len(series["t"]) < len(candidates):
        first = min(set(candidates) - set(series["stamp"].tolist()))
        notes.append(f"{len(candidates) - len(series['t'])} of {len(candidates)} steps have no reference "
                     f"{'with their stamp' if lockstep else 'before them'} (first at "
                     f"t = {ns_to_seconds(first - origin):g} s): left out")
    if window is not None:
        keep = (series["t"] >= window[0]) & (series["t"] < window[1])
        if not keep.any():
            raise BagError(f"bag {path}: no step in the window {window[0]:g} .. {window[1]:g} s")
        series = {k: v[keep] for k, v in series.items()}
    keys = series.pop("stamp").tolist()
    n = len(keys)
    end_ns = origin + seconds_to_ns(duration)

    # Commands: (ud, wd) from cmd_vel_desired in Case III, from cmd_vel in I and II.
    cmd_list = decode(topics.get("cmd_vel", []), "cmd_vel", "twist_stamped")
    cmd = first_by_stamp(cmd_list)
    desired = first_by_stamp(decode(topics.get("cmd_vel_desired", []), "cmd_vel_desired", "twist_stamped"))
    thetas = decode(topics.get("theta_hat", []), "theta_hat", "float64_array")
    case3 = bool(desired) or bool(thetas)
    kin_cmd = desired if desired else cmd
    if topics.get("cmd_vel") and not cmd:
        notes.append("cmd_vel is not stamped (Twist): u_ref, w_ref left empty")
    period = float(sim["period"]) if run_params is not None and lockstep else step_period(series["t"]) if n > 1 \
        else float(P.spec("robot_sim", "period").default)
    kin_of, cmd_of = _match(kin_cmd, keys, lockstep, end_ns=end_ns), _match(cmd, keys, lockstep, end_ns=end_ns)
    series.update(ud=_column(kin_of, 0), wd=_column(kin_of, 1), u_ref=_column(cmd_of, 0), w_ref=_column(cmd_of, 1))
    theta_final: tuple[float, ...] = tuple(float(v) for v in comp["theta_hat0"])
    if case3:
        theta_by_stamp = _theta_by_stamp(thetas, [s_ for s_, _ in cmd_list], notes)
        if theta_by_stamp is not None:
            matched = _match(theta_by_stamp, keys, lockstep, end_ns=end_ns)
            nan6 = (math.nan,) * 6
            series["theta_hat"] = np.array([v if v is not None else nan6 for v in matched], dtype=float).reshape(n, 6)
            if lockstep:
                theta_final = _final_estimate(theta_by_stamp, desired, odom, keys, origin, comp, adapt_start, notes)
            elif matched[-1] is not None:  # real time: the estimate sent in answer to the last step
                theta_final = matched[-1]
        elif thetas:
            theta_final = thetas[-1]

    indexes = series_indexes(series, adapt_start, period)
    case = _case(run_params, case3)
    summary: dict[str, Any] = dict(indexes)
    summary["theta_hat_final"] = [float(v) for v in theta_final]
    summary["case"] = case
    summary["saturation"] = params["kinematic_controller"]["saturation"] if run_params is not None else None
    summary["noise"] = bool(sim["noise"]) if run_params is not None else _noise_seen(truth, odom, source)
    summary["duration"] = float(duration)
    summary["steps"] = n
    summary["bag"] = str(path)
    summary["source"] = source
    summary["period"] = period
    if window is not None:
        summary["window"] = [float(window[0]), float(window[1])]
    return BagRun(path, series, summary, notes, adapt_start, case)


def _match(values: Mapping[int, Any], keys: Sequence[int], exact: bool, end_ns: int | None = None) -> list:
    """What a node sent in answer to each row stamp, or None. Lockstep
    (``exact``): the value with that stamp. Real time: the latest value
    stamped in [this row, next row) (the last row: up to ``end_ns``)."""
    if exact:
        return [values.get(k) for k in keys]
    stamps = sorted(values)
    out = []
    for i, k in enumerate(keys):
        end = keys[i + 1] if i + 1 < len(keys) else end_ns
        j = (bisect.bisect_left(stamps, end) if end is not None else len(stamps)) - 1
        out.append(values[stamps[j]] if j >= 0 and stamps[j] >= k else None)
    return out


def _column(values: Sequence[tuple[float, float] | None], i: int) -> np.ndarray:
    return np.array([v[i] if v is not None else math.nan for v in values], dtype=float)


def _theta_by_stamp(thetas: list[tuple[float, ...]], cmd_stamps: list[int], notes: list[str]) -> dict[int, tuple[float, ...]] | None:
    """theta_hat has no header: the compensator publishes it right after the
    step's cmd_vel, so the i-th theta_hat belongs to the i-th cmd_vel (both
    counted with resends, which repeat the pair)."""
    if not thetas:
        notes.append("no theta_hat in the bag: no estimate to plot")
        return None
    if any(len(v) != 6 for v in thetas):
        notes.append("theta_hat messages do not hold 6 values: no estimate to plot")
        return None
    if len(cmd_stamps) != len(thetas):
        notes.append(f"{len(thetas)} theta_hat messages for {len(cmd_stamps)} stamped cmd_vel messages: "
                     "cannot tell their steps, no estimate to plot")
        return None
    return first_by_stamp(list(zip(cmd_stamps, thetas)))


def _final_estimate(theta_by_stamp, desired, odom, keys, origin, comp_p, adapt_start, notes) -> tuple[float, ...]:
    """The estimate after the last row: that step's estimate moved by one step
    of the adaptive law, as the compensator did (it publishes the estimate it
    used, not the one it moved to)."""
    from ..core.compensator import CompensatorGains, DynamicCompensator, compensates

    last = keys[-1]
    th = theta_by_stamp.get(last)
    if th is None:
        notes.append("no theta_hat for the last step: theta_hat_final is empty")
        return (math.nan,) * 6
    if last not in desired or last not in odom:
        notes.append("no cmd_vel_desired or odom for the last step: theta_hat_final is the last estimate published")
        return th
    gains = CompensatorGains.from_params(comp_p)
    comp = DynamicCompensator(gains, th, comp_p["adapt"], adapt_start,
                              compensates(comp_p.get("compensate", True), comp_p.get("theta_source", "none")))
    earlier = [s for s in desired if s < last]
    if earlier:  # the previous step sets the time step and ud', wd' (estimate untouched)
        prev = max(earlier)
        u_prev, w_prev = odom[prev][3:5] if prev in odom else (0.0, 0.0)
        comp.step(ns_to_seconds(prev - origin), *desired[prev], u_prev, w_prev, adapt_enabled=False)
    comp.step(ns_to_seconds(last - origin), *desired[last], *odom[last][3:5])
    return tuple(float(v) for v in comp.theta_hat)


def _case(params: Mapping[str, Mapping[str, Any]] | None, case3: bool) -> int | None:
    if case3:
        return 3
    if params is None:
        return None  # Case I or II: only the plant model tells them apart
    return 1 if params["robot_sim"]["model"] == "kinematic" else 2


def _noise_seen(truth, odom, source) -> bool | None:
    if source == "odom" or not odom:
        return None
    common = [s for s in truth if s in odom]
    return any(odom[s] != truth[s] for s in common)


# -- writing an offline run as a bag -----------------------------------------------
def write_simulation_bag(path: str | Path, result, params: Mapping[str, Mapping[str, Any]]) -> Path:
    """Write an offline run (:func:`~unicycle_control.core.simulation.simulate`)
    as the graph would have recorded it: the topics, types, frames and stamps
    of docs/interfaces.md, one lockstep step after the other, plus the run's
    ``params.yaml``. For tests and benchmarks of the bag tools, and to put
    an offline run next to recorded ones (``unicycle-analyze`` compares them).

    ``params`` are the node parameters the run was built from
    (:meth:`Experiment.from_params`). The odometry is what robot_sim
    published in the run (the series' odom_x, odom_y, odom_psi, um, wm).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer

    from ..core.geometry import base_from_h, yaw_to_quaternion

    path = Path(path)
    exp, s = result.experiment, result.series
    ts = typestore()
    T = ts.types
    Time, Duration = T["builtin_interfaces/msg/Time"], T["builtin_interfaces/msg/Duration"]
    Header, Vector3, Point = T["std_msgs/msg/Header"], T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Point"]
    Quaternion, Twist = T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Twist"]
    zeros36 = np.zeros(36)
    sim_p = params["robot_sim"]
    odom_frame, base_frame = sim_p["odom_frame_id"], sim_p["base_frame_id"]

    def stamp(ns: int):
        return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def twist(u: float, w: float):
        return Twist(linear=Vector3(x=u, y=0.0, z=0.0), angular=Vector3(x=0.0, y=0.0, z=w))

    def odometry(ns: int, xb: float, yb: float, psi: float, u: float, w: float):
        qx, qy, qz, qw = yaw_to_quaternion(psi)
        pose = T["geometry_msgs/msg/Pose"](position=Point(x=xb, y=yb, z=0.0),
                                           orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))
        return T["nav_msgs/msg/Odometry"](
            header=Header(stamp=stamp(ns), frame_id=odom_frame), child_frame_id=base_frame,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=zeros36),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=twist(u, w), covariance=zeros36))

    def reference(ns: int, t: float):
        xd, yd, vxd, vyd, axd, ayd = exp.trajectory.sample(t)
        tf = T["geometry_msgs/msg/Transform"](translation=Vector3(x=xd, y=yd, z=0.0),
                                              rotation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0))
        vel = Twist(linear=Vector3(x=vxd, y=vyd, z=0.0), angular=Vector3(x=0.0, y=0.0, z=0.0))
        acc = Twist(linear=Vector3(x=axd, y=ayd, z=0.0), angular=Vector3(x=0.0, y=0.0, z=0.0))
        point = T["trajectory_msgs/msg/MultiDOFJointTrajectoryPoint"](
            transforms=[tf], velocities=[vel], accelerations=[acc],
            time_from_start=Duration(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000))
        return T["trajectory_msgs/msg/MultiDOFJointTrajectory"](
            header=Header(stamp=stamp(ns), frame_id=params["reference_trajectory"]["frame_id"]),
            joint_names=["h"], points=[point])

    def twist_stamped(ns: int, u: float, w: float):
        return T["geometry_msgs/msg/TwistStamped"](header=Header(stamp=stamp(ns), frame_id=base_frame),
                                                   twist=twist(u, w))

    def theta(values):
        layout = T["std_msgs/msg/MultiArrayLayout"](
            dim=[T["std_msgs/msg/MultiArrayDimension"](label="theta_hat", size=6, stride=6)], data_offset=0)
        return T["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.asarray(values, dtype=np.float64))

    case3 = exp.case == 3
    topics = G.run_topics(exp.case)  # name -> type, in the order a step publishes them
    a = exp.robot.a
    serialize = ts.serialize_cdr
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    try:
        conns = {name: writer.add_connection(f"/{name}", msgtype, typestore=ts) for name, msgtype in topics.items()}
        n = len(s["t"])
        for k in range(n):  # the steps of the series (the state at t_N is not in it)
            ns = step_time_ns(k, exp.period)
            t = ns_to_seconds(ns)
            x, y, psi, u, w = (float(s[c][k]) for c in ("x", "y", "psi", "u", "w"))
            odom = (float(s[c][k]) for c in ("odom_x", "odom_y", "odom_psi", "um", "wm"))
            xt, yt = base_from_h(x, y, psi, a)
            msgs = {"clock": T["rosgraph_msgs/msg/Clock"](clock=stamp(ns)),
                    "ground_truth": odometry(ns, xt, yt, psi, u, w),
                    "odom": odometry(ns, *odom),
                    "reference": reference(ns, t),
                    "cmd_vel": twist_stamped(ns, float(s["u_ref"][k]), float(s["w_ref"][k]))}
            if case3:
                msgs["cmd_vel_desired"] = twist_stamped(ns, float(s["ud"][k]), float(s["wd"][k]))
                msgs["theta_hat"] = theta(s["theta_hat"][k])
            for i, name in enumerate(topics):
                writer.write(conns[name], ns + i, serialize(msgs[name], msgs[name].__msgtype__))
    finally:
        writer.close()
    (path / PARAMS_FILE).write_text(P.render_params_yaml(
        {node: values for node, values in params.items() if node in P.NODE_PARAMS},
        header="Parameters of this run (an offline simulation written as a bag)."))
    return path
