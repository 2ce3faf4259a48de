"""The codecs' CDR bytes are what a real rclpy publisher puts on the wire for the same message.

One process, real DDS: for each hot contract type a publisher sends the rclpy message and then our
bytes (`Publisher.publish(bytes)`), and a `raw=True` subscription receives both; they must be equal
byte for byte (padding included, unlike `serialize_message`, which leaves it unwritten).
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest
from geometry_msgs.msg import AccelStamped, PoseArray
from nav_msgs.msg import Odometry, Path
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int32MultiArray

from helpers.node_process import local_node, spin_until
from monitoring_common.codec import coordinator_msgs, sim_time, tracker_msgs, world_msgs

pytestmark = pytest.mark.ros

QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _cases() -> list[tuple[type, object, bytes]]:
    """(type, rclpy message, our bytes) for random and edge-case values of each hot topic."""
    rng = np.random.default_rng(3)
    cases: list[tuple[type, object, bytes]] = []
    stats = tracker_msgs.MpcStats(tick=9, solve_time_s=0.003, iterations=12, status=0, fallbacks_total=1,
                                  fallbacks_by_cause={"timeout": 1}, cost_mode="adjacent", h_t=5, h_e=41,
                                  ellipsoids=(3, 8), solve_cpu_s=float("nan"))
    cases.append((Float64MultiArray, tracker_msgs.encode_mpc_stats(stats), tracker_msgs.encode_mpc_stats_cdr(stats)))
    for m in (0, 1, 2, 15, 200):
        tick = int(rng.integers(0, 10**6))
        pos, yaw = rng.normal(0, 20, (m, 2)), rng.uniform(-7, 7, m)
        cases.append((PoseArray, world_msgs.encode_target_poses(tick, pos, yaw),
                      world_msgs.encode_target_poses_cdr(tick, pos, yaw)))
        cases.append((PoseArray, world_msgs.encode_viewpoints(tick, pos, yaw, 1.0),
                      world_msgs.encode_viewpoints_cdr(tick, pos, yaw, 1.0)))
        ids = rng.integers(0, 300, m).tolist()
        cases.append((Int32MultiArray, coordinator_msgs.encode_assignment(tick, ids),
                      coordinator_msgs.encode_assignment_cdr(tick, ids)))
        cases.append((Int32MultiArray, world_msgs.encode_live_trackers(tick, ids),
                      world_msgs.encode_live_trackers_cdr(tick, ids)))
    for n in (1, 2, 41):
        tick = int(rng.integers(0, 10**6))
        states = rng.normal(0, 5, (n, 5))
        cases.append((Path, tracker_msgs.encode_plan(tick, states), tracker_msgs.encode_plan_cdr(tick, states)))
    for tracker in (0, 7, 123):
        tick = int(rng.integers(0, 10**6))
        state, accel = rng.normal(0, 3, 5), rng.normal(0, 1, 2)
        cases.append((Odometry, world_msgs.encode_odom(tracker, tick, state),
                      world_msgs.encode_odom_cdr(tracker, tick, state)))
        cases.append((AccelStamped, world_msgs.encode_cmd(tick, accel), world_msgs.encode_cmd_cdr(tick, accel)))
        visits = [(tracker, 4), (tracker + 1, 5)][: 1 + tracker % 2]
        cases.append((Int32MultiArray, coordinator_msgs.encode_visits(tick, visits),
                      coordinator_msgs.encode_visits_cdr(tick, visits)))
        cases.append((Clock, sim_time.clock_of_tick(tick), sim_time.clock_cdr_of_tick(tick)))
    return cases


@pytest.fixture
def node(ros_env: dict[str, str]) -> Iterator[tuple[Node, SingleThreadedExecutor]]:
    with local_node("cdr_wire") as pair:
        yield pair


def test_our_bytes_are_the_published_bytes(node: tuple[Node, SingleThreadedExecutor]) -> None:
    n, executor = node
    cases = _cases()
    received: dict[type, list[bytes]] = {}
    pubs = {}
    for cls in {c[0] for c in cases}:
        topic = f"/cdr_wire/{cls.__name__}"
        pubs[cls] = n.create_publisher(cls, topic, QOS)
        n.create_subscription(cls, topic, lambda data, cls=cls: received.setdefault(cls, []).append(data),
                              QOS, raw=True)
    deadline = time.monotonic() + 10
    while any(p.get_subscription_count() == 0 for p in pubs.values()) and time.monotonic() < deadline:
        time.sleep(0.05)
    for cls, msg, ours in cases:
        pubs[cls].publish(msg)
        pubs[cls].publish(ours)
    spin_until(executor, lambda: sum(map(len, received.values())) == 2 * len(cases), 10.0, "every message back")
    for cls in pubs:
        got = received[cls]
        sent = [ours for c, _msg, ours in cases if c is cls]
        assert got[0::2] == sent, f"{cls.__name__}: rclpy's publish put other bytes on the wire"
        assert got[1::2] == sent
