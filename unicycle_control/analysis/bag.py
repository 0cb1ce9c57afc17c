"""Bags of a run -> the time series and indexes of ``unicycle-sim``.

A bag (rosbag2 directory or a bare ``.mcap``) holding the topics of
docs/interfaces.md is read with the rosbags AnyReader (no ROS needed) and
turned into the rows of :func:`unicycle_control.core.simulation.simulate`,
with the same conventions:

* rows k = 0..N-1 are the ground-truth stamps t_k < duration (the final state
  at t_N is published but has no row), duplicates of a stamp (a lockstep
  resend) counted once;
* point h = B + a (cos psi, sin psi) from the pose of base_link
  (:func:`~unicycle_control.core.geometry.h_from_base`, ``a`` of the plant);
* d_k = |hd(t_k) - h(t_k)|, hd the reference with the same header stamp
  (a real-time run, stamped with wall clocks: the latest reference stamped
  at or before t_k, and the commands sent during the step);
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
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .. import params as P
from ..core.geometry import h_from_base, ns_to_seconds, quaternion_to_yaw, step_time_ns
from ..core.metrics import performance_indexes

PARAMS_FILE = "params.yaml"
TOPICS = ("reference", "ground_truth", "odom", "cmd_vel_desired", "cmd_vel", "theta_hat")
#: Stamps below this are sim time (counted from 0); above, wall-clock epoch.
_SIM_TIME_LIMIT_NS = 10**9 * 10**7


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


def read_topics(path: Path, wanted: Iterable[str] = TOPICS) -> tuple[dict[str, list[tuple[str, bytes]]], list[str], Any]:
    """The raw CDR payloads of the ``wanted`` topics (matched by the last name
    component, so a namespaced run works too), in bag order.

    Returns ``({name: [(msgtype, payload), ...]}, all topic names in the bag,
    a rosbags type store that can decode them)``; raises BagError for
    anything that is not a readable bag.
    """
    from rosbags.highlevel import AnyReader

    path = Path(path)
    if not path.exists():
        raise BagError(f"no such bag: {path}")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        mcaps = sorted(path.glob("*.mcap"))
        hint = f" (it holds {mcaps[0].name}: pass that file)" if len(mcaps) == 1 else ""
        raise BagError(f"{path} is not a bag: no metadata.yaml{hint}")
    if path.is_file() and path.suffix != ".mcap":
        raise BagError(f"{path} is not a bag: expected a rosbag2 directory or an .mcap file")
    wanted = set(wanted)
    out: dict[str, list[tuple[str, bytes]]] = {}
    try:
        with AnyReader([path]) as reader:
            names = sorted({c.topic for c in reader.connections})
            conns = [c for c in reader.connections if _topic_key(c.topic) in wanted]
            for conn, _, raw in reader.messages(connections=conns):
                out.setdefault(_topic_key(conn.topic), []).append((conn.msgtype, raw))
            typestore = reader.typestore
    except Exception as exc:  # rosbags raises many kinds for a damaged file
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise BagError(f"cannot read bag {path}: {text}") from None
    return out, names, typestore


# -- decoding --------------------------------------------------------------------
# The few fields the analysis needs, read straight from the CDR payload
# (little-endian XCDR1, as every ROS 2 middleware here writes it; offsets are
# aligned from the end of the 4-byte encapsulation header). Anything else
# (big-endian data, an unexpected layout) goes through the rosbags decoder.
# Tested against it field by field; about 20x faster, which is what keeps the
# analysis of a 200 s run under a second.
_I = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_D2 = struct.Struct("<2d")
_D6 = struct.Struct("<6d")
_D7 = struct.Struct("<7d")


def _skip_header(buf: bytes) -> tuple[int, int]:
    """(stamp [ns], offset after std_msgs/Header) of a payload that starts with one."""
    sec, nsec = _STAMP.unpack_from(buf, 4)
    (n,) = _I.unpack_from(buf, 12)
    return sec * 1_000_000_000 + nsec, 12 + n  # offsets from the start of the data (buf[4:])


def _align(off: int, n: int) -> int:
    return (off + n - 1) & -n


def _fast_odometry(buf: bytes) -> tuple[int, tuple[float, ...]]:
    stamp, off = _skip_header(buf)
    off = _align(off, 4)
    (n,) = _I.unpack_from(buf, 4 + off)
    off = _align(off + 4 + n, 8)
    px, py, _, qx, qy, qz, qw = _D7.unpack_from(buf, 4 + off)
    off += 56 + 288  # pose, covariance
    lx, _, _, _, _, az = _D6.unpack_from(buf, 4 + off)
    return stamp, (px, py, qx, qy, qz, qw, lx, az)


def _fast_twist_stamped(buf: bytes) -> tuple[int, tuple[float, float]]:
    stamp, off = _skip_header(buf)
    lx, _, _, _, _, az = _D6.unpack_from(buf, 4 + _align(off, 8))
    return stamp, (lx, az)


def _fast_reference(buf: bytes) -> tuple[int, tuple[float, float]]:
    stamp, off = _skip_header(buf)
    off = _align(off, 4)
    (names,) = _I.unpack_from(buf, 4 + off)
    off += 4
    for _ in range(names):
        off = _align(off, 4)
        (n,) = _I.unpack_from(buf, 4 + off)
        off += 4 + n
    off = _align(off, 4)
    (points,) = _I.unpack_from(buf, 4 + off)
    (transforms,) = _I.unpack_from(buf, 4 + off + 4) if points else (0,)
    if not transforms:
        return stamp, (math.nan, math.nan)
    return stamp, _D2.unpack_from(buf, 4 + _align(off + 8, 8))


def _fast_float64_array(buf: bytes) -> tuple[float, ...]:
    (dims,) = _I.unpack_from(buf, 4)
    off = 4
    for _ in range(dims):
        off = _align(off, 4)
        (n,) = _I.unpack_from(buf, 4 + off)
        off = _align(off + 4 + n, 4) + 8  # label, size, stride
    off = _align(off, 4) + 4  # data_offset
    (count,) = _I.unpack_from(buf, 4 + _align(off, 4))
    off = _align(_align(off, 4) + 4, 8)
    return struct.unpack_from(f"<{count}d", buf, 4 + off)


def _slow(typestore, msgtype: str, raw: bytes, kind: str):
    m = typestore.deserialize_cdr(raw, msgtype)
    if kind == "odometry":
        p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        return _stamp(m), (p.x, p.y, q.x, q.y, q.z, q.w, tw.linear.x, tw.angular.z)
    if kind == "twist_stamped":
        return _stamp(m), (m.twist.linear.x, m.twist.angular.z)
    if kind == "reference":
        if not m.points or not m.points[0].transforms:
            return _stamp(m), (math.nan, math.nan)
        tr = m.points[0].transforms[0].translation
        return _stamp(m), (tr.x, tr.y)
    return tuple(float(v) for v in m.data)


_FAST = {"odometry": _fast_odometry, "twist_stamped": _fast_twist_stamped, "reference": _fast_reference,
         "float64_array": _fast_float64_array}
_KIND_TYPES = {"odometry": "nav_msgs/msg/Odometry", "twist_stamped": "geometry_msgs/msg/TwistStamped",
               "reference": "trajectory_msgs/msg/MultiDOFJointTrajectory",
               "float64_array": "std_msgs/msg/Float64MultiArray"}


def decode(items: Sequence[tuple[str, bytes]], kind: str, typestore) -> list:
    """Decode the messages of one kind (others on the topic are skipped)."""
    msgtype = _KIND_TYPES[kind]
    fast = _FAST[kind]
    out = []
    for t, raw in items:
        if t != msgtype:
            continue
        raw = bytes(raw)
        if raw[1] == 1:  # CDR little-endian
            try:
                out.append(fast(raw))
                continue
            except struct.error:
                pass
        out.append(_slow(typestore, msgtype, raw, kind))
    return out


def _stamp(msg) -> int:
    s = msg.header.stamp
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


def _first_by_stamp(items: Sequence[tuple[int, Any]]) -> dict[int, Any]:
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
        return P.load_params_file(path)
    except P.ParamError as exc:
        raise BagError(f"{exc}") from None


# -- analysis --------------------------------------------------------------------
def analyze(path: str | Path, *, a: float | None = None, adapt_start: float | None = None,
            window: tuple[float, float] | None = None) -> BagRun:
    """Series and indexes of one bag. Explicit ``a``/``adapt_start`` override
    the bag's params.yaml, which overrides the parameter table's defaults;
    ``window = (start, end)`` keeps the rows with start <= t < end."""
    path = Path(path)
    topics, names, typestore = read_topics(path)
    run_params = load_run_params(path)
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

    refs = _first_by_stamp(decode(topics.get("reference", []), "reference", typestore))
    if not refs:
        raise BagError(f"bag {path} has no messages on reference (needed for hd); topics in it: {listing()}")
    source = "ground_truth" if topics.get("ground_truth") else "odom"
    truth = _first_by_stamp(decode(topics.get(source, []), "odometry", typestore))
    if not truth:
        raise BagError(f"bag {path} has no messages on ground_truth or odom (needed for h); topics in it: {listing()}")
    if source == "odom":
        notes.append("no ground_truth in the bag: using the measured odom (noisy if the run had noise)")
    odom = truth if source == "odom" else _first_by_stamp(decode(topics.get("odom", []), "odometry", typestore))

    stamps = np.array(sorted(truth), dtype=np.int64)
    # Lockstep stamps are sim time from 0 and shared by the messages of a step;
    # real-time stamps are wall clock (t counts from the first odometry) and
    # each node stamps with its own clock, so messages are matched in time.
    lockstep = int(stamps[0]) < _SIM_TIME_LIMIT_NS
    origin = 0 if lockstep else int(stamps[0])
    if run_params is not None and sim["duration"] > 0:
        # simulate()'s N = round(duration / period) steps at t_k = k T
        duration = float(sim["duration"])
        end_ns = origin + step_time_ns(int(round(duration / sim["period"])), sim["period"])
    else:  # the last ground-truth message is the final state, t_N
        end_ns = int(stamps[-1])
        duration = ns_to_seconds(end_ns - origin)
        if run_params is None:
            notes.append(f"duration taken from the last {source} stamp: {duration:g} s")
    rows = stamps[stamps < end_ns]
    if window is not None:
        t_rows = (rows - origin) / 1e9
        rows = rows[(t_rows >= window[0]) & (t_rows < window[1])]
    keys = [int(s) for s in rows]
    ref_of = _match(refs, keys, lockstep, within_step=False)
    missing = [k for k, r in zip(keys, ref_of) if r is None]
    if missing:
        notes.append(f"{len(missing)} of {len(keys)} steps have no reference "
                     f"{'with their stamp' if lockstep else 'before them'} (first at "
                     f"t = {ns_to_seconds(missing[0] - origin):g} s): left out")
        keys, ref_of = [k for k, r in zip(keys, ref_of) if r is not None], [r for r in ref_of if r is not None]
    if not keys:
        raise BagError(f"bag {path}: no step has both {source} and reference "
                       f"{'with the same stamp' if lockstep else 'before it'}" + (" in the window" if window else ""))

    n = len(keys)
    gt = np.array([truth[k] for k in keys], dtype=float).reshape(n, 8)
    xb, yb, qx, qy, qz, qw, u, w = (gt[:, i].copy() for i in range(8))
    psi = np.array([quaternion_to_yaw(*q) for q in zip(qx.tolist(), qy.tolist(), qz.tolist(), qw.tolist())])
    h = [h_from_base(x_, y_, p_, a) for x_, y_, p_ in zip(xb.tolist(), yb.tolist(), psi.tolist())]
    hx = np.array([v[0] for v in h])
    hy = np.array([v[1] for v in h])
    ref = np.array(ref_of, dtype=float).reshape(n, 2)
    xd, yd = ref[:, 0].copy(), ref[:, 1].copy()
    hypot = math.hypot
    d = np.array([hypot(xd_ - x_, yd_ - y_) for xd_, yd_, x_, y_ in zip(xd.tolist(), yd.tolist(), hx.tolist(), hy.tolist())])
    t = np.array([ns_to_seconds(k - origin) for k in keys])

    # Commands: (ud, wd) from cmd_vel_desired in Case III, from cmd_vel in I and II.
    cmd_list = decode(topics.get("cmd_vel", []), "twist_stamped", typestore)
    cmd = _first_by_stamp(cmd_list)
    desired = _first_by_stamp(decode(topics.get("cmd_vel_desired", []), "twist_stamped", typestore))
    thetas = decode(topics.get("theta_hat", []), "float64_array", typestore)
    case3 = bool(desired) or bool(thetas)
    kin_cmd = desired if desired else cmd
    if topics.get("cmd_vel") and not cmd:
        notes.append("cmd_vel is not stamped (Twist): u_ref, w_ref left empty")
    period = float(sim["period"]) if run_params is not None and lockstep else _period(np.array(keys))
    kin_of, cmd_of = _match(kin_cmd, keys, lockstep), _match(cmd, keys, lockstep)
    series: dict[str, np.ndarray] = {
        "t": t, "x": hx, "y": hy, "psi": psi, "u": u, "w": w, "xd": xd, "yd": yd,
        "ud": _column(kin_of, 0), "wd": _column(kin_of, 1), "u_ref": _column(cmd_of, 0), "w_ref": _column(cmd_of, 1),
        "d": d,
    }
    theta_final: tuple[float, ...] = tuple(float(v) for v in comp["theta_hat0"])
    if case3:
        theta_by_stamp = _theta_by_stamp(thetas, [s_ for s_, _ in cmd_list], notes)
        if theta_by_stamp is not None:
            nan6 = (math.nan,) * 6
            series["theta_hat"] = np.array([v if v is not None else nan6 for v in _match(theta_by_stamp, keys, lockstep)],
                                           dtype=float).reshape(n, 6)
            if lockstep:
                theta_final = _final_estimate(theta_by_stamp, desired, odom, keys, origin, comp, adapt_start, notes)
            else:
                theta_final = thetas[-1]
        elif thetas:
            theta_final = thetas[-1]

    indexes = performance_indexes(t, d, u, w, period, adapt_start)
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


def _match(values: Mapping[int, Any], keys: Sequence[int], exact: bool, within_step: bool = True) -> list:
    """The value for each row stamp, or None. Lockstep (``exact``): the value
    with that stamp. Real time: the latest value stamped at or before the row
    (the reference in force), or with ``within_step`` the latest stamped in
    [this row, next row) -- what a node sent in answer to that step."""
    if exact:
        return [values.get(k) for k in keys]
    stamps = sorted(values)
    out = []
    for i, k in enumerate(keys):
        if within_step:
            end = keys[i + 1] if i + 1 < len(keys) else None
            j = (bisect.bisect_left(stamps, end) if end is not None else len(stamps)) - 1
            out.append(values[stamps[j]] if j >= 0 and stamps[j] >= k else None)
        else:
            j = bisect.bisect_right(stamps, k) - 1
            out.append(values[stamps[j]] if j >= 0 else None)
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
    return _first_by_stamp(list(zip(cmd_stamps, thetas)))


def _final_estimate(theta_by_stamp, desired, odom, keys, origin, comp_p, adapt_start, notes) -> tuple[float, ...]:
    """The estimate after the last row: that step's estimate moved by one step
    of the adaptive law, as the compensator did (it publishes the estimate it
    used, not the one it moved to)."""
    from ..core.compensator import CompensatorGains, DynamicCompensator

    last = keys[-1]
    th = theta_by_stamp.get(last)
    if th is None:
        notes.append("no theta_hat for the last step: theta_hat_final is empty")
        return (math.nan,) * 6
    if last not in desired or last not in odom:
        notes.append("no cmd_vel_desired or odom for the last step: theta_hat_final is the last estimate published")
        return th
    gains = CompensatorGains(ku=comp_p["ku"], kw=comp_p["kw"], lu=comp_p["lu"], lw=comp_p["lw"],
                             saturation=comp_p["saturation"], gamma=tuple(comp_p["gamma"]),
                             gamma_sigma=tuple(comp_p["gamma_sigma"]))
    comp = DynamicCompensator(gains, th, comp_p["adapt"], adapt_start)
    earlier = [s for s in desired if s < last]
    if earlier:  # the previous step sets the time step and ud', wd' (estimate untouched)
        prev = max(earlier)
        u_prev, w_prev = odom[prev][6:8] if prev in odom else (0.0, 0.0)
        comp.step(ns_to_seconds(prev - origin), *desired[prev], u_prev, w_prev, adapt_enabled=False)
    comp.step(ns_to_seconds(last - origin), *desired[last], *odom[last][6:8])
    return tuple(float(v) for v in comp.theta_hat)


def _period(stamps: np.ndarray) -> float:
    if len(stamps) < 2:
        return float(P.spec("robot_sim", "period").default)
    return float(np.median(np.diff(stamps))) / 1e9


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
def write_simulation_bag(path: str | Path, result, params: Mapping[str, Mapping[str, Any]], *,
                         final_state: bool = True) -> Path:
    """Write an offline run (:func:`~unicycle_control.core.simulation.simulate`)
    as the graph would have recorded it: the topics, types, frames and stamps
    of docs/interfaces.md, one lockstep step after the other, plus the run's
    ``params.yaml``. For tests and benchmarks of the bag tools, and to put
    an offline run next to recorded ones (``unicycle-analyze`` compares them).

    ``params`` are the node parameters the run was built from
    (:meth:`Experiment.from_params`). The odometry is rebuilt as robot_sim
    publishes it (noise drawn again from the run's seed).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from ..core.geometry import base_from_h, yaw_to_quaternion
    from ..core.noise import MeasurementNoise

    path = Path(path)
    exp, s = result.experiment, result.series
    ts = get_typestore(Stores.ROS2_JAZZY)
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
    topics = [("/clock", "rosgraph_msgs/msg/Clock"), ("/ground_truth", "nav_msgs/msg/Odometry"),
              ("/odom", "nav_msgs/msg/Odometry"), ("/reference", "trajectory_msgs/msg/MultiDOFJointTrajectory")]
    if case3:
        topics.append(("/cmd_vel_desired", "geometry_msgs/msg/TwistStamped"))
    topics.append(("/cmd_vel", "geometry_msgs/msg/TwistStamped"))
    if case3:
        topics.append(("/theta_hat", "std_msgs/msg/Float64MultiArray"))
    noise = MeasurementNoise(exp.noise_seed, exp.noise_std_xy, exp.noise_std_uw, enabled=exp.noise)
    a = exp.robot.a
    serialize = ts.serialize_cdr
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    try:
        conns = {name: writer.add_connection(name, msgtype, typestore=ts) for name, msgtype in topics}
        n = len(s["t"])
        for k in range(n + (1 if final_state else 0)):
            ns = step_time_ns(k, exp.period)
            t = ns_to_seconds(ns)
            if k < n:
                x, y, psi, u, w = (float(s[c][k]) for c in ("x", "y", "psi", "u", "w"))
            else:  # the state at t_N is not in the series: nothing to publish for it
                break
            nx, ny, nu, nw = noise.draw()
            xt, yt = base_from_h(x, y, psi, a)
            xm, ym = base_from_h(x + nx, y + ny, psi, a)
            msgs = [("/clock", T["rosgraph_msgs/msg/Clock"](clock=stamp(ns))),
                    ("/ground_truth", odometry(ns, xt, yt, psi, u, w)),
                    ("/odom", odometry(ns, xm, ym, psi, u + nu, w + nw)),
                    ("/reference", reference(ns, t))]
            if case3:
                msgs.append(("/cmd_vel_desired", twist_stamped(ns, float(s["ud"][k]), float(s["wd"][k]))))
            msgs.append(("/cmd_vel", twist_stamped(ns, float(s["u_ref"][k]), float(s["w_ref"][k]))))
            if case3:
                msgs.append(("/theta_hat", theta(s["theta_hat"][k])))
            for i, (name, msg) in enumerate(msgs):
                writer.write(conns[name], ns + i, serialize(msg, msg.__msgtype__))
    finally:
        writer.close()
    (path / PARAMS_FILE).write_text(P.render_params_yaml(
        {node: values for node, values in params.items() if node in P.NODE_PARAMS},
        header="Parameters of this run (an offline simulation written as a bag)."))
    return path
