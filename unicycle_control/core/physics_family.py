"""A family of physics bases: :class:`~unicycle_control.core.physics.PhysicsParams`
drawn at random within a documented envelope, seeded, each writable as a file.

The presets (light, heavy, slow_servo) are three bases; identification and
the compensation rule must hold for bases no project code was tuned on.
:func:`sample` draws one base from :data:`ENVELOPE` (base ``seed`` is the
same base on every machine), :func:`to_yaml` / :func:`from_yaml` write and
read it as a parameters file (``physics: {field: value}``, the fields of
PhysicsParams). The envelope, per quantity (uniform, or log-uniform where
it spans a factor):

    chassis_mass          4 - 40 kg (log)
    chassis inertia       the box's size scaled 0.8 - 1.4 (inertia ~ size^2)
    chassis_com_x         -0.10 - -0.02 m (centre of mass behind the axle, over the caster)
    wheel_radius          0.05 - 0.15 m
    wheel_separation      0.25 - 0.55 m
    torque_max            what accelerates the base at 0.6 - 4 m/s^2 (log):
                          2 torque_max / (r m) with m the chassis' and wheels' mass
    servo_kp              a wheel speed loop of time constant 0.02 - 0.3 s (log):
                          kp = J / tau with J the inertia one wheel drives,
                          (m / 2) r^2 + the wheel's
    servo_ki              kp times 0.5 - 3 /s (log)
    odom_rate             20, 50, 100 or 200 Hz
    odom_window           1 - 20 updates, spanning at most 0.2 s (at 20 Hz: 1 - 4)
    odom_delay            0 - 40 ms extra, rounded to whole updates (0 or 50 ms at 20 Hz)
    wheel_friction        0.5 - 1.2 (floor)
    caster_friction       0.005 - 0.05
    wheel_damping         0.001 - 0.02 N m s/rad (log)

Where the envelope ends is a choice: a base outside it (a servo slower than
0.3 s, less than 0.6 m/s^2 of torque, odometry below 20 Hz) is not claimed.
The centre of mass stays at least 0.02 m behind the axle because the
physics base stands on its wheels and one caster behind them: with its
centre of mass over or ahead of the axle it pitches onto its nose (the
chassis box has no contact, so it swings under the axle) and is no
diff-drive base at all. The envelope is the box above *and* a base that
stays level: the box also holds a few draws that tip forward when they
brake (a centre of mass near the axle, a large wheel, a servo that brakes
hard), and a draw that pitches more than :data:`LEVEL_PITCH` in
:func:`largest_pitch` is outside the envelope (bench/bench_family.py counts
it as such and does not run it).
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace

import numpy as np

from .physics import PRESETS, PhysicsParams


@dataclass(frozen=True)
class Range:
    low: float
    high: float
    log: bool = False

    def draw(self, rng: np.random.Generator) -> float:
        if self.log:
            return float(math.exp(rng.uniform(math.log(self.low), math.log(self.high))))
        return float(rng.uniform(self.low, self.high))


#: The envelope the family is drawn from (module docstring).
ENVELOPE: dict[str, Range] = {
    "chassis_mass": Range(4.0, 40.0, log=True),
    "size_scale": Range(0.8, 1.4),
    "chassis_com_x": Range(-0.10, -0.02),
    "wheel_radius": Range(0.05, 0.15),
    "wheel_separation": Range(0.25, 0.55),
    "acceleration": Range(0.6, 4.0, log=True),
    "servo_tau": Range(0.02, 0.3, log=True),
    "servo_ki_ratio": Range(0.5, 3.0, log=True),
    "odom_delay_s": Range(0.0, 0.04),
    "wheel_friction": Range(0.5, 1.2),
    "caster_friction": Range(0.005, 0.05),
    "wheel_damping": Range(0.001, 0.02, log=True),
}
ODOM_RATES = (20.0, 50.0, 100.0, 200.0)
ODOM_WINDOWS = (1, 20)
#: The longest span of the odometry's rolling mean [s].
WINDOW_SPAN = 0.2


def wheel_inertia(p: PhysicsParams) -> float:
    """The inertia one wheel's servo drives [kg m^2]: half the chassis' mass at the wheel's radius plus the wheel's disc."""
    return 0.5 * p.chassis_mass * p.wheel_radius**2 + 0.5 * p.wheel_mass * p.wheel_radius**2


def sample(seed: int) -> tuple[PhysicsParams, dict[str, float]]:
    """Base ``seed`` of the family: its PhysicsParams and what it was drawn as (servo_tau [s],
    acceleration [m/s^2], odom_delay_s [s], ...: the design values, the truth where the base has one)."""
    rng = np.random.default_rng([20261222, seed])
    d = {name: r.draw(rng) for name, r in ENVELOPE.items()}
    base = PRESETS["light"]
    rate = float(rng.choice(ODOM_RATES))
    window = int(rng.integers(ODOM_WINDOWS[0], min(ODOM_WINDOWS[1], int(WINDOW_SPAN * rate)) + 1))
    size = tuple(v * d["size_scale"] for v in base.chassis_size)
    radius = d["wheel_radius"]
    p = replace(base, chassis_mass=d["chassis_mass"], chassis_size=size, chassis_com_x=d["chassis_com_x"],
                wheel_radius=radius, wheel_separation=d["wheel_separation"], wheel_damping=d["wheel_damping"],
                wheel_friction=d["wheel_friction"], caster_friction=d["caster_friction"],
                caster_x=-0.45 * size[0], caster_radius=min(base.caster_radius, 0.5 * radius),
                odom_rate=rate, odom_window=window, odom_delay=int(round(d["odom_delay_s"] * rate)))
    mass = p.chassis_mass + 2.0 * p.wheel_mass
    kp = wheel_inertia(p) / d["servo_tau"]
    p = replace(p, torque_max=0.5 * d["acceleration"] * radius * mass, servo_kp=kp, servo_ki=kp * d["servo_ki_ratio"])
    design = dict(d, odom_rate=rate, odom_window=window, odom_delay_s=p.odom_delay / rate,
                  rolling_mean_delay=window / (2.0 * rate))
    return p, design


#: A base whose chassis pitches more than this [deg] in :func:`largest_pitch` does not stand on its caster.
LEVEL_PITCH = 5.0


def largest_pitch(p: PhysicsParams, speed: float = 0.5, turn: float = 1.0, hold: float = 3.0) -> float:
    """The largest pitch of the chassis [deg] while the base drives ``speed`` [m/s] forward, stops,
    turns at ``turn`` [rad/s] on the spot, backs up and stops, each for ``hold`` [s] (each command a
    step: the servos brake at their torque limit). Under :data:`LEVEL_PITCH` for a base that stays on
    its wheels and caster (needs MuJoCo)."""
    from .model import PlantState, RobotParams
    from .physics import PhysicsPlant

    plant = PhysicsPlant(RobotParams(), PlantState(0.0, 0.0, 0.0), p)
    q = plant.data.qpos
    worst = 0.0
    for u, w in ((speed, 0.0), (0.0, 0.0), (0.0, turn), (-speed, 0.0), (0.0, 0.0)):
        for _ in range(int(round(hold / 0.1))):
            plant.step(u, w, 0.1)
            qw, qx, qy, qz = q[3:7]
            worst = max(worst, abs(math.degrees(math.asin(max(-1.0, min(1.0, 2.0 * (qw * qy - qz * qx)))))))
    return worst


def to_yaml(p: PhysicsParams, comment: str = "") -> str:
    """The base as a parameters file: ``physics: {field: value}`` (:func:`from_yaml` reads it)."""
    import yaml

    values = {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(p).items()}
    head = "".join(f"# {line}\n" for line in comment.splitlines())
    return head + yaml.safe_dump({"physics": values}, sort_keys=False)


def from_yaml(text: str) -> PhysicsParams:
    """The PhysicsParams of a file :func:`to_yaml` wrote (unknown fields: ValueError)."""
    import yaml

    data = yaml.safe_load(text) or {}
    values = dict(data.get("physics") or {})
    known = {f.name for f in fields(PhysicsParams)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"unknown physics parameter {unknown[0]!r} (known: {', '.join(sorted(known))})")
    if "chassis_size" in values:
        values["chassis_size"] = tuple(values["chassis_size"])
    return PhysicsParams(**values)
