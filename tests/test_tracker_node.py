"""The `tracker_mpc` node as a real process (namespace /tracker_1), fed by an in-test rclpy node.

The feeder publishes the latched map topics and plays the world's and the
coordinator's part of the lockstep: odometry, target poses, viewpoints and
the assignments of each tick (/coordinator/assignments, the tracker takes its own row); it integrates the tracker's commands with the
RK4 plant and checks that cmd_accel, plan and mpc_stats answer the right ticks.
"""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Callable

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import AccelStamped, PoseArray
from nav_msgs.msg import Odometry, Path
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from std_msgs.msg import Float64MultiArray, Int32MultiArray
from visualization_msgs.msg import MarkerArray

from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.map_loading import load_map
from ellipsoid_map.unicycle import integrate_unicycle
from helpers.node_process import NodeProcess, spin_until
from monitoring_common.codec import map_msgs, qos
from monitoring_common.codec.coordinator_msgs import encode_assignments
from monitoring_common.codec.tracker_msgs import MpcStats, decode_mpc_stats, decode_plan
from monitoring_common.codec.world_msgs import decode_cmd, encode_odom, encode_target_poses, encode_viewpoints
from monitoring_common.contract import ASSIGNMENTS
from tracker_mpc import DEFAULT_PARAMS_FILE

pytestmark = pytest.mark.ros

INDEX = 1
NS = f"/tracker_{INDEX}"


class TrackerProcess(NodeProcess):
    """`python -m tracker_mpc.node` in its namespace."""

    def __init__(self, env: dict[str, str], params: list[str]):
        argv = [sys.executable, "-m", "tracker_mpc.node", "--ros-args", "-r", f"__ns:={NS}",
                "--params-file", str(DEFAULT_PARAMS_FILE)]
        super().__init__(argv, env, params)


class Feeder:
    """Map node + world + coordinator, as far as one tracker sees them."""

    def __init__(self, free_space: FreeSpace):
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("tracker_test_feeder", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        n = self.node
        self.odom_pub = n.create_publisher(Odometry, f"{NS}/odom", qos.LOCKSTEP)
        self.assign_pub = n.create_publisher(Int32MultiArray, ASSIGNMENTS, qos.LOCKSTEP)
        self.poses_pub = n.create_publisher(PoseArray, "/targets/poses", qos.LOCKSTEP)
        self.views_pub = n.create_publisher(PoseArray, "/targets/viewpoints", qos.LOCKSTEP)
        self.cmds: list[tuple[int, np.ndarray]] = []
        self.plans: list[tuple[int, np.ndarray]] = []
        self.stats: list[MpcStats] = []
        n.create_subscription(AccelStamped, f"{NS}/cmd_accel", lambda m: self.cmds.append(decode_cmd(m)), qos.LOCKSTEP)
        n.create_subscription(Path, f"{NS}/plan", lambda m: self.plans.append(decode_plan(m)), qos.RELIABLE)
        n.create_subscription(Float64MultiArray, f"{NS}/mpc_stats", lambda m: self.stats.append(decode_mpc_stats(m)),
                              qos.RELIABLE)
        self._map_pubs = []
        for topic, msg in (
            ("/map/obstacles", map_msgs.encode_obstacles(free_space.obstacle_map)),
            ("/map/ellipsoids", map_msgs.encode_ellipsoids(free_space.graph.ellipsoids)),
            ("/map/graph", map_msgs.encode_graph(free_space.graph)),
        ):
            pub = n.create_publisher(Float64MultiArray if topic == "/map/graph" else MarkerArray, topic, qos.LATCHED)
            pub.publish(msg)
            self._map_pubs.append(pub)

    def spin_until(self, done: Callable[[], bool], timeout_s: float, what: str, proc: TrackerProcess | None = None) -> None:
        detail = (lambda: f"; tracker output:\n{proc.output()}") if proc is not None else None
        spin_until(self.executor, done, timeout_s, what, detail)

    def world_tick(self, tick: int, state: np.ndarray, targets: np.ndarray, headings: np.ndarray, eta: np.ndarray) -> None:
        self.odom_pub.publish(encode_odom(INDEX, tick, state))
        self.poses_pub.publish(encode_target_poses(tick, targets, headings))
        self.views_pub.publish(encode_viewpoints(tick, targets, eta, 1.0))

    def assign(self, tick: int, ids: list[int]) -> None:
        """/coordinator/assignments of tick k: `ids` in this tracker's row, target 0 in the others'."""
        self.assign_pub.publish(encode_assignments(tick, [[0], ids, [0]]))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture(scope="module")
def free_space() -> FreeSpace:
    return build_free_space(load_map("jagged"))


def test_lockstep_answers_every_tick(ros_env, free_space: FreeSpace) -> None:
    rng = np.random.default_rng(7)
    start, target = free_space.obstacle_map.sample_free(rng, 2, margin=1.0)
    targets = np.array([target, target + [0.5, 0.5]])
    headings, eta = np.array([0.0, 1.0]), np.array([0.5, -1.0])
    proc = TrackerProcess(ros_env, [f"tracker_index:={INDEX}", "codegen:=false", "assignment_grace_s:=0.3"])
    feeder = Feeder(free_space)
    try:
        feeder.spin_until(lambda: proc.has(f"tracker_{INDEX} ready"), 90, "the tracker's ready line", proc)
        state = np.array([start[0], start[1], 0.3, 0.0, 0.0])
        for tick in range(6):
            feeder.world_tick(tick, state, targets, headings, eta)
            if tick != 3:  # tick 3: no assignment; the tracker answers after the grace with the newest one
                feeder.assign(tick, [0])
            feeder.spin_until(lambda t=tick: any(k == t for k, _ in feeder.cmds), 30, f"cmd_accel of tick {tick}")
            accel = next(a for k, a in feeder.cmds if k == tick)
            state = integrate_unicycle(state, accel, 0.125, 10)
        # a stale tick (older than the newest answered) gets no answer
        feeder.world_tick(2, state, targets, headings, eta)
        feeder.assign(2, [0])
        feeder.spin_until(lambda: len(feeder.plans) >= 6 and len(feeder.stats) >= 6, 10, "plans and stats")
        end = time.monotonic() + 0.5
        feeder.spin_until(lambda: time.monotonic() > end, 2, "a quiet moment")
    finally:
        feeder.close()
        code = proc.stop()
    assert code == 0, proc.output()
    assert [k for k, _ in feeder.cmds] == list(range(6))
    assert [k for k, _ in feeder.plans] == list(range(6))
    assert [s.tick for s in feeder.stats] == list(range(6))
    assert all(s.status == 0 for s in feeder.stats), proc.output()
    assert {s.cost_mode for s in feeder.stats} <= {"waypoint", "adjacent", "viewpoint"}
    assert all(s.solve_time_s > 0 and s.iterations > 0 for s in feeder.stats)
    assert all(plan.shape == (41, 3) for _, plan in feeder.plans)
    np.testing.assert_allclose(feeder.plans[0][1][0, :2], start, atol=1e-9)  # the plan starts at the state
    assert any("no assignment for tick 3" in line for line in proc.lines), proc.output()
    assert all(np.abs(a[0]) <= 1.0 + 1e-9 and np.abs(a[1]) <= 2.0 + 1e-9 for _, a in feeder.cmds)
    assert np.hypot(*(state[:2] - start)) > 0.01  # it moved


def test_no_assignment_brakes(ros_env, free_space: FreeSpace) -> None:
    rng = np.random.default_rng(8)
    start = free_space.obstacle_map.sample_free(rng, 1, margin=1.5)[0]
    proc = TrackerProcess(ros_env, [f"tracker_index:={INDEX}", "codegen:=false", "assignment_grace_s:=0.2"])
    feeder = Feeder(free_space)
    try:
        feeder.spin_until(lambda: proc.has(f"tracker_{INDEX} ready"), 90, "the tracker's ready line", proc)
        state = np.array([start[0], start[1], 0.0, 1.0, 0.0])
        for tick in range(3):
            feeder.world_tick(tick, state, np.zeros((1, 2)), np.zeros(1), np.zeros(1))
            feeder.assign(tick, [])  # the others' rows name target 0: braking shows it read its own
            feeder.spin_until(lambda t=tick: any(k == t for k, _ in feeder.cmds), 30, f"cmd_accel of tick {tick}")
            state = integrate_unicycle(state, feeder.cmds[-1][1], 0.125, 10)
        feeder.spin_until(lambda: len(feeder.stats) >= 3, 10, "stats")
        # a message without this tracker's row: one line, exit 2
        feeder.assign_pub.publish(encode_assignments(3, [[0]]))
        feeder.spin_until(lambda: proc.proc.poll() is not None, 10, "the tracker's exit", proc)
    finally:
        feeder.close()
        code = proc.stop()
    assert all(a[0] < 0 for _, a in feeder.cmds)  # braking
    assert {s.cost_mode for s in feeder.stats} == {"hold"}
    assert code == 2, proc.output()
    assert (f"error: assignments message: tracker index {INDEX} out of range (the message has 1 trackers)"
            in proc.output()), proc.output()
    assert "Traceback" not in proc.output()


def test_bad_parameter_is_one_line_and_exit_2(ros_env) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "tracker_mpc.node", "--ros-args", "-r", f"__ns:={NS}", "-p", "solver:=snopt"],
        env=ros_env, capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2
    assert "error: tracker_mpc parameter 'solver' = 'snopt': expected one of fatrop, ipopt" in proc.stderr
    assert "Traceback" not in proc.stderr
