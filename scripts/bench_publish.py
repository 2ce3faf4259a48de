#!/usr/bin/env python3
"""CPU cost of one Fast DDS write from rclpy: raw Odometry bytes to one raw reader in another process.

  python scripts/bench_publish.py [--count 5000] [--gap-ms 0.5]

The publisher sends the CDR bytes of a tracker's odometry (`world_msgs.encode_odom_cdr`, the LOCKSTEP
QoS) --count times, --gap-ms apart (as the lockstep's messages are spread, so each write wakes its
reader), and prints the publishing thread's CPU time per publish.  Run it once per transport set,
e.g. `FASTDDS_BUILTIN_TRANSPORTS=UDPv4 python scripts/bench_publish.py` (docs/benchmarks.md §3).
Uses the caller's ROS_DOMAIN_ID; run it under the heavy lock.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from ellipsoid_map.cli import cli_main


def _reader(count: int) -> int:
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.node import Node

    from monitoring_common.codec import qos

    rclpy.init()
    node = Node("bench_publish_reader")
    got = [0]
    node.create_subscription(Odometry, "/bench_publish", lambda _d: got.__setitem__(0, got[0] + 1),
                             qos.LOCKSTEP, raw=True)
    deadline = time.monotonic() + 60
    while got[0] < count and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
    print(f"reader got {got[0]} of {count}", flush=True)
    return 0 if got[0] == count else 1


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--count", type=int, default=5000)
    parser.add_argument("--gap-ms", type=float, default=0.5)
    parser.add_argument("--reader", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.reader:
        return _reader(args.count)
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.node import Node

    from monitoring_common.codec import qos, world_msgs

    reader = subprocess.Popen([sys.executable, __file__, "--reader", "--count", str(args.count)])
    try:
        rclpy.init()
        node = Node("bench_publish_writer")
        pub = node.create_publisher(Odometry, "/bench_publish", qos.LOCKSTEP)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.0)
        data = world_msgs.encode_odom_cdr(0, 1, [1.0, 2.0, 3.0, 4.0, 5.0])
        cpu = time.thread_time()
        for _ in range(args.count):
            pub.publish(data)
            time.sleep(args.gap_ms * 1e-3)
        per = (time.thread_time() - cpu) / args.count
        transports = os.environ.get("FASTDDS_BUILTIN_TRANSPORTS", "default")
        print(f"transports {transports}: {1e6 * per:.1f} us CPU per publish ({len(data)} bytes, "
              f"{args.count} publishes {args.gap_ms:g} ms apart)")
        return reader.wait(timeout=60)
    finally:
        if reader.poll() is None:
            reader.kill()


if __name__ == "__main__":
    raise SystemExit(main())
