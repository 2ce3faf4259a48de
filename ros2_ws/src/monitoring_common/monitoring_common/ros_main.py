"""The one `main()` pattern of every node executable (as in ros2/examples).

Each node runs in its own rclpy Context; Ctrl-C, SIGTERM, SIGHUP (treated as Ctrl-C) and external
shutdown end it cleanly; user errors (EllipsoidGraphsError) print one line and exit 2. The executor
is LeanExecutor unless MONITORING_EXECUTOR=rclpy (monitoring_common.lean_executor.make_executor); Fast
DDS's threads run under SCHED_BATCH unless MONITORING_MIDDLEWARE_SCHED=normal (monitoring_common.middleware_sched).
A node started by the launcher also watches it and stops when it is gone (monitoring_common.supervision)."""

from __future__ import annotations

import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import NoReturn

import rclpy
from rclpy.context import Context
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ellipsoid_map.errors import ConfigError, EllipsoidGraphsError

from .lean_executor import LeanExecutor, make_executor
from .middleware_sched import start_middleware_sched
from .supervision import START_LATER_SIGNAL, forward_hangup_as_interrupt, watch_supervisor

MakeNodes = Callable[[Context], list[Node]]


def own_args(argv: Sequence[str]) -> list[str]:
    """The arguments of a program itself: those before `--ros-args` (all of them without it)."""
    args = list(argv)
    return args[: args.index("--ros-args")] if "--ros-args" in args else args


def run_node(make_node: Callable[[Context], Node], args: Sequence[str] | None = None) -> int:
    """Create the node with its own Context, spin until shutdown, always clean up."""
    return run_nodes(lambda context: [make_node(context)], args)


def run_nodes(make_nodes: MakeNodes, args: Sequence[str] | None = None, later: MakeNodes | None = None) -> int:
    """`run_node` for several nodes in one process: one Context, one executor spinning them all
    (a component container; `tracker_mpc.host`, `monitoring_bringup.node_host`).  `later` runs once the
    process gets START_LATER_SIGNAL from its launcher, in the executor's thread, and may make more nodes
    (node_host: it starts the held world of a shared process when every other node of the run is ready)."""
    if later is not None:
        # Before any thread exists, so that every thread inherits the mask and only _wait_for_start takes it.
        signal.pthread_sigmask(signal.SIG_BLOCK, {START_LATER_SIGNAL})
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
    stop_sched = None
    executor: Executor | None = None
    try:
        executor = make_executor(context)  # before the nodes: a bad MONITORING_EXECUTOR costs nothing
        stop_sched = start_middleware_sched()  # likewise a bad MONITORING_MIDDLEWARE_SCHED
        nodes = make_nodes(context)
        for node in nodes:
            executor.add_node(node)
        if later is not None:
            _start_later(context, executor, nodes, later)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except EllipsoidGraphsError as exc:
        print(f"error: {exc}", file=sys.stderr, flush=True)
        code = 2
    finally:
        if stop_sched is not None:
            stop_sched.set()
        if isinstance(executor, LeanExecutor) and context.ok():
            _flush(executor)
        for node in nodes:
            node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)
    return code


def exit_process(code: int) -> NoReturn:
    """End a node process right after `run_nodes` returned ``code`` (its nodes are destroyed, its Context shut
    down): standard streams flushed, then os._exit, skipping the interpreter's teardown of modules and
    middleware objects, which took 0.4-0.5 s in the shared world process (docs/benchmarks.md §3)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def _flush(executor: LeanExecutor) -> None:
    """Publish what the nodes deferred (a tracker's last plan and statistics) before they are destroyed."""
    try:
        executor.flush_deferred()
    except Exception as exc:  # noqa: BLE001 - the middleware may already be going down: say so, end anyway
        print(f"warning: {len(executor._deferred) + 1} deferred publications not sent at shutdown: {exc}",
              file=sys.stderr, flush=True)


def _start_later(context: Context, executor: Executor, nodes: list[Node], later: MakeNodes) -> None:
    """Run `later` in the executor's thread once START_LATER_SIGNAL arrives (a thread waits for it and
    triggers a guard condition of the first node); the nodes it makes join `nodes`, destroyed at the end."""
    if not nodes:
        raise ConfigError("run_nodes: nodes started later need at least one node started at once")

    started = threading.Event()

    def start() -> None:
        if started.is_set():
            return
        started.set()
        for node in later(context):
            nodes.append(node)
            executor.add_node(node)

    guard = nodes[0].create_guard_condition(start)

    def wait_for_start() -> None:
        signal.sigwait({START_LATER_SIGNAL})
        try:
            guard.trigger()
        except Exception:  # noqa: BLE001 (the process is shutting down: nothing to start)
            pass

    threading.Thread(target=wait_for_start, name="start-later", daemon=True).start()
