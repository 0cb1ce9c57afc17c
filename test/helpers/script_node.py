"""The start every helper script shares: rclpy without its signal handlers,
one node, and a stop flag set by SIGINT/SIGTERM (the script's loop ends
when the flag is set, then it cleans up itself)."""
from __future__ import annotations

import signal

import rclpy
from rclpy.signals import SignalHandlerOptions


def start(name: str):
    """(node ``name``, stop): ``stop`` is a list that gets an entry on SIGINT or SIGTERM."""
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.append(1))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    return rclpy.create_node(name), stop
