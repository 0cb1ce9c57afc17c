"""The parameter table in Markdown, generated from :data:`params.NODE_PARAMS`
(the table every node declares), for docs/ (docs/real_robot.md):

    python -m unicycle_control.tools.docs_tables                     # every node
    python -m unicycle_control.tools.docs_tables kinematic_controller dynamic_compensator
    python -m unicycle_control.tools.docs_tables --heading '####' robot_sim

One section per node: name, type, default, range (or the allowed values),
unit, description.
"""
from __future__ import annotations

import argparse
import math
import sys
from typing import Iterable

from .. import params as P


def _number(v: float) -> str:
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if isinstance(v, float) and v == int(v) and abs(v) < 1e15:
        return f"{v:.1f}" if abs(v) < 1e6 else f"{v:.0e}"
    return f"{v:g}"


def default_text(spec: P.ParamSpec) -> str:
    d = spec.default
    if isinstance(d, bool):
        return "true" if d else "false"
    if isinstance(d, str):
        return f"`{d}`" if d else '`""`'
    if isinstance(d, float):
        return P.yaml_value(d)
    if isinstance(d, int):
        return str(d)
    return "[" + ", ".join(f"{float(v):.6g}" for v in d) + "]"


def range_text(spec: P.ParamSpec) -> str:
    if spec.choices:
        return ", ".join(f"`{c}`" for c in spec.choices)
    if spec.type_name in ("bool", "string"):
        return ""
    lo, hi = spec.min, spec.max
    each = "each " if spec.type_name == "double[]" else ""
    if lo is None and hi is None:
        return ""
    if hi is None:
        return f"{each}{'>' if spec.min_exclusive else '>='} {_number(lo)}"
    if spec.type_name == "integer":
        return f"{int(lo)} .. {int(hi)}"
    return f"{each}{'(' if spec.min_exclusive else '['}{_number(lo)}, {_number(hi)}]"


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


def node_table(node: str) -> str:
    """The Markdown table of one node's parameters."""
    lines = ["| name | type | default | range | unit | description |", "|---|---|---|---|---|---|"]
    for spec in P.NODE_PARAMS[node]:
        lines.append("| " + " | ".join(_cell(c) for c in (
            f"`{spec.name}`", spec.type_name, default_text(spec), range_text(spec), spec.unit, spec.description)) + " |")
    return "\n".join(lines)


def render(nodes: Iterable[str] = P.NODES, heading: str = "###") -> str:
    parts = []
    for node in nodes:
        parts.append(f"{heading} `{node}`\n\n{node_table(node)}\n")
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m unicycle_control.tools.docs_tables", description=__doc__.split("\n\n")[0])
    parser.add_argument("nodes", nargs="*", help=f"nodes to list (default: all: {', '.join(P.NODES)})")
    parser.add_argument("--heading", default="###", help="Markdown heading of each node's section (default ###)")
    args = parser.parse_args(argv)
    unknown = [n for n in args.nodes if n not in P.NODE_PARAMS]
    if unknown:
        print(f"{parser.prog}: error: unknown node {unknown[0]!r} (known: {', '.join(P.NODES)})", file=sys.stderr)
        return 2
    sys.stdout.write(render(args.nodes or P.NODES, args.heading))
    return 0


if __name__ == "__main__":
    sys.exit(main())
