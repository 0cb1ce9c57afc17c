"""A probe node run as its own process (e.g. inside a network namespace):
subscribes ``cmd_vel`` (geometry_msgs/TwistStamped) and ``odom``, and exits
0 as soon as it has seen ``--count`` non-zero commands, printing one JSON
line with what it saw; exits 1 after ``--timeout`` s.

    python test/helpers/cmd_probe.py --count 20 --timeout 60
"""
from __future__ import annotations

import argparse
import json
import sys
import time


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--timeout", type=float, default=60.0)
    args = parser.parse_args()

    import rclpy
    from geometry_msgs.msg import TwistStamped
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node("cmd_probe")
    seen = {"commands": 0, "nonzero": 0, "odom": 0, "frames": []}

    def on_cmd(msg):
        seen["commands"] += 1
        if (msg.twist.linear.x, msg.twist.angular.z) != (0.0, 0.0):
            seen["nonzero"] += 1
        if msg.header.frame_id not in seen["frames"]:
            seen["frames"].append(msg.header.frame_id)

    def on_odom(msg):
        seen["odom"] += 1

    qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(TwistStamped, "cmd_vel", on_cmd, qos)
    node.create_subscription(Odometry, "odom", on_odom, qos)
    deadline = time.monotonic() + args.timeout
    status = 1
    try:
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
            if seen["nonzero"] >= args.count:
                status = 0
                break
    except KeyboardInterrupt:
        pass
    finally:
        print(json.dumps(seen), flush=True)
        node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == "__main__":
    sys.exit(main())
