"""`tracker_mpc.host`: several tracker nodes in one process, spun by one executor (a component
container for trackers).

Each tracker is still its own node `/tracker_<i>/tracker_mpc` with its own topics and parameters:
the node gets the arguments a tracker process gets (`-r __ns:=/tracker_<i> -p tracker_index:=<i>`)
as its own `cli_args`, and the run's params file (global `--ros-args`) reaches every node by its
full name as before.  The nodes share one Context (one DDS participant), one LeanExecutor and the
Python interpreter, which is what saves memory (docs/benchmarks.md §5).

Run: python -m tracker_mpc.host --trackers 0,1,2,3 --ros-args --params-file PARAMS.yaml
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from rclpy.context import Context
from rclpy.node import Node

from ellipsoid_map.errors import ConfigError
from monitoring_common.ros_main import own_args, run_nodes

TRACKERS_FLAG = "--trackers"


def tracker_args(index: int) -> list[str]:
    """The ROS arguments that make a tracker node tracker `index` (own process or hosted)."""
    return ["-r", f"__ns:=/tracker_{index}", "-p", f"tracker_index:={index}"]


def parse_indices(argv: Sequence[str]) -> list[int]:
    """The tracker indices after `--trackers` (comma-separated, before `--ros-args`); ConfigError if bad."""
    own = own_args(argv)
    if TRACKERS_FLAG not in own or own.index(TRACKERS_FLAG) + 1 >= len(own):
        raise ConfigError(f"tracker_mpc.host: {TRACKERS_FLAG} I,J,... is required")
    text = own[own.index(TRACKERS_FLAG) + 1]
    try:
        indices = [int(t) for t in text.split(",")]
    except ValueError:
        raise ConfigError(f"tracker_mpc.host: {TRACKERS_FLAG} {text!r}: expected comma-separated integers") from None
    if any(i < 0 for i in indices) or len(set(indices)) != len(indices):
        raise ConfigError(f"tracker_mpc.host: {TRACKERS_FLAG} {text!r}: indices must be distinct and >= 0")
    return indices


def host_nodes(indices: Sequence[int]):  # noqa: ANN201 (a make_nodes callable for run_nodes)
    def make(context: Context) -> list[Node]:
        from .node import TrackerMpcNode  # here: the launcher imports this module for tracker_args only

        return [TrackerMpcNode(context, cli_args=["--ros-args", *tracker_args(i)]) for i in indices]

    return make


def main(args: list[str] | None = None) -> int:
    argv = list(sys.argv if args is None else args)
    try:
        indices = parse_indices(argv[1:])
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        return 2
    return run_nodes(host_nodes(indices), argv)


if __name__ == "__main__":
    raise SystemExit(main())
