"""``unicycle-bag``: maintenance of recorded bags.

    unicycle-bag reindex bags/20250101-120000     # rebuild a bag cut short (crash, full disk)

``reindex`` rebuilds the MCAP index and summary and ``metadata.yaml`` from
what the bag's MCAP file holds, up to the first record that is cut off or
damaged (see :mod:`unicycle_control.analysis.bagfile`), in the spirit of
``ros2 bag reindex``.
"""
from __future__ import annotations

import sys
from pathlib import Path

from .options import ArgumentParser, fail

PROG = "unicycle-bag"


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog=PROG, description="Maintenance of recorded bags (rosbag2 directories with one MCAP).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    reindex = sub.add_parser("reindex", help="rebuild the MCAP summary and metadata.yaml of a bag cut short")
    reindex.add_argument("bags", nargs="+", metavar="BAG", help="rosbag2 directory (or .mcap file)")
    return parser


def main(argv: list[str] | None = None) -> int:
    from ..analysis.bagfile import ReindexError, reindex

    args = build_parser().parse_args(argv)
    for bag in args.bags:
        try:
            directory, kept, found = reindex(Path(bag))
        except ReindexError as exc:
            fail(PROG, str(exc))
        topics = len({c.topic for c in found.channels.values()})
        tail = "" if found.complete else f"; the file was cut short ({found.problem or 'no footer'}): the rest is lost"
        print(f"{PROG}: rebuilt {directory}: {kept} messages on {topics} topics{tail}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
