"""``unicycle-sim``: the paper's experiment offline (numpy core, no ROS).

    unicycle-sim --case 3 --json
    unicycle-sim --case 2 --saturation tanh --out out/case2
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from . import params as P
from .cli import ArgumentParser, add_experiment_args, experiment_params, fail
from .core.simulation import Experiment, simulate


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="unicycle-sim", description=__doc__.split("\n\n")[0])
    add_experiment_args(parser)
    parser.add_argument("--out", metavar="DIR", default=None,
                        help="write the time series (CSV) and the paper's figures (PNG) here")
    return parser


def print_table(summary: dict, file=sys.stdout) -> None:
    print(f"Case {summary['case']}, saturation {summary['saturation']}, "
          f"{'noise' if summary['noise'] else 'no noise'}, {summary['duration']:g} s", file=file)
    for key in ("iae", "ise", "itae", "itse", "energy", "iae_before_adaptation", "iae_after_adaptation"):
        print(f"  {key:24s} {summary[key]:12.6f}", file=file)
    print("  theta_hat_final          " + ", ".join(f"{v:.5f}" for v in summary["theta_hat_final"]), file=file)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        params = experiment_params(args)
        exp = Experiment.from_params(args.case, params)
    except (P.ParamError, ValueError) as exc:
        fail(parser.prog, str(exc))
    result = simulate(exp)
    summary = result.summary()
    if args.out:
        from .analysis.plots import write_outputs

        try:
            written = write_outputs(result.series, Path(args.out), case=args.case, adapt_start=exp.adapt_start)
        except OSError as exc:
            fail(parser.prog, f"cannot write to {args.out}: {exc.strerror}")
        print(f"wrote {len(written)} files to {args.out}", file=sys.stderr)
    if args.json:
        print(json.dumps(summary))
    else:
        print_table(summary)
    return 0


if __name__ == "__main__":
    sys.exit(main())
