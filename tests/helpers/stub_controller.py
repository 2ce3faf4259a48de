"""A stand-in tracker controller for the world-node tests: answers each odom k with cmd_accel k.

Run: python tests/helpers/stub_controller.py INDEX [--delay-s S]  (with the test's ROS env).
The command it sends is `stub_command(tick, index)`, so a test can check the world applied it.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np


def stub_command(tick: int, index: int) -> np.ndarray:
    """[a, alpha] for a tick: a > 0 always, so it never equals a braking command."""
    return np.array([0.6 + 0.3 * math.sin(0.1 * tick + index), 1.2 * math.cos(0.15 * tick + index)])


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("index", type=int)
    parser.add_argument("--delay-s", type=float, default=0.0, help="wall delay before each answer")
    args, ros_args = parser.parse_known_args()

    from geometry_msgs.msg import AccelStamped
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.node import Node

    from ellipsoid_map.codec import qos, world_msgs
    from ellipsoid_map.ros_main import run_node

    class StubController(Node):
        def __init__(self, context: Context) -> None:
            super().__init__(f"stub_controller_{args.index}", context=context)
            self._answered = -1
            self._pub = self.create_publisher(AccelStamped, f"/tracker_{args.index}/cmd_accel", qos.LOCKSTEP)
            self.create_subscription(Odometry, f"/tracker_{args.index}/odom", self._on_odom, qos.LOCKSTEP)
            self.get_logger().info(f"stub_controller_{args.index} ready")

        def _on_odom(self, msg: Odometry) -> None:
            tick, _ = world_msgs.decode_odom(msg)
            if tick <= self._answered:
                return  # a replayed (transient-local) or duplicate odom
            self._answered = tick
            if args.delay_s > 0:
                time.sleep(args.delay_s)
            self._pub.publish(world_msgs.encode_cmd(tick, stub_command(tick, args.index)))

    return run_node(StubController, [sys.argv[0], *ros_args])


if __name__ == "__main__":
    sys.exit(main())
