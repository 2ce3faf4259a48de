"""`replay` node: republishes a bag (every topic, /clock included) with the recorded QoS.

Parameters: bag (path), rate (times real time; 0 = as fast as possible), delay_s (wall wait before the
first message, so subscribers are discovered), linger_s (stay up after the last
message, so latched topics still reach late joiners), topics (subset; unset = all): the PARAMS table.
"""

from __future__ import annotations

import time

from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.node import Node

from ellipsoid_map.errors import ConfigError
from monitoring_common.ros_main import run_node
from monitoring_common.ros_params import Param, declare_all

from ..bag.qos_yaml import replay_profile
from ..bag.reader import open_bag
from ..bag.schemas import message_class
from .replay import parse_rate, plan_replay

MAX_RATE_BATCH = 20  # messages per callback at rate 'max' (lets the middleware drain in between)
NODE_LABEL = "replay"
PARAMS: tuple[Param, ...] = (
    Param("bag", "", "Bag directory, run directory or .mcap (required)."),
    Param("rate", 1.0, "Times real time; 0 = as fast as possible."),
    Param("delay_s", 1.0, "Wall seconds to wait before the first message.", min=0.0),
    Param("linger_s", 0.0, "Wall seconds to stay up after the last message.", min=0.0),
    Param("topics", None, "Topics to replay (unset: all).", kind="str[]"),
)


class ReplayFinished(KeyboardInterrupt):
    """Ends spin like Ctrl-C once everything was published (run_node then exits 0)."""


class ReplayNode(Node):
    def __init__(self, context: Context) -> None:
        super().__init__(NODE_LABEL, context=context)
        p = declare_all(self, PARAMS, NODE_LABEL)
        bag_path = p["bag"]
        self._rate = None if p["rate"] == 0 else parse_rate(p["rate"])
        delay_s = p["delay_s"]
        self._linger_s = p["linger_s"]
        topics = p["topics"]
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
