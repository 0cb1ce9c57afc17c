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

from .limits import Limits
from .numeric import clip, cos_sin, number, six

#: Identified Pioneer 3-DX parameters of reference [16] (published model).
PIONEER_3DX_THETA = (0.2604, 0.2509, -0.000499, 0.9965, 0.00263, 1.0768)


@dataclass(frozen=True)
class RobotParams:
    """Dynamic parameters theta (6), point offset a and limits of a robot.

    theta's entries are floats, or (in a batch) numpy arrays of one value per
    robot.
    """

    theta: tuple[float, ...] = PIONEER_3DX_THETA  # [s, s, s*m/rad^2, -, s/m, -]
    a: float = 0.2  # [m] distance from B to the controlled point h
    limits: Limits = field(default_factory=Limits)

    def __post_init__(self) -> None:
        theta = six("theta", self.theta)
        object.__setattr__(self, "theta", theta)
        for i in (0, 1, 3, 5):
            number(f"theta{i + 1}", theta[i], positive=True)
        try:
            object.__setattr__(self, "a", number("a", self.a, positive=True))
        except ValueError:
            raise ValueError(f"a must be positive (point h ahead of B), got {self.a!r}") from None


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


def dynamic_coefficients(theta) -> tuple:
    """(c1..c6) of u' = c1 w^2 - c2 u + c3 u_ref, w' = -c4 u w - c5 w + c6 w_ref."""
    t1, t2, t3, t4, t5, t6 = theta
    return (t3 / t1, t4 / t1, 1.0 / t1, t5 / t2, t6 / t2, 1.0 / t2)


def acceleration_demand(u, w, bu, bw, coef) -> tuple:
    """(u', w') of eq. 1 before the limits, with bu = c3 u_ref, bw = c6 w_ref."""
    c1, c2, _, c4, c5, _ = coef
    return c1 * w * w - c2 * u + bu, -c4 * u * w - c5 * w + bw


def dynamics_rhs(psi, u, w, bu, bw, coef, a, limits: tuple) -> tuple:
    """The plant's right-hand side (x', y', psi', u', w'): eq. 1 with the
    reference model's limits. The accelerations are clipped to du_max,
    dw_max, and none pushes a velocity beyond its limit (saturating
    integrator: at u >= u_max, u' <= 0; at u <= -u_max, u' >= 0).
    ``limits`` is (du_max, dw_max, u_max, w_max).

    With coef (0, 0, 1, 0, 0, 1) and infinite limits this is the kinematic
    model (eq. 2) accelerated by (bu, bw): :class:`KinematicPlant` moves h so.
    """
    du, dw = acceleration_demand(u, w, bu, bw, coef)
    du_max, dw_max, u_max, w_max = limits
    c, s = cos_sin(psi)
    return (u * c - a * w * s, u * s + a * w * c, w,
            clip(du, -du_max * (u > -u_max), du_max * (u < u_max)),
            clip(dw, -dw_max * (w > -w_max), dw_max * (w < w_max)))


def rk4_step(state, h: float, rhs, *args):
    """One classic RK4 step of length ``h`` for the 5-state ``(x, y, psi, u, w)``.

    ``rhs(psi, u, w, *args)`` returns ``(x', y', psi', u', w')``; works on
    floats and on numpy arrays (one run per element) alike.
    """
    x, y, psi, u, w = state
    h2 = 0.5 * h
    a1, b1, c1, d1, e1 = rhs(psi, u, w, *args)
    a2, b2, c2, d2, e2 = rhs(psi + h2 * c1, u + h2 * d1, w + h2 * e1, *args)
    a3, b3, c3, d3, e3 = rhs(psi + h2 * c2, u + h2 * d2, w + h2 * e2, *args)
    a4, b4, c4, d4, e4 = rhs(psi + h * c3, u + h * d3, w + h * e3, *args)
    h6 = h / 6.0
    return (
        x + h6 * (a1 + 2.0 * (a2 + a3) + a4),
        y + h6 * (b1 + 2.0 * (b2 + b3) + b4),
        psi + h6 * (c1 + 2.0 * (c2 + c3) + c4),
        u + h6 * (d1 + 2.0 * (d2 + d3) + d4),
        w + h6 * (e1 + 2.0 * (e2 + e3) + e4),
    )


class _Plant:
    """What both model plants hold: the robot, the state of h, the RK4
    substeps; and their sensors: ``measured`` is the true state (the caller
    adds the noise); the physics plant's is its odometry instead."""

    def __init__(self, robot: RobotParams, initial: PlantState, substeps: int = 1) -> None:
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.robot = robot
        self.substeps = int(substeps)
        self.state = PlantState(*initial)

    @property
    def measured(self) -> PlantState:
        return self.state


class DynamicPlant(_Plant):
    """Kinematic + dynamic model (paper eq. 1) with the reference model's limits.

    ``step(u_ref, w_ref, dt)`` advances the state by one control period with
    the command held (:func:`rk4_step` of :func:`dynamics_rhs`, ``substeps``
    steps per period, the velocities clipped after each) and returns the new
    :class:`PlantState`. State, commands and theta may be numpy arrays: one
    robot per element.
    """

    def __init__(self, robot: RobotParams, initial: PlantState, substeps: int = 1) -> None:
        super().__init__(robot, initial, substeps)
        self._coef = dynamic_coefficients(robot.theta)
        lim = robot.limits
        self._limits = (lim.du_max, lim.dw_max, lim.u_max, lim.w_max)

    def step(self, u_ref, w_ref, dt: float) -> PlantState:
        """Integrate one period ``dt`` [s] under the command (u_ref, w_ref)."""
        coef, a, lim = self._coef, self.robot.a, self._limits
        bu, bw = coef[2] * u_ref, coef[5] * w_ref
        u_max, w_max = lim[2], lim[3]
        state = self.state
        h = dt / self.substeps
        for _ in range(self.substeps):
            x, y, psi, u, w = rk4_step(state, h, dynamics_rhs, bu, bw, coef, a, lim)
            state = (x, y, psi, clip(u, -u_max, u_max), clip(w, -w_max, w_max))
        self.state = PlantState(*state)
        return self.state

    def limits_active(self, u_ref, w_ref, dt: float) -> tuple:
        """Which limits bind at the start of a period under (u_ref, w_ref):
        (u at u_max, w at w_max, u' demand beyond du_max, w' beyond dw_max)."""
        _, _, _, u, w = self.state
        coef, lim = self._coef, self.robot.limits
        du, dw = acceleration_demand(u, w, coef[2] * u_ref, coef[5] * w_ref, coef)
        return abs(u) >= lim.u_max, abs(w) >= lim.w_max, abs(du) > lim.du_max, abs(dw) > lim.dw_max


#: dynamics_rhs's coefficients and limits that make it the kinematic model (eq. 2).
_KINEMATIC_COEF = (0.0, 0.0, 1.0, 0.0, 0.0, 1.0)
_UNLIMITED = (math.inf,) * 4


def _ramp(v0: float, target: float, rate: float, tau: float) -> float:
    """Value at time ``tau`` of a rate limiter moving from v0 toward target."""
    dv = target - v0
    step = rate * tau
    if dv > step:
        return v0 + step
    if dv < -step:
        return v0 - step
    return target


class KinematicPlant(_Plant):
    """Kinematic-only model (paper eq. 2): the robot moves at the commanded
    velocities, clipped to the velocity limits and rate-limited by the
    acceleration limits (exact ramps). The period is split where a ramp ends,
    so that u and w are linear in time on each piece, and h is moved by RK4
    (``substeps`` steps per piece)."""

    def step(self, u_cmd: float, w_cmd: float, dt: float) -> PlantState:
        x, y, psi, u0, w0 = self.state
        a = self.robot.a
        lim = self.robot.limits
        ut, wt = clip(u_cmd, -lim.u_max, lim.u_max), clip(w_cmd, -lim.w_max, lim.w_max)
        # Breakpoints where a ramp reaches its target.
        cuts = sorted({0.0, dt, *(tau for tau in (abs(ut - u0) / lim.du_max, abs(wt - w0) / lim.dw_max) if 0.0 < tau < dt)})
        state = (x, y, psi, u0, w0)
        for t0, t1 in zip(cuts[:-1], cuts[1:]):
            ua, wa = _ramp(u0, ut, lim.du_max, t0), _ramp(w0, wt, lim.dw_max, t0)
            ub, wb = _ramp(u0, ut, lim.du_max, t1), _ramp(w0, wt, lim.dw_max, t1)
            span = t1 - t0
            au, aw_ = (ub - ua) / span, (wb - wa) / span  # constant accelerations on the piece
            state = (state[0], state[1], state[2], ua, wa)
            h = span / self.substeps
            for _ in range(self.substeps):
                state = rk4_step(state, h, dynamics_rhs, au, aw_, _KINEMATIC_COEF, a, _UNLIMITED)
        self.state = PlantState(state[0], state[1], state[2], _ramp(u0, ut, lim.du_max, dt), _ramp(w0, wt, lim.dw_max, dt))
        return self.state

    def limits_active(self, u_cmd: float, w_cmd: float, dt: float) -> tuple:
        """Which limits bind over a period under (u_cmd, w_cmd): (|u_cmd| >
        u_max, |w_cmd| > w_max, the u ramp longer than the period, the w ramp)."""
        _, _, _, u0, w0 = self.state
        lim = self.robot.limits
        ut, wt = clip(u_cmd, -lim.u_max, lim.u_max), clip(w_cmd, -lim.w_max, lim.w_max)
        return (abs(u_cmd) > lim.u_max, abs(w_cmd) > lim.w_max,
                abs(ut - u0) > lim.du_max * dt, abs(wt - w0) > lim.dw_max * dt)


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
