"""`replay` node: republishes a bag (every topic, /clock included) with the recorded QoS.

Parameters: bag (path), rate (times real time; 0 = as fast as possible), delay_s (wall wait before the
first message, so subscribers are discovered), linger_s (stay up after the last
message, so latched topics still reach late joiners), topics (subset; empty = all).
"""

from __future__ import annotations

import time
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from ellipsoid_map.errors import ConfigError
from ellipsoid_map.ros_main import run_node

from .bag_reading import open_bag
from .msg_schema import message_class
from .qos_yaml import replay_profile
from .replay import parse_rate, plan_replay

MAX_RATE_BATCH = 20  # messages per callback at rate 'max' (lets the middleware drain in between)


class ReplayFinished(KeyboardInterrupt):
    """Ends spin like Ctrl-C once everything was published (run_node then exits 0)."""


class ReplayNode(Node):
    def __init__(self, context: Context) -> None:
        super().__init__("replay", context=context)

        def declare(name: str, value: object, text: str) -> Any:
            return self.declare_parameter(name, value, ParameterDescriptor(description=text)).value

        bag_path = str(declare("bag", "", "bag directory, run directory or .mcap"))
        rate = float(declare("rate", 1.0, "times real time; 0 = as fast as possible"))
        self._rate = None if rate == 0 else parse_rate(rate)
        delay_s = float(declare("delay_s", 1.0, "wall seconds to wait before the first message"))
        self._linger_s = float(declare("linger_s", 0.0, "wall seconds to stay up after the last message"))
        # Declared by type: a default [] would make it a BYTE_ARRAY parameter that rejects a string list.
        topics = self.declare_parameter("topics", Parameter.Type.STRING_ARRAY,
                                        ParameterDescriptor(description="topics to replay (unset: all)")).value
        if not bag_path:
            raise ConfigError("replay: parameter bag is empty (give -p bag:=PATH)")
        bag = open_bag(bag_path)
        self._plan = plan_replay(bag, self._rate, list(topics or []) or None)
        self._replay_pubs = {
            t.name: self.create_publisher(message_class(t.type_name), t.name, replay_profile(t.offered_qos_profiles))
            for t in self._plan.topics
        }
        self._next = 0
        self._start = time.monotonic() + delay_s
        self._done_at: float | None = None
        self.create_timer(0.002, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        rate_text = "max" if self._rate is None else f"{self._rate:g}x"
        self.get_logger().info(
            f"replay ready: {len(self._plan.items)} messages on {len(self._plan.topics)} topics "
            f"from {bag.mcap_path} at {rate_text}"
        )

    def _tick(self) -> None:
        now = time.monotonic() - self._start
        if now < 0:
            return
        items = self._plan.items
        budget = MAX_RATE_BATCH if self._rate is None else len(items)
        while self._next < len(items) and items[self._next].due_s <= now and budget > 0:
            item = items[self._next]
            self._replay_pubs[item.topic].publish(item.data)
            self._next += 1
            budget -= 1
        if self._next >= len(items):
            if self._done_at is None:
                self._done_at = time.monotonic()
                self.get_logger().info(f"replay finished: {len(items)} messages published")
            if time.monotonic() - self._done_at >= self._linger_s:
                raise ReplayFinished


def main(args: list[str] | None = None) -> int:
    return run_node(ReplayNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
