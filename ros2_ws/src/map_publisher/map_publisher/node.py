"""map_node: decompose a map file and publish obstacles, ellipsoids and graph, latched."""

from __future__ import annotations

import time

from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from ellipsoid_map.errors import ConfigError
from ellipsoid_map.free_space import build_free_space, summary_line
from ellipsoid_map.map_loading import CROP_MARGIN_M, load_map
from monitoring_common.codec import qos
from monitoring_common.codec.map_msgs import encode_ellipsoids, encode_graph, encode_obstacles
from monitoring_common.contract import MAP_ELLIPSOIDS, MAP_GRAPH, MAP_OBSTACLES
from monitoring_common.ros_main import run_node
from monitoring_common.ros_params import Param, declare_all

NODE_NAME = "map_node"
# The launcher's preflight checks a run's params against this table.
PARAMS: tuple[Param, ...] = (
    Param("map_file", "", "Polygon map YAML/JSON, map_server YAML, or a shipped name (required)."),
    Param("lattice_spacing", 0.0, "Seed lattice spacing d [m]; 0 = adapt to the map.", min=0.0),
    Param("strict", False, "Reject messy polygons instead of repairing them."),
    Param("crop_margin_m", CROP_MARGIN_M,
          "map_server maps: crop to the free cells + this margin [m]; 0 = off.",
          min=0.0),
)


class MapNode(Node):
    def __init__(self, context: Context) -> None:
        super().__init__(NODE_NAME, context=context)
        p = declare_all(self, PARAMS, NODE_NAME)
        map_file, spacing = p["map_file"], p["lattice_spacing"]
        if not map_file:
            raise ConfigError("map_node: parameter 'map_file' is required")
        obstacle_map = load_map(map_file, strict=p["strict"], crop_margin_m=p["crop_margin_m"])
        for line in obstacle_map.warnings:
            self.get_logger().warning(line)
        t0 = time.perf_counter()
        free_space = build_free_space(obstacle_map, spacing if spacing > 0 else None)
        elapsed = time.perf_counter() - t0
        for line in free_space.report.warnings if free_space.report else []:
            self.get_logger().warning(line)
        self._pubs = {
            MAP_OBSTACLES: self.create_publisher(MarkerArray, MAP_OBSTACLES, qos.LATCHED),
            MAP_ELLIPSOIDS: self.create_publisher(MarkerArray, MAP_ELLIPSOIDS, qos.LATCHED),
            MAP_GRAPH: self.create_publisher(Float64MultiArray, MAP_GRAPH, qos.LATCHED),
        }
        self._pubs[MAP_OBSTACLES].publish(encode_obstacles(obstacle_map))
        self._pubs[MAP_ELLIPSOIDS].publish(encode_ellipsoids(free_space.ellipsoids))
        self._pubs[MAP_GRAPH].publish(encode_graph(free_space.graph))
        self.get_logger().info(f"map_node ready: {summary_line(free_space, elapsed)}")


def main(args: list[str] | None = None) -> int:
    return run_node(MapNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
