"""Shared fixtures: DDS isolation for every test process and its children.

Each test session reserves its own ROS_DOMAIN_ID (unless the user set one)
with domain_coordinator, as unicycle-run does, and holds it until the
session ends; discovery stays on localhost. So concurrent test sessions and
runs on one machine never share a domain."""
from __future__ import annotations

import importlib.util
import os

import pytest

_reservation = None
if "ROS_DOMAIN_ID" not in os.environ:
    if importlib.util.find_spec("domain_coordinator") is None:  # a ROS install without it: unchecked
        import random

        os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 232))
    else:
        from unicycle_control.tools.run_graph import reserved_domain

        _reservation = reserved_domain(os.environ)
        _reservation.__enter__()  # released when the session's process ends
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import sys

    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")
