"""The MuJoCo physics plant (core.physics): basic physics, odometry, lockstep determinism."""
from __future__ import annotations

import math

import pytest

pytest.importorskip("mujoco", reason="the physics plant needs MuJoCo (pip install mujoco)")

from unicycle_control.core.model import Limits, PlantState, RobotParams, make_plant  # noqa: E402
from unicycle_control.core.physics import PRESETS, PhysicsParams, PhysicsPlant, build_mjcf, preset  # noqa: E402
from unicycle_control.core.simulation import Experiment, simulate  # noqa: E402

PERIOD = 0.1


def run(plant: PhysicsPlant, u: float, w: float, seconds: float) -> PlantState:
    for _ in range(int(round(seconds / PERIOD))):
        plant.step(u, w, PERIOD)
    return plant.state


def new_plant(name: str = "light", **robot) -> PhysicsPlant:
    return PhysicsPlant(RobotParams(**robot), PlantState(0.2, 0.0, 0.0), preset(name))


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_straight_line_speed_reaches_the_commanded_speed(name):
    plant = new_plant(name)
    state = run(plant, 0.3, 0.0, 8.0)
    assert state.u == pytest.approx(0.3, rel=0.01)
    assert abs(state.w) < 1e-3
    assert abs(state.y) < 0.01 and abs(state.psi) < 0.01  # it went straight
    assert state.x == pytest.approx(0.2 + 0.3 * 8.0, abs=0.3)  # minus the start-up


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_turn_rate_matches_the_command(name):
    state = run(new_plant(name), 0.2, 0.5, 8.0)
    assert state.w == pytest.approx(0.5, rel=0.03)
    assert state.u == pytest.approx(0.2, rel=0.02)


def test_turning_in_place_keeps_the_axle_midpoint_still():
    plant = new_plant()
    run(plant, 0.0, 1.0, 6.0)
    xb, yb = plant.data.qpos[0], plant.data.qpos[1]
    assert math.hypot(xb, yb) < 0.02
    assert plant.state.w == pytest.approx(1.0, rel=0.03)


def test_odometry_drift_on_a_straight_line_is_below_one_percent():
    plant = new_plant()
    state = run(plant, 0.4, 0.0, 10.0)
    odom = plant.measured
    travelled = state.x - 0.2
    assert travelled > 3.0
    assert math.hypot(odom.x - state.x, odom.y - state.y) < 0.01 * travelled
    assert odom.u == pytest.approx(state.u, rel=0.01)


def test_odometry_twist_is_a_rolling_mean_that_lags_the_true_speed():
    plant = new_plant()
    plant.step(0.3, 0.0, PERIOD)
    # Accelerating: the mean over the last 10 updates (0.1 s) is behind the speed now.
    assert 0.0 < plant.measured.u < plant.state.u


def test_the_command_is_clipped_to_the_velocity_limits():
    plant = new_plant(limits=Limits(u_max=0.2))
    assert run(plant, 0.5, 0.0, 6.0).u == pytest.approx(0.2, rel=0.01)


def test_heavy_base_accelerates_slower_than_the_light_one():
    light, heavy = new_plant("light"), new_plant("heavy")
    assert run(heavy, 0.5, 0.0, 0.5).u < run(light, 0.5, 0.0, 0.5).u


def test_lockstep_is_deterministic():
    def trace():
        plant = make_plant("physics", RobotParams(), PlantState(0.2, 0.0, 0.0), physics=preset("slow_servo"))
        out = []
        for k in range(60):
            out.append((tuple(plant.step(0.3 * math.sin(0.1 * k), 0.8 * math.cos(0.07 * k), PERIOD)), tuple(plant.measured)))
        return out

    assert trace() == trace()


def test_a_period_that_is_not_whole_physics_steps_is_refused():
    with pytest.raises(ValueError, match="whole number of physics steps"):
        new_plant().step(0.1, 0.0, 0.0105)


def test_invalid_physics_parameters_are_refused():
    with pytest.raises(ValueError, match="chassis_mass"):
        PhysicsParams(chassis_mass=0.0)
    with pytest.raises(ValueError, match="odom_rate"):
        PhysicsParams(odom_rate=300.0)
    with pytest.raises(ValueError, match="unknown physics preset 'nope'"):
        preset("nope")


def test_mjcf_places_the_base_at_the_initial_pose():
    plant = PhysicsPlant(RobotParams(a=0.2), PlantState(1.0, 2.0, math.pi / 2), PhysicsParams())
    assert plant.state.x == pytest.approx(1.0, abs=1e-9) and plant.state.y == pytest.approx(2.0, abs=1e-9)
    assert plant.state.psi == pytest.approx(math.pi / 2)
    assert plant.data.qpos[1] == pytest.approx(1.8)  # B is a behind h
    assert "<freejoint" in build_mjcf(PhysicsParams())


def test_offline_simulation_runs_on_the_physics_plant():
    exp = Experiment(case=2, duration=20.0, physics=preset("light"))
    assert exp.model == "physics"
    result = simulate(exp)
    d = result.series["d"]
    assert d[-1] < 0.1  # it tracks the figure eight
    assert result.series["u"].max() > 0.1
