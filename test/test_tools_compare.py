"""unicycle-compare and docs/comparison.md: the page is what its numbers
render to, some of those numbers are recomputed (one run each, the
figures to 1e-9: far below the digits the page prints), and the command
prints one JSON object per cell."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from unicycle_control.core.simulation import Experiment
from unicycle_control.tools import compare
from unicycle_control.tools.compare_page import load, render

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "comparison.md"
DATA = ROOT / "docs" / "figures" / "comparison.json"
REGENERATE = "regenerate docs/comparison.md: nice -n 19 .venv/bin/python bench/bench_compare.py --run (as on the page)"
#: Cells whose first seed is recomputed: each law, the model and every physics base, both gains, both
#: compensators.
RECOMPUTED = ("point_h/model/figure_eight/default/on", "kanayama/model/lawn_mower/tuned/off",
              "pure_pursuit/model/hairpin/tuned/on", "point_h/light/hairpin/tuned/on",
              "kanayama/heavy/hairpin/tuned/on", "pure_pursuit/slow_servo/hairpin/default/off")


@pytest.fixture(scope="module")
def data() -> dict:
    return load(DATA)


def test_the_page_is_what_its_numbers_render_to(data):
    assert DOC.read_text() == render(data), REGENERATE


def test_every_cell_has_the_same_ten_or_more_seeds_and_every_law_the_same_tuning_budget(data):
    assert len(data["seeds"]) >= 10
    short = [key for key, figures in data["cells"].items() if any(len(v) != len(data["seeds"]) for v in figures.values())]
    assert not short, f"cells without a value per seed: {short[:3]}"
    assert len(set(data["tuned_from"].values())) == 1, f"unequal tuning budgets: {data['tuned_from']}"


def test_each_plant_of_the_page_has_its_verdicts(data):
    text = DOC.read_text()
    for plant in {key.split("/")[1] for key in data["cells"]}:
        for name in ("time-indexed error (mean d)", "cross-track error"):
            assert f"**Lowest mean {name} on {plant}: " in text, (plant, name)


@pytest.mark.parametrize("key", RECOMPUTED)
def test_the_pages_numbers_are_what_the_code_computes(data, key):
    if key not in data["cells"]:
        pytest.fail(f"{key} is not on the page: {REGENERATE}")
    cell = compare.Cell(*key.split("/"))
    if cell.plant != "model":
        pytest.importorskip("mujoco")
    params = compare.cell_params(cell, data["seeds"][0], data["tuned"], data["identified"])
    figures = compare.run_figures(Experiment.from_params(3, params), data["settle"])
    for name, value in figures.items():
        assert value == pytest.approx(data["cells"][key][name][0], rel=1e-9, abs=1e-12), f"{key} {name}: {REGENERATE}"


def test_the_pages_compensator_on_a_physics_base_is_what_identification_recommends_now(data):
    pytest.importorskip("mujoco")
    assert data["identified"]["slow_servo"] == compare.identify_base("slow_servo"), REGENERATE


def test_json_is_one_object_per_cell_and_no_progress_off_a_terminal(capsys):
    assert compare.main(["--laws", "kanayama,pure_pursuit", "--plants", "model", "--references", "hairpin",
                         "--compensator", "off", "--seeds", "0:1", "--workers", "1", "--json"]) == 0
    captured = capsys.readouterr()
    cells = [json.loads(line) for line in captured.out.splitlines()]
    assert [(c["law"], c["reference"], c["gains"], c["compensator"]) for c in cells] == [
        ("kanayama", "hairpin", "default", "off"), ("pure_pursuit", "hairpin", "default", "off")]
    assert set(compare.FIGURES) <= set(cells[0]) and cells[0]["seeds"] == [0]
    assert "batches" not in captured.err
    pursuit = cells[1]
    assert pursuit["cross_track"] < pursuit["mean_d"] and pursuit["lag"] > 0.0  # a path follower, behind the clock


@pytest.mark.parametrize("args, needle", [
    (["--laws", "stanley"], "--laws"),
    (["--plants", "model,moon"], "--plants"),
    (["--gains", "tuned"], "--tuned point_h=FILE"),
    (["--tuned", "point_h"], "--tuned must be LAW=FILE"),
    (["--settle", "1.5"], "--settle"),
])
def test_bad_options_give_one_line(capsys, args, needle):
    with pytest.raises(SystemExit) as exc:
        compare.main(["--laws", "point_h,kanayama", *args] if args[0] != "--laws" else args)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0], err
