"""Round trips of monitoring_common.codec.world_msgs (odom, cmd, target poses, viewpoints, run config)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.errors import MessageError
from monitoring_common.codec import world_msgs as wm
from monitoring_common.codec.sim_time import stamp_of_tick

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
angle = st.floats(min_value=-math.pi + 1e-9, max_value=math.pi, allow_nan=False)
ticks = st.integers(min_value=0, max_value=10_000_000)


def wrap(a: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * np.asarray(a)))


@settings(max_examples=50, deadline=None)
@given(i=st.integers(0, 50), tick=ticks, xy=st.tuples(finite, finite), theta=angle, v=finite, w=finite)
def test_odom_round_trip(i: int, tick: int, xy: tuple, theta: float, v: float, w: float) -> None:
    state = np.array([xy[0], xy[1], theta, v, w])
    msg = wm.encode_odom(i, tick, state)
    assert msg.header.frame_id == "map"
    assert msg.child_frame_id == f"tracker_{i}/base_link"
    assert msg.header.stamp == stamp_of_tick(tick)
    assert msg.twist.twist.linear.x == v and msg.twist.twist.angular.z == w
    got_tick, got = wm.decode_odom(msg)
    assert got_tick == tick
    assert got.shape == (5,) and got.dtype == np.float64
    np.testing.assert_array_equal(got[[0, 1, 3, 4]], state[[0, 1, 3, 4]])
    assert abs(wrap(got[2] - theta)) < 1e-12


def test_odom_unwrapped_heading_decodes_wrapped() -> None:
    _, got = wm.decode_odom(wm.encode_odom(0, 3, [0, 0, 2 * math.pi + 0.5, 1, 0]))
    assert got[2] == pytest.approx(0.5, abs=1e-12)


@settings(max_examples=50, deadline=None)
@given(tick=ticks, a=finite, alpha=finite)
def test_cmd_round_trip(tick: int, a: float, alpha: float) -> None:
    msg = wm.encode_cmd(tick, np.array([a, alpha]))
    assert msg.header.frame_id == "map"
    assert msg.accel.linear.x == a and msg.accel.angular.z == alpha
    got_tick, got = wm.decode_cmd(msg)
    assert got_tick == tick
    np.testing.assert_array_equal(got, [a, alpha])


@settings(max_examples=30, deadline=None)
@given(tick=ticks, poses=st.lists(st.tuples(finite, finite, angle), min_size=0, max_size=12))
def test_target_poses_round_trip(tick: int, poses: list) -> None:
    arr = np.array(poses, dtype=np.float64).reshape(-1, 3)
    msg = wm.encode_target_poses(tick, arr[:, :2], arr[:, 2])
    assert len(msg.poses) == arr.shape[0]
    got_tick, pos, head = wm.decode_target_poses(msg)
    assert got_tick == tick
    assert pos.shape == (arr.shape[0], 2) and head.shape == (arr.shape[0],)
    np.testing.assert_array_equal(pos, arr[:, :2])
    assert np.all(np.abs(wrap(head - arr[:, 2])) < 1e-12)


@settings(max_examples=30, deadline=None)
@given(
    tick=ticks,
    poses=st.lists(st.tuples(finite, finite, angle), min_size=1, max_size=12),
    r=st.floats(min_value=0.0, max_value=5.0),
)
def test_viewpoints_round_trip(tick: int, poses: list, r: float) -> None:
    arr = np.array(poses, dtype=np.float64)
    msg = wm.encode_viewpoints(tick, arr[:, :2], arr[:, 2], r)
    got_tick, view, eta = wm.decode_viewpoints(msg)
    assert got_tick == tick
    expected = arr[:, :2] + r * np.column_stack([np.cos(arr[:, 2]), np.sin(arr[:, 2])])
    np.testing.assert_allclose(view, expected, rtol=0, atol=1e-12)
    assert np.all(np.abs(wrap(eta - arr[:, 2])) < 1e-12)
    # The viewpoint lies r from its target along eta.
    np.testing.assert_allclose(np.linalg.norm(view - arr[:, :2], axis=1), r, atol=1e-9)


def test_viewpoint_geometry_concrete() -> None:
    _, view, eta = wm.decode_viewpoints(wm.encode_viewpoints(0, [[1.0, 2.0]], [math.pi / 2], 1.0))
    np.testing.assert_allclose(view, [[1.0, 3.0]], atol=1e-15)
    assert eta[0] == pytest.approx(math.pi / 2)


def test_quaternion_yaw() -> None:
    for yaw in np.linspace(-math.pi + 1e-6, math.pi, 17):
        q = wm.yaw_to_quaternion(yaw)
        assert q.x == 0.0 and q.y == 0.0
        assert q.z**2 + q.w**2 == pytest.approx(1.0)
        assert wm.quaternion_to_yaw(q) == pytest.approx(yaw, abs=1e-12)


def test_run_config_round_trip() -> None:
    config = {
        "map_file": "jagged",
        "method": "dynamic",
        "seed": np.int64(7),
        "num_trackers": 3,
        "num_targets": 5,
        "dt_s": 0.125,
        "duration_s": np.float64(60.0),
        "eta_offsets_rad": np.array([0.0, 0.5]),
        "tracker_initial": [[1.0, 2.0, 0.0]],
        "realtime": False,
    }
    got = wm.decode_run_config(wm.encode_run_config(config))
    assert got == {
        "map_file": "jagged",
        "method": "dynamic",
        "seed": 7,
        "num_trackers": 3,
        "num_targets": 5,
        "dt_s": 0.125,
        "duration_s": 60.0,
        "eta_offsets_rad": [0.0, 0.5],
        "tracker_initial": [[1.0, 2.0, 0.0]],
        "realtime": False,
    }
    assert list(got) == list(config)  # insertion order kept


def test_run_config_rejects_non_mapping() -> None:
    from std_msgs.msg import String

    with pytest.raises(MessageError, match="expected a YAML mapping"):
        wm.decode_run_config(String(data="- 1\n- 2\n"))
    with pytest.raises(MessageError, match="not valid YAML"):
        wm.decode_run_config(String(data="a: [1, 2"))
