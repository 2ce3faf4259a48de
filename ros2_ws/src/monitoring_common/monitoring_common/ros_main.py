"""The one `main()` pattern of every node executable (as in ros2/examples).

Each node runs in its own rclpy Context; Ctrl-C, SIGTERM, SIGHUP (treated as Ctrl-C) and external
shutdown end it cleanly; user errors (EllipsoidGraphsError) print one line and exit 2. The executor
is LeanExecutor unless MONITORING_EXECUTOR=rclpy (monitoring_common.lean_executor.make_executor). A node
started by the launcher also watches it and stops when it is gone (monitoring_common.supervision)."""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ellipsoid_map.errors import EllipsoidGraphsError

from .lean_executor import make_executor
from .supervision import forward_hangup_as_interrupt, watch_supervisor


def run_node(make_node: Callable[[Context], Node], args: Sequence[str] | None = None) -> int:
    """Create the node with its own Context, spin until shutdown, always clean up."""
    return run_nodes(lambda context: [make_node(context)], args)


def run_nodes(make_nodes: Callable[[Context], list[Node]], args: Sequence[str] | None = None) -> int:
    """`run_node` for several nodes in one process: one Context, one executor spinning them all
    (a component container; `tracker_mpc.host`)."""
    forward_hangup_as_interrupt()
    watch_supervisor()
    context = Context()
    # A non-default Context gets no signal handler unless asked: without this a
    # node that spins without timers ignores SIGINT.
    rclpy.init(
        args=list(sys.argv if args is None else args),
        context=context,
        signal_handler_options=SignalHandlerOptions.ALL,
    )
    nodes: list[Node] = []
    code = 0
    try:
        executor = make_executor(context)  # before the nodes: a bad MONITORING_EXECUTOR costs nothing
        nodes = make_nodes(context)
        for node in nodes:
            executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except EllipsoidGraphsError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        code = 2
    finally:
        for node in nodes:
            node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)
    return code
