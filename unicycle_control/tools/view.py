"""``unicycle-view``: serve the topics of a running graph live over the
Foxglove WebSocket protocol (the ``foxglove_server`` node, the [view]
extra), for the Foxglove app to connect to; run it beside ``unicycle-run
--view --realtime`` (the same ROS_DOMAIN_ID), ``tracking.launch.py`` or a
robot. ``unicycle-run --foxglove`` starts the same node inside a run.

    unicycle-view                      # ws://127.0.0.1:8765
    unicycle-view --port 0 --wait-for-client
"""
from __future__ import annotations

import argparse
import sys

from .. import params as P


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="unicycle-view", description=__doc__.split("\n\n")[0].replace("``", ""))
    defaults = P.defaults("foxglove_server")
    parser.add_argument("--host", default=defaults["host"], help="address to listen on (default %(default)s)")
    parser.add_argument("--port", type=int, default=defaults["port"], help="port (default %(default)s; 0: a free one)")
    parser.add_argument("--topics", default=None, metavar="LIST",
                        help="name:type entries to serve (default: the view's topics and the run's)")
    parser.add_argument("--wait-for-client", action="store_true",
                        help="subscribe the topics once a client has subscribed every channel")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    ros = ["-p", f"host:={args.host}", "-p", f"port:={args.port}",
           "-p", f"wait_for_client:={'true' if args.wait_for_client else 'false'}"]
    if args.topics:
        ros += ["-p", f"topics:={args.topics}"]
    from ..nodes.foxglove_server import main as node_main

    sys.argv = ["unicycle-view", "--ros-args", *ros]
    return node_main(sys.argv)


if __name__ == "__main__":
    raise SystemExit(main())
