"""The `coordinator` node as a real process, fed by an in-test rclpy node (own Context).

The feeder publishes the map (latched /map/* via monitoring_common.codec.map_msgs),
then plays the world's part of the lockstep: odometry, target poses and
viewpoints per tick, and waits for the coordinator's assignments (/coordinator/assignments, every
tick; /tracker_<i>/assignment, the changes).
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64MultiArray, Int32MultiArray
from visualization_msgs.msg import MarkerArray

from coordinator import DEFAULT_PARAMS_FILE
from coordinator.assignment import Method, build_static_regions
from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.map_loading import load_map
from helpers.node_process import NodeProcess, spin_until
from monitoring_common.codec import map_msgs, qos
from monitoring_common.codec.coordinator_msgs import (
    VisitEvent,
    decode_assignment,
    decode_assignments,
    decode_partition,
    decode_visits,
)
from monitoring_common.codec.world_msgs import (
    encode_live_trackers,
    encode_odom,
    encode_target_poses,
    encode_viewpoints,
)
from monitoring_common.contract import ASSIGNMENTS, LIVE_TRACKERS

pytestmark = pytest.mark.ros

WALL_MAP = Path(__file__).parent / "data" / "coord_wall.yaml"
N_TRACKERS = 2
N_TARGETS = 3


class CoordinatorProcess(NodeProcess):
    """`python -m coordinator.node` with its output collected line by line."""

    def __init__(self, env: dict[str, str], params: list[str]):
        argv = [sys.executable, "-m", "coordinator.node", "--ros-args", "--params-file", str(DEFAULT_PARAMS_FILE)]
        super().__init__(argv, env, params)


class Feeder:
    """The world's side of the lockstep plus the map node's latched topics."""

    def __init__(self, free_space: FreeSpace, num_trackers: int):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("coordinator_test_feeder", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.assignments: dict[tuple[int, int], list[int]] = {}  # (tracker, tick) -> ids, /coordinator/assignments
        self.changes: list[list[tuple[int, list[int]]]] = [[] for _ in range(num_trackers)]  # /tracker_<i>/assignment
        self.visits: list[VisitEvent] = []
        self.visit_messages: list[list[VisitEvent]] = []  # one per message: every visit of one tick
        self.partition: np.ndarray | None = None
        n = self.node
        self.odom_pubs = [n.create_publisher(Odometry, f"/tracker_{i}/odom", qos.LOCKSTEP) for i in range(num_trackers)]
        self.poses_pub = n.create_publisher(PoseArray, "/targets/poses", qos.LOCKSTEP)
        self.views_pub = n.create_publisher(PoseArray, "/targets/viewpoints", qos.LOCKSTEP)
        self.live_pub = n.create_publisher(Int32MultiArray, LIVE_TRACKERS, qos.LOCKSTEP)
        n.create_subscription(Int32MultiArray, ASSIGNMENTS, self._on_assignments, qos.LOCKSTEP)
        for i in range(num_trackers):
            n.create_subscription(
                Int32MultiArray, f"/tracker_{i}/assignment", lambda m, i=i: self.changes[i].append(decode_assignment(m)),
                qos.LATCHED,
            )
        n.create_subscription(Int32MultiArray, "/coordinator/visits", self._on_visit, qos.RELIABLE)
        n.create_subscription(Int32MultiArray, "/coordinator/partition", self._on_partition, qos.LATCHED)
        self._map_pubs = self._publish_map(free_space)

    def _publish_map(self, fs: FreeSpace) -> list:
        n = self.node
        obstacles = n.create_publisher(MarkerArray, "/map/obstacles", qos.LATCHED)
        ellipsoids = n.create_publisher(MarkerArray, "/map/ellipsoids", qos.LATCHED)
        graph = n.create_publisher(Float64MultiArray, "/map/graph", qos.LATCHED)
        obstacles.publish(map_msgs.encode_obstacles(fs.obstacle_map))
        ellipsoids.publish(map_msgs.encode_ellipsoids(fs.graph.ellipsoids))
        graph.publish(map_msgs.encode_graph(fs.graph))
        return [obstacles, ellipsoids, graph]

    def _on_assignments(self, msg: Int32MultiArray) -> None:
        tick, rows = decode_assignments(msg)
        assert len(rows) == N_TRACKERS
        for tracker, ids in enumerate(rows):
            self.assignments[(tracker, tick)] = ids

    def _on_visit(self, msg: Int32MultiArray) -> None:
        visits = decode_visits(msg)
        self.visits.extend(visits)
        self.visit_messages.append(visits)

    def _on_partition(self, msg: Int32MultiArray) -> None:
        self.partition = decode_partition(msg)

    def spin_until(self, done: Callable[[], bool], timeout_s: float, what: str) -> None:
        spin_until(self.executor, done, timeout_s, what)

    def tick(self, tick: int, tracker_xy: dict[int, tuple[float, float]], targets: np.ndarray, eta: np.ndarray,
             live: bool = False) -> None:
        """Publish tick k like the world (odometry of the given trackers, with `live` also them as the live
        set, then poses, viewpoints)."""
        for i, (x, y) in tracker_xy.items():
            self.odom_pubs[i].publish(encode_odom(i, tick, np.array([x, y, 0.0, 0.0, 0.0])))
        if live:
            self.live_pub.publish(encode_live_trackers(tick, list(tracker_xy)))
        self.poses_pub.publish(encode_target_poses(tick, targets, eta))
        self.views_pub.publish(encode_viewpoints(tick, targets, eta, 1.0))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def _free_space() -> FreeSpace:
    return build_free_space(load_map(WALL_MAP), spacing=1.0)


def _start(ros_env: dict[str, str], method: str, seed: int = 3,
           extra: tuple[str, ...] = ()) -> tuple[CoordinatorProcess, Feeder, FreeSpace]:
    fs = _free_space()
    proc = CoordinatorProcess(
        ros_env,
        [
            f"method:={method}",
            f"seed:={seed}",
            f"num_trackers:={N_TRACKERS}",
            f"num_targets:={N_TARGETS}",
            "w_staleness_mps:=8",  # an integer for a float parameter is accepted
            *extra,
        ],
    )
    feeder = Feeder(fs, N_TRACKERS)
    try:
        feeder.spin_until(lambda: proc.has("ready") or proc.proc.poll() is not None, 60, "coordinator ready")
        assert proc.proc.poll() is None, proc.output()
    except BaseException:
        feeder.close()
        proc.stop()
        raise
    return proc, feeder, fs


def _run_tick(feeder: Feeder, tick: int, trackers: dict[int, tuple[float, float]], targets, eta,
              live: bool = False) -> list[list[int]]:
    feeder.tick(tick, trackers, targets, eta, live)
    feeder.spin_until(
        lambda: all((i, tick) in feeder.assignments for i in range(N_TRACKERS)), 10, f"assignments of tick {tick}"
    )
    return [feeder.assignments[(i, tick)] for i in range(N_TRACKERS)]


TARGETS = np.array([[-4.0, -1.5], [-6.0, 4.0], [5.0, 3.0]])
ETA_DOWN = np.full(N_TARGETS, -math.pi / 2)
ABOVE, BELOW = (-4.0, 1.5), (2.0, -4.0)


def test_liveness_visits_and_path_based_assignment(ros_env: dict[str, str]) -> None:
    proc, feeder, _fs = _start(ros_env, "dynamic-ellipsoid")
    try:
        feeder.spin_until(lambda: feeder.partition is not None, 10, "latched partition")
        assert feeder.partition is not None and (feeder.partition == -1).all()
        both = {0: ABOVE, 1: BELOW}
        for k in range(4):
            a = _run_tick(feeder, k, both, TARGETS, ETA_DOWN)
            # target 0 is below the wall: tracker 1 is nearer by path although tracker 0 is nearer in a line
            assert 0 in a[1] and sorted(a[0] + a[1]) == [0, 1, 2]
        # tracker 1 goes silent after tick 3: with odom_timeout_s = 0.5 (4 ticks) it is live up to tick 7
        for k in range(4, 8):
            a = _run_tick(feeder, k, {0: ABOVE}, TARGETS, ETA_DOWN)
            assert 0 in a[1]
        for k in range(8, 11):
            a = _run_tick(feeder, k, {0: ABOVE}, TARGETS, ETA_DOWN)
            assert a[1] == [] and sorted(a[0]) == [0, 1, 2]
        feeder.spin_until(lambda: proc.has("tracker_1 not live at tick 8"), 5, "the not-live warning")
        # it returns: work again from that tick
        below_target0 = (-4.0, -2.5)  # 1 m below target 0, inside its cone (eta points down)
        a = _run_tick(feeder, 11, {0: ABOVE, 1: below_target0}, TARGETS, ETA_DOWN)
        assert 0 in a[1] and sorted(a[0] + a[1]) == [0, 1, 2]
        feeder.spin_until(lambda: any(v.tick == 11 for v in feeder.visits), 5, "visit event of tick 11")
        assert [v for v in feeder.visits if v.tick == 11] == [VisitEvent(tick=11, tracker=1, target=0)]
        assert all(v.tick == 11 for v in feeder.visits), "no visit before tracker 1 came below target 0"
        assert feeder.visit_messages == [[VisitEvent(tick=11, tracker=1, target=0)]], "no message on ticks without visits"
        feeder.spin_until(lambda: proc.has("tracker_1 live at tick 11"), 5, "the live-again message")
        _check_the_changes(feeder, 12)
    finally:
        feeder.close()
        code = proc.stop()
    assert code == 0, proc.output()


def _check_the_changes(feeder: Feeder, ticks: int) -> None:
    """/tracker_<i>/assignment carries tracker i's first tick and every tick its list changed (from
    /coordinator/assignments), and a late subscriber gets the current one (latched, depth 1)."""
    for i in range(N_TRACKERS):
        _check_tracker_changes(feeder, i, ticks)


def _check_tracker_changes(feeder: Feeder, i: int, ticks: int) -> None:
    every = [(k, feeder.assignments[(i, k)]) for k in range(ticks)]
    expected = [(k, ids) for j, (k, ids) in enumerate(every) if j == 0 or ids != every[j - 1][1]]
    feeder.spin_until(lambda: len(feeder.changes[i]) >= len(expected), 5, f"tracker_{i}'s changes")
    assert feeder.changes[i] == expected, i
    assert 1 < len(expected) < ticks, "the test changes some assignments, not all"
    late: list[tuple[int, list[int]]] = []
    feeder.node.create_subscription(
        Int32MultiArray, f"/tracker_{i}/assignment", lambda m: late.append(decode_assignment(m)), qos.LATCHED
    )
    feeder.spin_until(lambda: bool(late), 5, f"the latched assignment of tracker_{i}")
    time.sleep(0.2)
    feeder.executor.spin_once(timeout_sec=0.1)
    assert late == expected[-1:], i


def test_a_tracker_the_world_lost_holds_up_no_tick(ros_env: dict[str, str]) -> None:
    """With /world/live_trackers the coordinator waits only for the odometry of the trackers the world holds
    live: tracker 1 lost at tick 3 costs no grace wait (30 s here, longer than the 10 s the test allows)."""
    proc, feeder, _fs = _start(ros_env, "dynamic-ellipsoid", extra=("odom_grace_s:=30.0",))
    try:
        for k in range(3):
            _run_tick(feeder, k, {0: ABOVE, 1: BELOW}, TARGETS, ETA_DOWN, live=True)
        started = time.monotonic()
        for k in range(3, 6):
            _run_tick(feeder, k, {0: ABOVE}, TARGETS, ETA_DOWN, live=True)
        assert time.monotonic() - started < 10.0
    finally:
        feeder.close()
        code = proc.stop()
    assert code == 0, proc.output()


def test_static_partition_matches_the_core(ros_env: dict[str, str]) -> None:
    proc, feeder, fs = _start(ros_env, "static-ellipsoid", seed=5)
    try:
        feeder.spin_until(lambda: feeder.partition is not None, 10, "latched partition")
        expected = build_static_regions(fs.graph, Method.STATIC_ELLIPSOID, N_TRACKERS, seed=5)
        np.testing.assert_array_equal(feeder.partition, expected.owner_of_ellipsoid)
        a = _run_tick(feeder, 0, {0: ABOVE, 1: BELOW}, TARGETS, ETA_DOWN)
        assert sorted(a[0] + a[1]) == [0, 1, 2]
    finally:
        feeder.close()
        code = proc.stop()
    assert code == 0, proc.output()


@pytest.mark.parametrize(
    "param, message",
    [
        ("method:=voronoi", "error: coordinator parameter 'method' = 'voronoi': expected one of dynamic-ellipsoid"),
        ("w_staleness_mps:=fast", "error: coordinator parameter 'w_staleness_mps' = 'fast': expected a finite number"),
        ("r_max_m:=-1.0", "error: coordinator parameter 'r_max_m' = -1.0: must be > 0"),
        ("num_trackers:=two", "error: coordinator parameter 'num_trackers': expected an integer"),
    ],
)
def test_bad_parameter_is_one_line_and_exit_2(ros_env: dict[str, str], param: str, message: str) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "coordinator.node", "--ros-args", "-p", param],
        env=ros_env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2, result.stderr
    assert message in result.stderr
    assert "Traceback" not in result.stderr
