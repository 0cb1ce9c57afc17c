"""The scripts' environment: the venv that scripts/_venv.sh sets up holds
exactly the versions of requirements/lock.txt."""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements" / "lock.txt"


def _pins(lines) -> dict[str, str]:
    """name (normalised) -> version of ``name==version`` lines."""
    pins = {}
    for line in lines:
        line = line.strip()
        if not line or line.startswith(("#", "-e")):
            continue
        name, _, version = line.partition("==")
        pins[re.sub(r"[-_.]+", "-", name).lower()] = version
    return pins


def test_the_lock_pins_every_entry_to_one_version():
    pins = _pins(LOCK.read_text().splitlines())
    lines = [ln for ln in LOCK.read_text().splitlines() if ln and not ln.startswith("#")]
    assert len(pins) == len(lines), "one line per distribution"
    assert all(re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._+!-]*", v) for v in pins.values()), "exact versions (==) only"
    assert {"numpy", "scipy", "pip", "setuptools", "pytest", "ros-jazzy-rclpy"} <= set(pins)
    assert "unicycle-control" not in pins, "the package itself is not in its lock"


def test_the_scripts_venv_holds_exactly_the_lock():
    if not (Path(sys.prefix) / ".unicycle-installed").is_file():
        pytest.skip("not the locked venv of scripts/_venv.sh")
    freeze = subprocess.run([sys.executable, "-m", "pip", "freeze", "--all", "--exclude-editable"],
                            capture_output=True, text=True, check=True, timeout=120).stdout.splitlines()
    installed, locked = _pins(freeze), _pins(LOCK.read_text().splitlines())
    moved = {n: (locked.get(n), installed.get(n)) for n in locked.keys() | installed.keys()
             if locked.get(n) != installed.get(n)}
    assert not moved, f"(lock, installed) differ: {moved}; refresh the lock (scripts/lock) or set up the venv anew"
