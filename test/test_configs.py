"""The parameters files under config/ are what the parameter table renders."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from unicycle_control import params as P
from unicycle_control.tools.generate_configs import case_params, config_name, render_case
from unicycle_control.core.saturation import SATURATIONS
from unicycle_control.core.simulation import CASES

CONFIG = Path(__file__).resolve().parents[1] / "config"


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("saturation", SATURATIONS)
def test_checked_in_config_matches_the_table(case, saturation):
    path = CONFIG / config_name(case, saturation)
    assert path.read_text() == render_case(case, saturation), f"regenerate with python -m unicycle_control.tools.generate_configs ({path.name})"


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("saturation", SATURATIONS)
def test_configs_hold_the_tables_values_exactly(case, saturation):
    """Every value is a plain Python number of the table (Python's arithmetic,
    e.g. theta / 1.5: correctly rounded, the same everywhere; never a numpy
    scalar, whose text and last bits vary between releases) and the file reads
    back as exactly that value."""
    params = case_params(case, saturation)
    data = yaml.safe_load((CONFIG / config_name(case, saturation)).read_text())
    for node, values in params.items():
        for name, value in values.items():
            items = value if isinstance(value, (list, tuple)) else [value]
            assert all(type(v) in (bool, int, float, str) for v in items), (node, name, value)
            read = data[node]["ros__parameters"][name]
            assert (list(read) if isinstance(value, (list, tuple)) else read) == (list(value) if isinstance(value, (list, tuple)) else value), (node, name)


@pytest.mark.parametrize("path", sorted(CONFIG.glob("*.yaml")), ids=lambda p: p.name)
def test_floats_are_written_as_floats(path):
    """A YAML [1, 2] is an integer array, which a double[] parameter refuses."""
    data = yaml.safe_load(path.read_text())
    for node, block in data.items():
        for spec in P.NODE_PARAMS[node]:
            value = block["ros__parameters"][spec.name]
            if spec.type_name == "double":
                assert isinstance(value, float), (node, spec.name, value)
            if spec.type_name == "double[]":
                assert all(isinstance(v, float) for v in value), (node, spec.name, value)


def test_render_writes_exponents_that_yaml_reads_as_floats():
    text = P.render_params_yaml({"dynamic_compensator": {"gamma_sigma": [6e-05, 1e-3, 1e20, 1.0, 2.0, 3.0]}})
    values = yaml.safe_load(text)["dynamic_compensator"]["ros__parameters"]["gamma_sigma"]
    assert values == [6e-05, 1e-3, 1e20, 1.0, 2.0, 3.0]
    assert all(isinstance(v, float) for v in values)
