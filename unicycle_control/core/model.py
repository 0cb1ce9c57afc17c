"""Robot model of the seed paper (eq. 1): kinematics of point h plus the
velocity-based dynamics of reference [16], with the limits of the published
Simulink model.

State of the plant, all of point h (a metres ahead of the wheel-axis midpoint B)::

    x, y  [m]      position of h in the odom frame
    psi   [rad]    heading (not wrapped)
    u     [m/s]    linear velocity
    w     [rad/s]  angular velocity

Equations (theta = [theta1..theta6])::

    x'   = u cos(psi) - a w sin(psi)
    y'   = u sin(psi) + a w cos(psi)
    psi' = w
    u'   = (theta3/theta1) w^2 - (theta4/theta1) u + u_ref/theta1
    w'   = -(theta5/theta2) u w - (theta6/theta2) w + w_ref/theta2

Limits, as the reference model applies them: the dynamic block clips the
accelerations to ``du_max``, ``dw_max`` and integrates with the velocity
limits ``u_max``, ``w_max`` (a saturating integrator); the kinematic-only plant
rate-limits and clips the commanded velocities before moving h.

Integration: classic fixed-step RK4 with ``substeps`` steps per control
period, the command held constant over the period (zero-order hold).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

#: Identified Pioneer 3-DX parameters of reference [16] (published model).
PIONEER_3DX_THETA = (0.2604, 0.2509, -0.000499, 0.9965, 0.00263, 1.0768)


@dataclass(frozen=True)
class Limits:
    """Velocity and acceleration limits of the plant."""

    u_max: float = 0.75  # [m/s]
    w_max: float = 1.745  # [rad/s] (100 deg/s)
    du_max: float = 0.3  # [m/s^2]
    dw_max: float = 1.745  # [rad/s^2]

    def __post_init__(self) -> None:
        for name in ("u_max", "w_max", "du_max", "dw_max"):
            value = getattr(self, name)
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"limit {name} must be a positive finite number, got {value!r}")


@dataclass(frozen=True)
class RobotParams:
    """Dynamic parameters theta (6), point offset a and limits of a robot."""

    theta: tuple[float, ...] = PIONEER_3DX_THETA  # [s, s, s*m/rad^2, -, s/m, -]
    a: float = 0.2  # [m] distance from B to the controlled point h
    limits: Limits = field(default_factory=Limits)

    def __post_init__(self) -> None:
        theta = tuple(float(v) for v in self.theta)
        object.__setattr__(self, "theta", theta)
        if len(theta) != 6 or not all(math.isfinite(v) for v in theta):
            raise ValueError(f"theta must hold 6 finite numbers, got {self.theta!r}")
        for i in (0, 1, 3, 5):
            if theta[i] <= 0.0:
                raise ValueError(f"theta{i + 1} must be positive, got {theta[i]!r}")
        if not (self.a > 0.0 and math.isfinite(self.a)):
            raise ValueError(f"a must be positive (point h ahead of B), got {self.a!r}")


def theta_from_physical(
    *,
    m: float,
    Iz: float,
    Ra: float,
    ka: float,
    kb: float,
    Be: float,
    Ie: float,
    r: float,
    d: float,
    b: float,
    kPT: float,
    kPR: float,
    kDT: float = 0.0,
    kDR: float = 0.0,
) -> tuple[float, ...]:
    """theta1..theta6 from physical parameters (the paper's formulas, from [16]).

    Args:
        m: mass [kg]; Iz: moment of inertia at G [kg m^2]; Ra: motor armature
        resistance [ohm]; ka: torque constant [N m/A]; kb: electromotive
        constant [V s/rad]; Be: friction coefficient [N m s/rad]; Ie: wheel
        moment of inertia [kg m^2]; r: wheel radius [m]; d: wheel separation
        [m]; b: distance from G to B [m]; kPT, kPR: proportional gains of the
        servo PD controllers (> 0); kDT, kDR: derivative gains (>= 0).
    """
    if kPT <= 0.0 or kPR <= 0.0:
        raise ValueError("the proportional gains kPT and kPR must be positive")
    ra_ka = Ra / ka
    th1 = (ra_ka * (m * r**2 + 2.0 * Ie) + 2.0 * r * kDT) / (2.0 * r * kPT)
    th2 = (ra_ka * (Ie * d**2 + 2.0 * r**2 * (Iz + m * b**2)) + 2.0 * r * d * kDR) / (2.0 * r * d * kPR)
    th3 = ra_ka * m * b * r / (2.0 * kPT)
    th4 = ra_ka * (ka * kb / Ra + Be) / (r * kPT) + 1.0
    th5 = ra_ka * m * b * r / (d * kPR)
    th6 = ra_ka * (ka * kb / Ra + Be) * d / (2.0 * r * kPR) + 1.0
    return (th1, th2, th3, th4, th5, th6)


class PlantState(NamedTuple):
    """State of point h (see the module docstring for units)."""

    x: float
    y: float
    psi: float
    u: float = 0.0
    w: float = 0.0


def _clip(v: float, lim: float) -> float:
    return lim if v > lim else (-lim if v < -lim else v)


def rk4_step(state, h: float, rhs):
    """One classic RK4 step of length ``h`` for the 5-state ``(x, y, psi, u, w)``.

    ``rhs(psi, u, w)`` returns ``(x', y', psi', u', w')``; works on floats and
    on numpy arrays (one run per element) alike.
    """
    x, y, psi, u, w = state
    h2 = 0.5 * h
    a1, b1, c1, d1, e1 = rhs(psi, u, w)
    a2, b2, c2, d2, e2 = rhs(psi + h2 * c1, u + h2 * d1, w + h2 * e1)
    a3, b3, c3, d3, e3 = rhs(psi + h2 * c2, u + h2 * d2, w + h2 * e2)
    a4, b4, c4, d4, e4 = rhs(psi + h * c3, u + h * d3, w + h * e3)
    h6 = h / 6.0
    return (
        x + h6 * (a1 + 2.0 * (a2 + a3) + a4),
        y + h6 * (b1 + 2.0 * (b2 + b3) + b4),
        psi + h6 * (c1 + 2.0 * (c2 + c3) + c4),
        u + h6 * (d1 + 2.0 * (d2 + d3) + d4),
        w + h6 * (e1 + 2.0 * (e2 + e3) + e4),
    )


class _ExactSensing:
    """The model plants' sensors: ``measured`` is the true state (the caller
    adds the noise); the physics plant's is its odometry instead."""

    state: PlantState

    @property
    def measured(self) -> PlantState:
        return self.state


class DynamicPlant(_ExactSensing):
    """Kinematic + dynamic model (paper eq. 1) with the reference model's limits.

    ``step(u_ref, w_ref, dt)`` advances the state by one control period with
    the command held and returns the new :class:`PlantState`.
    """

    def __init__(self, robot: RobotParams, initial: PlantState, substeps: int = 1) -> None:
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.robot = robot
        self.substeps = int(substeps)
        self.state = PlantState(*initial)
        t1, t2, t3, t4, t5, t6 = robot.theta
        # Coefficients of u' and w' (precomputed once).
        self._c = (t3 / t1, t4 / t1, 1.0 / t1, t5 / t2, t6 / t2, 1.0 / t2)
        lim = robot.limits
        self._k = (robot.a, lim.u_max, lim.w_max, lim.du_max, lim.dw_max, *self._c)

    def step(self, u_ref: float, w_ref: float, dt: float) -> PlantState:
        """Integrate one period ``dt`` [s] under the command (u_ref, w_ref).

        This is :func:`rk4_step` written out inline (the hot loop of every
        simulation); :meth:`step_batch` runs the same scheme on arrays and
        the tests hold the two equal.
        """
        a, umax, wmax, dumax, dwmax, c1, c2, c3, c4, c5, c6 = self._k
        bu, bw = c3 * u_ref, c6 * w_ref
        cos, sin = math.cos, math.sin
        x, y, psi, u, w = self.state
        h = dt / self.substeps
        h2, h6 = 0.5 * h, h / 6.0
        for _ in range(self.substeps):
            # Stage 1
            du1 = c1 * w * w - c2 * u + bu
            dw1 = -c4 * u * w - c5 * w + bw
            du1 = dumax if du1 > dumax else (-dumax if du1 < -dumax else du1)
            dw1 = dwmax if dw1 > dwmax else (-dwmax if dw1 < -dwmax else dw1)
            if (u >= umax and du1 > 0.0) or (u <= -umax and du1 < 0.0):
                du1 = 0.0
            if (w >= wmax and dw1 > 0.0) or (w <= -wmax and dw1 < 0.0):
                dw1 = 0.0
            c, s = cos(psi), sin(psi)
            dx1, dy1 = u * c - a * w * s, u * s + a * w * c
            # Stage 2
            p2, u2, w2 = psi + h2 * w, u + h2 * du1, w + h2 * dw1
            du2 = c1 * w2 * w2 - c2 * u2 + bu
            dw2 = -c4 * u2 * w2 - c5 * w2 + bw
            du2 = dumax if du2 > dumax else (-dumax if du2 < -dumax else du2)
            dw2 = dwmax if dw2 > dwmax else (-dwmax if dw2 < -dwmax else dw2)
            if (u2 >= umax and du2 > 0.0) or (u2 <= -umax and du2 < 0.0):
                du2 = 0.0
            if (w2 >= wmax and dw2 > 0.0) or (w2 <= -wmax and dw2 < 0.0):
                dw2 = 0.0
            c, s = cos(p2), sin(p2)
            dx2, dy2 = u2 * c - a * w2 * s, u2 * s + a * w2 * c
            # Stage 3
            p3, u3, w3 = psi + h2 * w2, u + h2 * du2, w + h2 * dw2
            du3 = c1 * w3 * w3 - c2 * u3 + bu
            dw3 = -c4 * u3 * w3 - c5 * w3 + bw
            du3 = dumax if du3 > dumax else (-dumax if du3 < -dumax else du3)
            dw3 = dwmax if dw3 > dwmax else (-dwmax if dw3 < -dwmax else dw3)
            if (u3 >= umax and du3 > 0.0) or (u3 <= -umax and du3 < 0.0):
                du3 = 0.0
            if (w3 >= wmax and dw3 > 0.0) or (w3 <= -wmax and dw3 < 0.0):
                dw3 = 0.0
            c, s = cos(p3), sin(p3)
            dx3, dy3 = u3 * c - a * w3 * s, u3 * s + a * w3 * c
            # Stage 4
            p4, u4, w4 = psi + h * w3, u + h * du3, w + h * dw3
            du4 = c1 * w4 * w4 - c2 * u4 + bu
            dw4 = -c4 * u4 * w4 - c5 * w4 + bw
            du4 = dumax if du4 > dumax else (-dumax if du4 < -dumax else du4)
            dw4 = dwmax if dw4 > dwmax else (-dwmax if dw4 < -dwmax else dw4)
            if (u4 >= umax and du4 > 0.0) or (u4 <= -umax and du4 < 0.0):
                du4 = 0.0
            if (w4 >= wmax and dw4 > 0.0) or (w4 <= -wmax and dw4 < 0.0):
                dw4 = 0.0
            c, s = cos(p4), sin(p4)
            dx4, dy4 = u4 * c - a * w4 * s, u4 * s + a * w4 * c
            x += h6 * (dx1 + 2.0 * (dx2 + dx3) + dx4)
            y += h6 * (dy1 + 2.0 * (dy2 + dy3) + dy4)
            psi += h6 * (w + 2.0 * (w2 + w3) + w4)
            u += h6 * (du1 + 2.0 * (du2 + du3) + du4)
            w += h6 * (dw1 + 2.0 * (dw2 + dw3) + dw4)
            u = umax if u > umax else (-umax if u < -umax else u)
            w = wmax if w > wmax else (-wmax if w < -wmax else w)
        self.state = PlantState(x, y, psi, u, w)
        return self.state

    def step_batch(self, state, u_ref, w_ref, dt: float, theta=None):
        """:meth:`step` for many robots at once, with the same scheme.

        Args:
            state: tuple of five arrays (x, y, psi, u, w), one entry per robot.
            u_ref, w_ref: command arrays of the same shape.
            theta: optional (N, 6) array of per-robot parameters (default:
                this plant's theta for all).
        Returns the new state tuple (this object's own state is untouched).
        For many periods in a row, :class:`BatchStepper` keeps its buffers
        and the stacked state between calls (this method builds one per call).
        """
        stacked = np.array(np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in state)), dtype=float)
        shape = stacked.shape[1:]
        stepper = BatchStepper(self, stacked[0].size, theta)
        stepper.state[...] = stacked.reshape(5, -1)
        stepper.step(np.asarray(u_ref, dtype=float).reshape(-1), np.asarray(w_ref, dtype=float).reshape(-1), dt)
        return tuple(row.reshape(shape).copy() for row in stepper.state)


class BatchStepper:
    """:meth:`DynamicPlant.step` for N robots at once, on a stacked state.

    ``self.state`` is one (5, N) array, rows (x, y, psi, u, w), advanced in
    place by :meth:`step`. At N ~ 1000 the cost of a numpy call is its
    overhead, not its arithmetic, so the code is flat: every intermediate
    lives in a buffer allocated once, every call writes into one, and the
    constants are 0-d (or per-robot) arrays, the cheapest operands numpy
    has. The scheme is :meth:`DynamicPlant.step`'s (RK4 with ``substeps``
    steps per period, accelerations clipped, saturating integrator,
    velocities clipped after each step) with the operations in another
    order, and cos/sin of stage 3's heading obtained from stage 2's by a
    rotation through their tiny difference (:attr:`TURN_MAX`): results agree
    with the scalar plant to rounding (the tests hold them within 1e-9
    relative), not bit for bit.
    """

    def __init__(self, plant: DynamicPlant, count: int, theta=None) -> None:
        n = int(count)
        self.substeps = plant.substeps
        a, self.u_max, self.w_max, self.du_max, self.dw_max, *coef = plant._k
        if theta is not None:
            th = np.asarray(theta, dtype=float).reshape(n, 6)
            t1, t2 = th[:, 0], th[:, 1]
            coef = [th[:, 2] / t1, th[:, 3] / t1, 1.0 / t1, th[:, 4] / t2, th[:, 5] / t2, 1.0 / t2]
        self._c3, self._c6 = np.array(coef[2], dtype=float), np.array(coef[5], dtype=float)
        self._a = np.array(a)
        self.state = np.zeros((5, n))
        # Variable-major buffers, so that each variable over the 4 RK4 stages
        # is one contiguous (4, N) block (strided operands cost numpy more).
        self._stages = np.empty((3, 4, n))  # (psi, u, w) of the stages
        self._derivs = np.empty((5, 4, n))  # (x', y', psi', u', w') of the stages
        self._trig = np.empty((2, 4, n))  # (cos psi, sin psi) of the stages
        #: cos and sin of the current heading; :meth:`step` with ``trig_ready`` takes them as they are.
        self.cos_sin = self._trig[:, 0]
        self._sum = np.empty((5, 1, n))
        self._t4, self._aw4 = np.empty((4, n)), np.empty((4, n))
        self._bu, self._bw = np.empty(n), np.empty(n)
        self._abs = np.empty((2, n))
        self._lims = tuple(np.array(v) for v in (self.u_max, -self.u_max, self.w_max, -self.w_max))
        self._turn = (*(np.empty(n) for _ in range(5)),
                      *(np.array(v) for v in (1.0, 0.5, 1.0 / 6.0, 1.0 / 24.0, 1.0 / 120.0)))
        self._steps: dict[float, tuple] = {}
        self._accel = self._make_accel(coef)
        # Views made once (a view costs numpy about as much as a small operation).
        self._views = (
            self.state, self._accel, tuple(self.state), self.state[3:5],
            tuple(tuple(row) for row in self._stages), tuple(tuple(row) for row in self._trig),
            tuple(self._derivs[:3]) + tuple(tuple(row) for row in self._derivs[3:]),
            (self._stages[1], self._stages[2], self._trig[0], self._trig[1]),
            self._aw4, self._t4, self._sum.reshape(self.state.shape), self._lims,
            self._c3, self._c6, self._bu, self._bw, self._abs,
        )

    def _make_accel(self, coef):
        """(u', w') of one RK4 stage as a closure over its buffers."""
        mul, add, sub, vmin, vmax = np.multiply, np.add, np.subtract, np.minimum, np.maximum
        ge, le = np.greater_equal, np.less_equal
        c1, c2, _, c4, c5, _ = (np.array(v, dtype=float) for v in coef)
        du_hi, du_lo, dw_hi, dw_lo = (np.array(v) for v in (self.du_max, -self.du_max, self.dw_max, -self.dw_max))
        u_hi, u_lo, w_hi, w_lo = self._lims
        zero = np.array(0.0)
        n = self.state.shape[1]
        bu, bw = self._bu, self._bw
        tmp = np.empty(n)
        mask = np.empty(n, dtype=bool)

        def accel(du, dw, u, w, near: bool) -> None:
            """u' into ``du`` and w' into ``dw`` at the stage velocities (u, w)."""
            # u' = c1 w^2 - c2 u + c3 u_ref, clipped to du_max
            mul(w, w, du)
            mul(du, c1, du)
            mul(u, c2, tmp)
            sub(du, tmp, du)
            add(du, bu, du)
            vmin(du, du_hi, out=du)
            vmax(du, du_lo, out=du)
            # w' = -c4 u w - c5 w + c6 w_ref, clipped to dw_max
            mul(u, c4, tmp)
            add(tmp, c5, tmp)
            mul(tmp, w, tmp)
            sub(bw, tmp, dw)
            vmin(dw, dw_hi, out=dw)
            vmax(dw, dw_lo, out=dw)
            if near:
                # Saturating integrator: no acceleration beyond a velocity limit.
                for v, acc, hi, lo in ((u, du, u_hi, u_lo), (w, dw, w_hi, w_lo)):
                    ge(v, hi, mask)
                    vmin(acc, zero, out=acc, where=mask)
                    le(v, lo, mask)
                    vmax(acc, zero, out=acc, where=mask)

        return accel

    #: Largest angle [rad] between the headings of stages 2 and 3 that is turned by
    #: series instead of two more np.cos/np.sin (the first terms left out, e^6/720
    #: and e^7/5040, are below 3e-17 there); about a tenth of a period's cost.
    TURN_MAX = 0.005

    def _step_constants(self, h: float) -> tuple:
        """0-d constants of a substep ``h``: h/2, h, (h/2)^2 and the (1, 4) RK4 weights."""
        if h not in self._steps:
            self._steps[h] = (np.array(0.5 * h), np.array(h), np.array(0.25 * h * h),
                              np.array([[h / 6.0, h / 3.0, h / 3.0, h / 6.0]]))
        return self._steps[h]

    def step(self, u_ref, w_ref, dt: float, trig_ready: bool = False) -> np.ndarray:
        """Advance ``self.state`` by one period ``dt`` [s] under the commands
        (arrays of N); ``trig_ready``: ``self.cos_sin`` already holds cos and
        sin of the current heading. Returns ``self.state``."""
        mul, add, sub, vmin, vmax, cos, sin = np.multiply, np.add, np.subtract, np.minimum, np.maximum, np.cos, np.sin
        (state, accel, (_, _, psi, u, w), vel, stages, trig, derivs, all4, aw, t4, total, lims,
         k_u, k_w, bu, bw, absbuf) = self._views
        mul(k_u, u_ref, bu)  # c3 u_ref
        mul(k_w, w_ref, bw)  # c6 w_ref
        h = dt / self.substeps
        h2, h1, h2sq, weights = self._step_constants(h)
        # Stage 3's heading differs from stage 2's by (h/2)^2 w'1, at most (h/2)^2 dw_max.
        turn = self._turn if float(h2sq) * self.dw_max <= self.TURN_MAX else None
        near_u, near_w = self.u_max - h * self.du_max, self.w_max - h * self.dw_max
        (p1, p2, p3, p4), (u1, u2, u3, u4), (w1, w2, w3, w4) = stages
        (c1, c2, c3, c4), (s1, s2, s3, s4) = trig
        dx, dy, dp, (du1, du2, du3, du4), (dw1, dw2, dw3, dw4) = derivs
        u_all, w_all, cos_all, sin_all = all4
        u_hi, u_lo, w_hi, w_lo = lims
        a0 = self._a
        for i in range(self.substeps):
            # Within a substep no stage moves u (w) by more than h*du_max
            # (h*dw_max): far from the limits the integrator check is a no-op.
            top = np.abs(vel, absbuf).max(axis=1)
            near = bool(top[0] >= near_u or top[1] >= near_w)
            # Stage 1: the state itself.
            u1[...] = u
            w1[...] = w
            if i > 0 or not trig_ready:
                cos(psi, c1)
                sin(psi, s1)
            accel(du1, dw1, u1, w1, near)
            # Stage 2: state + h/2 k1.
            mul(w1, h2, p2)
            add(p2, psi, p2)
            mul(du1, h2, u2)
            add(u2, u, u2)
            mul(dw1, h2, w2)
            add(w2, w, w2)
            cos(p2, c2)
            sin(p2, s2)
            accel(du2, dw2, u2, w2, near)
            # Stage 3: state + h/2 k2.
            mul(du2, h2, u3)
            add(u3, u, u3)
            mul(dw2, h2, w3)
            add(w3, w, w3)
            if turn is None:
                mul(w2, h2, p3)
                add(p3, psi, p3)
                cos(p3, c3)
                sin(p3, s3)
            else:
                # psi3 - psi2 = (h/2)^2 w'1 =: e, tiny: (cos, sin) of stage 3 are those of
                # stage 2 turned by e, with the series of cos e and sin e (exact to rounding).
                eps, e2, ce, se, t, one, half, sixth, k24, k120 = turn
                mul(dw1, h2sq, eps)
                mul(eps, eps, e2)
                mul(e2, k24, t)  # cos e = 1 - e^2 (1/2 - e^2/24)
                sub(half, t, t)
                mul(t, e2, t)
                sub(one, t, ce)
                mul(e2, k120, t)  # sin e = e (1 - e^2 (1/6 - e^2/120))
                sub(sixth, t, t)
                mul(t, e2, t)
                sub(one, t, t)
                mul(t, eps, se)
                mul(c2, ce, c3)
                mul(s2, se, t)
                sub(c3, t, c3)
                mul(s2, ce, s3)
                mul(c2, se, t)
                add(s3, t, s3)
            accel(du3, dw3, u3, w3, near)
            # Stage 4: state + h k3.
            mul(w3, h1, p4)
            add(p4, psi, p4)
            mul(du3, h1, u4)
            add(u4, u, u4)
            mul(dw3, h1, w4)
            add(w4, w, w4)
            cos(p4, c4)
            sin(p4, s4)
            accel(du4, dw4, u4, w4, near)
            # psi' = w,  x' = u cos psi - a w sin psi,  y' = u sin psi + a w cos psi  (all stages)
            dp[...] = w_all
            mul(w_all, a0, aw)
            mul(u_all, cos_all, dx)
            mul(aw, sin_all, t4)
            sub(dx, t4, dx)
            mul(u_all, sin_all, dy)
            mul(aw, cos_all, t4)
            add(dy, t4, dy)
            # state += h/6 (k1 + 2 k2 + 2 k3 + k4), then the velocity limits
            np.matmul(weights, self._derivs, self._sum)
            add(state, total, state)
            vmin(u, u_hi, out=u)
            vmax(u, u_lo, out=u)
            vmin(w, w_hi, out=w)
            vmax(w, w_lo, out=w)
        return state


def _ramp(v0: float, target: float, rate: float, tau: float) -> float:
    """Value at time ``tau`` of a rate limiter moving from v0 toward target."""
    dv = target - v0
    step = rate * tau
    if dv > step:
        return v0 + step
    if dv < -step:
        return v0 - step
    return target


class KinematicPlant(_ExactSensing):
    """Kinematic-only model (paper eq. 2): the robot moves at the commanded
    velocities, clipped to the velocity limits and rate-limited by the
    acceleration limits (exact ramps). The period is split where a ramp ends,
    so that u and w are linear in time on each piece, and h is moved by RK4
    (``substeps`` steps per piece)."""

    def __init__(self, robot: RobotParams, initial: PlantState, substeps: int = 1) -> None:
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.robot = robot
        self.substeps = int(substeps)
        self.state = PlantState(*initial)

    def step(self, u_cmd: float, w_cmd: float, dt: float) -> PlantState:
        x, y, psi, u0, w0 = self.state
        a = self.robot.a
        lim = self.robot.limits
        ut, wt = _clip(u_cmd, lim.u_max), _clip(w_cmd, lim.w_max)
        cos, sin = math.cos, math.sin
        # Breakpoints where a ramp reaches its target.
        cuts = sorted({0.0, dt, *(tau for tau in (abs(ut - u0) / lim.du_max, abs(wt - w0) / lim.dw_max) if 0.0 < tau < dt)})
        state = (x, y, psi, u0, w0)
        for t0, t1 in zip(cuts[:-1], cuts[1:]):
            ua, wa = _ramp(u0, ut, lim.du_max, t0), _ramp(w0, wt, lim.dw_max, t0)
            ub, wb = _ramp(u0, ut, lim.du_max, t1), _ramp(w0, wt, lim.dw_max, t1)
            span = t1 - t0
            au, aw_ = (ub - ua) / span, (wb - wa) / span  # constant accelerations on the piece

            def rhs(psi: float, u: float, w: float):
                c, s = cos(psi), sin(psi)
                return u * c - a * w * s, u * s + a * w * c, w, au, aw_

            state = (state[0], state[1], state[2], ua, wa)
            h = span / self.substeps
            for _ in range(self.substeps):
                state = rk4_step(state, h, rhs)
        self.state = PlantState(state[0], state[1], state[2], _ramp(u0, ut, lim.du_max, dt), _ramp(w0, wt, lim.dw_max, dt))
        return self.state


def make_plant(model: str, robot: RobotParams, initial: PlantState, substeps: int = 1, physics=None):
    """Build the plant called ``model``: "dynamic" (Cases II, III), "kinematic"
    (Case I) or "physics" (core.physics, with the PhysicsParams ``physics``)."""
    if model == "physics":
        from .physics import PhysicsPlant

        return PhysicsPlant(robot, initial, physics)
    if model == "dynamic":
        return DynamicPlant(robot, initial, substeps)
    if model == "kinematic":
        return KinematicPlant(robot, initial, substeps)
    raise ValueError(f"unknown plant model {model!r}: expected 'dynamic', 'kinematic' or 'physics'")
