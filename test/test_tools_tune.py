"""unicycle-tune: a few trials on a local cluster; its parameters file loads in
unicycle-sim and reproduces the held-out figures it printed."""
from __future__ import annotations

import json

import numpy as np
import pytest

from unicycle_control import params as P
from unicycle_control.tools import simulate as sim
from unicycle_control.tools import tune

PNG = b"\x89PNG\r\n\x1a\n"


def test_objective_syntax():
    assert tune.parse_objective("iae") == {"iae": 1.0}
    assert tune.parse_objective("0.5*iae + 2*energy") == {"iae": 0.5, "energy": 2.0}
    with pytest.raises(P.ParamError, match="weighted sum"):
        tune.parse_objective("iae*2")
    with pytest.raises(P.ParamError, match="weighted sum"):
        tune.parse_objective("rmse")


def test_training_thetas_are_seeded_and_within_the_spread():
    theta = P.defaults("robot_sim")["theta"]
    a = tune.training_thetas(theta, [1, 2, 3], 0.3)
    assert np.array_equal(a, tune.training_thetas(theta, [1, 2, 3], 0.3))
    ratio = a / np.asarray(theta)
    assert np.all((ratio >= 0.7) & (ratio <= 1.3)) and not np.allclose(ratio, 1.0)


def test_tune_smoke_writes_a_params_file_that_reproduces_its_held_out_figures(capsys, tmp_path):
    """Another law than eq. 7 (its own gains), Case III's default search (each gamma_i too)."""
    out = tmp_path / "tuned.yaml"
    common = ["--case", "3", "--noise", "--duration", "20", "--law", "kanayama"]
    assert tune.main([*common, "--trials", "6", "--seeds", "0:2", "--holdout", "50:53", "--workers", "1",
                      "--out", str(out), "--json"]) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert set(summary["best"]) == {"kanayama_kx", "kanayama_ky", "kanayama_ktheta", "ku", "kw", "lu", "lw",
                                    *(f"gamma_{i}" for i in range(1, 7))}
    assert "trial 6/6" in captured.err
    loaded = P.load_params_file(out)  # the file the nodes and unicycle-sim load
    assert loaded["kinematic_controller"]["law"] == "kanayama"
    assert loaded["kinematic_controller"]["kanayama_ky"] == pytest.approx(summary["best"]["kanayama_ky"])
    assert loaded["dynamic_compensator"]["lw"] == pytest.approx(summary["best"]["lw"])
    assert loaded["dynamic_compensator"]["gamma"][4] == pytest.approx(summary["best"]["gamma_5"])
    for params, key in ((["--params", str(out)], "iae_tuned"), ([], "iae_published")):
        iae = []
        for seed in (50, 51, 52):
            assert sim.main([*common, *params, "--seed", str(seed), "--json"]) == 0
            iae.append(json.loads(capsys.readouterr().out)["iae"])
        assert np.mean(iae) == pytest.approx(summary[key], rel=1e-9), key
    report = out.with_suffix(".md").read_text()
    assert "| iae |" in report and "tuned_convergence.png" in report
    assert out.with_name("tuned_convergence.png").read_bytes()[:8] == PNG


@pytest.mark.parametrize("args, needle", [
    (["--objective", "speed"], "--objective"),
    (["--holdout", "0:5"], "--holdout"),
    (["--case", "2", "--tune-gamma"], "--tune-gamma"),
    (["--spread", "1.5"], "--spread"),
    (["--case", "2", "--tune-gamma", "each"], "--tune-gamma"),
])
def test_bad_tune_options_give_one_line(capsys, tmp_path, args, needle):
    with pytest.raises(SystemExit) as exc:
        tune.main(["--trials", "2", "--seeds", "0:2", "--out", str(tmp_path / "t.yaml"), *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


def test_a_parameters_file_whose_plant_and_reference_differ_in_duration_is_one_line(capsys, tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("robot_sim:\n  ros__parameters:\n    duration: 3.0\n")
    with pytest.raises(SystemExit) as exc:
        tune.main(["--trials", "2", "--seeds", "0:2", "--out", str(tmp_path / "t.yaml"), "--params", str(params)])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "robot_sim.duration (3 s) and reference_trajectory.duration (200 s) differ" in err[0], err


def test_each_gamma_is_searched_on_its_own_and_written_into_gamma():
    base = P.all_defaults()
    gamma = base["dynamic_compensator"]["gamma"]
    space = tune.search_space(3, "each", base)
    assert [k for k in space if k.startswith("gamma")] == [f"gamma_{i}" for i in range(1, 7)]
    assert space["gamma_1"] == pytest.approx((gamma[0] / tune.SPAN, gamma[0] * tune.SPAN))
    assert tune.published_gains(base, space)["gamma_4"] == gamma[3]
    out = tune.apply_gains(base, {"gamma_2": 0.05, "ku": 7.0})
    assert out["dynamic_compensator"]["gamma"] == [gamma[0], 0.05, *gamma[2:]]
    assert out["dynamic_compensator"]["ku"] == 7.0 and base["dynamic_compensator"]["gamma"] == gamma
    assert "gamma_scale" in tune.search_space(3, True, base) and "gamma_1" not in tune.search_space(3, "scale", base)
    assert not any(k.startswith("gamma") for k in tune.search_space(2, "each", base))


@pytest.mark.parametrize("args, needle", [
    (["--tune-gamma", "all"], "--tune-gamma"),
    (["--clip-factor", "0"], "--clip-factor"),
    (["--popsize", "1"], "--popsize"),
])
def test_bad_gamma_clip_and_popsize_options_give_one_line(capsys, tmp_path, args, needle):
    with pytest.raises(SystemExit) as exc:
        tune.main(["--case", "3", "--trials", "2", "--seeds", "0:2", "--out", str(tmp_path / "t.yaml"), *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err


@pytest.mark.parametrize("law", ["point_h", "kanayama", "pure_pursuit"])
def test_each_law_searches_its_own_gains_around_its_defaults(law):
    base = P.all_defaults()
    base["kinematic_controller"]["law"] = law
    space = tune.search_space(2, None, base)
    assert list(space) == list(tune.LAW_GAINS[law])
    for name, (low, high) in space.items():
        value = base["kinematic_controller"][name]
        assert low == pytest.approx(value / tune.SPAN) and high <= value * tune.SPAN, name
    assert set(tune.search_space(3, None, base)) == {*tune.LAW_GAINS[law], "ku", "kw", "lu", "lw"}
    assert tune.apply_gains(base, tune.published_gains(base, space)) == base


def test_a_searched_longest_lookahead_below_the_shortest_is_the_shortest():
    base = P.all_defaults()
    base["kinematic_controller"]["law"] = "pure_pursuit"
    out = tune.apply_gains(base, {"pp_min_lookahead": 0.5, "pp_max_lookahead": 0.2})["kinematic_controller"]
    assert out["pp_min_lookahead"] == out["pp_max_lookahead"] == 0.5
    from unicycle_control.core.laws import PurePursuitGains

    PurePursuitGains.from_params(out)  # valid
