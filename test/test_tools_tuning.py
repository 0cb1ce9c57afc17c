"""docs/tuning.md is what unicycle_control.tools.tuning computes: the
settings' checksum, the page rendered from its raw numbers, and the
published gains' phases, the best gains' phases and the front's gains at the
published share re-evaluated on the held-out seeds (the tuning itself takes
minutes). The page is compared to the digits it prints
(:func:`~unicycle_control.tools.pages.differences`); none of the re-evaluated
figures is near instability."""
from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from unicycle_control.tools import pages, tuning
from unicycle_control.tools.pages import base_params
from unicycle_control.tools.tune import apply_gains

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "tuning.md"
DATA = ROOT / "docs" / "figures" / "tuning" / "tuning_data.json"
PNG = b"\x89PNG\r\n\x1a\n"
REGENERATE = "regenerate: python -m unicycle_control.tools.tuning --out docs"


@pytest.fixture(scope="module")
def doc() -> str:
    if not DOC.exists():
        pytest.fail(f"{DOC} is missing: python -m unicycle_control.tools.tuning --out docs")
    return DOC.read_text()


@pytest.fixture(scope="module")
def data() -> dict:
    return json.loads(DATA.read_text())


def same(page: str, settings: tuning.Settings, data: dict) -> list[str]:
    """:func:`pages.differences` of ``page`` and the page rendered from ``data``."""
    with pages.recording() as figures:
        template = tuning.render(settings, data)
    return pages.differences(page, template, figures)


def test_doc_was_made_with_the_current_settings_and_renders_from_its_numbers(doc, data):
    settings = tuning.Settings()
    assert f"Settings checksum `{settings.checksum()}`" in doc, \
        "the tuning page's settings changed: python -m unicycle_control.tools.tuning --out docs"
    assert data["checksum"] == settings.checksum(), "the raw numbers are from other settings"
    assert same(doc, settings, data) == [], "re-render: python -m unicycle_control.tools.tuning --out docs --render-only"
    assert "figures/tuning/front.png" in doc and (DOC.parent / "figures/tuning/front.png").read_bytes()[:8] == PNG


def test_the_phases_of_the_published_and_the_best_gains_are_what_the_code_computes(doc, data):
    """Both phase tables recomputed; the page rendered from them says what it says."""
    settings = tuning.Settings()
    best = min((p for p in data["points"] if p["factor"] == 1.0 and p["found"]), key=lambda p: np.mean(p["iae"]))
    assert best["mode"] == data["tuned_phases"]["mode"]
    computed = copy.deepcopy(data)
    computed["phases"] = tuning.phase_table(settings.holdout)
    computed["tuned_phases"]["table"] = tuning.phase_table(settings.holdout, best["gains"])
    assert same(doc, settings, computed) == [], REGENERATE


def held_out(points: list[tuning.Point], settings: tuning.Settings, perturbation: float = 0.0):
    """Held-out results of the published gains and of each point's, the gains k x (1 + perturbation)."""
    gains = [{}] + [p.gains for p in points]
    if perturbation:
        gains = [pages.perturbed_gains(3, g, perturbation) for g in gains]
    return tuning.evaluate_local([apply_gains(base_params(3), g) for g in gains], settings.holdout)


def test_the_gains_at_the_published_share_give_the_doc_held_out_figures(doc, data):
    """The published gains and the front's gains at F = 1 on the held-out seeds:
    the page rendered from these runs says what it says, and with the gains k x
    (1 + 1e-9) no run's IAE or clipped share moves by more than 1e-6 of itself
    (the loop is not near instability, so the digits are comparable)."""
    settings = tuning.Settings()
    points = [tuning.Point(**p) for p in data["points"] if p["factor"] == 1.0]
    assert {p.mode for p in points} == set(settings.modes)
    runs = held_out(points, settings)
    computed = copy.deepcopy(data)
    computed["published"]["iae"] = runs[0]["iae"].tolist()
    computed["published"]["clipped"] = tuning.clipped(runs[0]).tolist()
    recomputed = {p.mode: run for p, run in zip(points, runs[1:])}
    for p in computed["points"]:
        if p["factor"] == 1.0:
            p["iae"], p["clipped"] = recomputed[p["mode"]]["iae"].tolist(), tuning.clipped(recomputed[p["mode"]]).tolist()
    assert same(doc, settings, computed) == [], REGENERATE
    for name, run, moved in zip(["published"] + [p.mode for p in points], runs,
                                held_out(points, settings, pages.PERTURBATION)):
        for key, values in (("iae", run["iae"]), ("clipped", tuning.clipped(run))):
            shifted = moved["iae"] if key == "iae" else tuning.clipped(moved)
            assert pages.relative_change(shifted, values) <= pages.SENSITIVE, (name, key)
