"""docs/tuning.md is what unicycle_control.tools.tuning computes: the
settings' checksum, the page rendered from its raw numbers, and the
published gains' phases and the front's gains at the published share
re-evaluated on the held-out seeds (the tuning itself takes minutes)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from unicycle_control.tools import tuning
from unicycle_control.tools.pages import base_params
from unicycle_control.tools.tune import apply_gains

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "tuning.md"
DATA = ROOT / "docs" / "figures" / "tuning" / "tuning_data.json"
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def doc() -> str:
    if not DOC.exists():
        pytest.fail(f"{DOC} is missing: python -m unicycle_control.tools.tuning --out docs")
    return DOC.read_text()


@pytest.fixture(scope="module")
def data() -> dict:
    return json.loads(DATA.read_text())


def test_doc_was_made_with_the_current_settings_and_renders_from_its_numbers(doc, data):
    settings = tuning.Settings()
    assert f"Settings checksum `{settings.checksum()}`" in doc, \
        "the tuning page's settings changed: python -m unicycle_control.tools.tuning --out docs"
    assert data["checksum"] == settings.checksum(), "the raw numbers are from other settings"
    assert tuning.render(settings, data) == doc, "re-render: python -m unicycle_control.tools.tuning --out docs --render-only"
    assert "figures/tuning/front.png" in doc and (DOC.parent / "figures/tuning/front.png").read_bytes()[:8] == PNG


def flat(tree, prefix=""):
    """{"a/0/b": number} of nested dicts and lists."""
    items = tree.items() if isinstance(tree, dict) else enumerate(tree) if isinstance(tree, list) else None
    if items is None:
        return {prefix: tree}
    return {k: v for key, sub in items for k, v in flat(sub, f"{prefix}/{key}").items()}


def test_the_published_gains_phases_are_what_the_code_computes(data):
    computed, stored = flat(tuning.phase_table(tuning.Settings().holdout)), flat(data["phases"])
    assert computed.keys() == stored.keys()
    for key, value in stored.items():
        assert computed[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key


def test_the_gains_at_the_published_share_give_the_doc_held_out_figures(doc, data):
    settings = tuning.Settings()
    points = [tuning.Point(**p) for p in data["points"] if p["factor"] == 1.0]
    assert {p.mode for p in points} == set(settings.modes)
    runs = tuning.evaluate_local([base_params(3)] + [apply_gains(base_params(3), p.gains) for p in points],
                                 settings.holdout)
    assert runs[0]["iae"] == pytest.approx(data["published"]["iae"], rel=1e-9)
    pub_iae, pub_clip = float(np.mean(data["published"]["iae"])), float(np.mean(data["published"]["clipped"]))
    for point, run in zip(points, runs[1:]):
        assert run["iae"] == pytest.approx(point.iae, rel=1e-9), point.mode
        assert tuning.clipped(run) == pytest.approx(point.clipped, rel=1e-9, abs=1e-12), point.mode
        assert tuning.point_line(point, pub_iae, pub_clip) in doc
