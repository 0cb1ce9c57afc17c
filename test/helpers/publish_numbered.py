"""Test helper: publish numbered std_msgs/UInt64 messages on several topics
until stopped.

    python publish_numbered.py TOPIC [TOPIC ...] [--burst N] [--period S]

Every --period seconds, N messages go out on each topic in turn (data = the
message's number on its topic, counting from 0), reliably, keep last 10,000
(20 s at the tests' rate: a subscription stalled by the load is repaired, not
overwritten), so that several subscriptions hold queued messages at any moment. Prints
"publishing" once started, and "subscribers K" whenever the fewest
subscriptions matched by its publishers (the writer side: only then does a
subscription get the samples) changes. Runs until SIGINT/SIGTERM.
"""
from __future__ import annotations

import argparse
import sys
import time

import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt64

from script_node import start  # test/helpers/ (sys.path[0] when run as a script)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("topics", nargs="+")
    parser.add_argument("--burst", type=int, default=10)
    parser.add_argument("--period", type=float, default=0.01)
    args = parser.parse_args()
    node, stop = start("publish_numbered")
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10_000, reliability=ReliabilityPolicy.RELIABLE)
    pubs = [node.create_publisher(UInt64, t, qos) for t in args.topics]
    print("publishing", flush=True)
    n = 0
    msg = UInt64()
    next_burst = time.monotonic()
    matched = -1
    try:
        while not stop:
            count = min(pub.get_subscription_count() for pub in pubs)
            if count != matched:
                matched = count
                print(f"subscribers {count}", flush=True)
            for _ in range(args.burst):
                msg.data = n
                for pub in pubs:
                    pub.publish(msg)
                n += 1
            next_burst += args.period
            time.sleep(max(0.0, next_burst - time.monotonic()))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
