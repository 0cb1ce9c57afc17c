"""Test helper: publish numbered nav_msgs/Odometry messages reliably.

    python publish_odometry.py --count N [--rate HZ] [--topic odom] [--subscribers K]

Waits until the topic has K matched subscriptions (so nothing is published
into the void), then publishes message i = 0..N-1 with header.stamp = i ms,
pose.position.x = i and frame ids "odom"/"base_link", paced at --rate
messages/s (0: as fast as possible). Prints "matched", then "published <i>"
every --report messages and "done <N>" once every message is acknowledged
(reliable QoS, keep last 1000) with the seconds the publishing took, all
flushed, so a test can wait on them.
Runs until done or SIGINT/SIGTERM.
"""
from __future__ import annotations

import argparse
import sys
import time

import rclpy
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message

from script_node import start  # test/helpers/ (sys.path[0] when run as a script)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--count", type=int, required=True)
    parser.add_argument("--rate", type=float, default=0.0)
    parser.add_argument("--topic", default="odom")
    parser.add_argument("--subscribers", type=int, default=1)
    parser.add_argument("--report", type=int, default=100)
    parser.add_argument("--timeout", type=float, default=30.0)
    parser.add_argument("--keep-all", action="store_true",
                        help="publisher history keep-all: a sample is never overwritten before every reader has it")
    args = parser.parse_args()
    node, stop = start("publish_odometry")
    if args.keep_all:
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    else:
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(Odometry, args.topic, qos)
    try:
        deadline = time.monotonic() + args.timeout
        while pub.get_subscription_count() < args.subscribers:
            if stop or time.monotonic() > deadline:
                print("no subscriber", flush=True)
                return 1
            time.sleep(0.01)
        print("matched", flush=True)
        msg = Odometry()
        msg.header.frame_id, msg.child_frame_id = "odom", "base_link"
        msg.pose.pose.orientation.w = 1.0
        payloads = []
        for i in range(args.count):
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
            msg.pose.pose.position.x = float(i)
            msg.twist.twist.linear.x = 0.001 * i
            payloads.append(serialize_message(msg))
        t0 = time.perf_counter()
        for i, data in enumerate(payloads):
            if stop:
                return 0
            if args.rate > 0:
                ahead = i / args.rate - (time.perf_counter() - t0)
                if ahead > 0.001:  # sleep rather than spin: the middleware threads need the CPU
                    time.sleep(ahead)
            pub.publish(data)
            if (i + 1) % args.report == 0:
                print(f"published {i + 1}", flush=True)
        published = time.perf_counter() - t0
        pub.wait_for_all_acked(Duration(seconds=args.timeout))
        print(f"done {args.count} {published:.6f}", flush=True)
        # Stay until told to go: a publisher that leaves at once can take the
        # last samples with it before the subscriber has taken them.
        while not stop:
            time.sleep(0.01)
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
