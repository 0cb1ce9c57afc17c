"""The algorithm core imports neither rclpy nor matplotlib (numpy only)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_core_runs_without_rclpy_or_matplotlib():
    code = (
        "import sys, pkgutil, importlib\n"
        "import unicycle_control.core as core\n"
        "for m in pkgutil.iter_modules(core.__path__): importlib.import_module('unicycle_control.core.' + m.name)\n"
        "from unicycle_control.core.simulation import Experiment, simulate\n"
        "simulate(Experiment(case=3, duration=1.0))\n"
        "bad = sorted(n for n in sys.modules if n.split('.')[0] in ('rclpy', 'matplotlib', 'rosbags', 'mcap'))\n"
        "print(bad)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=os.environ.copy(), capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
