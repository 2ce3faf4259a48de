"""`monitoring_bringup.node_host`: the run's single nodes (map, coordinator, world) in one process,
spun by one executor (the launcher's default layout; docs/architecture.md §5, docs/benchmarks.md §3).

Each stays its own node with its own name, topics and parameters (the run's params file reaches each by
its name).  The nodes take no `cli_args`, so a remap meant for one of them is scoped to it by ROS's
node-name prefix (`-r world:/map/obstacles:=...`, which every other node ignores).  `--later` nodes are
made only when the launcher sends START_LATER_SIGNAL (ros_main.run_nodes): the world, which must not
start ticking before every other node of the run is ready.

Run: python -m monitoring_bringup.node_host --nodes map_node,coordinator --later world \\
         --ros-args --params-file PARAMS.yaml [-r world:FROM:=TO ...]
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from rclpy.context import Context
from rclpy.node import Node

from ellipsoid_map.errors import ConfigError
from monitoring_common.ros_main import MakeNodes, own_args, run_nodes

PROG = "monitoring_bringup.node_host"
# node name -> (module, class); each name is that module's NODE_NAME (tests/test_launcher.py checks)
NODES = {
    "map_node": ("map_publisher.node", "MapNode"),
    "coordinator": ("coordinator.node", "CoordinatorNode"),
    "world": ("target_sim.node", "WorldNode"),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        raise ConfigError(f"{PROG}: {message}")


def _names(text: str) -> list[str]:
    names = [n for n in text.split(",") if n]
    unknown = [n for n in names if n not in NODES]
    if unknown:
        raise ConfigError(f"{PROG}: unknown node {unknown[0]!r}: expected some of {', '.join(NODES)}")
    return names


def parse_nodes(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """(nodes made at once, nodes made on the start signal) from the arguments before `--ros-args`."""
    own = own_args(argv)
    parser = _Parser(prog=PROG, add_help=False)
    parser.add_argument("--nodes", required=True)
    parser.add_argument("--later", default="")
    a = parser.parse_args(own)
    now, later = _names(a.nodes), _names(a.later)
    if not now:
        raise ConfigError(f"{PROG}: --nodes: at least one node is made at once")
    if len(set(now + later)) != len(now + later):
        raise ConfigError(f"{PROG}: --nodes {a.nodes!r} --later {a.later!r}: each node at most once")
    return now, later


def make_nodes(names: Sequence[str]) -> MakeNodes:
    """A make_nodes callable for run_nodes: the named nodes, in this order (imported only here)."""
    def make(context: Context) -> list[Node]:
        classes = [getattr(importlib.import_module(m), c) for m, c in (NODES[n] for n in names)]
        return [cls(context) for cls in classes]

    return make


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    try:
        now, later = parse_nodes(argv[1:])
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return 2
    return run_nodes(make_nodes(now), argv, make_nodes(later) if later else None)


if __name__ == "__main__":
    raise SystemExit(main())
