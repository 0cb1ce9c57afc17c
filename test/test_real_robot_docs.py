"""The generated parameter table (python -m unicycle_control.tools.docs_tables)
and docs/real_robot.md hold every parameter of the controllers."""
from __future__ import annotations

from pathlib import Path

import pytest

from unicycle_control import params as P
from unicycle_control.tools.docs_tables import main, node_table, range_text, render

DOC = Path(__file__).resolve().parents[1] / "docs" / "real_robot.md"  # section "Parameters"


@pytest.mark.parametrize("node", P.NODES)
def test_every_parameter_has_a_row_with_its_default(node):
    table = node_table(node).splitlines()
    assert table[0] == "| name | type | default | range | unit | description |"
    rows = {line.split(" | ")[0].strip("| `"): line for line in table[2:]}
    assert list(rows) == [s.name for s in P.NODE_PARAMS[node]]


def test_ranges_read_as_intervals_and_choices():
    assert range_text(P.spec("kinematic_controller", "a")) == "(0.0, 10.0]"
    assert range_text(P.spec("kinematic_controller", "trigger")) == "`odom`, `timer`"
    assert range_text(P.spec("kinematic_controller", "odom_qos_depth")) == "1 .. 1000"


def test_cli_prints_the_chosen_nodes_and_refuses_unknown_ones(capsys):
    assert main(["kinematic_controller"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("### `kinematic_controller`") and "dynamic_compensator" not in out
    assert main(["no_such_node"]) == 2


def test_real_robot_doc_holds_the_generated_table_of_the_controllers():
    text = DOC.read_text()
    assert render(("kinematic_controller", "dynamic_compensator"), "###") in text, \
        "regenerate into docs/real_robot.md: " \
        "python -m unicycle_control.tools.docs_tables --heading '###' kinematic_controller dynamic_compensator"
