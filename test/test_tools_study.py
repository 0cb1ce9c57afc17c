"""docs/saturation_study.md is what unicycle_control.tools.study computes:
the settings' checksum, the page rendered from its raw numbers, a few grid
cells recomputed, and the tuned gains re-evaluated on the held-out seeds (the
whole study takes minutes). The page is compared to the digits it prints
(:func:`~unicycle_control.tools.pages.differences`); a cell near instability
by its mark, not its digits."""
from __future__ import annotations

import json
import re
from dataclasses import asdict
from pathlib import Path

import pytest

from unicycle_control.tools import pages, study, sweep
from unicycle_control.tools.cluster import open_client

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "saturation_study.md"
DATA = DOC.parent / "figures" / "study" / "study_data.json"
ROMAN = {"I": 1, "II": 2, "III": 3}
PNG = b"\x89PNG\r\n\x1a\n"
REGENERATE = "regenerate: python -m unicycle_control.tools.study --out docs"
PUBLISHED = {sat: {} for sat in study.SATURATIONS}  # each saturation at the published gains


@pytest.fixture(scope="module")
def client():
    with open_client(None, workers=1) as c:
        yield c


@pytest.fixture(scope="module")
def doc() -> str:
    if not DOC.exists():
        pytest.fail(f"{DOC} is missing: python -m unicycle_control.tools.study --out docs")
    return DOC.read_text()


def same(page: str, render) -> list[str]:
    """:func:`pages.differences` of ``page`` and what ``render()`` prints."""
    with pages.recording() as figures:
        template = render()
    return pages.differences(page, template, figures)


def test_the_settings_are_the_values_they_mean():
    """The grids are written as decimals (not computed, whose last bits vary
    between numpy releases), so the checksum is of exact values."""
    settings = study.Settings()
    for name in ("k_grid", "l_grid", "ku_grid", "lu_grid"):
        grid = getattr(settings, name)
        assert all(type(v) is float and float(f"{v:.4g}") == v for v in grid), (name, grid)
        assert all(b == 2.0 * a for a, b in zip(grid, grid[1:])), (name, grid)  # factors of 2, exactly
    text = json.dumps(asdict(settings), sort_keys=True)
    assert "0.19999" not in text and "00000000" not in text, text


def test_doc_was_made_with_the_current_settings_and_shows_its_heat_maps(doc):
    assert f"Settings checksum `{study.Settings().checksum()}`" in doc, \
        "the study's settings changed: python -m unicycle_control.tools.study --out docs"
    for case in (1, 2, 3):
        link = f"figures/study/case{case}_ratio.png"
        assert link in doc and (DOC.parent / link).read_bytes()[:8] == PNG, link
    assert "## The answer" in doc
    data = json.loads(DATA.read_text())
    assert data["checksum"] == study.Settings().checksum(), "the raw numbers are from other settings"


def test_the_page_renders_from_its_raw_numbers(doc):
    """--render-only: the page is a function of figures/study/study_data.json."""
    grids, tuned = study.load(DATA)
    assert same(doc, lambda: study.render(study.Settings(), grids, tuned)) == [], REGENERATE


def cell_rows(doc: str) -> dict[int, list[str]]:
    rows: dict[int, list[str]] = {}
    for line in doc.splitlines():
        if re.match(r"^\| (I|II|III) \| [0-9.e+-]+ \| [0-9.e+-]+ \| ", line):
            rows.setdefault(ROMAN[line.split("|")[1].strip()], []).append(line)
    return rows


def tuned_gains(doc: str) -> dict[int, dict[str, dict]]:
    """Case -> saturation -> the tuned gains the page lists."""
    gains: dict[int, dict[str, dict]] = {}
    for case, sat, text in re.findall(r"^\| (I|II|III) \| (sinatan|tanh) \| `(\{.*\})` \|$", doc, re.M):
        gains.setdefault(ROMAN[case], {})[sat] = json.loads(text)
    return gains


@pytest.fixture(scope="module")
def recomputed(doc, client) -> dict[int, dict]:
    """What the two tests below check, per case from one sweep
    (:func:`sweep.sweep_together`): the first, a middle and the last cell of
    the case's table, each with its gain perturbed too; the held-out IAE at
    the page's tuned gains and at the published ones, each perturbed too."""
    settings = study.Settings()
    gains = tuned_gains(doc)
    out = {}
    for case, lines in cell_rows(doc).items():
        grid_a = settings.ku_grid if case == 3 else settings.k_grid
        grid_b = settings.lu_grid if case == 3 else settings.l_grid
        assert len(lines) == len(grid_a) * len(grid_b), case
        picks = [0, len(lines) // 2, len(lines) - 1]
        cells = [(grid_a[i // len(grid_b)], grid_b[i % len(grid_b)]) for i in picks]
        chosen = {"own": gains.get(case, PUBLISHED), "published": PUBLISHED}
        groups = [study.grid_runs(case, settings, cells),
                  study.grid_runs(case, settings, study.perturbed(cells, settings.perturbation))]
        for name in ("own", "published"):
            moved = {sat: study.perturbed_gains(case, chosen[name][sat], settings.perturbation) for sat in study.SATURATIONS}
            groups += [study.tuned_runs(case, settings, chosen[name]), study.tuned_runs(case, settings, moved)]
        iae = sweep.sweep_together(client, case, groups)
        shape = (len(cells), len(settings.seeds))
        out[case] = {"lines": [lines[i] for i in picks], "cells": cells,
                     "iae": study.by_saturation(iae[0], *shape), "moved": study.by_saturation(iae[1], *shape),
                     "tuned": {name: (study.by_saturation(iae[2 + 2 * n]), study.by_saturation(iae[3 + 2 * n]))
                               for n, name in enumerate(("own", "published"))}}
    return out


def test_some_cells_of_the_doc_are_what_the_code_computes(recomputed):
    """The first, a middle and the last cell of each case, run again with and
    without the perturbed gain: the figures of a cell to the digits the page
    prints, a cell near instability by its mark (the last cells of Cases I and
    II are near instability)."""
    settings = study.Settings()
    marked = 0
    for case, got in recomputed.items():
        iae, moved = got["iae"], got["moved"]
        for n, (line, cell) in enumerate(zip(got["lines"], got["cells"])):
            grid = study.Grid(case, (cell[0],), (cell[1],),
                              {k: v[n].reshape(1, 1, -1) for k, v in iae.items()},
                              {k: v[n].reshape(1, 1, -1) for k, v in moved.items()}, settings.sensitive)
            marked += bool(grid.unstable()[0, 0])
            assert same(line, lambda: study.cell_line(grid, 0, 0)) == [], REGENERATE
    assert marked >= 2, "the cells near instability are compared by their mark"


def test_the_tuned_gains_of_the_doc_give_its_held_out_figures(doc, recomputed):
    """The tuned rows to the digits they print; and none of them is near
    instability (so their digits are comparable)."""
    settings = study.Settings()
    gains = tuned_gains(doc)
    assert set(gains) == {1, 2, 3}
    section = doc.split("## Each saturation at its own tuned gains")[1].split("Tuned gains")[0]
    rows = {ROMAN[line.split("|")[1].strip()]: line for line in section.splitlines() if re.match(r"^\| I+ \| ", line)}
    for case, own in gains.items():
        (iae, iae_moved), (published, published_moved) = (recomputed[case]["tuned"][name] for name in ("own", "published"))
        tuned = study.Tuned(case, own, iae, published)
        assert same(rows[case], lambda: study.tuned_line(tuned)) == [], f"Case {case}: {REGENERATE}"
        for chosen, at, moved in ((own, iae, iae_moved), (PUBLISHED, published, published_moved)):
            for sat in study.SATURATIONS:
                assert pages.relative_change(moved[sat], at[sat]) <= settings.sensitive, (case, sat, chosen[sat])
