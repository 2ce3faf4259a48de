"""Receive the latched /map/* topics and hand the decoded FreeSpace to a callback once."""

from __future__ import annotations

from collections.abc import Callable

from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from ellipsoid_map.free_space import FreeSpace

from .codec import qos
from .codec.map_msgs import decode_free_space
from .contract import MAP_ELLIPSOIDS, MAP_GRAPH, MAP_OBSTACLES


class MapListener:
    """Subscribes to the three latched map topics; calls ``on_ready(free_space)`` once all are in."""

    def __init__(self, node: Node, on_ready: Callable[[FreeSpace], None]) -> None:
        self._node = node
        self._on_ready = on_ready
        self._msgs: dict[str, object] = {}
        self.free_space: FreeSpace | None = None
        self._subs = [
            node.create_subscription(MarkerArray, MAP_OBSTACLES, self._store(MAP_OBSTACLES), qos.LATCHED),
            node.create_subscription(MarkerArray, MAP_ELLIPSOIDS, self._store(MAP_ELLIPSOIDS), qos.LATCHED),
            node.create_subscription(Float64MultiArray, MAP_GRAPH, self._store(MAP_GRAPH), qos.LATCHED),
        ]

    def _store(self, topic: str) -> Callable[[object], None]:
        def callback(msg: object) -> None:
            if self.free_space is not None:
                return
            self._msgs[topic] = msg
            if len(self._msgs) == 3:
                self.free_space = decode_free_space(
                    self._msgs[MAP_OBSTACLES],
                    self._msgs[MAP_ELLIPSOIDS],
                    self._msgs[MAP_GRAPH],
                )
                self._node.get_logger().info(
                    f"map received: {self.free_space.graph.size} ellipsoids, "
                    f"{len(self.free_space.graph.edges)} edges"
                )
                self._on_ready(self.free_space)

        return callback
