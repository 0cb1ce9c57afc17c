"""Shared fixtures: DDS isolation for every test process and its children.

Each test session takes its own ROS_DOMAIN_ID (unless the user set one) and
keeps discovery on localhost, so concurrent runs on one machine never see
each other's topics."""
from __future__ import annotations

import os
import random

import pytest

if "ROS_DOMAIN_ID" not in os.environ:
    # 1..101 keeps the DDS ports in range for the default participant counts.
    os.environ["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 101))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    import sys

    if "matplotlib.pyplot" in sys.modules:
        sys.modules["matplotlib.pyplot"].close("all")
