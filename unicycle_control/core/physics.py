"""A physics plant: a differential-drive base simulated with MuJoCo, so the
controllers can be tested on a robot that is *not* their own model.

The base (built as MJCF from :class:`PhysicsParams`, see :func:`build_mjcf`)::

    chassis   a box of mass ``chassis_mass`` on a free joint; its frame origin
              is B, the wheel-axis midpoint, at axle height; its centre of
              mass ``chassis_com_x`` ahead of B (negative: behind)
    wheels    two discs of radius ``wheel_radius`` (a disc's inertia, a
              sphere's single contact point) on hinge joints,
              ``wheel_separation`` apart, viscous ``wheel_damping``, contact
              friction ``wheel_friction`` with the floor (a plane)
    caster    a sphere fixed under the chassis at ``caster_x``, sliding on
              the floor with the low friction ``caster_friction``

Each wheel is driven by its own speed servo, the base's low-level controller
(the part the paper's velocity-based model abstracts), discrete at the
physics rate (``timestep``, 1 kHz by default)::

    wheel speed commands   wl* = (u* - w* d/2) / r,  wr* = (u* + w* d/2) / r
                           (u*, w*) = the command clipped to u_max, w_max
    PI with a torque limit tau = clip(kp e + I, -tau_max, tau_max),  e = w* - w_wheel
                           I += ki e dt only while tau is not clipped (anti-windup)

Odometry is dead reckoning from the wheel angles, as ros2_controllers'
``diff_drive_controller`` computes it (``Odometry::updateFromPosition``),
updated at ``odom_rate``: per update the wheel travels ds_l, ds_r [m] give
ds = (ds_r + ds_l)/2 and dpsi = (ds_r - ds_l)/d, the pose is integrated
exactly along the arc (second-order Runge-Kutta when dpsi ~ 0) and the twist
is the rolling mean over the last ``odom_window`` updates of ds/dt and
dpsi/dt (so it lags the true velocity by about half the window), reported
``odom_delay`` updates late (an extra measurement delay: transport, filtering).
With ``odometry_log`` set to a list, every update appends (t, u, w) of the
twist as reported: the odometry at its own rate, as a bag of the base holds it.

Ground truth comes from the physics: B is the chassis frame origin, psi its
yaw (unwrapped), u the velocity of B along the heading, w the yaw rate.

The step interface is the model plants' (core.model): ``state`` is the true
:class:`~unicycle_control.core.model.PlantState` of point h (``a`` metres
ahead of B), ``measured`` the odometry's, and ``step(u_ref, w_ref, dt)``
advances ``dt`` (a whole number of physics steps: lockstep is deterministic)
with the command held and returns the new true state.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

from ..extras import require
from .geometry import base_from_h, h_from_base, quaternion_to_yaw
from .limits import clip_velocity
from .model import PlantState, RobotParams


@dataclass(frozen=True)
class PhysicsParams:
    """Masses, dimensions, servo, friction and sensing of the physics base."""

    chassis_mass: float = 9.0  # [kg]
    chassis_size: tuple[float, float, float] = (0.42, 0.30, 0.15)  # [m] length, width, height of the box
    chassis_com_x: float = -0.04  # [m] centre of mass ahead of B (negative: behind the axle)
    wheel_mass: float = 0.5  # [kg] each
    wheel_radius: float = 0.0975  # [m]
    wheel_width: float = 0.04  # [m]
    wheel_separation: float = 0.33  # [m] between the wheels' contact points
    wheel_damping: float = 0.005  # [N m s/rad] viscous friction of each wheel's bearing and gears
    wheel_friction: float = 1.0  # [-] sliding friction coefficient wheel-floor
    caster_radius: float = 0.03  # [m]
    caster_x: float = -0.20  # [m] ahead of B (negative: behind)
    caster_friction: float = 0.01  # [-] sliding friction coefficient caster-floor
    servo_kp: float = 1.0  # [N m s/rad] proportional gain of each wheel's speed loop
    servo_ki: float = 1.0  # [N m/rad] integral gain
    torque_max: float = 1.5  # [N m] torque limit of each wheel's motor
    timestep: float = 0.001  # [s] physics step = servo period
    odom_rate: float = 100.0  # [Hz] odometry updates (the diff_drive_controller's update rate)
    odom_window: int = 10  # [updates] rolling-mean window of the twist (velocity_rolling_window_size)
    odom_delay: int = 0  # [updates] the odometry is reported this many updates late (transport, filtering)

    def __post_init__(self) -> None:
        for name in ("chassis_mass", "wheel_mass", "wheel_radius", "wheel_width", "wheel_separation",
                     "caster_radius", "servo_kp", "torque_max", "timestep", "odom_rate"):
            value = getattr(self, name)
            if not (value > 0.0 and math.isfinite(value)):
                raise ValueError(f"physics parameter {name} must be a positive finite number, got {value!r}")
        for name in ("wheel_damping", "wheel_friction", "caster_friction", "servo_ki"):
            value = getattr(self, name)
            if not (value >= 0.0 and math.isfinite(value)):
                raise ValueError(f"physics parameter {name} must be a non-negative finite number, got {value!r}")
        if len(self.chassis_size) != 3 or not all(v > 0.0 and math.isfinite(v) for v in self.chassis_size):
            raise ValueError(f"physics parameter chassis_size must be 3 positive numbers, got {self.chassis_size!r}")
        if self.caster_radius >= self.wheel_radius:
            raise ValueError("physics parameter caster_radius must be smaller than wheel_radius")
        if int(self.odom_window) != self.odom_window or self.odom_window < 1:
            raise ValueError(f"physics parameter odom_window must be a positive integer, got {self.odom_window!r}")
        if int(self.odom_delay) != self.odom_delay or self.odom_delay < 0:
            raise ValueError(f"physics parameter odom_delay must be a non-negative integer, got {self.odom_delay!r}")
        ratio = 1.0 / (self.odom_rate * self.timestep)
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError("physics parameter odom_rate must divide the physics rate 1/timestep")

    @property
    def steps_per_odom(self) -> int:
        """Physics steps between two odometry updates."""
        return int(round(1.0 / (self.odom_rate * self.timestep)))


_LIGHT = PhysicsParams()

#: The presets: ``light`` a Pioneer-like base whose wheel servo follows within
#: about 0.05 s; ``heavy`` twice the chassis mass and a quarter of the torque;
#: ``slow_servo`` the light base with a servo of about 0.22 s, like the Pioneer's.
#: (bench/bench_physics.py prints the measured time constants.)
PRESETS: dict[str, PhysicsParams] = {
    "light": _LIGHT,
    "heavy": replace(_LIGHT, chassis_mass=2.0 * _LIGHT.chassis_mass, torque_max=_LIGHT.torque_max / 4.0),
    "slow_servo": replace(_LIGHT, servo_kp=0.22, servo_ki=0.15),
}


def preset(name: str) -> PhysicsParams:
    """The preset called ``name`` (:data:`PRESETS`); ValueError names the choices."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown physics preset {name!r}: expected one of {', '.join(PRESETS)}") from None


def build_mjcf(p: PhysicsParams, xb: float = 0.0, yb: float = 0.0, psi: float = 0.0) -> str:
    """The MJCF text of the base with B at (xb, yb) and heading ``psi``."""
    r, d = p.wheel_radius, p.wheel_separation
    lx, ly, lz = p.chassis_size
    ca, sa = math.cos(0.5 * psi), math.sin(0.5 * psi)
    mw, ww = p.wheel_mass, p.wheel_width
    # A disc's inertia (axle: m r^2/2); the contact is a sphere's single point
    # (a cylinder touches at its two rims, which scrub when the base turns).
    inertial = (f'<inertial pos="0 0 0" mass="{mw!r}" '
                f'diaginertia="{mw * (3 * r * r + ww * ww) / 12!r} {0.5 * mw * r * r!r} {mw * (3 * r * r + ww * ww) / 12!r}"/>')
    wheel = f'type="sphere" size="{r!r}" friction="{p.wheel_friction!r} 0.005 0.0001" condim="3" priority="1"'
    joint = f'type="hinge" axis="0 1 0" damping="{p.wheel_damping!r}"'
    return f"""<mujoco model="diff_drive">
  <option timestep="{p.timestep!r}" integrator="implicitfast"/>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" friction="1 0.005 0.0001"/>
    <body name="chassis" pos="{xb!r} {yb!r} {r!r}" quat="{ca!r} 0 0 {sa!r}">
      <freejoint name="base"/>
      <geom name="box" type="box" size="{0.5 * lx!r} {0.5 * ly!r} {0.5 * lz!r}"
            pos="{p.chassis_com_x!r} 0 0" mass="{p.chassis_mass!r}" contype="0" conaffinity="0"/>
      <geom name="caster" type="sphere" size="{p.caster_radius!r}" pos="{p.caster_x!r} 0 {p.caster_radius - r!r}"
            mass="0" friction="{p.caster_friction!r} 0 0" condim="3" priority="1"/>
      <body name="left_wheel" pos="0 {0.5 * d!r} 0">
        <joint name="left" {joint}/>
        {inertial}
        <geom name="left_tyre" {wheel}/>
      </body>
      <body name="right_wheel" pos="0 {-0.5 * d!r} 0">
        <joint name="right" {joint}/>
        {inertial}
        <geom name="right_tyre" {wheel}/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="left_motor" joint="left" ctrlrange="{-p.torque_max!r} {p.torque_max!r}" ctrllimited="true"/>
    <motor name="right_motor" joint="right" ctrlrange="{-p.torque_max!r} {p.torque_max!r}" ctrllimited="true"/>
  </actuator>
</mujoco>
"""


class WheelServo:
    """Discrete PI speed loop of one wheel with a torque limit (module docstring)."""

    def __init__(self, kp: float, ki: float, torque_max: float, dt: float) -> None:
        self.kp, self.ki_dt, self.torque_max = kp, ki * dt, torque_max
        self.integral = 0.0  # [N m]

    def torque(self, speed_ref: float, speed: float) -> float:
        """tau [N m] for the wheel speed command and measurement [rad/s]."""
        e = speed_ref - speed
        integral = self.integral + self.ki_dt * e
        tau = self.kp * e + integral
        lim = self.torque_max
        if tau > lim:
            return lim
        if tau < -lim:
            return -lim
        self.integral = integral
        return tau


class WheelOdometry:
    """Dead reckoning of B from the two wheel angles (diff_drive_controller's way).

    ``pose`` = (x, y, psi) of B [m, m, rad] (psi not wrapped), ``twist`` =
    (u, w) [m/s, rad/s], the rolling means over ``window`` updates.
    """

    def __init__(self, radius: float, separation: float, window: int, pose: tuple[float, float, float],
                 delay: int = 0) -> None:
        self.radius, self.separation = radius, separation
        self.pose = pose
        self.twist = (0.0, 0.0)
        #: (pose, twist) of the last ``delay`` + 1 updates: the reported one is the oldest (:attr:`reported`).
        self._out: deque[tuple] = deque([(pose, self.twist)], maxlen=delay + 1)
        self._last: tuple[float, float] | None = None
        self._lin: deque[float] = deque(maxlen=window)
        self._ang: deque[float] = deque(maxlen=window)

    def update(self, left: float, right: float, dt: float) -> None:
        """New wheel angles [rad] ``dt`` [s] after the previous update."""
        if self._last is None:
            self._last = (left, right)
            return
        ds_l = (left - self._last[0]) * self.radius
        ds_r = (right - self._last[1]) * self.radius
        self._last = (left, right)
        ds = 0.5 * (ds_r + ds_l)
        dpsi = (ds_r - ds_l) / self.separation
        x, y, psi = self.pose
        if abs(dpsi) < 1e-6:  # Runge-Kutta 2 along the mean heading
            mid = psi + 0.5 * dpsi
            x += ds * math.cos(mid)
            y += ds * math.sin(mid)
        else:  # exact integration along the arc of radius ds/dpsi
            rho = ds / dpsi
            x += rho * (math.sin(psi + dpsi) - math.sin(psi))
            y -= rho * (math.cos(psi + dpsi) - math.cos(psi))
        self.pose = (x, y, psi + dpsi)
        self._lin.append(ds / dt)
        self._ang.append(dpsi / dt)
        self.twist = (sum(self._lin) / len(self._lin), sum(self._ang) / len(self._ang))
        self._out.append((self.pose, self.twist))

    @property
    def reported(self) -> tuple[tuple[float, float, float], tuple[float, float]]:
        """(pose, twist) as reported: ``delay`` updates old (the latest with no delay)."""
        return self._out[0]


class PhysicsPlant:
    """The MuJoCo base behind the plant interface of core.model (module docstring).

    ``robot`` supplies a (point h) and the command limits u_max, w_max; its
    theta and acceleration limits do not apply (the physics has its own).
    """

    def __init__(self, robot: RobotParams, initial: PlantState, params: PhysicsParams | None = None) -> None:
        mujoco = require("mujoco")  # here, not at the top: the presets stay importable without it (params.py)

        self._mj = mujoco
        self.robot = robot
        self.params = p = params or PhysicsParams()
        x, y, psi = initial[0], initial[1], initial[2]
        xb, yb = base_from_h(x, y, psi, robot.a)
        self.model = mujoco.MjModel.from_xml_string(build_mjcf(p, xb, yb, psi))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._jl = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "left")]
        self._jr = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "right")]
        self._vl = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "left")]
        self._vr = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "right")]
        self._servos = tuple(WheelServo(p.servo_kp, p.servo_ki, p.torque_max, p.timestep) for _ in range(2))
        self._psi = psi  # unwrapped yaw of the chassis
        self.time = 0.0  # [s] physics time
        self._steps = 0  # physics steps taken
        mujoco.mj_forward(self.model, self.data)
        self.odometry = WheelOdometry(p.wheel_radius, p.wheel_separation, p.odom_window, (xb, yb, psi), p.odom_delay)
        self.odometry.update(self.data.qpos[self._jl], self.data.qpos[self._jr], 0.0)
        #: None, or a list to which every odometry update appends (t [s], u, w) of the reported twist.
        self.odometry_log: list[tuple[float, float, float]] | None = None
        self.state = self._truth()

    def _truth(self) -> PlantState:
        """True state of point h from the chassis pose and velocity."""
        d = self.data
        qw, qx, qy, qz = d.qpos[3:7]  # MuJoCo's order: w first
        yaw = quaternion_to_yaw(qx, qy, qz, qw)
        self._psi += math.remainder(yaw - self._psi, 2.0 * math.pi)
        psi = self._psi
        c, s = math.cos(psi), math.sin(psi)
        u = d.qvel[0] * c + d.qvel[1] * s
        # qvel[3:6] is the angular velocity in the chassis frame: its world z component.
        mat = d.xmat[1]
        w = mat[6] * d.qvel[3] + mat[7] * d.qvel[4] + mat[8] * d.qvel[5]
        xh, yh = h_from_base(d.qpos[0], d.qpos[1], psi, self.robot.a)
        return PlantState(float(xh), float(yh), psi, float(u), float(w))

    @property
    def measured(self) -> PlantState:
        """Point h as the odometry reports it (pose by dead reckoning, rolling-mean twist)."""
        (xb, yb, psi), (u, w) = self.odometry.reported
        xh, yh = h_from_base(xb, yb, psi, self.robot.a)
        return PlantState(xh, yh, psi, u, w)

    def wheel_commands(self, u_ref: float, w_ref: float) -> tuple[float, float]:
        """(left, right) wheel speed commands [rad/s] for a body command clipped to the limits."""
        u, w = clip_velocity(self.robot.limits, u_ref, w_ref)
        half = 0.5 * self.params.wheel_separation * w
        r = self.params.wheel_radius
        return (u - half) / r, (u + half) / r

    def step(self, u_ref: float, w_ref: float, dt: float) -> PlantState:
        """Advance ``dt`` [s] (a whole number of physics steps) under the held command."""
        p = self.params
        n = int(round(dt / p.timestep))
        if n < 1 or abs(n * p.timestep - dt) > 1e-9 * max(1.0, dt):
            raise ValueError(f"the period {dt!r} s is not a whole number of physics steps of {p.timestep!r} s")
        ref_l, ref_r = self.wheel_commands(u_ref, w_ref)
        model, data = self.model, self.data
        ctrl, qvel, qpos = data.ctrl, data.qvel, data.qpos
        servo_l, servo_r = self._servos
        vl, vr, jl, jr = self._vl, self._vr, self._jl, self._jr
        per_odom, odom_dt = p.steps_per_odom, p.steps_per_odom * p.timestep
        mj_step, update = self._mj.mj_step, self.odometry.update
        steps, log, odometry = self._steps, self.odometry_log, self.odometry
        for _ in range(n):
            ctrl[0] = servo_l.torque(ref_l, qvel[vl])
            ctrl[1] = servo_r.torque(ref_r, qvel[vr])
            mj_step(model, data)
            steps += 1
            if steps % per_odom == 0:
                update(qpos[jl], qpos[jr], odom_dt)
                if log is not None:
                    log.append((steps * p.timestep, *odometry.reported[1]))
        self._steps = steps
        self.time = steps * p.timestep
        self.state = self._truth()
        return self.state
