"""monitoring_common.lean_executor.LeanExecutor: what the nodes rely on, in one process with real DDS.

Two Contexts per test: the node under test spins on the executor under test in the first (LeanExecutor,
and rclpy's SingleThreadedExecutor that MONITORING_EXECUTOR=rclpy switches back to: both must keep the
same semantics), a peer on rclpy's SingleThreadedExecutor in the second, so messages and service calls
really cross the middleware.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from dataclasses import dataclass

import pytest
import rclpy
from rcl_interfaces.srv import GetParameters
from rclpy.context import Context
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from std_msgs.msg import Int32

from ellipsoid_map.errors import ConfigError
from helpers.node_process import spin_until
from monitoring_common.lean_executor import (
    EXECUTOR_ENV,
    MAX_DEFERRED,
    LeanExecutor,
    check_rclpy_version,
    defer_or_run,
    make_executor,
)

pytestmark = pytest.mark.ros


@dataclass
class Pair:
    node: Node
    executor: LeanExecutor | SingleThreadedExecutor
    peer: Node
    peer_executor: SingleThreadedExecutor

    def spin_both_until(self, done, timeout_s: float, what: str) -> None:  # type: ignore[no-untyped-def]
        def done_after_peer() -> bool:
            self.peer_executor.spin_once(timeout_sec=0.0)
            return bool(done())

        spin_until(self.executor, done_after_peer, timeout_s, what)


@pytest.fixture(params=["lean", "rclpy"])
def pair(ros_env: dict[str, str], request: pytest.FixtureRequest) -> Iterator[Pair]:
    contexts = [Context(), Context()]
    for c in contexts:
        rclpy.init(context=c)
    node = Node("lean_under_test", context=contexts[0])
    peer = Node("lean_peer", context=contexts[1])
    ex, peer_ex = make_executor(contexts[0], request.param), SingleThreadedExecutor(context=contexts[1])
    ex.add_node(node)
    peer_ex.add_node(peer)
    try:
        yield Pair(node, ex, peer, peer_ex)
    finally:
        for n, e, c in ((node, ex, contexts[0]), (peer, peer_ex, contexts[1])):
            e.shutdown()
            n.destroy_node()
            if c.ok():
                rclpy.shutdown(context=c)


def test_subscription_created_while_spinning_gets_every_message(pair: Pair) -> None:
    got: list[int] = []
    pub = pair.peer.create_publisher(Int32, "/lean/numbers", 100)
    # Created after the executor has built its wait set: rclpy's wake-up makes it rebuild.
    spin_until(pair.executor, lambda: True, 1.0, "one wait")
    pair.node.create_subscription(Int32, "/lean/numbers", lambda m: got.append(m.data), 100)
    pair.spin_both_until(lambda: pub.get_subscription_count() > 0, 20.0, "discovery")
    for i in range(50):
        pub.publish(Int32(data=i))
    pair.spin_both_until(lambda: len(got) == 50, 20.0, "50 messages")
    assert got == list(range(50))


def test_subscription_destroyed_in_its_callback_stops_cleanly(pair: Pair) -> None:
    got: list[int] = []
    pub = pair.peer.create_publisher(Int32, "/lean/once", 100)

    def once(msg: Int32) -> None:
        got.append(msg.data)
        pair.node.destroy_subscription(sub)

    sub = pair.node.create_subscription(Int32, "/lean/once", once, 100)
    pair.spin_both_until(lambda: pub.get_subscription_count() > 0, 20.0, "discovery")
    for i in range(5):
        pub.publish(Int32(data=i))
    pair.spin_both_until(lambda: bool(got), 20.0, "the first message")
    for _ in range(20):
        pair.executor.spin_once(timeout_sec=0.01)
    assert got == [0]


def test_one_shot_timer_fires_once_per_reset(pair: Pair) -> None:
    fired: list[int] = []

    def on_timer() -> None:
        fired.append(1)
        timer.cancel()

    timer = pair.node.create_timer(0.01, on_timer, autostart=False)
    spin_until(pair.executor, lambda: True, 1.0, "one wait")
    assert fired == []
    timer.reset()
    spin_until(pair.executor, lambda: len(fired) == 1, 5.0, "the timer")
    for _ in range(10):
        pair.executor.spin_once(timeout_sec=0.02)
    assert fired == [1]  # cancelled in its callback: no second call


def test_several_nodes_on_one_executor_each_get_their_messages_and_timers(pair: Pair) -> None:
    """Nodes hosted together (tracker_mpc.host): same name in different namespaces, each with its own
    subscription and timer, on one executor.  A node busy with a burst of slow callbacks does not starve
    another node's timer, and bursts to several nodes are taken in turns (one message per ready
    subscription per wait), not one node's queue after the other."""
    import time

    context = pair.node.context
    hosted = [Node("hosted", namespace=f"/n{i}", context=context) for i in range(3)]
    got: list[list[int]] = [[] for _ in hosted]
    order: list[int] = []
    ticks = [0, 0, 0]

    def on_msg(i: int, m: Int32) -> None:
        got[i].append(m.data)
        order.append(i)
        if i == 0:
            time.sleep(0.02)  # node 0 is slow (a tracker's solve)

    def on_timer(i: int) -> None:
        ticks[i] += 1

    try:
        for i, n in enumerate(hosted):
            assert n.get_fully_qualified_name() == f"/n{i}/hosted"
            n.create_subscription(Int32, "numbers", lambda m, i=i: on_msg(i, m), 100)
            n.create_timer(0.05, lambda i=i: on_timer(i))
            pair.executor.add_node(n)
        pubs = [pair.peer.create_publisher(Int32, f"/n{i}/numbers", 100) for i in range(3)]
        pair.spin_both_until(lambda: all(p.get_subscription_count() > 0 for p in pubs), 20.0, "discovery")
        time.sleep(0.5)  # let every writer match its reader before the burst
        before = list(ticks)
        for k in range(30):
            for p in pubs:
                p.publish(Int32(data=k))
        started = time.monotonic()
        pair.spin_both_until(lambda: all(len(g) == 30 for g in got), 30.0, "30 messages per node")
        busy_s = time.monotonic() - started
    finally:
        for n in hosted:
            pair.executor.remove_node(n)
            n.destroy_node()
    assert got == [list(range(30))] * 3
    assert busy_s >= 0.5  # node 0's 30 slow callbacks
    for i in (1, 2):  # the other nodes' timers kept firing meanwhile
        assert ticks[i] - before[i] >= int(busy_s / 0.05) // 2, (ticks, before, busy_s)
    # Turns: when node 0 (the slow one) has its 15th message, the others are at least that far as well.
    at = [k for k, i in enumerate(order) if i == 0][14]
    assert all(order[: at + 1].count(i) >= 14 for i in (1, 2)), order


def test_parameter_service_answers(pair: Pair) -> None:
    pair.node.declare_parameter("answer", 42)
    client = pair.peer.create_client(GetParameters, "/lean_under_test/get_parameters")
    pair.spin_both_until(client.service_is_ready, 20.0, "the parameter service")
    future = client.call_async(GetParameters.Request(names=["answer"]))
    pair.spin_both_until(future.done, 20.0, "the response")
    assert future.result().values[0].integer_value == 42


def test_incompatible_qos_event_reaches_its_callback(pair: Pair) -> None:
    """QoS events are polled (EVENT_POLL_S), not lost."""
    events: list[object] = []
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    pair.node.create_subscription(Int32, "/lean/qos", lambda m: None, reliable,
                                  event_callbacks=SubscriptionEventCallbacks(incompatible_qos=events.append))
    pair.peer.create_publisher(Int32, "/lean/qos", best_effort)
    pair.spin_both_until(lambda: bool(events), 20.0, "the incompatible-QoS event")


def test_spin_until_future_complete(pair: Pair) -> None:
    future = Future()
    pair.node.create_timer(0.05, lambda: None if future.done() else future.set_result("done"))
    pair.executor.spin_until_future_complete(future, timeout_sec=10.0)
    assert future.result() == "done"


def test_callback_exception_propagates_out_of_spin(pair: Pair) -> None:
    def boom() -> None:
        raise RuntimeError("callback failed on purpose")

    pair.node.create_timer(0.01, boom)
    with pytest.raises(RuntimeError, match="callback failed on purpose"):
        for _ in range(200):
            pair.executor.spin_once(timeout_sec=0.05)


def test_shutdown_in_a_callback_ends_spin(pair: Pair) -> None:
    pair.node.create_timer(0.01, lambda: rclpy.shutdown(context=pair.node.context))
    pair.executor.spin()  # returns: the context is no longer ok
    assert not pair.node.context.ok()


def test_shutdown_while_waiting_raises_external_shutdown(pair: Pair) -> None:
    """What SIGINT does to a node: run_node treats this exception as a clean end."""
    stopper = threading.Timer(0.3, lambda: rclpy.shutdown(context=pair.node.context))
    stopper.start()
    try:
        with pytest.raises(ExternalShutdownException):
            pair.executor.spin()  # nothing to do: blocked in the wait when the shutdown comes
    finally:
        stopper.join()


def test_deferred_work_waits_until_nothing_is_ready(pair: Pair) -> None:
    """`defer_or_run`: under LeanExecutor the work runs only when a wait finds nothing ready (one item per
    wait, in order), so a burst of messages is handled before it; under rclpy's executor it runs at once."""
    log: list[str] = []
    pub = pair.peer.create_publisher(Int32, "/lean/deferred", 100)
    pair.node.create_subscription(Int32, "/lean/deferred", lambda m: log.append(f"msg {m.data}"), 100)
    pair.spin_both_until(lambda: pub.get_subscription_count() > 0, 20.0, "discovery")
    for i in range(3):
        pub.publish(Int32(data=i))
    pair.spin_both_until(lambda: len(log) == 1, 20.0, "the first message")
    for name in ("a", "b"):
        defer_or_run(pair.node, lambda name=name: log.append(f"deferred {name}"))
    pair.spin_both_until(lambda: len(log) == 5, 20.0, "the messages and the deferred work")
    if isinstance(pair.executor, LeanExecutor):
        assert log == ["msg 0", "msg 1", "msg 2", "deferred a", "deferred b"]
    else:
        assert log[1:3] == ["deferred a", "deferred b"]  # run at once, before the other messages


def test_flush_deferred_runs_what_is_left(pair: Pair) -> None:
    if not isinstance(pair.executor, LeanExecutor):
        pytest.skip("deferring is LeanExecutor's")
    done: list[int] = []
    for i in range(3):
        pair.executor.defer(lambda i=i: done.append(i))
    pair.executor.spin_once(timeout_sec=1.0)  # nothing ready: one item
    assert done == [0]
    pair.executor.flush_deferred()
    assert done == [0, 1, 2]
    pair.executor.flush_deferred()  # nothing left: nothing runs twice
    assert done == [0, 1, 2]


def test_too_many_deferred_items_run_before_the_next_wait(pair: Pair) -> None:
    """A node that is never idle long enough (the world stepping with no live tracker) cannot pile them up."""
    if not isinstance(pair.executor, LeanExecutor):
        pytest.skip("deferring is LeanExecutor's")
    done: list[int] = []
    for i in range(MAX_DEFERRED + 1):
        pair.executor.defer(lambda i=i: done.append(i))
    pair.executor.spin_once(timeout_sec=1.0)
    assert done == list(range(MAX_DEFERRED + 1))


def test_make_executor_chooses_by_name_or_environment(ros_env: dict[str, str],
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    context = Context()
    rclpy.init(context=context)
    try:
        made = []
        for choice, env, kind in [("lean", None, LeanExecutor), ("rclpy", None, SingleThreadedExecutor),
                                  (None, "rclpy", SingleThreadedExecutor), (None, None, LeanExecutor)]:
            if env is None:
                monkeypatch.delenv(EXECUTOR_ENV, raising=False)
            else:
                monkeypatch.setenv(EXECUTOR_ENV, env)
            made.append(make_executor(context, choice))
            assert type(made[-1]) is kind
        with pytest.raises(ConfigError, match="MONITORING_EXECUTOR='multi': expected one of lean, rclpy"):
            make_executor(context, "multi")
        for executor in made:
            executor.shutdown()
    finally:
        rclpy.shutdown(context=context)


def test_rclpy_version_guard(monkeypatch: pytest.MonkeyPatch) -> None:
    check_rclpy_version()  # the installed rclpy is the one it was written for
    check_rclpy_version("7.1.9")
    with pytest.raises(ConfigError, match=r"rclpy 7\.1\.x .*found 8\.0\.0; set MONITORING_EXECUTOR=rclpy"):
        check_rclpy_version("8.0.0")
    monkeypatch.setenv("ROS_DISTRO", "jazzy")
    check_rclpy_version("")  # no package metadata (a source build): trust ROS_DISTRO
    monkeypatch.setenv("ROS_DISTRO", "rolling")
    with pytest.raises(ConfigError, match="found an unknown rclpy"):
        check_rclpy_version("")
