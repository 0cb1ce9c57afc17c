"""The package's optional parts (the extras of setup.py) and the one way the
code imports them.

The required dependencies are what the nodes and the offline simulation
import (numpy, scipy, toppra, PyYAML, mcap, rosbags). The physics plant, the
figures and the tuning tools need more; each module of an extra is imported
only where it is used, through :func:`require`, so that a command or a node
that needs a missing one says which in one line and exits with status 2:

    unicycle-sim: error: the physics plant needs the [physics] extra (No module named 'mujoco'): pip install 'mujoco>=3.1,<5'
"""
from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path
from types import ModuleType

#: Top-level module -> (the extra of setup.py that installs it, what needs it).
EXTRAS = {
    "mujoco": ("physics", "the physics plant"),
    "matplotlib": ("analysis", "the figures"),
    "optuna": ("tune", "the gain search"),
    "cmaes": ("tune", "the CMA-ES sampler"),
    "distributed": ("tune", "the Dask cluster"),
    "dask": ("tune", "the Dask cluster"),
    "foxglove": ("view", "the live view (Foxglove WebSocket server)"),
}


class MissingExtra(SystemExit):
    """A module of an extra cannot be imported (exit status 2; the one-line
    message, :attr:`message`, is already on stderr)."""

    def __init__(self, message: str) -> None:
        super().__init__(2)
        self.message = message


def require(module: str) -> ModuleType:
    """``importlib.import_module(module)``, a module of one of the EXTRAS.

    If it cannot be imported, print one line naming the extra and what to
    install (the extra's requirements as this package's metadata states
    them) on stderr and raise :class:`MissingExtra` (exit status 2)."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        extra, purpose = EXTRAS[module.partition(".")[0]]
        message = f"{_prog()}: error: {purpose} needs the [{extra}] extra ({exc}): pip install {_install(extra, module)}"
        print(message, file=sys.stderr, flush=True)
        raise MissingExtra(message) from None


def _prog() -> str:
    """The command's name: the console script, or the module file's stem."""
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] not in ("", "-c", "-m") else ""
    return name.removesuffix(".py") or "unicycle_control"


def _install(extra: str, module: str) -> str:
    """What to install for ``extra``: its requirements of the package's
    metadata, quoted for a shell (the module's name when that is not found)."""
    from importlib import metadata  # here, not at the top: its imports would slow every command's start

    try:
        requires = metadata.requires("unicycle_control") or []
    except metadata.PackageNotFoundError:
        requires = []
    pattern = re.compile(rf"""extra\s*==\s*["']{re.escape(extra)}["']""")
    specs = [r.split(";")[0].strip().replace(" ", "") for r in requires if pattern.search(r)]
    return " ".join(f"'{s}'" for s in specs) or module.partition(".")[0]


def pyplot():
    """matplotlib.pyplot with the Agg backend (files only, no display)."""
    matplotlib = require("matplotlib")
    matplotlib.use("Agg")
    return require("matplotlib.pyplot")
