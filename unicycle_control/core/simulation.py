"""Closed loop of the paper's three cases, offline (no ROS).

Per control step k (t_k = k T, T = ``period``)::

    reference  hd, hd'   = trajectory(t_k)
    measure    h~, psi~, v~  = the plant's sensors (the true state; the
                             physics plant's wheel odometry) + noise, through
                             the same pose conversions the ROS graph applies (odom of B)
    kinematic  vd = eq. 7 (h~, psi~)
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

from .compensator import CompensatorGains, DynamicCompensator
from .geometry import base_from_h, h_from_base, ns_to_seconds, quaternion_to_yaw, step_time_ns, yaw_to_quaternion
from .kinematic import KinematicGains, kinematic_control
from .metrics import performance_indexes
from .model import BatchStepper, Limits, PlantState, RobotParams, make_plant
from .noise import MeasurementNoise
from .path import path_from_params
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
    #: core.physics.PhysicsParams: run on the MuJoCo base instead of the case's model (None: the model).
    physics: Any = None

    def __post_init__(self) -> None:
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
            trajectory=Trajectory(
                kind=ref["trajectory"], radius=ref["radius"], omega=ref["omega"],
                start_time=ref["start_time"], offset=tuple(ref["offset"]),
                radius_step=ref["radius_step"], radius_step_period=ref["radius_step_period"],
                line_start=tuple(ref["line_start"]), line_velocity=tuple(ref["line_velocity"]),
                point=tuple(ref["point"]), path=path_from_params(ref) if ref["trajectory"] in ("waypoints", "path") else None,
                excitation_center=tuple(ref["excitation_center"]),
                excitation_size=tuple(ref["excitation_size"]), excitation_speed=tuple(ref["excitation_speed"]),
                excitation_sweep_period=ref["excitation_sweep_period"],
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
            physics=physics_params(sim),
        )


def physics_params(sim: Mapping[str, Any]):
    """The PhysicsParams of robot_sim's parameters when its model is "physics", else None."""
    if sim["model"] != "physics":
        return None
    from .physics import preset

    return preset(sim["physics_preset"])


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
    plant = make_plant(exp.model, exp.robot, exp.initial, exp.substeps, exp.physics)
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
        xh, yh, psi, um, wm = measure(plant.measured, draw(), a_plant, a_ctrl)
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

    The loop is :func:`simulate`'s, with every per-robot quantity one row of
    N (the state one (5, N) array, see :class:`BatchStepper`): the same
    equations (eq. 7, 10/11, 13, the plant), the operations in another
    order, so the runs agree with :func:`simulate` to rounding (the tests
    hold them within 1e-9 relative), not bit for bit. At N ~ 1000 a numpy
    call costs its overhead more than its arithmetic, so the loop writes
    every result into a buffer allocated once, with contiguous operands
    (constants as 0-d arrays or full rows) and no views made per step.
    """
    if exp.case == 1 or exp.physics is not None:
        raise ValueError("simulate_batch runs Cases II and III on the model (the kinematic-only and physics plants are not batched)")
    if seeds is None and thetas is None:
        raise ValueError("simulate_batch needs seeds or thetas to say how many runs")
    count = len(seeds) if seeds is not None else len(thetas)
    if seeds is not None and thetas is not None and len(thetas) != count:
        raise ValueError("seeds and thetas must have the same length")
    if count < 1:
        raise ValueError("simulate_batch needs at least one run")
    if thetas is not None:
        thetas = np.asarray(thetas, dtype=float).reshape(count, 6)
    seeds = list(seeds) if seeds is not None else [exp.noise_seed] * count
    n = exp.steps
    period = exp.period
    plant = make_plant(exp.model, exp.robot, exp.initial, exp.substeps)
    stepper = BatchStepper(plant, count, thetas)
    kin, comp = exp.kinematic, exp.compensator
    case3 = exp.case == 3
    adapt, adapt_start = exp.adapt, exp.adapt_start

    mul, add, sub, div, cos, sin, sqrt = np.multiply, np.add, np.subtract, np.divide, np.cos, np.sin, np.sqrt
    c0 = np.array  # 0-d constants: the cheapest scalar operands for numpy

    def rows(*values: float) -> np.ndarray:
        """A (len(values), N) constant: row i all values[i] (contiguous, unlike a broadcast column)."""
        return np.repeat(np.asarray(values, dtype=float)[:, None], count, axis=1)

    one, a_ctrl, dt_ = c0(1.0), c0(kin.a), c0(0.0)
    kin_slope, kin_level = rows(kin.kx / kin.lx, kin.ky / kin.ly), rows(kin.lx, kin.ly)
    comp_slope, comp_level = rows(comp.ku / comp.lu, comp.kw / comp.lw), rows(comp.lu, comp.lw)
    gamma, gamma_sigma = rows(*comp.gamma), rows(*comp.gamma_sigma)
    offset = c0(kin.a - exp.robot.a)  # measure(): h -> B with the plant's a, B -> h with the controller's

    def saturation(name: str):
        """S(x) into ``out`` (core.saturation: tanh, or sin(arctan x) = x / sqrt(1 + x^2))."""
        if name == "tanh":
            return lambda x, out, tmp: np.tanh(x, out)

        def sinatan(x, out, tmp):
            mul(x, x, tmp)
            add(tmp, one, tmp)
            sqrt(tmp, tmp)
            div(x, tmp, out)

        return sinatan

    sat_kin, sat_comp = saturation(kin.saturation), saturation(comp.saturation)

    state = stepper.state
    state[:] = np.asarray(exp.initial, dtype=float)[:, None]
    pos, psi, vel = state[0:2], state[2], state[3:5]
    theta_hat = rows(*exp.theta_hat0)
    th12, (_, _, th3, th4, th5, th6) = theta_hat[0:2], theta_hat
    d = np.empty((n, count))
    vel_hist = np.empty((n, 2, count))

    cs = stepper.cos_sin  # cos, sin of the true heading (also the plant's first stage)
    c, s = cs
    pos_ref, vel_ref = np.empty((2, count)), np.empty((2, count))  # (xd, yd), (xd', yd') on every row
    (xd_row, yd_row), (vxd_row, vyd_row) = pos_ref, vel_ref
    hm = np.empty((2, count))  # measured h
    vm = np.empty((2, count))  # measured (u, w)
    err, sat_out, tmp2, vxy = (np.empty((2, count)) for _ in range(4))
    sq0, sq1 = tmp2
    vx, vy = vxy
    vd = np.empty((2, count))  # (ud, wd)
    ud, wd = vd
    vd_prev = np.empty((2, count))
    dvd = np.zeros((2, count))  # (ud', wd')
    ev = np.empty((2, count))  # vd - v (measured)
    eu, ew = ev
    sig = np.empty((2, count))  # (s1, s2)
    vref = np.empty((2, count))  # (u_ref, w_ref)
    u_ref, w_ref = vref
    p1, q, p2, g23, tmp = (np.empty(count) for _ in range(5))
    rate = np.empty((6, count))
    rate12, (_, _, rate3, rate4, rate5, rate6) = rate[0:2], rate
    tmp6 = np.empty((6, count))

    noise = _NoiseBlocks(seeds, exp, n) if exp.noise else None
    h_meas = hm if noise is not None or offset != 0.0 else pos
    v_meas = vm if noise is not None else vel
    um, wm = v_meas
    times = [ns_to_seconds(step_time_ns(k, period)) for k in range(n)]
    sample = exp.trajectory.sample
    t_prev = None
    for k in range(n):
        t = times[k]
        xd, yd, vxd, vyd, _, _ = sample(t)
        xd_row.fill(xd)
        yd_row.fill(yd)
        vxd_row.fill(vxd)
        vyd_row.fill(vyd)
        # What the controllers see (measure()); the quaternion round trip
        # leaves psi as it is, up to rounding.
        cos(psi, c)
        sin(psi, s)
        if noise is not None:
            nxy, nuw = noise.row(k)
            add(pos, nxy, hm)
            add(vel, nuw, vm)
        if offset != 0.0:
            if noise is None:
                hm[...] = pos
            mul(cs, offset, tmp2)
            add(hm, tmp2, hm)
        # Kinematic controller, eq. 7 (kinematic_control), both rows at once:
        # (vx, vy) = (xd', yd') + l S(k/l (hd - h)).
        sub(pos_ref, h_meas, err)
        mul(err, kin_slope, err)
        sat_kin(err, sat_out, tmp2)
        mul(sat_out, kin_level, vxy)
        add(vxy, vel_ref, vxy)
        # (ud, wd) = A^-1(psi) (vx, vy)
        mul(c, vx, ud)
        mul(s, vy, tmp)
        add(ud, tmp, ud)
        mul(c, vy, wd)
        mul(s, vx, tmp)
        sub(wd, tmp, wd)
        div(wd, a_ctrl, wd)
        if case3:
            # Dynamic compensator, eq. 10/11 (DynamicCompensator.step).
            dt_k = 0.0
            if t_prev is not None:
                dt_k = t - t_prev
                if dt_k > 0.0:
                    dt_[()] = dt_k
                    sub(vd, vd_prev, dvd)
                    div(dvd, dt_, dvd)
            t_prev = t
            vd_prev[...] = vd
            sub(vd, v_meas, ev)
            # (s1, s2) = (ud', wd') + l S(k/l (vd - v))
            mul(ev, comp_slope, err)
            sat_comp(err, sat_out, tmp2)
            mul(sat_out, comp_level, sig)
            add(sig, dvd, sig)
            # G = [[s1, 0, -wd w, ud, 0, 0], [0, s2, ud w - u wd, 0, u wd, wd]]
            mul(wd, wm, p1)  # -G[0, 2]
            mul(ud, wm, q)
            mul(um, wd, p2)  # G[1, 4]
            sub(q, p2, g23)  # G[1, 2]
            # (u_ref, w_ref) = G theta_hat
            mul(sig, th12, vref)
            mul(p1, th3, tmp)
            sub(u_ref, tmp, u_ref)
            mul(ud, th4, tmp)
            add(u_ref, tmp, u_ref)
            mul(g23, th3, tmp)
            add(w_ref, tmp, w_ref)
            mul(p2, th5, tmp)
            add(w_ref, tmp, w_ref)
            mul(wd, th6, tmp)
            add(w_ref, tmp, w_ref)
            if adapt and t >= adapt_start and dt_k > 0.0:
                # Adaptive law, eq. 13, one Euler step:
                # theta_hat += T gamma (G^T (vd - v) - Gamma_sigma theta_hat).
                mul(sig, ev, rate12)
                mul(g23, ew, rate3)
                mul(p1, eu, tmp)
                sub(rate3, tmp, rate3)
                mul(ud, eu, rate4)
                mul(p2, ew, rate5)
                mul(wd, ew, rate6)
                mul(gamma_sigma, theta_hat, tmp6)
                sub(rate, tmp6, rate)
                mul(rate, gamma, rate)
                mul(rate, dt_, rate)
                add(theta_hat, rate, theta_hat)
            command = vref
        else:
            command = vd
        # Distance error of the true h, and the true velocities (indexes).
        dk = d[k]
        sub(pos_ref, pos, tmp2)
        mul(tmp2, tmp2, tmp2)
        add(sq0, sq1, dk)
        sqrt(dk, dk)
        vel_hist[k] = vel
        stepper.step(command[0], command[1], period, trig_ready=True)
    p, ta = period, adapt_start
    times_arr = np.asarray(times, dtype=float)
    before = times_arr < ta
    tcol = times_arr[:, None]
    indexes = {
        "iae": d.sum(axis=0) * p,
        "ise": (d * d).sum(axis=0) * p,
        "itae": (tcol * d).sum(axis=0) * p,
        "itse": (tcol * d * d).sum(axis=0) * p,
        "energy": (vel_hist * vel_hist).sum(axis=1).sum(axis=0) * p,
        "iae_before_adaptation": d[before].sum(axis=0) * p,
        "iae_after_adaptation": d[~before].sum(axis=0) * p,
    }
    final = theta_hat.T.copy() if case3 else np.tile(np.asarray(exp.theta_hat0, dtype=float), (count, 1))
    return BatchResult(indexes, final, d)


class _NoiseBlocks:
    """The rows MeasurementNoise(seed) hands out, for N seeds at once.

    Each run keeps its own generator and draws its rows a block of steps at a
    time (the sequence does not depend on how the draws are split, see the
    noise tests); the block is then transposed to (steps, 4, N) in one pass.
    The raw rows of consecutive runs are padded apart to an odd number of
    cache lines (a power-of-two stride made the transpose several times
    slower).
    """

    VALUES_PER_BLOCK = 1_000_000  # about 8 MB for each of the two buffers

    def __init__(self, seeds, exp: Experiment, steps: int) -> None:
        self._gens = [np.random.default_rng(s) for s in seeds]
        count = len(self._gens)
        self._steps = steps
        self.block = max(16, min(500, self.VALUES_PER_BLOCK // (4 * count)))  # [steps]
        self._scale = np.array([exp.noise_std_xy, exp.noise_std_xy, exp.noise_std_uw, exp.noise_std_uw])[:, None]
        width = 4 * self.block
        width += (8 - width) % 16  # row stride = 8 doubles mod 16 = an odd number of 64-byte lines
        self._raw = np.empty((count, width))
        self._rows = np.empty((self.block, 4, count))
        self._pairs = self._rows.reshape(self.block, 2, 2, count)
        self._start = 0  # first step of the block in self._rows
        self._next = 0  # first step not drawn yet

    def row(self, k: int) -> np.ndarray:
        """(2, 2, N): noise ((nx, ny), (nu, nw)) of step ``k`` (steps in order)."""
        if k >= self._next:
            size = min(self.block, self._steps - k)
            raw = self._raw[:, : 4 * size]
            for j, gen in enumerate(self._gens):
                gen.standard_normal(out=raw[j])
            # The same product as MeasurementNoise: standard normal times the std.
            np.multiply(raw.reshape(-1, size, 4).transpose(1, 2, 0), self._scale, out=self._rows[:size])
            self._start, self._next = k, k + size
        return self._pairs[k - self._start]
