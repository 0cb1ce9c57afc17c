"""``unicycle-sim``: the paper's experiment offline (numpy core, no ROS).

    unicycle-sim --case 3 --json
    unicycle-sim --case 2 --saturation tanh --out out/case2
"""
from __future__ import annotations

import sys
from pathlib import Path

from ..core.simulation import SimulationDiverged, simulate
from .options import ArgumentParser, add_experiment_args, fail, load_experiment, print_summary


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="unicycle-sim", description=__doc__.split("\n\n")[0].replace("``", ""))
    add_experiment_args(parser)
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="write the time series (CSV) and the paper's figures (PNG) here")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _, exp = load_experiment(parser, args)
    try:
        result = simulate(exp)
    except SimulationDiverged as exc:
        fail(parser.prog, str(exc))
    summary = result.summary()
    if args.out:
        from ..analysis.plots import write_outputs

        try:
            written = write_outputs(result.series, Path(args.out), case=args.case, adapt_start=exp.adapt_start)
        except OSError as exc:
            fail(parser.prog, f"cannot write to {args.out}: {exc.strerror}")
        print(f"wrote {len(written)} files to {args.out}", file=sys.stderr)
    print_summary(summary, args.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
