"""The package stays readable for its next maintainer: a README a newcomer
reads in minutes (the rest in docs/), naming no commit, and no Python
module longer than a reader can hold."""
from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README_LINES_MAX = 250
MODULE_LINES_MAX = 500


def test_the_readme_is_short_and_names_no_commit():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) < README_LINES_MAX
    hashes = [t for t in re.findall(r"\b[0-9a-f]{7,40}\b", text) if re.search(r"[a-f]", t) and re.search(r"[0-9]", t)]
    assert not hashes, f"commit hashes belong in docs/ (as a figure's provenance): {hashes}"


def test_no_python_module_is_longer_than_the_limit():
    long = {str(p.relative_to(ROOT)): n for p in sorted((ROOT / "unicycle_control").rglob("*.py"))
            if (n := len(p.read_text().splitlines())) > MODULE_LINES_MAX}
    assert not long, f"split these modules along their jobs: {long}"
