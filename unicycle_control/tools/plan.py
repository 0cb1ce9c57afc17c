"""The runs of a sweep: ``--seeds`` and ``--set`` parsed into a list of runs.

Syntax of ``--set NODE.PARAM<op>SPEC`` (``<op>`` is ``=`` to set the value,
``*=`` to multiply the base value, element-wise for arrays)::

    kinematic_controller.kx=0.3          one value for every run (a YAML value: 0.3, true, tanh, [1, 2])
    kinematic_controller.kx=0.1,0.2,0.4  grid axis: each listed value
    kinematic_controller.kx=0.05:0.8:5   grid axis: 5 values evenly spaced from 0.05 to 0.8 (both included)
    kinematic_controller.kx=0.05:0.8:5:log   the same, geometrically spaced
    kinematic_controller.kx=uniform:0.05:0.8     random: one uniform draw per sample (--samples N)
    kinematic_controller.kx=loguniform:0.05:0.8  random: log-uniform
    robot_sim.theta[0]=0.2:0.3:3         element i of an array parameter
    robot_sim.theta*=uniform:0.7:1.3     every element times its own draw (Monte Carlo over robots)
    *.saturation=tanh,sinatan            NODE '*': every node that has the parameter

The runs are the Cartesian product of the grid axes (in the order given),
times ``--samples`` random draws (one generator seeded with
``--sample-seed``, the same draws at every grid point), times the seeds
``--seeds A:B`` (A, A+1, ..., B-1; or one seed ``N``). Every value is checked
against the parameter table (params.py) before anything runs.
"""
from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from .. import params as P

_TARGET = re.compile(r"^(?P<node>[A-Za-z_*][A-Za-z0-9_]*)\.(?P<name>[A-Za-z_][A-Za-z0-9_]*)(\[(?P<index>\d+)\])?(?P<op>\*?=)(?P<spec>.*)$")
_NUMBER = r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?"
_GRID = re.compile(rf"^(?P<a>{_NUMBER}):(?P<b>{_NUMBER}):(?P<n>\d+)(?P<log>:log)?$")
_RANDOM = re.compile(rf"^(?P<kind>uniform|loguniform):(?P<a>{_NUMBER}):(?P<b>{_NUMBER})$")

Params = dict[str, dict[str, Any]]


def parse_seeds(text: str) -> list[int]:
    """``A:B`` -> [A, ..., B-1]; ``N`` -> [N]. Raises ParamError."""
    parts = text.split(":")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        raise P.ParamError(f"--seeds must be A:B or N (integers), got {text!r}") from None
    if len(values) == 1:
        values.append(values[0] + 1)
    if len(values) != 2 or values[0] < 0 or values[1] <= values[0]:
        raise P.ParamError(f"--seeds A:B needs 0 <= A < B (seeds A..B-1), got {text!r}")
    return list(range(values[0], values[1]))


@dataclass(frozen=True)
class Target:
    """What one ``--set`` changes: a parameter (or one element of it) of some nodes."""

    nodes: tuple[str, ...]
    name: str
    index: int | None
    scale: bool  # '*=': multiply the base value

    @property
    def label(self) -> str:
        node = self.nodes[0] if len(self.nodes) == 1 else "*"
        return f"{node}.{self.name}" + (f"[{self.index}]" if self.index is not None else "") + ("*" if self.scale else "")


@dataclass(frozen=True)
class Axis:
    """One ``--set``: its target and its values (grid) or its distribution (random)."""

    target: Target
    values: tuple[Any, ...] = ()  # grid or fixed (one value)
    random: tuple[str, float, float] | None = None  # (uniform|loguniform, a, b)


def _yaml_value(text: str) -> Any:
    import yaml

    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        raise P.ParamError(f"cannot read the value {text!r}") from None


def parse_set(text: str) -> Axis:
    """One ``--set`` argument (module docstring) -> :class:`Axis`. Raises ParamError."""
    m = _TARGET.match(text.strip())
    if not m:
        raise P.ParamError(f"--set needs NODE.PARAM=VALUE (or NODE.PARAM*=FACTOR), got {text!r}")
    node, name, index, spec = m["node"], m["name"], m["index"], m["spec"].strip()
    nodes = tuple(n for n in P.NODES if any(s.name == name for s in P.NODE_PARAMS[n])) if node == "*" else (node,)
    if node != "*" and node not in P.NODE_PARAMS:
        raise P.ParamError(f"--set {text}: unknown node {node!r} (known: {', '.join(P.NODES)})")
    if not nodes or not all(any(s.name == name for s in P.NODE_PARAMS[n]) for n in nodes):
        raise P.ParamError(f"--set {text}: unknown parameter {name!r} for node {node!r}")
    kind = P.spec(nodes[0], name).type_name
    if index is not None and kind != "double[]":
        raise P.ParamError(f"--set {text}: {name!r} is not an array, it takes no [index]")
    if index is not None and int(index) >= (P.spec(nodes[0], name).length or 0):
        raise P.ParamError(f"--set {text}: index {index} out of range for {name!r}")
    scale = m["op"] == "*="
    if scale and kind not in ("double", "double[]"):
        raise P.ParamError(f"--set {text}: '*=' needs a floating-point parameter, {name!r} is {kind}")
    target = Target(nodes, name, None if index is None else int(index), scale)
    if not spec:
        raise P.ParamError(f"--set {text}: no value")
    if (r := _RANDOM.match(spec)):
        a, b = float(r["a"]), float(r["b"])
        if not a < b or (r["kind"] == "loguniform" and a <= 0.0):
            raise P.ParamError(f"--set {text}: {r['kind']}:A:B needs A < B{' and A > 0' if r['kind'] == 'loguniform' else ''}")
        return Axis(target, random=(r["kind"], a, b))
    if (g := _GRID.match(spec)):
        a, b, n = float(g["a"]), float(g["b"]), int(g["n"])
        if n < 1:
            raise P.ParamError(f"--set {text}: A:B:N needs N >= 1")
        if g["log"] and (a <= 0.0 or b <= 0.0):
            raise P.ParamError(f"--set {text}: A:B:N:log needs positive A and B")
        values = np.geomspace(a, b, n) if g["log"] else np.linspace(a, b, n)
        return Axis(target, values=tuple(float(v) for v in values))
    if spec.startswith("[") or "," not in spec:
        return Axis(target, values=(_yaml_value(spec),))
    return Axis(target, values=tuple(_yaml_value(part) for part in spec.split(",")))


def _apply(params: Params, target: Target, value: Any) -> None:
    """Set ``value`` at ``target`` in ``params`` (in place), checked by the table."""
    for node in target.nodes:
        spec = P.spec(node, target.name)
        current = params[node][target.name]
        if target.index is not None:
            new = list(current)
            new[target.index] = new[target.index] * value if target.scale else value
        elif target.scale:
            factors = np.broadcast_to(np.asarray(value, dtype=float), np.shape(current))
            new = (np.asarray(current, dtype=float) * factors).tolist() if isinstance(current, list) else current * float(value)
        else:
            new = value
        if spec.type_name == "integer" and isinstance(new, float) and new.is_integer():
            new = int(new)
        try:
            params[node][target.name] = spec.check(new)
        except P.ParamError as exc:
            raise P.ParamError(f"--set {target.label}: {exc}") from None


@dataclass(frozen=True)
class Run:
    """One run of a sweep: the parameters of its point and its noise seed.

    ``params`` is shared by the runs of one point (do not change it); the
    run's own parameters are :meth:`full_params` (``noise_seed`` = ``seed``).
    """

    params: Params
    seed: int
    values: tuple[tuple[str, Any], ...]  # what --set chose, (label, value), for the report
    point: int = 0  # index of (grid point, sample): runs of one point differ only in the seed

    def full_params(self) -> Params:
        out = {node: dict(values) for node, values in self.params.items()}
        out["robot_sim"]["noise_seed"] = self.seed
        return out


def expand(base: Params, axes: Sequence[Axis], seeds: Sequence[int], *, samples: int = 1, sample_seed: int = 0) -> list[Run]:
    """The runs of the module docstring, in order: grid point, sample, seed.

    ``samples`` counts only when some axis is random. Raises ParamError on a
    value the parameter table refuses or on the same target set twice.
    """
    labels = [axis.target.label for axis in axes]
    if len(set(labels)) != len(labels):
        raise P.ParamError(f"--set given twice for {next(x for x in labels if labels.count(x) > 1)}")
    if samples < 1:
        raise P.ParamError(f"--samples must be >= 1, got {samples}")
    grid = [axis for axis in axes if axis.random is None]
    rand = [axis for axis in axes if axis.random is not None]
    draws = _draws(base, rand, samples if rand else 1, sample_seed)
    runs: list[Run] = []
    points = itertools.product(itertools.product(*(axis.values for axis in grid)), draws)
    for index, (point, sample) in enumerate(points):
        params = {node: dict(values) for node, values in base.items()}
        chosen = []
        for axis, value in itertools.chain(zip(grid, point), zip(rand, sample)):
            _apply(params, axis.target, value)
            chosen.append((axis.target.label, value))
        values = tuple(chosen)
        runs.extend(Run(params, int(seed), values, index) for seed in seeds)
    return runs


def _draws(base: Params, axes: Sequence[Axis], samples: int, seed: int) -> list[tuple[Any, ...]]:
    """``samples`` tuples of one draw per random axis (arrays: one per element)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(samples):
        row = []
        for axis in axes:
            kind, a, b = axis.random
            t = axis.target
            current = base[t.nodes[0]][t.name]
            size = len(current) if isinstance(current, list) and t.index is None else None
            if kind == "uniform":
                value = rng.uniform(a, b, size)
            else:
                value = np.exp(rng.uniform(math.log(a), math.log(b), size))
            row.append(value.tolist() if size is not None else float(value))
        out.append(tuple(row))
    return out


def describe(values: Mapping[str, Any] | Sequence[tuple[str, Any]]) -> str:
    """``kx=0.2, theta*=[1.08, 0.862, ...]`` for a table row (4 significant digits)."""
    items = values.items() if isinstance(values, Mapping) else values

    def text(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}"
        if isinstance(v, list):
            return "[" + ", ".join(text(x) for x in v) + "]"
        return str(v)

    return ", ".join(f"{k}={text(v)}" for k, v in items)
