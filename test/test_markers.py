"""The markers of test/conftest.py name what exists: every module of
ROS_MODULES and SLOW and every test of SLOW is in test/ (a renamed test
would otherwise lose its marker without a word)."""
from __future__ import annotations

import ast
from pathlib import Path

from conftest import ROS_MODULES, SLOW

HERE = Path(__file__).resolve().parent


def test_every_marked_module_and_test_exists():
    for module in ROS_MODULES | set(SLOW):
        assert (HERE / f"{module}.py").is_file(), module
    for module, names in SLOW.items():
        tree = ast.parse((HERE / f"{module}.py").read_text())
        tests = {node.name for node in ast.walk(tree) if isinstance(node, ast.FunctionDef)}
        assert names <= tests, (module, sorted(names - tests))
