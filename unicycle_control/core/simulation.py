"""Closed loop of the paper's three cases, offline (no ROS).

Per control step k (t_k = k T, T = ``period``)::

    reference  hd, hd'   = trajectory(t_k)
    measure    h~, psi~, v~  = the plant's sensors (the true state; the
                             physics plant's wheel odometry) + noise, through
                             the same pose conversions the ROS graph applies (odom of B)
    kinematic  vd = eq. 7 (h~, psi~), or the ``law`` chosen instead (core.laws)
    dynamic    Case III: v_ref = compensator(vd, v~) (eq. 10/11, adapts by
               eq. 13 from adapt_start); Cases I, II: v_ref = vd
    plant      state_{k+1} = plant(state_k, v_ref) over T

The indexes use the true position of h. Case I uses the kinematic-only
plant, Cases II and III the kinematic + dynamic one; with ``physics`` set,
every case runs on the MuJoCo base of core.physics instead.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from .compensator import CompensatorGains, DynamicCompensator, compensates
from .geometry import base_from_h, ns_to_seconds, quaternion_to_yaw, step_time_ns, yaw_to_quaternion
from .kinematic import KinematicGains, kinematic_control_from_base
from .laws import (LAWS, REFERENCE_PATH_POINTS, KanayamaGains, KanayamaTracker, PurePursuitGains, PurePursuitTracker,
                   reference_path_points, reference_path_window)
from .limits import LIMIT_NAMES, Limits
from .metrics import INDEX_KEYS, performance_indexes
from .model import PlantState, RobotParams, make_plant
from .noise import MeasurementNoise, MeasurementNoiseBatch
from .numeric import NonFiniteError, cos_sin, hypot
from .path.timing import path_from_params
from .trajectory import Trajectory

CASES = (1, 2, 3)
CASE_MODEL = {1: "kinematic", 2: "dynamic", 3: "dynamic"}


@dataclass(frozen=True)
class Experiment:
    """Everything that defines one closed-loop run."""

    case: int = 3
    period: float = 0.1  # [s]
    duration: float = 200.0  # [s]
    trajectory: Trajectory = field(default_factory=Trajectory)
    kinematic: KinematicGains = field(default_factory=KinematicGains)
    #: The tracking law (core.laws.LAWS): "point_h" is eq. 7 with ``kinematic``.
    law: str = "point_h"
    kanayama: KanayamaGains = field(default_factory=KanayamaGains)
    pure_pursuit: PurePursuitGains = field(default_factory=PurePursuitGains)
    compensator: CompensatorGains = field(default_factory=CompensatorGains)
    theta_hat0: tuple[float, ...] = tuple(v / 1.5 for v in RobotParams().theta)
    adapt: bool = True
    adapt_start: float = 100.0  # [s]
    #: Case III: False passes vd through (dynamic_compensator compensate: false, or theta_source: none).
    compensate: bool = True
    #: Case III: dynamic_compensator's measurement_delay [s] (0: the measured velocities used as they are).
    measurement_delay: float = 0.0
    robot: RobotParams = field(default_factory=RobotParams)
    initial: PlantState = field(default_factory=lambda: PlantState(0.2, 0.0, 0.0))
    substeps: int = 1
    noise: bool = False
    noise_seed: int = 0
    noise_std_xy: float = 0.01  # [m]
    noise_std_uw: float = math.sqrt(2e-4)
    #: core.physics.PhysicsParams: run on the MuJoCo base instead of the case's model (None: the model).
    physics: Any = None

    def __post_init__(self) -> None:
        if self.law not in LAWS:
            raise ValueError(f"unknown law {self.law!r}: expected one of {', '.join(LAWS)}")
        if self.case not in CASES:
            raise ValueError(f"unknown case {self.case!r}: expected 1, 2 or 3")
        if not (self.period > 0.0 and math.isfinite(self.period)):
            raise ValueError(f"period must be positive, got {self.period!r}")
        if not (self.duration >= 0.0 and math.isfinite(self.duration)):
            raise ValueError(f"duration must be a non-negative number of seconds, got {self.duration!r}")

    @property
    def model(self) -> str:
        return "physics" if self.physics is not None else CASE_MODEL[self.case]

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.period))

    @classmethod
    def from_params(cls, case: int, params: Mapping[str, Mapping[str, Any]]) -> "Experiment":
        """Build from node parameters ``{node: {name: value}}`` (see params.py)."""
        ref, kin = params["reference_trajectory"], params["kinematic_controller"]
        comp, sim = params["dynamic_compensator"], params["robot_sim"]
        return cls(
            case=case,
            period=sim["period"],
            duration=sim["duration"],
            trajectory=Trajectory.from_params(
                ref, path=path_from_params(ref) if ref["trajectory"] in ("waypoints", "path") else None),
            kinematic=KinematicGains.from_params(kin),
            law=kin.get("law", "point_h"),
            kanayama=KanayamaGains.from_params(kin) if "kanayama_kx" in kin else KanayamaGains(a=kin["a"]),
            pure_pursuit=PurePursuitGains.from_params(kin) if "pp_lookahead_time" in kin else PurePursuitGains(),
            compensator=CompensatorGains.from_params(comp),
            theta_hat0=tuple(comp["theta_hat0"]),
            adapt=comp["adapt"],
            adapt_start=comp["adapt_start"],
            compensate=compensates(comp.get("compensate", True), comp.get("theta_source", "none")),
            measurement_delay=comp.get("measurement_delay", 0.0),
            robot=RobotParams(
                theta=tuple(sim["theta"]), a=sim["a"],
                limits=Limits.from_params(sim),
            ),
            initial=PlantState(sim["x0"], sim["y0"], sim["psi0"]),
            substeps=sim["substeps"],
            noise=sim["noise"],
            noise_seed=sim["noise_seed"],
            noise_std_xy=sim["noise_std_xy"],
            noise_std_uw=sim["noise_std_uw"],
            physics=physics_params(sim),
        )


def physics_params(sim: Mapping[str, Any]):
    """The PhysicsParams of robot_sim's parameters when its model is "physics", else None: the base of
    ``physics_file`` when one is given (core.physics_family.from_yaml; ValueError naming the file when it
    cannot be read or holds an unknown field), else ``physics_preset``."""
    if sim["model"] != "physics":
        return None
    path = sim.get("physics_file", "")
    if path:
        from pathlib import Path

        from .physics_family import from_yaml

        try:
            return from_yaml(Path(path).read_text())
        except (OSError, ValueError, TypeError) as exc:
            raise ValueError(f"physics_file {path}: {exc}") from None
    from .physics import preset

    return preset(sim["physics_preset"])


@dataclass
class SimResult:
    """Time series of a run (one row per control step), its indexes and the
    share of steps each limit bound (LIMIT_NAMES -> float)."""

    experiment: Experiment
    series: dict[str, np.ndarray]
    indexes: dict[str, float]
    theta_hat_final: tuple[float, ...]
    limited: dict[str, float] = field(default_factory=dict)
    #: With ``simulate(exp, odometry=True)`` on the physics plant: (t [s], u, w) of every
    #: update of its wheel odometry, at the odometry's own rate, without noise; else None.
    odometry: np.ndarray | None = None

    def summary(self) -> dict[str, Any]:
        """The JSON object of ``unicycle-sim --json``."""
        out: dict[str, Any] = dict(self.indexes)
        out["theta_hat_final"] = list(self.theta_hat_final)
        out["case"] = self.experiment.case
        out["saturation"] = self.experiment.kinematic.saturation
        out["noise"] = self.experiment.noise
        out["duration"] = self.experiment.duration
        out["steps"] = self.experiment.steps
        return out


#: The columns of :attr:`SimResult.series`, one row per step: the true state of
#: h (x, y, psi, u, w); the odometry robot_sim publishes at that step, as the
#: controllers measured it (odom_x, odom_y: the position of B; odom_psi; um,
#: wm: the twist; the noise and the physics plant's wheel odometry in them);
#: the reference, the kinematic controller's and the plant's commands, and
#: the distance error d of h (plus "theta_hat", (steps, 6)).
SERIES = ("t", "x", "y", "psi", "u", "w", "odom_x", "odom_y", "odom_psi", "um", "wm",
          "xd", "yd", "ud", "wd", "u_ref", "w_ref", "d")


def measure(state, noise, a_plant: float) -> tuple:
    """What the controllers see: the odometry (xb, yb, psi, u, w) after the
    noise and the conversions of the ROS graph (h -> B -> odom quaternion),
    and (cos psi, sin psi) of that psi; floats, or arrays of one run per element.

    ``state`` is the plant's ``measured`` state (of h); its psi is the one
    robot_sim writes into odom's quaternion, the psi returned the one the
    controllers read back from it."""
    x, y, psi_odom, u, w = state
    nx, ny, nu, nw = noise
    xb, yb = base_from_h(x + nx, y + ny, psi_odom, a_plant)
    psi = quaternion_to_yaw(*yaw_to_quaternion(psi_odom))
    return xb, yb, psi, u + nu, w + nw, cos_sin(psi)


class SimulationDiverged(ValueError):
    """A run went non-finite (NaN or inf in the state, the commands or an
    index): the message says when and where; no index of it is returned."""


def _check_finite(series: Mapping[str, np.ndarray], what: str) -> None:
    """Raise SimulationDiverged naming the first step and the series that are not finite."""
    bad = {name: np.flatnonzero(~np.isfinite(values).reshape(len(values), -1).all(axis=1))
           for name, values in series.items() if name != "t"}
    bad = {name: rows for name, rows in bad.items() if rows.size}
    if bad:
        first = min(int(rows[0]) for rows in bad.values())
        names = ", ".join(name for name, rows in bad.items() if rows[0] == first)
        raise SimulationDiverged(f"{what} went non-finite at t = {series['t'][first]:g} s (step {first}: {names}); "
                                 "no index of it is valid")


def make_tracker(exp: Experiment):
    """The tracker of ``exp.law`` other than point_h (None for point_h, which
    :func:`closed_loop` calls directly): Kanayama's with its state, or pure
    pursuit on the reference's path as reference_trajectory publishes it on
    ``reference_path`` (core.laws.reference_path_points)."""
    if exp.law == "kanayama":
        return KanayamaTracker(exp.kanayama)
    if exp.law == "pure_pursuit":
        traj = exp.trajectory
        start, span = reference_path_window(traj.kind, traj.start_time, exp.duration, traj.omega,
                                            traj.path.duration if traj.kind == "waypoints" else None)
        return PurePursuitTracker(exp.pure_pursuit,
                                  reference_path_points(traj.sample, start, span, exp.period, REFERENCE_PATH_POINTS))
    return None


def closed_loop(exp: Experiment, plant, kin: KinematicGains, comp: DynamicCompensator | None, noise, record) -> tuple:
    """The loop of the module docstring over ``exp.steps`` steps, for one run
    (floats) or for N at once (the plant's state, gains, theta and noise
    arrays of N); the one loop :func:`simulate` and :func:`simulate_batch` run.

    Args:
        plant: a plant of :mod:`.model` (``state``, ``measured``, ``step``;
            ``limits_active`` where it has one: the physics plant has none).
        comp: the compensator of Case III, None for Cases I and II.
        noise: has ``draw()`` -> (nx, ny, nu, nw) for the next step.
        record: ``record(k, t, state, odom, xd, yd, ud, wd, u_ref, w_ref, theta_hat, d)``
            is called at every step with the true state the command is
            computed from and ``odom`` = (xb, yb, psi, u, w), the odometry
            robot_sim publishes at that step (the measured pose of B and
            twist, noise included: what the controllers were given).
    Returns the number of steps each limit bound in (u_max, w_max, du_max,
    dw_max; see the plant's ``limits_active``), None for a plant without.
    """
    a_plant, period = exp.robot.a, exp.period
    sample, draw, theta0 = exp.trajectory.sample, noise.draw, tuple(exp.theta_hat0)
    on_u = on_w = on_du = on_dw = 0
    limits_active = getattr(plant, "limits_active", None)
    state = plant.state
    tracker = make_tracker(exp)
    for k in range(exp.steps):
        t = ns_to_seconds(step_time_ns(k, period))
        try:
            xd, yd, vxd, vyd, _, _ = sample(t)
            seen = plant.measured
            xb, yb, psi, um, wm, cs = measure(seen, draw(), a_plant)
            if tracker is None:
                ud, wd = kinematic_control_from_base(kin, xd, yd, vxd, vyd, xb, yb, psi, cs)
            else:
                ud, wd = tracker.command(t, xd, yd, vxd, vyd, xb, yb, psi, um, cs)
            if comp is not None:
                u_ref, w_ref, th = comp.step(t, ud, wd, um, wm)
            else:
                u_ref, w_ref, th = ud, wd, theta0
        except NonFiniteError as exc:
            raise SimulationDiverged(f"the run went non-finite at t = {t:g} s: {exc}") from None
        record(k, t, state, (xb, yb, seen[2], um, wm), xd, yd, ud, wd, u_ref, w_ref, th,
               hypot(xd - state[0], yd - state[1]))
        if limits_active is not None:
            bu, bw, bdu, bdw = limits_active(u_ref, w_ref, period)
            on_u, on_w, on_du, on_dw = on_u + bu, on_w + bw, on_du + bdu, on_dw + bdw
        state = plant.step(u_ref, w_ref, period)
    return (on_u, on_w, on_du, on_dw) if limits_active is not None else None


def simulate(exp: Experiment, odometry: bool = False) -> SimResult:
    """Run one experiment and compute its indexes; raises SimulationDiverged
    when the run goes non-finite (never an index of NaN).

    ``odometry``: also keep the physics plant's wheel odometry at its own rate
    (:attr:`SimResult.odometry`); ValueError on a plant without one."""
    plant = make_plant(exp.model, exp.robot, exp.initial, exp.substeps, exp.physics)
    log: list | None = None
    if odometry:
        if not hasattr(plant, "odometry_log"):
            raise ValueError(f"the {exp.model} plant has no odometry of its own rate (only the physics plant has)")
        log = plant.odometry_log = []
    noise = MeasurementNoise(exp.noise_seed, exp.noise_std_xy, exp.noise_std_uw, enabled=exp.noise)
    comp = DynamicCompensator(exp.compensator, exp.theta_hat0, exp.adapt, exp.adapt_start, exp.compensate,
                              exp.measurement_delay) if exp.case == 3 else None
    rows: list[tuple[float, ...]] = []
    theta: list[tuple[float, ...]] = []

    def record(k, t, state, odom, xd, yd, ud, wd, u_ref, w_ref, th, d):
        rows.append((t, *state, *odom, xd, yd, ud, wd, u_ref, w_ref, d))
        theta.append(th)

    on = closed_loop(exp, plant, exp.kinematic, comp, noise, record)
    n = exp.steps
    table = np.array(rows, dtype=float).reshape(n, len(SERIES))
    series = {name: table[:, i] for i, name in enumerate(SERIES)}
    series["theta_hat"] = np.array(theta, dtype=float).reshape(n, 6)
    _check_finite(series, "the run")
    indexes = performance_indexes(series["t"], series["d"], series["u"], series["w"], exp.period, exp.adapt_start)
    final = tuple(comp.theta_hat) if comp is not None else tuple(exp.theta_hat0)
    odom = np.array(log, dtype=float).reshape(-1, 3) if log is not None else None
    return SimResult(exp, series, indexes, final, _shares(on, n), odom)


def _shares(counts, steps: int) -> dict:
    """Share of the steps in which each limit bound, keyed by LIMIT_NAMES ({} without counts)."""
    if counts is None:
        return {}
    return {name: (c / steps if steps else 0.0) for name, c in zip(LIMIT_NAMES, counts)}


def with_overrides(exp: Experiment, **changes: Any) -> Experiment:
    """A copy of ``exp`` with fields replaced (dataclasses.replace)."""
    return replace(exp, **changes)


#: Per-run values :func:`simulate_batch` takes in ``overrides``: name -> the
#: Experiment field it replaces. Scalars and the six-vectors are arrays of N
#: (or (N, 6)); a plain number (or six numbers) is broadcast to every run.
BATCH_GAINS = {"kinematic": ("kx", "ky", "lx", "ly"), "compensator": ("ku", "kw", "lu", "lw")}
BATCH_SIX = ("theta", "theta_hat0", "gamma", "gamma_sigma")


@dataclass
class BatchResult:
    """What :func:`simulate_batch` returns: arrays with one entry per run.

    indexes: INDEX_KEYS -> array (N,), as :func:`simulate`'s ``indexes``.
    theta_hat_final: (N, 6) estimate at the end.
    limited: LIMIT_NAMES -> array (N,), share of the steps in which that
        limit bound (see the plant's ``limits_active``).
    """

    indexes: dict[str, np.ndarray]
    theta_hat_final: np.ndarray
    limited: dict[str, np.ndarray]


def simulate_batch(exp: Experiment, seeds=None, overrides: Mapping[str, Any] | None = None) -> BatchResult:
    """Run N variants of ``exp`` at once: :func:`closed_loop` over numpy arrays.

    Usage::

        simulate_batch(exp, seeds=range(1000))                       # Monte Carlo over noise
        simulate_batch(exp, overrides={"kx": np.linspace(0.05, 1, 64),  # a sweep of gains,
                                       "theta": thetas})               # thetas of shape (64, 6)

    Args:
        exp: the experiment every run starts from (Case II or III; the
            kinematic-only plant of Case I is not batched).
        seeds: N noise seeds (used when ``exp.noise``); default
            ``exp.noise_seed`` for every run.
        overrides: per-run values, each an array of N (a number is
            broadcast): the gains ``kx, ky, lx, ly`` (eq. 7), ``ku, kw, lu,
            lw`` (eq. 10/11); and, each of shape (N, 6) (six numbers are
            broadcast), ``theta`` (the true plant), ``theta_hat0``,
            ``gamma`` and ``gamma_sigma`` (eq. 13). Everything else comes
            from ``exp``.
    N is the length of ``seeds`` or of any array in ``overrides`` (all must
    agree). Run i equals ``simulate(exp)`` with the values of row i
    (noise_seed = seeds[i], ...) to rounding: the same functions on arrays
    (numpy's sin and cos against math's are the only difference; the tests
    hold runs within 1e-9 relative).

    Returns a :class:`BatchResult`: per-run indexes, final estimates and the
    share of steps each limit bound. Raises SimulationDiverged when a run
    goes non-finite (the control laws cannot, but a plant with an extreme
    theta can).
    """
    if exp.case == 1 or exp.physics is not None:
        raise ValueError("simulate_batch runs Cases II and III on the model (the kinematic-only and physics plants are not batched)")
    if exp.law == "pure_pursuit":
        raise ValueError("simulate_batch does not run pure_pursuit (its path search is per run): use simulate")
    overrides = dict(overrides or {})
    unknown = set(overrides) - set(BATCH_SIX) - {n for names in BATCH_GAINS.values() for n in names}
    if unknown:
        raise ValueError(f"simulate_batch cannot vary {', '.join(sorted(unknown))}")
    count = _batch_size(seeds, overrides)
    seeds = [exp.noise_seed] * count if seeds is None else list(seeds)

    def per_run(value, six: bool = False) -> np.ndarray:
        """(N,) array, or (6, N) with contiguous rows, of a per-run value."""
        arr = np.asarray(value, dtype=float)
        if six:
            return np.ascontiguousarray(np.broadcast_to(arr, (count, 6)).T)
        return np.ascontiguousarray(np.broadcast_to(arr, (count,)))

    def pick(name: str, default, six: bool = False):
        """The override of ``name`` per run, else the experiment's value (a
        plain number broadcasts in the arithmetic itself, and costs less)."""
        return per_run(overrides[name], six) if name in overrides else default

    def gains(group: str, current):
        names = BATCH_GAINS[group] + (("gamma", "gamma_sigma") if group == "compensator" else ())
        return replace(current, **{n: pick(n, getattr(current, n), n in BATCH_SIX) for n in names})

    robot = replace(exp.robot, theta=pick("theta", exp.robot.theta, six=True))
    theta_hat0 = per_run(overrides.get("theta_hat0", exp.theta_hat0), six=True)
    initial = PlantState(*(np.full(count, float(v)) for v in exp.initial))
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # non-finite runs are reported below
        plant = make_plant(exp.model, robot, initial, exp.substeps)
    comp = DynamicCompensator(gains("compensator", exp.compensator), theta_hat0, exp.adapt, exp.adapt_start,
                              exp.compensate, exp.measurement_delay) if exp.case == 3 else None
    if exp.noise:
        noise = MeasurementNoiseBatch(seeds, exp.noise_std_xy, exp.noise_std_uw)
    else:
        noise = MeasurementNoise(enabled=False)
    indexes = _BlockIndexes(exp, count)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # non-finite runs are reported below
        on = closed_loop(exp, plant, gains("kinematic", exp.kinematic), comp, noise, indexes.record)
    final = np.array(comp.theta_hat if comp is not None else theta_hat0).T.copy()
    totals = indexes.totals()
    bad = np.flatnonzero(~np.all([np.isfinite(v) for v in totals.values()], axis=0))
    if bad.size:
        raise SimulationDiverged(f"{bad.size} of {count} runs went non-finite (runs {bad[:10].tolist()}"
                                 f"{', ...' if bad.size > 10 else ''}); no index of them is valid")
    return BatchResult(totals, final, _shares(on, exp.steps))


class _BlockIndexes:
    """:func:`performance_indexes` of N runs, taken over blocks of steps and
    added up (the indexes are sums over the steps), so that no (steps, N)
    history is kept: 10,000 runs of 2000 steps would hold 480 MB."""

    STEPS_PER_BLOCK = 100

    def __init__(self, exp: Experiment, count: int) -> None:
        self._exp = exp
        size = min(self.STEPS_PER_BLOCK, max(1, exp.steps))
        self._t, self._d, self._u, self._w = np.empty(size), np.empty((size, count)), np.empty((size, count)), np.empty((size, count))
        self._fill = 0
        self._sums = {key: np.zeros(count) for key in INDEX_KEYS}

    def record(self, k, t, state, odom, xd, yd, ud, wd, u_ref, w_ref, th, d) -> None:
        """The :func:`closed_loop` callback: keeps t, d, u, w of the step."""
        i = self._fill
        self._t[i], self._d[i], self._u[i], self._w[i] = t, d, state[3], state[4]
        self._fill = i + 1
        if self._fill == len(self._t):
            self._flush()

    def _flush(self) -> None:
        i, exp = self._fill, self._exp
        if i:
            part = performance_indexes(self._t[:i], self._d[:i], self._u[:i], self._w[:i], exp.period, exp.adapt_start)
            for key, value in part.items():
                self._sums[key] += value
        self._fill = 0

    def totals(self) -> dict[str, np.ndarray]:
        """The indexes of the steps recorded so far (INDEX_KEYS -> arrays of N)."""
        self._flush()
        return {key: value.copy() for key, value in self._sums.items()}


def _batch_size(seeds, overrides: Mapping[str, Any]) -> int:
    """N from the seeds and the per-run arrays (which must agree)."""
    sizes = {}
    if seeds is not None:
        sizes["seeds"] = len(seeds)
    for name, value in overrides.items():
        arr = np.asarray(value, dtype=float)
        if arr.ndim > (1 if name in BATCH_SIX else 0):
            sizes[name] = arr.shape[0]
    if not sizes:
        raise ValueError("simulate_batch needs seeds or a per-run array in overrides to say how many runs")
    if len(set(sizes.values())) > 1:
        raise ValueError(f"simulate_batch: the per-run values must have the same length, got {sizes}")
    count = next(iter(sizes.values()))
    if count < 1:
        raise ValueError("simulate_batch needs at least one run")
    return count
