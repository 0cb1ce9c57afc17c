"""Closed loop of the paper's three cases, offline (no ROS).

Per control step k (t_k = k T, T = ``period``)::

    reference  hd, hd'   = trajectory(t_k)
    measure    h~, psi~, v~  = true state + noise, through the same pose
                             conversions the ROS graph applies (odom of B)
    kinematic  vd = eq. 7 (h~, psi~)
    dynamic    Case III: v_ref = compensator(vd, v~) (eq. 10/11, adapts by
               eq. 13 from adapt_start); Cases I, II: v_ref = vd
    plant      state_{k+1} = plant(state_k, v_ref) over T

The indexes use the true position of h. Case I uses the kinematic-only
plant, Cases II and III the kinematic + dynamic one.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from .compensator import CompensatorGains, DynamicCompensator
from .geometry import base_from_h, h_from_base, ns_to_seconds, quaternion_to_yaw, step_time_ns, yaw_to_quaternion
from .kinematic import KinematicGains, kinematic_control
from .metrics import performance_indexes
from .model import Limits, PlantState, RobotParams, make_plant
from .noise import MeasurementNoise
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
    compensator: CompensatorGains = field(default_factory=CompensatorGains)
    theta_hat0: tuple[float, ...] = tuple(v / 1.5 for v in RobotParams().theta)
    adapt: bool = True
    adapt_start: float = 100.0  # [s]
    robot: RobotParams = field(default_factory=RobotParams)
    initial: PlantState = field(default_factory=lambda: PlantState(0.2, 0.0, 0.0))
    substeps: int = 1
    noise: bool = False
    noise_seed: int = 0
    noise_std_xy: float = 0.01  # [m]
    noise_std_uw: float = math.sqrt(2e-4)

    def __post_init__(self) -> None:
        if self.case not in CASES:
            raise ValueError(f"unknown case {self.case!r}: expected 1, 2 or 3")
        if not (self.period > 0.0 and math.isfinite(self.period)):
            raise ValueError(f"period must be positive, got {self.period!r}")
        if not (self.duration >= 0.0 and math.isfinite(self.duration)):
            raise ValueError(f"duration must be a non-negative number of seconds, got {self.duration!r}")

    @property
    def model(self) -> str:
        return CASE_MODEL[self.case]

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
            trajectory=Trajectory(
                kind=ref["trajectory"], radius=ref["radius"], omega=ref["omega"],
                start_time=ref["start_time"], offset=tuple(ref["offset"]),
                radius_step=ref["radius_step"], radius_step_period=ref["radius_step_period"],
                line_start=tuple(ref["line_start"]), line_velocity=tuple(ref["line_velocity"]),
                point=tuple(ref["point"]),
            ),
            kinematic=KinematicGains(kx=kin["kx"], ky=kin["ky"], lx=kin["lx"], ly=kin["ly"], a=kin["a"], saturation=kin["saturation"]),
            compensator=CompensatorGains(
                ku=comp["ku"], kw=comp["kw"], lu=comp["lu"], lw=comp["lw"], saturation=comp["saturation"],
                gamma=tuple(comp["gamma"]), gamma_sigma=tuple(comp["gamma_sigma"]),
            ),
            theta_hat0=tuple(comp["theta_hat0"]),
            adapt=comp["adapt"],
            adapt_start=comp["adapt_start"],
            robot=RobotParams(
                theta=tuple(sim["theta"]), a=sim["a"],
                limits=Limits(sim["u_max"], sim["w_max"], sim["du_max"], sim["dw_max"]),
            ),
            initial=PlantState(sim["x0"], sim["y0"], sim["psi0"]),
            substeps=sim["substeps"],
            noise=sim["noise"],
            noise_seed=sim["noise_seed"],
            noise_std_xy=sim["noise_std_xy"],
            noise_std_uw=sim["noise_std_uw"],
        )


@dataclass
class SimResult:
    """Time series of a run (one row per control step) and its indexes."""

    experiment: Experiment
    series: dict[str, np.ndarray]
    indexes: dict[str, float]
    theta_hat_final: tuple[float, ...]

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


SERIES = ("t", "x", "y", "psi", "u", "w", "xd", "yd", "ud", "wd", "u_ref", "w_ref", "d")


def measure(
    state: PlantState, noise: tuple[float, float, float, float], a_plant: float, a_ctrl: float
) -> tuple[float, float, float, float, float]:
    """What the controllers see: (xh, yh, psi, u, w) after the noise and the
    conversions of the ROS graph (h -> B -> odom quaternion -> h again)."""
    x, y, psi_true, u, w = state
    nx, ny, nu, nw = noise
    xb, yb = base_from_h(x + nx, y + ny, psi_true, a_plant)
    psi = quaternion_to_yaw(*yaw_to_quaternion(psi_true))
    xh, yh = h_from_base(xb, yb, psi, a_ctrl)
    return xh, yh, psi, u + nu, w + nw


def simulate(exp: Experiment) -> SimResult:
    """Run one experiment and compute its indexes."""
    plant = make_plant(exp.model, exp.robot, exp.initial, exp.substeps)
    noise = MeasurementNoise(exp.noise_seed, exp.noise_std_xy, exp.noise_std_uw, enabled=exp.noise)
    comp = DynamicCompensator(exp.compensator, exp.theta_hat0, exp.adapt, exp.adapt_start)
    n = exp.steps
    rows: list[tuple[float, ...]] = []
    theta: list[tuple[float, ...]] = []
    a_plant, a_ctrl = exp.robot.a, exp.kinematic.a
    kin, traj, period = exp.kinematic, exp.trajectory, exp.period
    state = plant.state
    times = [ns_to_seconds(step_time_ns(k, period)) for k in range(n)]
    sample, draw, step = traj.sample, noise.draw, plant.step
    case3 = exp.case == 3
    theta0 = tuple(exp.theta_hat0)
    hypot = math.hypot
    for t in times:
        xd, yd, vxd, vyd, _, _ = sample(t)
        xh, yh, psi, um, wm = measure(state, draw(), a_plant, a_ctrl)
        ud, wd = kinematic_control(kin, xd, yd, vxd, vyd, xh, yh, psi)
        if case3:
            u_ref, w_ref, th = comp.step(t, ud, wd, um, wm)
        else:
            u_ref, w_ref, th = ud, wd, theta0
        theta.append(th)
        x, y, p, u, w = state
        rows.append((t, x, y, p, u, w, xd, yd, ud, wd, u_ref, w_ref, hypot(xd - x, yd - y)))
        state = step(u_ref, w_ref, period)
    table = np.array(rows, dtype=float).reshape(n, len(SERIES))
    series = {name: table[:, i] for i, name in enumerate(SERIES)}
    series["theta_hat"] = np.array(theta, dtype=float).reshape(n, 6)
    indexes = performance_indexes(series["t"], series["d"], series["u"], series["w"], period, exp.adapt_start)
    final = tuple(comp.theta_hat) if exp.case == 3 else tuple(exp.theta_hat0)
    return SimResult(exp, series, indexes, final)


def with_overrides(exp: Experiment, **changes: Any) -> Experiment:
    """A copy of ``exp`` with fields replaced (dataclasses.replace)."""
    return replace(exp, **changes)


@dataclass
class BatchResult:
    """Indexes of N runs (arrays of N) and their final estimates (N, 6)."""

    indexes: dict[str, np.ndarray]
    theta_hat_final: np.ndarray
    d: np.ndarray  # (steps, N) distance error


def simulate_batch(exp: Experiment, seeds=None, thetas=None) -> BatchResult:
    """Run N copies of ``exp`` at once, vectorised with numpy.

    Args:
        seeds: N noise seeds (used when ``exp.noise``); run i then equals
            ``simulate(exp)`` with ``noise_seed=seeds[i]``.
        thetas: (N, 6) true plant parameters, one set per run (Monte Carlo
            over robots); default: ``exp.robot.theta`` for all.
    Only the dynamic-model cases (II, III) are batched.
    """
    if exp.case == 1:
        raise ValueError("simulate_batch runs Cases II and III (the kinematic-only plant is not batched)")
    if seeds is None and thetas is None:
        raise ValueError("simulate_batch needs seeds or thetas to say how many runs")
    count = len(seeds) if seeds is not None else len(thetas)
    if seeds is not None and thetas is not None and len(thetas) != count:
        raise ValueError("seeds and thetas must have the same length")
    if thetas is not None:
        thetas = np.asarray(thetas, dtype=float).reshape(count, 6)
    seeds = list(seeds) if seeds is not None else [exp.noise_seed] * count
    n = exp.steps
    noise = np.zeros((n, count, 4))
    if exp.noise:
        scale = np.array([exp.noise_std_xy, exp.noise_std_xy, exp.noise_std_uw, exp.noise_std_uw])
        for i, s in enumerate(seeds):  # the same rows MeasurementNoise(s) hands out
            noise[:, i, :] = np.random.default_rng(s).standard_normal((n, 4)) * scale
    plant = make_plant(exp.model, exp.robot, exp.initial, exp.substeps)
    comp = DynamicCompensator(exp.compensator, exp.theta_hat0, exp.adapt, exp.adapt_start)
    comp.theta_hat = tuple(np.full(count, v) for v in exp.theta_hat0)
    state = tuple(np.full(count, float(v)) for v in exp.initial)
    a_plant, a_ctrl = exp.robot.a, exp.kinematic.a
    d = np.empty((n, count))
    u_hist = np.empty((n, count))
    w_hist = np.empty((n, count))
    times = np.array([ns_to_seconds(step_time_ns(k, exp.period)) for k in range(n)])
    for k in range(n):
        t = float(times[k])
        xd, yd, vxd, vyd, _, _ = exp.trajectory.sample(t)
        x, y, psi, u, w = state
        nz = noise[k]
        # measure(): noise on h, then B and back with the controller's a
        # (the quaternion round trip leaves psi as it is, up to rounding).
        c, s = np.cos(psi), np.sin(psi)
        xh = x + nz[:, 0] + (a_ctrl - a_plant) * c
        yh = y + nz[:, 1] + (a_ctrl - a_plant) * s
        ud, wd = kinematic_control(exp.kinematic, xd, yd, vxd, vyd, xh, yh, psi, cos_sin=(c, s))
        if exp.case == 3:
            u_ref, w_ref, _ = comp.step(t, ud, wd, u + nz[:, 2], w + nz[:, 3])
        else:
            u_ref, w_ref = ud, wd
        d[k] = np.hypot(xd - x, yd - y)
        u_hist[k], w_hist[k] = u, w
        state = plant.step_batch(state, u_ref, w_ref, exp.period, thetas)
    p, ta = exp.period, exp.adapt_start
    before = times < ta
    tcol = times[:, None]
    indexes = {
        "iae": d.sum(axis=0) * p,
        "ise": (d * d).sum(axis=0) * p,
        "itae": (tcol * d).sum(axis=0) * p,
        "itse": (tcol * d * d).sum(axis=0) * p,
        "energy": (u_hist**2 + w_hist**2).sum(axis=0) * p,
        "iae_before_adaptation": d[before].sum(axis=0) * p,
        "iae_after_adaptation": d[~before].sum(axis=0) * p,
    }
    final = np.stack(comp.theta_hat, axis=1) if exp.case == 3 else np.tile(np.asarray(exp.theta_hat0), (count, 1))
    return BatchResult(indexes, final, d)
