"""A stand-in tracker controller for the world-node tests: answers each odom k with cmd_accel k.

Run: python tests/helpers/stub_controller.py INDEX [--delay-s S] [--record FILE]  (in the test's ROS env).
The command it sends is `stub_command(tick, index)`, so a test can check the world applied it.
With --record it writes one JSON line per message it receives (odom with the state; /clock,
/targets/poses and /targets/viewpoints ticks), flushed at once.  Being in the lockstep, it cannot
fall behind the world by more than a tick, so unlike a passive observer (whose samples a
depth-10 writer history may overwrite when it stalls) it sees every tick.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np


def stub_command(tick: int, index: int) -> np.ndarray:
    """[a, alpha] for a tick: a > 0 always, so it never equals a braking command."""
    return np.array([0.6 + 0.3 * math.sin(0.1 * tick + index), 1.2 * math.cos(0.15 * tick + index)])


def read_record(path: str) -> dict[str, dict[int, list[float] | None]]:
    """{topic: {tick: state or None}} from a --record file (a torn last line is skipped; no file yet:
    nothing received yet)."""
    out: dict[str, dict[int, list[float] | None]] = {"odom": {}, "clock": {}, "poses": {}, "viewpoints": {}}
    if not os.path.exists(path):
        return out
    with open(path) as fh:
        for line in fh:
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            out[row["topic"]].setdefault(row["tick"], row.get("state"))
    return out


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("index", type=int)
    parser.add_argument("--delay-s", type=float, default=0.0, help="wall delay before each answer")
    parser.add_argument("--record", default="", help="JSON-lines file of everything received")
    args, ros_args = parser.parse_known_args()

    from geometry_msgs.msg import AccelStamped, PoseArray
    from nav_msgs.msg import Odometry
    from rclpy.context import Context
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from monitoring_common.codec import qos, sim_time, world_msgs
    from monitoring_common.ros_main import run_node

    record = open(args.record, "a") if args.record else None

    def write(topic: str, tick: int, state: np.ndarray | None = None) -> None:
        if record is not None:
            row = {"topic": topic, "tick": int(tick)}
            if state is not None:
                row["state"] = [float(s) for s in state]
            record.write(json.dumps(row) + "\n")
            record.flush()

    class StubController(Node):
        def __init__(self, context: Context) -> None:
            super().__init__(f"stub_controller_{args.index}", context=context)
            self._answered = -1
            self._pub = self.create_publisher(AccelStamped, f"/tracker_{args.index}/cmd_accel", qos.LOCKSTEP)
            self.create_subscription(Odometry, f"/tracker_{args.index}/odom", self._on_odom, qos.LOCKSTEP)
            if record is not None:
                on_clock = lambda m: write("clock", sim_time.tick_of_stamp(m.clock))  # noqa: E731
                self.create_subscription(Clock, "/clock", on_clock, 100)
                for topic in ("poses", "viewpoints"):
                    self.create_subscription(
                        PoseArray,
                        f"/targets/{topic}",
                        lambda m, t=topic: write(t, sim_time.tick_of_stamp(m.header.stamp)),
                        qos.LOCKSTEP,
                    )
            self.get_logger().info(f"stub_controller_{args.index} ready")

        def _on_odom(self, msg: Odometry) -> None:
            tick, state = world_msgs.decode_odom(msg)
            write("odom", tick, state)
            if tick <= self._answered:
                return  # a replayed (transient-local) or duplicate odom
            self._answered = tick
            if args.delay_s > 0:
                time.sleep(args.delay_s)
            self._pub.publish(world_msgs.encode_cmd(tick, stub_command(tick, args.index)))

    return run_node(StubController, [sys.argv[0], *ros_args])


if __name__ == "__main__":
    sys.exit(main())
