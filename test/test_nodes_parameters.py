"""Parameter validation of the controllers (nodes/common.py's
ParameterizedNode and each node's check_parameters), in process as rclpy's
own tests do it: each node in its own Context, set_parameters called
directly, no spinning, no mocks. A refused value comes back with
successful=False and a reason, and the old value is kept (in the node's
parameter and in what it computes with)."""
from __future__ import annotations

import math

import pytest

pytest.importorskip("rclpy", reason="the node tests need rclpy (pip install 'ros-jazzy-rclpy[fastrtps]')")

from rclpy.parameter import Parameter  # noqa: E402

from unicycle_control import params as P  # noqa: E402
from unicycle_control.core.compensator import CompensatorGains  # noqa: E402
from unicycle_control.core.simulation import Experiment  # noqa: E402
from unicycle_control.nodes.common import ConfigError  # noqa: E402
from unicycle_control.nodes.dynamic_compensator import DynamicCompensatorNode  # noqa: E402
from unicycle_control.nodes.kinematic_controller import KinematicController  # noqa: E402

NODES = {"kinematic_controller": KinematicController, "dynamic_compensator": DynamicCompensatorNode}


@pytest.fixture
def make(make_node):
    """``make(name, **parameters)``: the controller ``name`` in the test's own Context."""
    return lambda name, **overrides: make_node(NODES[name], **overrides)


def value(node, name: str):
    v = node.get_parameter(name).value
    return list(v) if not isinstance(v, (str, bytes, bool, int, float)) else v


REFUSED = [
    # node, parameter, value, a word of the reason
    ("kinematic_controller", "a", 0.0, "'a' must be > 0.0"),
    ("kinematic_controller", "kx", -0.1, "out of range Min: 0.0, Max: 100.0"),
    ("kinematic_controller", "kx", math.nan, "kx"),
    ("kinematic_controller", "w_max", math.inf, "w_max"),
    ("kinematic_controller", "saturation", "cubic", "must be one of tanh, sinatan"),
    ("kinematic_controller", "kx", "fast", "Wrong parameter type"),
    ("kinematic_controller", "lockstep", True, "read-only"),
    ("kinematic_controller", "trigger", "timer", "read-only"),
    ("kinematic_controller", "odom_timeout", 0.0, "'odom_timeout' must be > 0.0"),
    ("dynamic_compensator", "ku", 0.0, "'ku' must be > 0.0"),
    ("dynamic_compensator", "gamma", [1.0, 1.0, -1.0, 1.0, 1.0, 1.0], "'gamma' entries must be > 0.0"),
    ("dynamic_compensator", "gamma_sigma", [0.0] * 5, "must hold 6 numbers, got 5"),
    ("dynamic_compensator", "gamma", [1e308] * 6, "gamma must be at most 1e+100"),  # the core's envelope
    ("dynamic_compensator", "theta_max", [0.2] * 6, "theta_hat0 must lie within"),
    ("dynamic_compensator", "theta_min", [0.0] * 5, "must hold 6 numbers, got 5"),
    ("dynamic_compensator", "theta_min", ["x"] * 6, "must hold finite numbers"),
    ("dynamic_compensator", "theta_hat0", [1.0] * 6, "read-only"),
    ("dynamic_compensator", "measurement_delay", 0.05, "read-only"),
    ("dynamic_compensator", "du_max", -2.0, "out of range"),
]


@pytest.mark.parametrize("node_name, name, bad, reason", REFUSED, ids=[f"{n}.{p}={v!r}" for n, p, v, _ in REFUSED])
def test_an_invalid_value_is_refused_with_the_reason_and_the_old_value_kept(make, node_name, name, bad, reason):
    node = make(node_name)
    before = value(node, name)
    (result,) = node.set_parameters([Parameter(name, value=bad)])
    assert result.successful is False
    assert reason in result.reason, result.reason
    assert value(node, name) == before
    assert node.p[name] == before


def test_a_valid_gain_is_applied_to_the_law_and_a_refused_one_leaves_it(make):
    node = make("kinematic_controller")
    (ok,) = node.set_parameters([Parameter("kx", value=0.3)])
    assert ok.successful and node.gains.kx == 0.3
    (bad,) = node.set_parameters([Parameter("ky", value=-1.0)])
    assert not bad.successful and node.gains.ky == 0.1


def test_a_lowered_limit_reaches_the_output_stage(make):
    node = make("kinematic_controller")
    (ok,) = node.set_parameters([Parameter("u_max", value=0.2)])
    assert ok.successful and node.mode.loop.output.limits.u_max == 0.2


def test_a_batch_is_refused_whole_when_one_value_is_invalid(make):
    node = make("dynamic_compensator")
    result = node.set_parameters_atomically([Parameter("ku", value=2.0), Parameter("lw", value=0.0)])
    assert not result.successful and "'lw' must be > 0.0" in result.reason
    assert (value(node, "ku"), node.comp.gains.ku) == (4.0, 4.0)


def test_gains_with_which_the_compensator_cannot_be_finite_are_refused_at_start_up(make):
    with pytest.raises(ConfigError, match="gamma must be at most"):
        make("dynamic_compensator", gamma=[1e308] * 6)


def test_an_inverted_box_is_refused_naming_the_entry_and_equal_bounds_hold_theta_hat_i_fixed(make):
    """The core's one rule (core.compensator._box): theta_min <= theta_max in every entry;
    theta_min_i = theta_max_i (= theta_hat0_i) is a known theta_i, accepted as the offline run accepts it."""
    hat0 = list(P.defaults("dynamic_compensator")["theta_hat0"])
    lo, hi = [v - 1.0 for v in hat0], [v + 1.0 for v in hat0]
    node = make("dynamic_compensator", theta_min=lo, theta_max=hi)
    bad = list(hi)
    bad[2] = lo[2] - 1.0
    (refused,) = node.set_parameters([Parameter("theta_max", value=bad)])
    assert not refused.successful and f"theta_min[2] = {lo[2]:g} must not exceed theta_max[2] = {bad[2]:g}" in refused.reason
    assert node.comp.gains.box[1] == tuple(hi)
    fixed = list(hi)
    fixed[3] = hat0[3]
    fixed_lo = list(lo)
    fixed_lo[3] = hat0[3]
    result = node.set_parameters_atomically([Parameter("theta_min", value=fixed_lo), Parameter("theta_max", value=fixed)])
    assert result.successful, result.reason
    assert node.comp.gains.box[0][3] == node.comp.gains.box[1][3] == hat0[3]
    params = P.all_defaults()
    params["dynamic_compensator"].update(node.p)
    assert Experiment.from_params(3, params).compensator.box == node.comp.gains.box


def test_the_projection_box_reaches_the_core_and_integer_arrays_are_accepted(make):
    """theta_min/theta_max as a YAML or command line writes them ([0, 0, -1, ...]
    is an integer array) reach the compensator's projection, at start-up and at runtime."""
    node = make("dynamic_compensator", theta_min=[0, 0, -1, 0, 0, 0])
    assert node.p["theta_min"] == [0.0, 0.0, -1.0, 0.0, 0.0, 0.0]
    assert node.comp.gains.box[0] == (0.0, 0.0, -1.0, 0.0, 0.0, 0.0)
    (ok,) = node.set_parameters([Parameter("theta_max", value=[1, 1, 1, 1, 1, 1])])
    assert ok.successful, ok.reason
    assert node.comp.gains.box[1] == (1.0,) * 6
    # The offline simulation reads the same parameters into the same box (lockstep == offline).
    params = P.all_defaults()
    params["dynamic_compensator"].update(node.p)
    assert Experiment.from_params(3, params).compensator.box == node.comp.gains.box


def test_the_measurement_delay_reaches_the_core_and_a_negative_one_is_refused_at_start_up(make):
    node = make("dynamic_compensator", measurement_delay=0.045)
    assert node.comp.measurement_delay == 0.045 and node.comp._predictor.delay == 0.045
    assert make("dynamic_compensator").comp._predictor is None  # default 0: the measured velocities as they are
    with pytest.raises(ConfigError, match="measurement_delay"):
        make("dynamic_compensator", measurement_delay=-0.01)


def test_without_a_theta_of_the_robot_the_command_passes_through_and_one_line_says_what_to_do(make, capfd):
    from unicycle_control.nodes.conversions import OdomState
    from unicycle_control.nodes.dynamic_compensator import NO_THETA

    odom = OdomState(0, 0.0, 0.0, 0.0, 0.1, 0.05)
    node = make("dynamic_compensator", adapt_start=0.0)  # the table's defaults: theta_source none
    assert node.comp.compensate is False
    for k in range(3):
        out, fault = node.compensate(0.1 * k, 0.3 + 0.01 * k, 0.2, odom)
        assert fault is None and (out.u_ref, out.w_ref) == (0.3 + 0.01 * k, 0.2)
        assert out.theta_hat == tuple(P.defaults("dynamic_compensator")["theta_hat0"])  # held, still published
    err = capfd.readouterr().err
    assert [line for line in err.splitlines() if NO_THETA in line], err
    assert "unicycle-identify" in NO_THETA and "theta_source: paper" in NO_THETA
    # compensate cannot switch it on without a theta; theta_source is fixed at start-up
    assert node.set_parameters([Parameter("compensate", value=True)])[0].successful
    assert node.comp.compensate is False
    assert not node.set_parameters([Parameter("theta_source", value="paper")])[0].successful


def test_a_theta_file_without_theta_source_passes_through_and_the_line_names_what_to_add_to_it(
        make, capfd, tmp_path, monkeypatch):
    """A theta file of unicycle-identify without theta_source (theta_hat0,
    compensate, adapt): nothing guesses whose theta it is, so the command
    passes through, and the start-up line says what to add to that file."""
    from unicycle_control.nodes.conversions import OdomState
    from unicycle_control.nodes.dynamic_compensator import NO_THETA, THETA_NOT_NAMED

    theta = [round(v * 1.3, 6) for v in P.defaults("dynamic_compensator")["theta_hat0"]]
    old = tmp_path / "robot_theta.yaml"
    old.write_text(f"dynamic_compensator:\n  ros__parameters:\n    theta_hat0: {theta}\n    compensate: true\n"
                   "    adapt: false\n")
    monkeypatch.setattr("sys.argv", ["dynamic_compensator", "--ros-args", "--params-file", str(old)])
    node = make("dynamic_compensator", theta_hat0=theta, compensate=True, adapt=False)
    assert node.comp.compensate is False
    out, fault = node.compensate(0.0, 0.3, 0.2, OdomState(0, 0.0, 0.0, 0.0, 0.1, 0.05))
    assert fault is None and (out.u_ref, out.w_ref) == (0.3, 0.2)
    err = capfd.readouterr().err
    line = (f"theta_hat0 is set but theta_source is none: add theta_source: identified to {old} if it is your "
            "robot's identified theta")
    assert [text for text in err.splitlines() if line in text], err
    assert THETA_NOT_NAMED.format(where=old) in err and NO_THETA not in err
    # Without a file (overrides, -p) the line says to add it to the node's parameters.
    monkeypatch.setattr("sys.argv", ["dynamic_compensator"])
    make("dynamic_compensator", theta_hat0=theta)
    assert THETA_NOT_NAMED.format(where="its parameters") in capfd.readouterr().err


def test_the_file_a_parameter_comes_from_is_the_last_that_sets_it_for_the_node(tmp_path):
    from unicycle_control.nodes.common import params_file_of

    mine, wild, other = tmp_path / "mine.yaml", tmp_path / "wild.yaml", tmp_path / "other.yaml"
    mine.write_text("dynamic_compensator:\n  ros__parameters:\n    theta_hat0: [1, 2, 3, 4, 5, 6]\n")
    wild.write_text("/**:\n  ros__parameters:\n    theta_hat0: [1, 2, 3, 4, 5, 6]\n")
    other.write_text("robot_sim:\n  ros__parameters:\n    theta_hat0: [1, 2, 3, 4, 5, 6]\n")
    args = ["node", "--ros-args", "--params-file", str(mine), "--params-file", str(other)]
    assert params_file_of(args, "dynamic_compensator", "theta_hat0") == str(mine)
    assert params_file_of(args + ["--params-file", str(wild)], "dynamic_compensator", "theta_hat0") == str(wild)
    assert params_file_of(args + ["-p", "theta_hat0:=[1.0]"], "dynamic_compensator", "theta_hat0") is None
    assert params_file_of(args, "dynamic_compensator", "adapt") is None
    assert params_file_of(["node", "--ros-args", "--params-file", str(mine)], "dynamic_compensator", "theta_hat0",
                          "/robot1") == str(mine)


@pytest.mark.parametrize("source", ["identified", "paper"])
def test_an_identified_or_the_paper_s_theta_is_compensated_from_without_the_note(make, capfd, source):
    from unicycle_control.nodes.dynamic_compensator import NO_THETA

    node = make("dynamic_compensator", theta_source=source)
    assert node.comp.compensate is True
    assert NO_THETA not in capfd.readouterr().err
    assert node.set_parameters([Parameter("compensate", value=False)])[0].successful
    assert node.comp.compensate is False
    with pytest.raises(ConfigError, match="theta_source"):
        make("dynamic_compensator", theta_source="robot")


def test_without_bounds_the_estimate_adapts_as_the_paper_s_law(make):
    node = make("dynamic_compensator")
    assert node.comp.gains.box == CompensatorGains().box  # default +-1e100: the core's envelope, no bound


def test_an_invalid_start_value_names_the_parameter(make):
    with pytest.raises(ConfigError, match="'a' must be > 0.0"):
        make("kinematic_controller", a=0.0)


@pytest.mark.parametrize("node_name", NODES)
def test_every_parameter_is_declared_with_its_table_default_and_descriptor(make, node_name):
    node = make(node_name)
    for spec in P.NODE_PARAMS[node_name]:
        assert value(node, spec.name) == spec.default, spec.name
        desc = node.describe_parameter(spec.name)
        assert desc.description.startswith(spec.description), spec.name
        if spec.type_name == "double" and spec.min is not None and spec.max is not None:
            (rng,) = desc.floating_point_range
            assert (rng.from_value, rng.to_value) == (spec.min, spec.max), spec.name


def test_a_params_file_is_read_once_for_the_start_up_check_and_the_node_s_own_names_each_a_copy(tmp_path, monkeypatch):
    from unicycle_control.nodes import common

    good = tmp_path / "good.yaml"
    good.write_text("kinematic_controller:\n  ros__parameters:\n    kx: 0.2\n/**:\n  ros__parameters:\n    ky: 0.3\n")
    reads = []
    real = P.read_params_yaml
    monkeypatch.setattr(P, "read_params_yaml", lambda path: reads.append(path) or real(path))
    argv = ["node", "--ros-args", "-p", "lx:=0.1", "--params-file", str(good)]
    first = common.params_files(argv)  # run's check, before rcl
    first[0]["kinematic_controller"]["ros__parameters"]["kz"] = 1.0  # a caller's change stays its own
    assert common.own_parameter_names(argv, "kinematic_controller") == {"lx", "kx"}, "not the /** block's"
    assert common.params_files(argv)[0]["kinematic_controller"]["ros__parameters"] == {"kx": 0.2}
    assert reads == [str(good)]


def test_a_name_the_node_no_longer_reads_is_refused_saying_what_to_write(make_node, tmp_path, monkeypatch):
    from unicycle_control.nodes.reference_trajectory import ReferenceTrajectory

    old = tmp_path / "old.yaml"
    old.write_text("reference_trajectory:\n  ros__parameters:\n    trajectory: excitation\n"
                   "    excitation_center: [2.0, 0.0]\n")
    monkeypatch.setattr("sys.argv", ["reference_trajectory", "--ros-args", "--params-file", str(old)])
    with pytest.raises(ConfigError, match="'excitation_center' is no longer read: write offset instead") as err:
        make_node(ReferenceTrajectory)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("text, words", [
    (None, "parameters file not found"),
    ("a: [1,\n", "is not valid YAML at line"),
    ("- 1\n", "must map node names to"),
])
def test_a_params_file_that_cannot_be_read_gives_one_line(tmp_path, text, words):
    from unicycle_control.nodes import common

    path = tmp_path / "p.yaml"
    if text is not None:
        path.write_text(text)
    with pytest.raises(ConfigError, match=words) as err:
        common.params_files(["node", "--ros-args", "--params-file", str(path)])
    assert "\n" not in str(err.value) and str(path) in str(err.value)
