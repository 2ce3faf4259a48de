"""`LeanExecutor`: the single-threaded executor every node of the system spins (ros_main.run_node).

rclpy's SingleThreadedExecutor rebuilds its wait set on every wake-up (a
context manager per subscription, timer, service and QoS-event handler) and
wraps every callback it runs in a Task; in the lockstep nodes, which wake up
several times per 0.125 s tick, that bookkeeping cost more CPU than the
nodes' own work (docs/benchmarks/system.md).  This executor keeps its wait
set and entity lists between wake-ups (rebuilt only when the nodes' entities
change), runs every ready entity of one wait, and calls callbacks directly.

Semantics kept from rclpy: one message is taken per ready subscription per
wait (the rest wake the next wait), timers are checked with
`is_timer_ready` before they are called, services answer, clients resolve
their futures, QoS-event handlers (waitables) run, guard conditions call
their callbacks, SIGINT/shutdown raise ExternalShutdownException out of
`spin`, and exceptions of callbacks propagate.  A coroutine callback is run
to completion if it never suspends; one that awaits raises (none of our
nodes have one).
"""

from __future__ import annotations

import inspect
from collections.abc import Coroutine
from dataclasses import dataclass, field
from typing import Any

from rclpy.context import Context
from rclpy.exceptions import InvalidHandle
from rclpy.executors import Executor, ExternalShutdownException, ShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.subscription import Subscription


def _run_to_completion(result: Any) -> Any:
    """The value of a callback; a coroutine must finish without suspending."""
    if not inspect.iscoroutine(result):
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
    """What the nodes have, in the order the wait set holds it."""

    key: tuple[int, ...]
    subscriptions: list[Any] = field(default_factory=list)
    timers: list[Any] = field(default_factory=list)
    clients: list[Any] = field(default_factory=list)
    services: list[Any] = field(default_factory=list)
    guards: list[Any] = field(default_factory=list)
    waitables: list[Any] = field(default_factory=list)


class LeanExecutor(Executor):
    """Single-threaded executor with a reused wait set and direct callback calls (see the module doc)."""

    def __init__(self, *, context: Context | None = None) -> None:
        super().__init__(context=context)
        self._entities: _Entities | None = None
        self._wait_set: Any = None

    # ------------------------------------------------------------------ entities
    def _current_key(self) -> tuple[int, ...]:
        key: list[int] = []
        for node in self.get_nodes():
            for group in (node.subscriptions, node.timers, node.clients, node.services, node.guards, node.waitables):
                key.extend(id(e) for e in group)
                key.append(-1)  # group separator: moving an entity between groups changes the key
        return tuple(key)

    def _refresh(self) -> _Entities:
        key = self._current_key()
        if self._entities is not None and self._entities.key == key:
            return self._entities
        ents = _Entities(key)
        for node in self.get_nodes():
            ents.subscriptions.extend(node.subscriptions)
            ents.timers.extend(node.timers)
            ents.clients.extend(node.clients)
            ents.services.extend(node.services)
            ents.guards.extend(node.guards)
            ents.waitables.extend(node.waitables)
        num_events = sum(w.get_num_entities().num_events for w in ents.waitables)
        extra = [w.get_num_entities() for w in ents.waitables]
        self._wait_set = _rclpy.WaitSet(
            len(ents.subscriptions) + sum(e.num_subscriptions for e in extra),
            len(ents.guards) + 2 + sum(e.num_guard_conditions for e in extra),  # + wake guard, SIGINT guard
            len(ents.timers) + sum(e.num_timers for e in extra),
            len(ents.clients) + sum(e.num_clients for e in extra),
            len(ents.services) + sum(e.num_services for e in extra),
            num_events,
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

    def _spin_once(self, timeout_sec: float | None) -> None:
        if self._is_shutdown:
            return
        self._run_tasks()
        ents = self._refresh()
        ws = self._wait_set
        timeout_ns = -1 if timeout_sec is None or timeout_sec < 0 else int(timeout_sec * 1e9)
        with self._context.handle:
            ws.clear_entities()
            for sub in ents.subscriptions:
                ws.add_subscription(sub.handle)
            for cli in ents.clients:
                ws.add_client(cli.handle)
            for srv in ents.services:
                ws.add_service(srv.handle)
            for tmr in ents.timers:
                ws.add_timer(tmr.handle)
            for gc in ents.guards:
                ws.add_guard_condition(gc.handle)
            ws.add_guard_condition(self._guard.handle)
            ws.add_guard_condition(self._sigint_gc.handle)
            for wt in ents.waitables:
                wt.add_to_wait_set(ws)
            ws.wait(timeout_ns)
            if self._is_shutdown:
                raise ShutdownException()
            if not self._context.ok():
                raise ExternalShutdownException()
            ready_waitables = [wt for wt in ents.waitables if wt.is_ready(ws)]
            subs_ready = set(ws.get_ready_entities("subscription"))
            timers_ready = set(ws.get_ready_entities("timer"))
            guards_ready = set(ws.get_ready_entities("guard_condition"))
            clients_ready = set(ws.get_ready_entities("client"))
            services_ready = set(ws.get_ready_entities("service"))
        for wt in ready_waitables:
            _run_to_completion(wt.execute(wt.take_data()))
        for tmr in ents.timers:
            if tmr.handle.pointer in timers_ready and tmr.handle.is_timer_ready():
                tmr.handle.call_timer()
                _run_to_completion(tmr.callback())
        for sub in ents.subscriptions:
            if sub.handle.pointer in subs_ready:
                self._take_and_call(sub)
        for gc in ents.guards:
            if gc.handle.pointer in guards_ready and gc.callback is not None:
                _run_to_completion(gc.callback())
        for cli in ents.clients:
            if cli.handle.pointer in clients_ready:
                self._resolve(cli)
        for srv in ents.services:
            if srv.handle.pointer in services_ready:
                self._answer(srv)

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
