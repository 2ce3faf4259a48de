"""map_node: decompose a map file and publish obstacles, ellipsoids and graph, latched."""

from __future__ import annotations

import time

from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from visualization_msgs.msg import MarkerArray

from .codec import qos
from .codec.map_msgs import encode_ellipsoids, encode_graph, encode_obstacles
from .errors import ConfigError
from .free_space import build_free_space, summary_line
from .map_listener import TOPIC_ELLIPSOIDS, TOPIC_GRAPH, TOPIC_OBSTACLES
from .map_loading import CROP_MARGIN_M, load_map
from .ros_main import run_node
from .ros_params import declare_checked

NODE_NAME = "map_node"
# name -> (default, description); the launcher's preflight checks a run's params against these
PARAMETERS: dict[str, tuple[object, str]] = {
    "map_file": ("", "polygon map YAML/JSON, map_server YAML, or a shipped name"),
    "lattice_spacing": (0.0, "seed lattice spacing d [m]; 0 = adapt to the map"),
    "strict": (False, "reject messy polygons instead of repairing them"),
    "crop_margin_m": (CROP_MARGIN_M, "map_server maps: crop to the free cells + this margin [m]; 0 = off"),
}


class MapNode(Node):
    def __init__(self, context: Context) -> None:
        super().__init__(NODE_NAME, context=context)
        map_file, spacing, strict, crop = (
            declare_checked(self, name, default, text, is_float=isinstance(default, float))
            for name, (default, text) in PARAMETERS.items()
        )
        if not map_file:
            raise ConfigError("map_node: parameter 'map_file' is required")
        if isinstance(spacing, bool) or not isinstance(spacing, (int, float)) or spacing < 0:
            raise ConfigError(f"map_node: parameter 'lattice_spacing' must be >= 0 (0 = adapt), got {spacing}")
        if not isinstance(strict, bool):
            raise ConfigError(f"map_node: parameter 'strict' must be a bool, got {strict!r}")
        if isinstance(crop, bool) or not isinstance(crop, (int, float)) or crop < 0:
            raise ConfigError(f"map_node: parameter 'crop_margin_m' must be >= 0, got {crop!r}")
        obstacle_map = load_map(map_file, strict=strict, crop_margin_m=float(crop))
        for line in obstacle_map.warnings:
            self.get_logger().warning(line)
        t0 = time.perf_counter()
        free_space = build_free_space(obstacle_map, float(spacing) if spacing > 0 else None)
        elapsed = time.perf_counter() - t0
        for line in free_space.report.warnings if free_space.report else []:
            self.get_logger().warning(line)
        self._pubs = {
            TOPIC_OBSTACLES: self.create_publisher(MarkerArray, TOPIC_OBSTACLES, qos.LATCHED),
            TOPIC_ELLIPSOIDS: self.create_publisher(MarkerArray, TOPIC_ELLIPSOIDS, qos.LATCHED),
            TOPIC_GRAPH: self.create_publisher(Float64MultiArray, TOPIC_GRAPH, qos.LATCHED),
        }
        self._pubs[TOPIC_OBSTACLES].publish(encode_obstacles(obstacle_map))
        self._pubs[TOPIC_ELLIPSOIDS].publish(encode_ellipsoids(free_space.ellipsoids))
        self._pubs[TOPIC_GRAPH].publish(encode_graph(free_space.graph))
        self.get_logger().info(f"map_node ready: {summary_line(free_space, elapsed)}")


def main(args: list[str] | None = None) -> int:
    return run_node(MapNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
