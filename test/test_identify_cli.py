"""unicycle-identify on bags: offline runs written as bags (cheap), one
recorded by unicycle-run over real DDS, the parameters file it writes, its
plots, and one-line errors (exit 2) for bags that cannot identify."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from graphutil import run_tool
from unicycle_control import params as P
from unicycle_control.analysis import bag as B
from unicycle_control.tools.options import apply_case
from unicycle_control.core import identification as I
from unicycle_control.core.model import Limits
from unicycle_control.core.simulation import Experiment, simulate
from unicycle_control.tools.identify import main, read_record


def excitation_params(duration: float, noise: bool = True, seed: int = 0, trajectory: str = "excitation") -> dict:
    params = apply_case(P.all_defaults(), 2, duration=duration, noise=noise, seed=seed)
    params["reference_trajectory"]["trajectory"] = trajectory
    return params


def sim_bag(path: Path, params: dict):
    result = simulate(Experiment.from_params(2, params))
    return B.write_simulation_bag(path, result, params), result


def assert_one_line_error(capsys, args, needle: str) -> None:
    """main(args) ends with exit status 2 and one line on stderr naming the problem (in-process: cheap)."""
    with pytest.raises(SystemExit) as exit_info:
        main([str(a) for a in args])
    out, err = capsys.readouterr()
    assert exit_info.value.code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("unicycle-identify: error: "), err
    assert needle in lines[0], lines[0]
    assert out == ""


@pytest.fixture(scope="module")
def excitation_bag(tmp_path_factory):
    path, result = sim_bag(tmp_path_factory.mktemp("identify") / "excitation", excitation_params(180.0))
    return path, result


def test_the_bag_holds_what_the_offline_run_measured(excitation_bag):
    path, result = excitation_bag
    rec, want = read_record(path), I.record_from_simulation(result)
    n = len(want.u)
    assert len(rec.u) >= n and rec.period == pytest.approx(0.1, abs=1e-12)
    for name in ("u", "w", "u_cmd", "w_cmd"):
        assert getattr(rec, name)[:n] == pytest.approx(getattr(want, name), abs=1e-12), name


def test_json_out_and_plots(excitation_bag, tmp_path):
    path, _ = excitation_bag
    out, plots = tmp_path / "theta.yaml", tmp_path / "plots"
    proc = run_tool("tools.identify", path, "--json", "--out", out, "--plots", plots, timeout=120)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert len(summary["theta"]) == 6 and len(summary["theta_std"]) == 6
    true = np.array(P.spec("robot_sim", "theta").default)
    theta = np.array(summary["theta"])
    assert np.all(np.abs(theta[[0, 1, 3, 5]] / true[[0, 1, 3, 5]] - 1.0) < 0.05), theta
    assert np.all(np.abs(theta[[2, 4]] - true[[2, 4]]) < 0.02), theta
    assert summary["vaf"]["u"] > 95.0 and summary["vaf"]["w"] > 95.0
    # the model's odometry has no delay: estimated near zero, nothing taken out (no --delay), written as 0
    assert summary["delay_s"] == 0.0 and summary["delay_estimate_s"] < 3.0 * summary["delay_std_s"], summary
    # the parameters file: standard ROS 2 YAML that the nodes' table accepts
    loaded = P.load_params_file(out)
    assert loaded["robot_sim"]["theta"] == pytest.approx(summary["theta"], rel=1e-12)
    # the compensator starts from it with the lags at LEAD_SHARE, the couplings theta3, theta5 at zero and the
    # gains near 1 at 1 (core.identification.recommendation)
    std = [math.nan if v is None else v for v in summary["theta_std"]]
    start = list(I.compensator_start(summary["theta"], std))
    assert start[2] == start[4] == 0.0 and start[0] == pytest.approx(I.LEAD_SHARE * summary["theta"][0], rel=1e-12)
    assert loaded["dynamic_compensator"]["theta_hat0"] == pytest.approx(start, rel=1e-12)
    assert summary["recommendation"]["theta_hat0"] == pytest.approx(start, rel=1e-12)
    assert loaded["dynamic_compensator"]["theta_source"] == "identified"  # the compensator runs from it
    # the Pioneer lags ~0.25 s, more than the 0.1 s period: compensate, estimate held, box around theta
    rec = summary["recommendation"]
    assert rec["mode"] == "fixed" and rec["period"] == pytest.approx(0.1)
    comp = loaded["dynamic_compensator"]
    assert comp["compensate"] is True and comp["adapt"] is False and comp["measurement_delay"] == 0.0
    assert np.all(np.array(comp["theta_min"]) <= theta) and np.all(theta <= np.array(comp["theta_max"]))
    pngs = sorted(plots.glob("*.png"))
    assert [p.name for p in pngs] == ["identify_excitation.png"] and pngs[0].stat().st_size > 10_000


def test_text_output_names_every_theta_with_its_standard_error(excitation_bag, capsys):
    assert main([str(excitation_bag[0])]) == 0
    out = capsys.readouterr().out
    for i in range(1, 7):
        assert f"theta{i} = " in out and "+-" in out
    assert "held-out VAF: u " in out
    assert "compensation: fixed -- time constants " in out


def test_a_bag_without_cmd_vel_is_refused(tmp_path, capsys):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    clock = ts.types["rosgraph_msgs/msg/Clock"](clock=ts.types["builtin_interfaces/msg/Time"](sec=1, nanosec=0))
    path = tmp_path / "clock_only"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/clock", "rosgraph_msgs/msg/Clock", typestore=ts)
        writer.write(conn, 1, ts.serialize_cdr(clock, "rosgraph_msgs/msg/Clock"))
    assert_one_line_error(capsys, [path], "has no cmd_vel")


def test_too_short_a_bag_is_refused(tmp_path, capsys):
    path, _ = sim_bag(tmp_path / "short", excitation_params(10.0))
    assert_one_line_error(capsys, [path], "too short")


def test_a_bag_without_excitation_is_refused(tmp_path, capsys):
    params = excitation_params(60.0, trajectory="fixed_point")
    params["reference_trajectory"]["point"] = [0.2, 0.0]  # where h starts: the robot never moves
    path, _ = sim_bag(tmp_path / "still", params)
    assert_one_line_error(capsys, [path], "no excitation")


def test_rate_odometry_keeps_the_lags_the_regression_resolves(excitation_bag, capsys):
    path = str(excitation_bag[0])
    assert main([path, "--json"]) == 0
    plain = json.loads(capsys.readouterr().out)
    assert main([path, "--json", "--rate", "odometry"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["theta"] == plain["theta"] and got["delay_s"] == plain["delay_s"]  # the model's 0.26 s lags are resolved
    kept = [n for n in got["notes"] if "the regression resolves it and it stands" in n]
    assert [n.split(":")[0] for n in kept] == ["theta1", "theta2"]


def test_no_such_bag_and_bad_options(tmp_path, capsys):
    assert_one_line_error(capsys, [tmp_path / "missing"], "no such bag")
    assert_one_line_error(capsys, [tmp_path, "--holdout", "1.5"], "--holdout must be in [0, 1)")
    assert_one_line_error(capsys, [tmp_path, "--delay", "soon"], "--delay must be a number of seconds in [0, 1] or 'estimate'")
    assert_one_line_error(capsys, [tmp_path, tmp_path, "--rate", "odometry"], "--rate odometry takes one bag, got 2")


@pytest.mark.ros
def test_a_run_recorded_by_unicycle_run_identifies_as_offline(tmp_path, capsys):
    """The lockstep graph over real DDS records what the offline run computes:
    the same samples, so the same theta (the bag also holds the final state)."""
    bag = tmp_path / "run"
    run = run_tool("tools.run_graph", "--case", "2", "--trajectory", "excitation", "--duration", "25", "--noise",
                   "--bag", bag, "--json", timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    rec = read_record(bag)
    want = I.record_from_simulation(simulate(Experiment.from_params(2, P.load_params_file(bag / "params.yaml"))))
    n = len(want.u)
    for name in ("u", "w", "u_cmd", "w_cmd"):
        assert getattr(rec, name)[:n] == pytest.approx(getattr(want, name), abs=1e-12), name
    assert main([str(bag), "--json"]) == 0
    theta = json.loads(capsys.readouterr().out)["theta"]
    assert theta[3] == pytest.approx(P.spec("robot_sim", "theta").default[3], rel=0.05)


def test_limits_come_from_the_bag_and_the_physics_plant_has_no_acceleration_limit(tmp_path):
    from unicycle_control.tools.identify import NO_LIMIT, bag_limits

    params = excitation_params(10.0)
    params["robot_sim"].update(u_max=0.5, du_max=0.7)
    (tmp_path / "model").mkdir()
    (tmp_path / "model" / "params.yaml").write_text(P.render_params_yaml(params))
    assert bag_limits(tmp_path / "model") == Limits(0.5, 1.745, 0.7, 1.745)
    params["robot_sim"]["model"] = "physics"
    (tmp_path / "physics").mkdir()
    (tmp_path / "physics" / "params.yaml").write_text(P.render_params_yaml(params))
    assert bag_limits(tmp_path / "physics") == Limits(0.5, 1.745, NO_LIMIT, NO_LIMIT)
    assert bag_limits(tmp_path) is None


def test_the_control_period_comes_from_the_nodes_parameters_file(excitation_bag, tmp_path, capsys):
    """A bag recorded beside the robot's own controller has no params.yaml: --params robot.yaml
    gives the controller's period (the output says which it used and from where)."""
    import shutil

    bag = tmp_path / "excitation"
    shutil.copytree(excitation_bag[0], bag)
    (bag / B.PARAMS_FILE).unlink()
    robot = tmp_path / "robot.yaml"
    robot.write_text("/**:\n  ros__parameters:\n    lockstep: false\n    period: 0.05\n"
                     "controller_manager:\n  ros__parameters:\n    update_rate: 100\n"
                     "kinematic_controller:\n  ros__parameters:\n    u_max: 0.9\n")
    assert main([str(bag), "--params", str(robot), "--max-delay", "0"]) == 0
    assert "control period: 50 ms, from robot.yaml (/**.period)" in capsys.readouterr().out
    assert main([str(bag), "--max-delay", "0"]) == 0
    assert "control period: 100 ms, from the odometry's period" in capsys.readouterr().out
    assert main([str(excitation_bag[0]), "--max-delay", "0", "--period", "0.2"]) == 0
    assert "control period: 200 ms, from --period" in capsys.readouterr().out


def test_the_controller_sections_give_the_period_in_order(tmp_path):
    from unicycle_control.tools.identify import _file_limits, file_setting

    robot = tmp_path / "robot.yaml"
    robot.write_text("/**:\n  ros__parameters:\n    period: 0.05\n"
                     "kinematic_controller:\n  ros__parameters:\n    period: 0.04\n    u_max: 0.5\n"
                     "dynamic_compensator:\n  ros__parameters:\n    period: 0.02\n")
    assert file_setting(robot, "period") == (0.02, "robot.yaml (dynamic_compensator.period)")
    assert file_setting(robot, "w_max") is None
    limits = _file_limits(str(robot))
    assert limits.u_max == 0.5 and limits.w_max == Limits().w_max
    robot.write_text("kinematic_controller:\n  ros__parameters:\n    period: fast\n")
    with pytest.raises(P.ParamError, match="kinematic_controller.period must be a positive number"):
        file_setting(robot, "period")
