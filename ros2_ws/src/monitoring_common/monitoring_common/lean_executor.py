"""`LeanExecutor`: the single-threaded executor every node of the system spins (ros_main.run_node).

rclpy's SingleThreadedExecutor rebuilds its wait set on every wake-up (a
context manager per subscription, timer, service and QoS-event handler) and
wraps every callback it runs in a Task; in the lockstep nodes, which wake up
several times per 0.125 s tick, that bookkeeping cost more CPU than the
nodes' own work (docs/benchmarks/system.md).  This executor keeps its wait
set and entity lists between wake-ups (rebuilt only when rclpy signals that
entities were created or destroyed, which it does by calling `wake`), runs
every ready entity of one wait, and calls callbacks directly (the entities' rcl handles read once
per rebuild, ready ones looked up by pointer).  QoS-event handlers (two per publisher and subscription, for
incompatible-QoS and -type warnings) and services (each node's parameter services, which nothing
in a run calls) join the wait set only every `EVENT_POLL_S` seconds: such events and requests stay
pending in the middleware until taken, so they are handled at most that late, and the many waits
of a tick skip them.

Semantics kept from rclpy: one message is taken per ready subscription per
wait (the rest wake the next wait), timers are checked with
`is_timer_ready` before they are called, services answer, clients resolve
their futures, QoS-event handlers (waitables) run, guard conditions call
their callbacks, SIGINT/shutdown raise ExternalShutdownException out of
`spin`, and exceptions of callbacks propagate.  A coroutine callback is run
to completion if it never suspends; one that awaits raises (none of our
nodes have one).

Order within one wait (as rclpy's SingleThreadedExecutor): ready waitables, then timers, then
subscriptions, guard conditions, clients, services.  The world relies on timers running before
subscriptions: when its command-timeout timer and late-processed commands become ready in the same
wait, the timer runs first and only starts a short grace (target_sim.node.TIMEOUT_GRACE_S), so the
commands still count in the next turn.

Work that nothing waits for (a tracker's plan and statistics after its command went out) can be
handed to `defer`: it runs when a wait finds nothing ready, one item per wait, in the order deferred,
so a node's next lockstep input is never queued behind it (more than `MAX_DEFERRED` run at once;
`defer_or_run` runs it at once under another executor); `flush_deferred` runs what is left before the nodes are destroyed.

It uses rclpy Executor internals (``_guard``, ``_sigint_gc``, ``_tasks``, the C WaitSet), so it is
guarded to the rclpy it was written for (WRITTEN_FOR_RCLPY, ROS 2 Jazzy); ``make_executor`` gives
rclpy's own SingleThreadedExecutor instead when ``MONITORING_EXECUTOR=rclpy`` (docs/architecture.md §3).
"""

from __future__ import annotations

import inspect
import os
import time
from collections import deque
from collections.abc import Callable, Coroutine
from dataclasses import dataclass, field
from typing import Any

from rclpy.context import Context
from rclpy.event_handler import EventHandler
from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException, ShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription

from ellipsoid_map.errors import ConfigError

MAX_DEFERRED = 16  # more deferred items than this run all at once before the next wait
EVENT_POLL_S = 0.2  # wall seconds between waits that include the QoS-event handlers
WRITTEN_FOR_RCLPY = "7.1."  # the rclpy release (Jazzy) whose Executor internals LeanExecutor uses
EXECUTOR_ENV = "MONITORING_EXECUTOR"  # lean (default) | rclpy: which executor make_executor builds
EXECUTORS = ("lean", "rclpy")


def rclpy_version() -> str:
    """The installed rclpy's version ('' if its package metadata is missing, e.g. a source build)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("rclpy")
    except PackageNotFoundError:
        return ""


def check_rclpy_version(found: str | None = None) -> None:
    """ConfigError unless rclpy is the release LeanExecutor was written for (unknown: ROS_DISTRO=jazzy)."""
    found = rclpy_version() if found is None else found
    if found.startswith(WRITTEN_FOR_RCLPY) or (not found and os.environ.get("ROS_DISTRO") == "jazzy"):
        return
    raise ConfigError(
        f"LeanExecutor was written for rclpy {WRITTEN_FOR_RCLPY}x (ROS 2 Jazzy), "
        f"found {found or 'an unknown rclpy'}; "
        f"set {EXECUTOR_ENV}=rclpy to spin rclpy's SingleThreadedExecutor instead"
    )


def defer_or_run(node: Any, work: Callable[[], None]) -> None:
    """``work`` deferred by the node's LeanExecutor (`LeanExecutor.defer`), or run now under any other."""
    executor = node.executor
    if isinstance(executor, LeanExecutor):
        executor.defer(work)
    else:
        work()


def make_executor(context: Context, choice: str | None = None) -> Executor:
    """The executor a node spins: LeanExecutor, or with MONITORING_EXECUTOR=rclpy rclpy's SingleThreadedExecutor."""
    choice = os.environ.get(EXECUTOR_ENV, "lean") if choice is None else choice
    if choice == "rclpy":
        return SingleThreadedExecutor(context=context)
    if choice != "lean":
        raise ConfigError(f"{EXECUTOR_ENV}={choice!r}: expected one of {', '.join(EXECUTORS)}")
    return LeanExecutor(context=context)


def _run_to_completion(result: Any) -> Any:
    """The value of a callback; a coroutine must finish without suspending."""
    if result is None or not inspect.iscoroutine(result):
        return result
    coro: Coroutine[Any, Any, Any] = result
    try:
        coro.send(None)
    except StopIteration as done:
        return done.value
    coro.close()
    raise RuntimeError("LeanExecutor: a coroutine callback awaited a future; use rclpy's executors for that")


@dataclass
class _Entities:
    """What the nodes have, in the order the wait set holds it, with each kind's rcl handles (read once
    per rebuild: rclpy's ``handle`` properties cost a Python call each) and, per handle pointer, the
    entity (the wait set reports ready ones by pointer)."""

    subscriptions: list[Any] = field(default_factory=list)
    timers: list[Any] = field(default_factory=list)
    clients: list[Any] = field(default_factory=list)
    services: list[Any] = field(default_factory=list)
    guards: list[Any] = field(default_factory=list)
    waitables: list[Any] = field(default_factory=list)  # other than QoS-event handlers
    event_handlers: list[Any] = field(default_factory=list)
    sub_handles: list[Any] = field(default_factory=list)
    timer_handles: list[Any] = field(default_factory=list)
    client_handles: list[Any] = field(default_factory=list)
    service_handles: list[Any] = field(default_factory=list)
    guard_handles: list[Any] = field(default_factory=list)
    by_pointer: dict[str, dict[int, Any]] = field(default_factory=dict)  # kind -> pointer -> entity

    def index(self) -> None:
        """Fill the handle lists and the pointer maps from the entity lists."""
        self.sub_handles = [e.handle for e in self.subscriptions]
        self.timer_handles = [e.handle for e in self.timers]
        self.client_handles = [e.handle for e in self.clients]
        self.service_handles = [e.handle for e in self.services]
        self.guard_handles = [e.handle for e in self.guards]
        for kind, entities, handles in (
            ("subscription", self.subscriptions, self.sub_handles),
            ("timer", self.timers, self.timer_handles),
            ("client", self.clients, self.client_handles),
            ("service", self.services, self.service_handles),
            ("guard_condition", self.guards, self.guard_handles),
        ):
            self.by_pointer[kind] = {h.pointer: e for e, h in zip(entities, handles)}


class LeanExecutor(Executor):
    """Single-threaded executor with a reused wait set and direct callback calls (see the module doc)."""

    def __init__(self, *, context: Context | None = None) -> None:
        check_rclpy_version()
        super().__init__(context=context)
        self._entities: _Entities | None = None  # None: rebuild before the next wait
        self._wait_set: Any = None
        self._next_event_poll = 0.0
        self._deferred: deque[Callable[[], None]] = deque()

    def defer(self, work: Callable[[], None]) -> None:
        """Run ``work`` (from this executor's thread) once a wait finds nothing else ready."""
        self._deferred.append(work)

    def flush_deferred(self) -> None:
        """Run every deferred item now (before the nodes are destroyed)."""
        while self._deferred:
            self._deferred.popleft()()

    def wake(self) -> None:
        """rclpy calls this whenever a node creates or destroys an entity: rebuild before the next wait."""
        self._entities = None
        super().wake()

    def add_node(self, node: Any) -> bool:
        self._entities = None
        return super().add_node(node)

    def remove_node(self, node: Any) -> None:
        self._entities = None
        super().remove_node(node)

    # ------------------------------------------------------------------ entities
    def _refresh(self) -> _Entities:
        if self._entities is not None:
            return self._entities
        ents = _Entities()
        for node in self.get_nodes():
            ents.subscriptions.extend(node.subscriptions)
            ents.timers.extend(node.timers)
            ents.clients.extend(node.clients)
            ents.services.extend(node.services)
            ents.guards.extend(node.guards)
            for w in node.waitables:
                (ents.event_handlers if isinstance(w, EventHandler) else ents.waitables).append(w)
        ents.index()
        extra = [w.get_num_entities() for w in ents.waitables + ents.event_handlers]
        self._wait_set = _rclpy.WaitSet(
            len(ents.subscriptions) + sum(e.num_subscriptions for e in extra),
            len(ents.guards) + 2 + sum(e.num_guard_conditions for e in extra),  # + wake guard, SIGINT guard
            len(ents.timers) + sum(e.num_timers for e in extra),
            len(ents.clients) + sum(e.num_clients for e in extra),
            len(ents.services) + sum(e.num_services for e in extra),
            sum(e.num_events for e in extra),
            self._context.handle,
        )
        self._entities = ents
        return ents

    # ------------------------------------------------------------------ one wait
    def spin_once(self, timeout_sec: float | None = None) -> None:
        try:
            self._spin_once(timeout_sec)
        except InvalidHandle:
            self._entities = None  # an entity was destroyed under us: rebuild on the next wait

    def spin_once_until_future_complete(self, future: Any, timeout_sec: Any = None) -> None:
        """One wait, woken when ``future`` completes (what `spin_until_future_complete` calls)."""
        future.add_done_callback(lambda _: self.wake())
        self.spin_once(getattr(timeout_sec, "timeout", timeout_sec))  # a float or rclpy's TimeoutObject

    def _spin_once(self, timeout_sec: float | None) -> None:
        if self._is_shutdown:
            return
        if self._tasks:  # create_task appends under its lock and wakes the wait set
            self._run_tasks()
        ents = self._refresh()
        ws = self._wait_set
        timeout_ns = -1 if timeout_sec is None or timeout_sec < 0 else int(timeout_sec * 1e9)
        deferred = self._deferred
        if len(deferred) > MAX_DEFERRED:  # never busy long enough to drain them one by one: all now
            self.flush_deferred()
        if deferred:
            timeout_ns = 0  # only look: if nothing is ready, run one deferred item instead of blocking
        with self._context.handle:  # type: ignore[union-attr]
            ws.clear_entities()
            for handle in ents.sub_handles:
                ws.add_subscription(handle)
            for handle in ents.client_handles:
                ws.add_client(handle)
            now = time.monotonic()
            poll = now >= self._next_event_poll
            if poll:  # services (the parameter services, which no run calls) and QoS events: every EVENT_POLL_S
                for handle in ents.service_handles:
                    ws.add_service(handle)
            for handle in ents.timer_handles:
                ws.add_timer(handle)
            for handle in ents.guard_handles:
                ws.add_guard_condition(handle)
            ws.add_guard_condition(self._guard.handle)
            ws.add_guard_condition(self._sigint_gc.handle)
            for wt in ents.waitables:
                wt.add_to_wait_set(ws)
            events = ents.event_handlers if poll else []
            for wt in events:
                wt.add_to_wait_set(ws)
            if poll:
                self._next_event_poll = now + EVENT_POLL_S
            if ents.event_handlers or ents.services:  # wake for the next poll even if nothing else happens
                poll_ns = max(int((self._next_event_poll - now) * 1e9), 0)
                timeout_ns = poll_ns if timeout_ns < 0 else min(timeout_ns, poll_ns)
            ws.wait(timeout_ns)
            if self._is_shutdown:
                raise ShutdownException()
            if not self._context.ok():
                raise ExternalShutdownException()
            ready_waitables = [wt for wt in ents.waitables + events if wt.is_ready(ws)] if ents.waitables or events else ()
            # Ready pointers come in wait-set order, which is the entity order.
            timers_ready = ws.get_ready_entities("timer") if ents.timers else ()
            subs_ready = ws.get_ready_entities("subscription") if ents.subscriptions else ()
            guards_ready = ws.get_ready_entities("guard_condition") if ents.guards else ()
            clients_ready = ws.get_ready_entities("client") if ents.clients else ()
            services_ready = ws.get_ready_entities("service") if poll and ents.services else ()
        if deferred and not (ready_waitables or timers_ready or subs_ready or guards_ready or clients_ready
                             or services_ready):
            deferred.popleft()()
            return
        for wt in ready_waitables:
            _run_to_completion(wt.execute(wt.take_data()))
        by_pointer = ents.by_pointer
        if timers_ready:
            timers = by_pointer["timer"]
            for pointer in timers_ready:
                tmr = timers.get(pointer)
                if tmr is not None and tmr.handle.is_timer_ready():
                    tmr.handle.call_timer()
                    _run_to_completion(tmr.callback())
        for kind, ready, run in (("subscription", subs_ready, self._take_and_call),
                                 ("guard_condition", guards_ready, self._call_guard),
                                 ("client", clients_ready, self._resolve),
                                 ("service", services_ready, self._answer)):
            if ready:
                entities = by_pointer[kind]
                for pointer in ready:
                    entity = entities.get(pointer)
                    if entity is not None:
                        run(entity)

    @staticmethod
    def _call_guard(gc: Any) -> None:
        if gc.callback is not None:
            _run_to_completion(gc.callback())

    @staticmethod
    def _take_and_call(sub: Any) -> None:
        taken = sub.handle.take_message(sub.msg_type, sub.raw)
        if taken is None:
            return
        if sub._callback_type is Subscription.CallbackType.MessageOnly:
            _run_to_completion(sub.callback(taken[0]))
        else:
            _run_to_completion(sub.callback(*taken))

    def _resolve(self, cli: Any) -> None:
        header, response = cli.handle.take_response(cli.srv_type.Response)
        if header is None:
            return
        try:
            future = cli.get_pending_request(header.request_id.sequence_number)
        except KeyError:
            return  # the request was cancelled
        future._set_executor(self)
        future.set_result(response)

    @staticmethod
    def _answer(srv: Any) -> None:
        request, header = srv.handle.service_take_request(srv.srv_type.Request)
        if header is None:
            return
        response = _run_to_completion(srv.callback(request, srv.srv_type.Response()))
        srv.send_response(response, header)

    def _run_tasks(self) -> None:
        """Tasks made with create_task (rclpy's API; none of our nodes use it) run as rclpy runs them."""
        with self._tasks_lock:
            tasks = [t for t in self._tasks if not t[0].done()]
            self._tasks = tasks
        for task, _entity, _node in tasks:
            if not task.executing():
                task()
