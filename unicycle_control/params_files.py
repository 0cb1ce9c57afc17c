"""Parameters files: reading a ROS 2 parameters YAML (one line for every
kind of bad file), validating it against the table of
:mod:`unicycle_control.params`, reading old names with their old meaning,
and writing one back. :mod:`unicycle_control.params` re-exports what is here,
so callers write ``params.load_params_file``."""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any, Mapping

from .core.compensator import DEFAULT_THETA_HAT0
from .params import NODE_PARAMS, NODES, ROS_BUILTIN, ParamError, _p, defaults, validate


def load_yaml(text):
    """``yaml.safe_load`` through libyaml's parser where PyYAML has it (the
    same values; about ten times faster: each node reads its parameters file
    at start-up)."""
    import yaml

    return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def read_params_yaml(path: str | Path) -> dict:
    """The sections of a ROS 2 parameters YAML as written (``{node:
    {ros__parameters: ...}}``; {} for an empty file), not validated. Raises
    ParamError with a one-line message when the file is missing or
    unreadable, not YAML, or not a mapping."""
    import yaml

    from .inputs import InputFileError, read_text

    try:
        text = read_text(path, "parameters file")
    except InputFileError as exc:
        raise ParamError(str(exc)) from None
    try:
        data = load_yaml(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise ParamError(f"parameters file {path} is not valid YAML{where}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ParamError(f"parameters file {path} must map node names to {{ros__parameters: ...}}")
    return data


#: Old names that files may still hold and no node reads, per node: name ->
#: what to write instead. :func:`load_params_file` reads each with its old
#: meaning (and says so); a node refuses it, saying this.
LEGACY: Mapping[str, Mapping[str, str]] = {
    "reference_trajectory": {
        "excitation_center": "write offset instead (the excitation's figure eight is centred on offset; "
                             "with excitation_center it was centred on offset + excitation_center)",
    },
}
_EXCITATION_CENTER = _p("excitation_center", [0.0, 0.0], "Old: centre of the excitation, now in offset.", "m", length=2)
_NOTED: set[tuple[str, str]] = set()  # (file, name) of the old names noted (once each in the process)


def _recorded_theta_source(values: Mapping[str, Any]) -> str:
    """dynamic_compensator's theta_source for a recorded params set without
    it: such a run's compensator compensated from its theta_hat0 whenever
    ``compensate`` was true, so it reads as 'paper' (theta_hat0 is the
    paper's start) or 'identified' (any other theta_hat0), either of which
    compensates as that run did."""
    paper = all(math.isclose(v, d, rel_tol=1e-12, abs_tol=0.0) for v, d in zip(values["theta_hat0"], DEFAULT_THETA_HAT0))
    return "paper" if paper else "identified"


#: Parameters whose default is not what a run recorded without them did, per
#: node: name -> the value, from the node's other values, that reads such a
#: recorded params set (a bag's params.yaml, every node's every parameter)
#: as its run behaved. :func:`load_params_file` with ``recorded=True``
#: applies it where the file does not set the name (and says so); a
#: parameters file given to a node or a tool gets the default.
RECORDED_WITHOUT: Mapping[str, Mapping[str, Any]] = {
    "dynamic_compensator": {"theta_source": _recorded_theta_source},
}


def _note_once(path: Path, name: str, text: str) -> None:
    if (str(path), name) not in _NOTED:
        _NOTED.add((str(path), name))
        print(f"note: parameters file {path}: {text}", file=sys.stderr)


def _fold_legacy(path: Path, node: str, values: dict[str, Any], legacy: Mapping[str, Any]) -> None:
    """Fold the old names ``legacy`` ({name: value}, of ``node``'s section of
    ``path``) into the node's ``values`` (changed in place) with their old
    meaning, and say so once per file on stderr. The one old name,
    reference_trajectory.excitation_center c: the excitation was
    offset + c + p(phi), now offset + p(phi), so offset += c; the other
    trajectories never read c."""
    try:
        (cx, cy) = _EXCITATION_CENTER.check(legacy["excitation_center"])
    except ParamError as exc:
        raise ParamError(f"parameters file {path}: {node}: {exc}") from None
    if values["trajectory"] == "excitation":
        values["offset"] = [values["offset"][0] + cx, values["offset"][1] + cy]
        meaning = f"read as offset: {yaml_value(values['offset'])}"
    else:
        meaning = f"ignored (trajectory {values['trajectory']} never read it)"
    _note_once(path, f"{node}.excitation_center",
               f"{node}.excitation_center is an old name, {meaning}; {LEGACY[node]['excitation_center']}")


def _fold_recorded(path: Path, node: str, values: dict[str, Any], given: set[str]) -> None:
    """Set the names of :data:`RECORDED_WITHOUT` that the recorded file
    ``path`` does not set (``given``: the names it sets for ``node``) in the
    node's ``values`` (changed in place) as its run behaved, and say so once
    per file."""
    for name, recorded in RECORDED_WITHOUT.get(node, {}).items():
        if name not in given:
            values[name] = recorded(values)
            _note_once(path, f"{node}.{name}",
                       f"{node} has no {name}, a params set recorded without it: read as {name}: "
                       f"{yaml_value(values[name])}, as its run behaved")


def load_params_file(path: str | Path, nodes: tuple[str, ...] = NODES, *,
                     recorded: bool = False) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameters YAML into ``{node: {name: value}}``, merged over
    the defaults and validated. ``/**`` blocks apply to every node that has
    the parameter; an old name of :data:`LEGACY` is read with its old meaning
    (:func:`_fold_legacy`). ``recorded``: the file is a run's record (a bag's
    params.yaml), and a name of :data:`RECORDED_WITHOUT` it does not set is
    read as that run behaved (:func:`_fold_recorded`). Raises ParamError with
    a one-line message on any problem."""
    path = Path(path)
    data = read_params_yaml(path)
    merged = {node: defaults(node) for node in nodes}
    wildcard: dict[str, Any] = {}
    for key, block in data.items():
        name = str(key).lstrip("/")
        if not isinstance(block, dict) or set(block) != {"ros__parameters"} or not isinstance(block["ros__parameters"], dict):
            raise ParamError(f"parameters file {path}: section {key!r} must hold exactly one mapping 'ros__parameters'")
        values = block["ros__parameters"]
        if name in ("**", "*"):
            wildcard.update(values)
            continue
        if name not in merged:
            raise ParamError(f"parameters file {path}: unknown node {key!r} (known: {', '.join(nodes)})")
    for node in nodes:
        table = {s.name for s in NODE_PARAMS[node]}
        merged[node].update(validate(node, {k: v for k, v in wildcard.items() if k in table}))
    unknown_wild = [k for k in wildcard if k not in ROS_BUILTIN and not any(k in {s.name for s in NODE_PARAMS[n]} for n in nodes)]
    if unknown_wild:
        raise ParamError(f"parameters file {path}: unknown parameter {unknown_wild[0]!r} under '/**'")
    for key, block in data.items():
        name = str(key).lstrip("/")
        if name in ("**", "*"):
            continue
        values = dict(block["ros__parameters"])
        legacy = {k: values.pop(k) for k in LEGACY.get(name, ()) if k in values}
        try:
            merged[name].update(validate(name, values))
        except ParamError as exc:
            raise ParamError(f"parameters file {path}: {exc}") from None
        if legacy:
            _fold_legacy(path, name, merged[name], legacy)
    if recorded:
        for node in nodes:
            given = set(wildcard)
            for key, block in data.items():
                if str(key).lstrip("/") == node:
                    given |= set(block["ros__parameters"])
            _fold_recorded(path, node, merged[node], given)
    return merged


def yaml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if not math.isfinite(v):
            return ".nan" if math.isnan(v) else (".inf" if v > 0 else "-.inf")
        text = repr(v)
        mantissa, _, exponent = text.partition("e")
        if "." not in mantissa:
            mantissa += ".0"
        return f"{mantissa}e{exponent}" if exponent else mantissa
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return v if v and v.replace("_", "").isalnum() and v not in ("true", "false", "null") else repr(v)
    return "[" + ", ".join(yaml_value(float(x)) for x in v) + "]"


def render_params_yaml(params: Mapping[str, Mapping[str, Any]], header: str = "") -> str:
    """A ROS 2 parameters YAML with every parameter of every node given,
    floats always written as floats (``[1.0, 2.0]``, never ``[1, 2]``)."""
    lines = [f"# {line}" if line else "#" for line in header.splitlines()]
    for node, values in params.items():
        lines.append(f"{node}:")
        lines.append("  ros__parameters:")
        for s in NODE_PARAMS[node]:
            if s.name in values:
                lines.append(f"    {s.name}: {yaml_value(values[s.name])}")
        for name in ROS_BUILTIN:
            if name in values:
                lines.append(f"    {name}: {yaml_value(values[name])}")
    return "\n".join(lines) + "\n"
