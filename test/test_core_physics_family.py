"""The family of physics bases (core.physics_family): seeded, within the envelope, written and read back
as a file, standing on its caster; and the physics odometry's extra measurement delay (core.physics.WheelOdometry)."""
from __future__ import annotations

from dataclasses import replace

import pytest

from unicycle_control.core import physics_family as F
from unicycle_control.core.physics import PRESETS, PhysicsParams, WheelOdometry


def test_a_base_is_the_same_for_the_same_seed_and_differs_between_seeds():
    assert F.sample(3) == F.sample(3)
    assert F.sample(3)[0] != F.sample(4)[0]


@pytest.mark.parametrize("seed", range(20))
def test_every_base_is_within_the_envelope_and_round_trips_as_a_file(seed):
    p, design = F.sample(seed)
    for name, r in F.ENVELOPE.items():
        if name != "odom_delay_s":  # the design holds the delay in whole updates (checked below)
            assert r.low <= design[name] <= r.high, name
    assert F.ENVELOPE["chassis_mass"].low <= p.chassis_mass <= F.ENVELOPE["chassis_mass"].high
    assert p.odom_rate in F.ODOM_RATES and 1 <= p.odom_window <= min(20, F.WINDOW_SPAN * p.odom_rate)
    assert p.odom_delay / p.odom_rate <= F.ENVELOPE["odom_delay_s"].high + 0.5 / p.odom_rate
    # the servo's time constant is the design's: kp = J / tau
    assert F.wheel_inertia(p) / p.servo_kp == pytest.approx(design["servo_tau"])
    mass = p.chassis_mass + 2.0 * p.wheel_mass
    assert 2.0 * p.torque_max / (p.wheel_radius * mass) == pytest.approx(design["acceleration"])
    assert F.from_yaml(F.to_yaml(p, f"base {seed}")) == p


def test_a_file_with_an_unknown_field_is_refused():
    with pytest.raises(ValueError, match="unknown physics parameter 'mass'"):
        F.from_yaml("physics:\n  mass: 3\n")


def test_the_odometry_is_reported_the_given_number_of_updates_late():
    on_time, late = WheelOdometry(0.1, 0.3, 1, (0.0, 0.0, 0.0)), WheelOdometry(0.1, 0.3, 1, (0.0, 0.0, 0.0), delay=2)
    reported = []
    for k in range(6):
        for odo in (on_time, late):
            odo.update(float(k * k), float(k * k), 0.01)
        reported.append((on_time.reported[1][0], late.reported[1][0]))
    # the wheel travels 0.1 (2k - 1) per update: speed 10 (2k - 1); the late one shows it two updates later
    assert [a for a, _ in reported][1:] == pytest.approx([10.0, 30.0, 50.0, 70.0, 90.0])
    assert [b for _, b in reported][3:] == pytest.approx([10.0, 30.0, 50.0])
    assert on_time.reported == (on_time.pose, on_time.twist)


def test_a_negative_or_fractional_odometry_delay_is_refused():
    for bad in (-1, 1.5):
        with pytest.raises(ValueError, match="odom_delay"):
            PhysicsParams(odom_delay=bad)


def test_a_base_of_the_family_stays_on_its_caster_and_one_with_its_centre_of_mass_ahead_of_the_axle_tips():
    pytest.importorskip("mujoco", reason="the physics plant needs MuJoCo (pip install mujoco)")
    p, _ = F.sample(0)
    assert F.largest_pitch(p, hold=1.0) < F.LEVEL_PITCH
    # the same base with its centre of mass ahead of the axle (outside the envelope) falls onto its nose
    assert F.largest_pitch(replace(p, chassis_com_x=0.02), hold=1.0) > 45.0


def _bench_family():
    """bench/bench_family.py as a module (the owner's flow on a base of the family)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("bench_family", Path(__file__).parents[1] / "bench" / "bench_family.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    return bench


def test_a_draw_that_tips_when_it_brakes_is_outside_the_envelope_and_the_benchmark_does_not_run_it(capsys):
    """Draw 251: its centre of mass 2 cm behind the axle, an 11 cm wheel and a servo that brakes at 2.9 m/s^2."""
    pytest.importorskip("mujoco", reason="the physics plant needs MuJoCo (pip install mujoco)")
    bench = _bench_family()
    res = bench.run_base(251)
    assert res["pitch"] > F.LEVEL_PITCH and bench.outside(res) and "runs" not in res
    assert "OUTSIDE the envelope" in bench.line(res)
    bench.summary([res])
    assert "outside the envelope" in capsys.readouterr().out


def test_robot_sim_runs_a_base_of_the_family_from_its_file(tmp_path):
    """robot_sim's physics_file: the base as to_yaml wrote it, instead of a preset (core.simulation.physics_params,
    what the node and Experiment.from_params build the plant from)."""
    from unicycle_control import params as P
    from unicycle_control.core.simulation import physics_params

    p, _ = F.sample(17)
    path = tmp_path / "base17.yaml"
    path.write_text(F.to_yaml(p, "base 17"))
    sim = dict(P.all_defaults()["robot_sim"], model="physics", physics_file=str(path))
    assert physics_params(sim) == p
    assert physics_params(dict(sim, physics_file="")) == PRESETS["light"]
    assert physics_params(dict(sim, model="dynamic")) is None
    with pytest.raises(ValueError, match="^physics_file .*nothing.yaml: "):
        physics_params(dict(sim, physics_file=str(tmp_path / "nothing.yaml")))
    path.write_text("physics:\n  mass: 3\n")
    with pytest.raises(ValueError, match="unknown physics parameter 'mass'"):
        physics_params(sim)


@pytest.mark.parametrize("seed, asked", [(537, 360), (592, 320), (656, 280), (403, 380)])
def test_a_family_base_refused_as_too_short_identifies_at_the_length_the_refusal_asks(seed, asked):
    """The family's refusals of the README's 180 s excitation run are `too short` (docs/identify.md:
    every refusal of the fresh seeds 500-699, and one of 400-499); that cause is true of the base: the
    excitation run at the length the message asks identifies it."""
    pytest.importorskip("mujoco", reason="the physics plant needs MuJoCo (pip install mujoco)")
    bench = _bench_family()
    refused = bench.run_base(seed, "odometry", track=False)["fits"]["delay"]
    assert refused["refused"].startswith("too short: ") and f"record about {asked} s" in refused["refused"], refused
    longer = bench.run_base(seed, "odometry", excitation=float(asked), track=False)["fits"]["delay"]
    assert "refused" not in longer and longer["mode"] == "fixed", longer
