"""``unicycle-analyze``: the indexes and figures of recorded runs (bags).

    unicycle-analyze bags/20250101-120000 --json
    unicycle-analyze bags/tanh bags/sinatan --plots out/compare
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Sequence

from ..core.metrics import INDEX_KEYS
from .options import ArgumentParser, fail, print_summary
from .progress import each

PROG = "unicycle-analyze"
_ROMAN = {1: "I", 2: "II", 3: "III"}


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog=PROG,
        description="Indexes (the keys of unicycle-sim --json) and the paper's figures from recorded runs. "
                    "Parameters come from params.yaml next to each bag (written by unicycle-run); "
                    "options given here override it.")
    parser.add_argument("bags", nargs="+", metavar="BAG",
                        help="rosbag2 directory (or .mcap file); several: one comparison table and overlay plots")
    parser.add_argument("--json", action="store_true",
                        help="print JSON on stdout: one object for one bag, a list of objects for several")
    parser.add_argument("--plots", metavar="DIR", default=None,
                        help="write the figures (and series.csv) here; for several bags one folder per bag plus "
                             "the overlays")
    parser.add_argument("--window", nargs=2, type=float, metavar=("START", "END"), default=None,
                        help="only the steps with START <= t < END [s]")
    parser.add_argument("--a", type=float, default=None, metavar="A",
                        help="offset of point h ahead of base_link [m] (default: robot_sim.a of params.yaml, else 0.2)")
    parser.add_argument("--adapt-start", type=float, default=None, metavar="T",
                        help="time adaptation starts [s], splits iae_before/after_adaptation "
                             "(default: dynamic_compensator.adapt_start of params.yaml, else 100)")
    return parser


def _check_args(parser: ArgumentParser, args: argparse.Namespace) -> None:
    if args.window is not None:
        lo, hi = args.window
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            parser.error(f"--window needs START < END, got {lo:g} {hi:g}")
    if args.a is not None and not (args.a > 0.0 and math.isfinite(args.a)):
        parser.error(f"--a must be a positive number of metres, got {args.a:g}")
    if args.adapt_start is not None and not (args.adapt_start >= 0.0 and math.isfinite(args.adapt_start)):
        parser.error(f"--adapt-start must be a non-negative number of seconds, got {args.adapt_start:g}")


def _labels(runs) -> list[str]:
    """Bag names, made unique (two runs called the same get their parent folder)."""
    labels = [r.label for r in runs]
    for i, label in enumerate(labels):
        if labels.count(label) > 1:
            labels[i] = f"{runs[i].path.resolve().parent.name}/{label}"
    seen: dict[str, int] = {}
    out = []
    for label in labels:
        seen[label] = seen.get(label, 0) + 1
        out.append(label if seen[label] == 1 else f"{label}#{seen[label]}")
    return out


def _title(run, label: str) -> str:
    s = run.summary
    parts = [label]
    if s.get("case"):
        parts.append(f"Case {_ROMAN.get(s['case'], s['case'])}")
    if s.get("saturation"):
        parts.append(s["saturation"])
    return ", ".join(parts)


def markdown_table(summaries: Sequence[dict[str, Any]], labels: Sequence[str]) -> str:
    """The comparison table of several runs."""
    head = ["bag", "case", "saturation", "noise", "steps", *INDEX_KEYS]
    lines = ["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
    for label, s in zip(labels, summaries):
        cells = [label, str(s.get("case") or "?"), str(s.get("saturation") or "?"),
                 {True: "yes", False: "no"}.get(s.get("noise"), "?"), str(s["steps"])]
        cells += [f"{s[k]:.6g}" for k in INDEX_KEYS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _check_args(parser, args)
    from ..analysis.bag import BagError, analyze

    runs = []
    for bag in each(args.bags, "analysing bag", prog=PROG, enabled=not args.json):
        try:
            run = analyze(bag, a=args.a, adapt_start=args.adapt_start,
                          window=tuple(args.window) if args.window else None)
        except BagError as exc:
            fail(PROG, str(exc))
        for note in run.notes:
            print(f"{PROG}: {run.label}: {note}", file=sys.stderr)
        runs.append(run)
    labels = _labels(runs)
    if args.plots:
        written = _plots(runs, labels, Path(args.plots))
        print(f"{PROG}: wrote {len(written)} files to {args.plots}", file=sys.stderr)
    summaries = [r.summary for r in runs]
    if args.json:
        print(json.dumps(summaries[0] if len(runs) == 1 else summaries))
    elif len(runs) == 1:
        print_summary(summaries[0])
    else:
        print(markdown_table(summaries, labels))
    return 0


def _plots(runs, labels: list[str], out: Path) -> list[Path]:
    from ..analysis.plots import plot_overlay, plot_run, write_csv

    written: list[Path] = []
    try:
        for run, label in zip(runs, labels):
            where = out if len(runs) == 1 else out / label.replace("/", "_")
            where.mkdir(parents=True, exist_ok=True)
            written.append(write_csv(run.series, where / "series.csv"))
            written += plot_run(run.series, where, title=_title(run, label), adapt_start=run.adapt_start,
                                with_theta="theta_hat" in run.series)
        if len(runs) > 1:
            written += plot_overlay(list(zip(labels, (r.series for r in runs))), out)
    except OSError as exc:
        fail(PROG, f"cannot write to {out}: {exc.strerror or exc}")
    return written


if __name__ == "__main__":
    sys.exit(main())
