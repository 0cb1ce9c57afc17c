"""docs/saturation_study.md is what unicycle_control.tools.study computes:
the settings' checksum, a few grid cells recomputed, and the tuned gains
re-evaluated on the held-out seeds (the whole study takes minutes)."""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from unicycle_control.tools import study
from unicycle_control.tools.cluster import open_client

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "saturation_study.md"
ROMAN = {"I": 1, "II": 2, "III": 3}
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def client():
    with open_client(None, workers=1) as c:
        yield c


@pytest.fixture(scope="module")
def doc() -> str:
    if not DOC.exists():
        pytest.fail(f"{DOC} is missing: python -m unicycle_control.tools.study --out docs")
    return DOC.read_text()


def test_doc_was_made_with_the_current_settings_and_shows_its_heat_maps(doc):
    assert f"Settings checksum `{study.Settings().checksum()}`" in doc, \
        "the study's settings changed: python -m unicycle_control.tools.study --out docs"
    for case in (1, 2, 3):
        link = f"figures/study/case{case}_ratio.png"
        assert link in doc and (DOC.parent / link).read_bytes()[:8] == PNG, link
    assert "## The answer" in doc
    data = json.loads((DOC.parent / "figures" / "study" / "study_data.json").read_text())
    assert data["checksum"] == study.Settings().checksum(), "the raw numbers are from other settings"


def test_the_page_renders_from_its_raw_numbers(doc):
    """--render-only: the page is a function of figures/study/study_data.json."""
    grids, tuned = study.load(DOC.parent / "figures" / "study" / "study_data.json")
    assert study.render(study.Settings(), grids, tuned) == doc


def test_some_cells_of_the_doc_are_what_the_code_computes(doc, client):
    settings = study.Settings()
    rows = [line for line in doc.splitlines() if re.match(r"^\| (I|II|III) \| [0-9.e+-]+ \| [0-9.e+-]+ \| ", line)]
    by_case: dict[int, list[str]] = {}
    for line in rows:
        by_case.setdefault(ROMAN[line.split("|")[1].strip()], []).append(line)
    for case, lines in by_case.items():
        grid_a = settings.ku_grid if case == 3 else settings.k_grid
        grid_b = settings.lu_grid if case == 3 else settings.l_grid
        assert len(lines) == len(grid_a) * len(grid_b), case
        picks = [0, len(lines) - 1]  # first and last cell of each case
        cells = [(grid_a[i // len(grid_b)], grid_b[i % len(grid_b)]) for i in picks]
        iae = study.run_cells(client, case, settings, cells)
        for n, i in enumerate(picks):
            grid = study.Grid(case, (cells[n][0],), (cells[n][1],), {k: v[n].reshape(1, 1, -1) for k, v in iae.items()})
            assert study.cell_line(grid, 0, 0) == lines[i], "regenerate: python -m unicycle_control.tools.study --out docs"


def test_the_tuned_gains_of_the_doc_give_its_held_out_figures(doc, client):
    settings = study.Settings()
    gains: dict[int, dict[str, dict]] = {}
    for case, sat, text in re.findall(r"^\| (I|II|III) \| (sinatan|tanh) \| `(\{.*\})` \|$", doc, re.M):
        gains.setdefault(ROMAN[case], {})[sat] = json.loads(text)
    assert set(gains) == {1, 2, 3}
    for case, own in gains.items():
        tuned = study.Tuned(case, own, study.evaluate_tuned(client, case, settings, own),
                            study.evaluate_tuned(client, case, settings, {"sinatan": {}, "tanh": {}}))
        assert study.tuned_line(tuned) in doc, f"Case {case}: regenerate with python -m unicycle_control.tools.study --out docs"
