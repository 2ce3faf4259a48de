"""`monitoring_bringup.node_host`: the run's single nodes (map, coordinator, world) in one process,
spun by one executor (the launcher's default layout; docs/architecture.md §5, docs/benchmarks.md §3).

Each stays its own node with its own name, topics and parameters (the run's params file reaches each by
its name).  The nodes take no `cli_args`, so a remap meant for one of them is scoped to it by ROS's
node-name prefix (`-r world:/map/obstacles:=...`, which every other node ignores).  `--held` nodes are
made at once but started (their ``start()``) only when the launcher sends START_LATER_SIGNAL
(ros_main.run_nodes): the world, which takes the map and builds itself with the others but must not send
tick 0 before every other node of the run is ready.

Run: python -m monitoring_bringup.node_host --nodes map_node,coordinator,world --held world \\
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
from monitoring_common.ros_main import MakeNodes, exit_process, own_args, run_nodes

PROG = "monitoring_bringup.node_host"
# node name -> (module, class); each name is that module's NODE_NAME (tests/test_launcher.py checks)
HOLDABLE = ("world",)  # the nodes that can be held (their class takes `held` and has `start()`)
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
    """(nodes made at once, those of them held until the start signal) from the arguments before `--ros-args`."""
    own = own_args(argv)
    parser = _Parser(prog=PROG, add_help=False)
    parser.add_argument("--nodes", required=True)
    parser.add_argument("--held", default="")
    a = parser.parse_args(own)
    now, held = _names(a.nodes), _names(a.held)
    if not now:
        raise ConfigError(f"{PROG}: --nodes: at least one node is made at once")
    if len(set(now)) != len(now) or len(set(held)) != len(held):
        raise ConfigError(f"{PROG}: --nodes {a.nodes!r} --held {a.held!r}: each node at most once")
    for name in held:
        if name not in now:
            raise ConfigError(f"{PROG}: --held {name!r}: not in --nodes {a.nodes!r}")
        if name not in HOLDABLE:
            raise ConfigError(f"{PROG}: --held {name!r}: only {', '.join(HOLDABLE)} can be held")
    return now, held


def make_nodes(names: Sequence[str], held: Sequence[str] = ()) -> tuple[MakeNodes, MakeNodes | None]:
    """run_nodes' callables: one making the named nodes in this order (imported only here), and one
    starting the ``held`` ones on the start signal (None without any)."""
    made: list[Node] = []

    def make(context: Context) -> list[Node]:
        for name in names:
            cls = getattr(importlib.import_module(NODES[name][0]), NODES[name][1])
            made.append(cls(context, held=True) if name in held else cls(context))
        return list(made)

    def start(_context: Context) -> list[Node]:
        for node in made:
            if node.get_name() in held:
                node.start()  # type: ignore[attr-defined]
        return []

    return make, (start if held else None)


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    try:
        now, held = parse_nodes(argv[1:])
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return 2
    make, start = make_nodes(now, held)
    return run_nodes(make, argv, start)


if __name__ == "__main__":
    exit_process(main())
