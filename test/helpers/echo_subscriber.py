"""Test helper: subscribe topics raw and log every message to a file.

    python echo_subscriber.py OUT TOPIC:TYPE [TOPIC:TYPE ...]

Writes one line per message to OUT: ``<topic> <receive time [s]> <payload
hex>``, flushed per message; the receive time is the middleware's (rmw
``received_timestamp``, the system clock, as ``time.time()``): when the sample
arrived, however late this process takes it; prints "subscribed" once the
subscriptions exist. Runs until SIGINT/SIGTERM.
"""
from __future__ import annotations

import importlib
import sys

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from script_node import start  # test/helpers/ (sys.path[0] when run as a script)


def main() -> int:
    out_path, specs = sys.argv[1], sys.argv[2:]
    node, stop = start("echo_subscriber")
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    out = open(out_path, "w")

    def callback(topic):
        def on_message(data: bytes, info) -> None:
            out.write(f"{topic} {info['received_timestamp'] / 1e9:.6f} {data.hex()}\n")
            out.flush()
        return on_message

    for spec in specs:
        topic, msgtype = spec.split(":")
        pkg, _, name = msgtype.split("/")
        cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
        node.create_subscription(cls, topic, callback(topic), qos, raw=True)
    print("subscribed", flush=True)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop:
            executor.spin_once(timeout_sec=0.05)
    finally:
        out.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
