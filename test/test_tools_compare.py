"""docs/comparison.md (python -m unicycle_control.tools.compare): its
cross-track distance is the distance to the curve, and a row of the page
is what the code computes, to the digits it prints."""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from unicycle_control.tools.compare import LAWS, PLANTS, compare, path_distance, render

DOC = Path(__file__).resolve().parents[1] / "docs" / "comparison.md"


def test_path_distance_is_the_distance_to_the_polyline_not_to_its_vertices():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    d = path_distance(np.array([0.5, 2.0, 1.2, -1.0]), np.array([0.3, 0.5, 0.5, 0.0]), path)
    assert d == pytest.approx([0.3, 1.0, 0.2, 1.0])


def test_the_page_holds_the_rows_the_code_computes_for_the_paper_model(monkeypatch):
    text = DOC.read_text()
    seeds = re.search(r"--seeds (\d+):(\d+)", text)
    seeds = range(int(seeds[1]), int(seeds[2]))
    monkeypatch.setattr("unicycle_control.tools.compare.PLANTS", PLANTS[:1])
    page = render(compare(seeds, 200.0, 20.0, jobs=1), seeds, 200.0, 20.0)
    section = page.split("## ")[1]
    for law in LAWS:
        row = next(line for line in section.splitlines() if line.startswith(f"| {law} |"))
        assert row in text, f"regenerate docs/comparison.md (python -m unicycle_control.tools.compare --out docs): {row}"
