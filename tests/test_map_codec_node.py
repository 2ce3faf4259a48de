"""Map codec round trip (exact) and the map node with a late-joining subscriber (real process)."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.map_loading import load_map
from monitoring_common.codec.map_msgs import (
    decode_ellipsoids,
    decode_graph,
    decode_obstacles,
    encode_ellipsoids,
    encode_graph,
    encode_obstacles,
)
from monitoring_common.lean_executor import EXECUTOR_ENV, EXECUTORS
from monitoring_common.map_listener import MapListener
from monitoring_common.middleware_sched import MIDDLEWARE_SCHED_ENV


@pytest.fixture(scope="module", params=["jagged", "box3d"])
def free_space(request: pytest.FixtureRequest) -> FreeSpace:
    return build_free_space(load_map(request.param), spacing=1.0 if request.param == "jagged" else 2.0)


def test_encode_then_decode_is_exact(free_space: FreeSpace) -> None:
    ells = decode_ellipsoids(encode_ellipsoids(free_space.ellipsoids))
    assert len(ells) == len(free_space.ellipsoids)
    for a, b in zip(free_space.ellipsoids, ells):
        assert np.array_equal(a.center, b.center) and np.array_equal(a.shape, b.shape)
    graph = decode_graph(encode_graph(free_space.graph), ells)
    assert [(e.i, e.j, e.weight) for e in graph.edges] == [(e.i, e.j, e.weight) for e in free_space.graph.edges]
    assert all(np.array_equal(a.point, b.point) for a, b in zip(graph.edges, free_space.graph.edges))
    assert np.array_equal(graph.dist, free_space.graph.dist)
    om = decode_obstacles(encode_obstacles(free_space.obstacle_map))
    assert np.array_equal(om.bounds, free_space.obstacle_map.bounds)
    assert om.name == free_space.obstacle_map.name
    assert len(om.convex_obstacles) == len(free_space.obstacle_map.convex_obstacles)
    rng = np.random.default_rng(0)
    lo, hi = om.bounds[:, 0], om.bounds[:, 1]
    pts = rng.uniform(lo, hi, size=(2000, om.dim))
    assert np.array_equal(om.in_obstacle(pts), free_space.obstacle_map.in_obstacle(pts))


def test_ellipsoid_markers_show_the_principal_axes(free_space: FreeSpace) -> None:
    msg = encode_ellipsoids(free_space.ellipsoids)
    e, m = free_space.ellipsoids[0], msg.markers[0]
    semi, rot = e.principal_axes()
    q = m.pose.orientation
    # rotate the marker's x axis by its quaternion: it must be the first principal axis
    x_axis = np.array([1 - 2 * (q.y**2 + q.z**2), 2 * (q.x * q.y + q.w * q.z), 2 * (q.x * q.z - q.w * q.y)])
    assert abs(abs(x_axis[: e.dim] @ rot[:, 0]) - 1.0) < 1e-9
    assert m.scale.x == pytest.approx(2 * semi[0]) and m.ns.startswith("ellipsoid_")


@pytest.mark.parametrize("executor", EXECUTORS)
def test_late_subscriber_still_receives_the_map(ros_env: dict[str, str], tmp_path, executor: str) -> None:  # type: ignore[no-untyped-def]
    log = open(tmp_path / "map_node.log", "w")
    proc = subprocess.Popen(
        [sys.executable, "-m", "map_publisher.node", "--ros-args", "-p", "map_file:=jagged"],
        env={**ros_env, EXECUTOR_ENV: executor}, stdout=log, stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 60
        while "ready" not in (tmp_path / "map_node.log").read_text():
            assert proc.poll() is None, (tmp_path / "map_node.log").read_text()
            assert time.monotonic() < deadline
            time.sleep(0.2)
        time.sleep(1.0)  # the map was published before this subscriber existed
        context = Context()
        rclpy.init(context=context)
        try:
            node = rclpy.create_node("late_subscriber", context=context)
            got: list[FreeSpace] = []
            MapListener(node, got.append)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            deadline = time.monotonic() + 30
            while not got and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.2)
            assert got, "the latched map never arrived"
            expected = build_free_space(load_map("jagged"))
            assert got[0].graph.size == expected.graph.size
            assert np.array_equal(got[0].graph.dist, expected.graph.dist)
            node.destroy_node()
        finally:
            rclpy.shutdown(context=context)
    finally:
        proc.terminate()
        proc.wait(timeout=20)
    assert proc.returncode in (0, -15)


def test_map_node_bad_map_file_is_one_line(ros_env: dict[str, str], tmp_path) -> None:  # type: ignore[no-untyped-def]
    bad = tmp_path / "bad.yaml"
    bad.write_text("bounds: [[0, 10], [0, 10]]\nobstacles: [[[1, 1], [2, 2]]]\n")
    res = subprocess.run(
        [sys.executable, "-m", "map_publisher.node", "--ros-args", "-p", f"map_file:={bad}", "-p", "strict:=true"],
        env=ros_env, capture_output=True, text=True, timeout=60,
    )  # strict: a two-vertex polygon is rejected (non-strict loading keeps it as a thin wall)
    assert res.returncode != 0
    assert "Traceback" not in res.stderr
    assert str(bad) in res.stderr


@pytest.mark.parametrize(("name", "value", "choices"), [(EXECUTOR_ENV, "multi", "lean, rclpy"),
                                                     (MIDDLEWARE_SCHED_ENV, "fifo", "batch, normal")])
def test_a_bad_environment_choice_is_one_line_before_the_node_starts(ros_env: dict[str, str], name: str, value: str,
                                                                     choices: str) -> None:
    res = subprocess.run(
        [sys.executable, "-m", "map_publisher.node", "--ros-args", "-p", "map_file:=jagged"],
        env={**ros_env, name: value}, capture_output=True, text=True, timeout=60, check=False,
    )
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert res.stderr == f"error: {name}={value!r}: expected one of {choices}\n"
