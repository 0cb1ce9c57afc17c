"""How long a node that has just joined takes to find a participant that was
already there: the evidence for middleware.FOREIGN_SETTLE, the time a lockstep
run's monitor is given before its last search for foreign publishers.

A "foreign" process (Fast DDS's defaults, no profile, the LOCALHOST range: a user's own node) is
started with a publisher on /reference and left alone for --age seconds, past
its initial announcements, so it announces itself only every 3 s. Then, --repeat
times, each after another --age seconds of quiet, a fresh process with the package's middleware settings (as unicycle-run's
monitor has them) creates its node and polls the graph until it sees that publisher.
Prints each time from the node's creation, the median and the maximum.

    .venv/bin/python bench/bench_discovery.py [--repeat 10] [--age 6]
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

FOREIGN = """
import time, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("foreign_publisher")
node.create_publisher(String, "reference", 10)
print("up", flush=True)
while rclpy.ok():  # until SIGTERM (rclpy's signal handler shuts the context down)
    time.sleep(0.05)
"""

PROBE = """
import time, rclpy
rclpy.init()
node = rclpy.create_node("probe")
t0 = time.monotonic()
while not node.get_publishers_info_by_topic("/reference"):
    if time.monotonic() - t0 > 30:
        print("nan", flush=True)
        raise SystemExit
    time.sleep(0.002)
print(time.monotonic() - t0, flush=True)
"""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=10)
    parser.add_argument("--age", type=float, default=6.0, help="[s] quiet before each probe")
    args = parser.parse_args()
    from unicycle_control.nodes.middleware import FOREIGN_SETTLE, middleware_environment
    from unicycle_control.tools.isolation import reserved_domain

    env = os.environ.copy()
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    foreign_env = {k: v for k, v in env.items() if k != "FASTRTPS_DEFAULT_PROFILES_FILE"}
    times = []
    with reserved_domain(env):
        foreign_env["ROS_DOMAIN_ID"] = env["ROS_DOMAIN_ID"]
        foreign = subprocess.Popen([sys.executable, "-c", FOREIGN], env=foreign_env, stdout=subprocess.PIPE, text=True)
        try:
            foreign.stdout.readline()
            probe_env = middleware_environment({k: v for k, v in foreign_env.items()
                                                if k != "ROS_AUTOMATIC_DISCOVERY_RANGE"})
            for i in range(args.repeat):
                time.sleep(args.age)
                out = subprocess.run([sys.executable, "-c", PROBE], env=probe_env, capture_output=True, text=True,
                                     timeout=120).stdout.strip()
                times.append(float(out))
                print(f"probe {i + 1:2d}: found after {times[-1]:.3f} s", flush=True)
        finally:
            foreign.terminate()
            foreign.wait()
    load = os.getloadavg()[0]
    print(f"found after: median {statistics.median(times):.3f} s, max {max(times):.3f} s over {len(times)} probes "
          f"(FOREIGN_SETTLE {FOREIGN_SETTLE:g} s; load average {load:.1f}, {os.cpu_count()} cores)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
