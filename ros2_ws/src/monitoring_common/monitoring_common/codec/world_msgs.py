"""World topics: /tracker_<i>/odom, /tracker_<i>/cmd_accel, /targets/poses, /targets/viewpoints, /run/config,
/world/live_trackers (std_msgs/Int32MultiArray [tick, live tracker ids...], labels "tick", "live_trackers").

Every stamp is `sim_time.stamp_of_tick(tick)` and every frame is "map"
(docs/architecture.md §4).  2D states are float64 numpy arrays:
tracker state = [x, y, theta, v, omega], command = [a, alpha].
Headings travel as yaw quaternions, so decoded angles are wrapped to (-pi, pi].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import yaml
from geometry_msgs.msg import AccelStamped, Pose, PoseArray, Quaternion
from nav_msgs.msg import Odometry
from numpy.typing import ArrayLike, NDArray
from std_msgs.msg import Int32MultiArray, String

from ellipsoid_map.errors import MessageError

from .coordinator_msgs import decode_tick_ids, encode_tick_ids
from .sim_time import stamp_of_tick, tick_of_stamp

FRAME_ID = "map"
FloatArray = NDArray[np.float64]


def yaw_to_quaternion(yaw: float) -> Quaternion:
    """Rotation by ``yaw`` about +z (REP 103)."""
    q = Quaternion(x=0.0, y=0.0)
    _set_yaw(q, yaw)
    return q


def quaternion_to_yaw(q: Quaternion) -> float:
    """Yaw (rotation about +z) of a quaternion, in (-pi, pi]."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def tracker_frame(tracker_index: int) -> str:
    return f"tracker_{int(tracker_index)}/base_link"


def encode_odom(tracker_index: int, tick: int, state: ArrayLike, reuse: Odometry | None = None) -> Odometry:
    """Tracker plant state [x, y, theta, v, omega] at ``tick``.

    ``reuse``: an Odometry from an earlier call for the same tracker, filled in place (the same
    message as a fresh one; rclpy serialises on publish, so a published message may be refilled).
    """
    x, y, theta, v, omega = (float(s) for s in np.asarray(state, dtype=np.float64).reshape(5))
    if reuse is None:
        msg = Odometry()
        msg.header.frame_id = FRAME_ID
        msg.child_frame_id = tracker_frame(tracker_index)
    else:
        msg = reuse
    msg.header.stamp = stamp_of_tick(tick)
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    _set_yaw(msg.pose.pose.orientation, theta)
    # Twist is in the child (body) frame: forward speed and yaw rate.
    msg.twist.twist.linear.x = v
    msg.twist.twist.angular.z = omega
    return msg


def _set_yaw(q: Quaternion, yaw: float) -> None:
    """q = yaw_to_quaternion(yaw), in place (x and y stay 0)."""
    half = 0.5 * float(yaw)
    q.z = math.sin(half)
    q.w = math.cos(half)


def decode_odom(msg: Odometry) -> tuple[int, FloatArray]:
    """(tick, state (5,)) with theta wrapped to (-pi, pi]."""
    p = msg.pose.pose
    state = np.array(
        [
            p.position.x,
            p.position.y,
            quaternion_to_yaw(p.orientation),
            msg.twist.twist.linear.x,
            msg.twist.twist.angular.z,
        ],
        dtype=np.float64,
    )
    return int(tick_of_stamp(msg.header.stamp)), state


def encode_cmd(tick: int, accel: ArrayLike) -> AccelStamped:
    """Tracker command [a, alpha] answering the odometry of ``tick``."""
    a, alpha = (float(u) for u in np.asarray(accel, dtype=np.float64).reshape(2))
    msg = AccelStamped()
    msg.header.stamp = stamp_of_tick(tick)
    msg.header.frame_id = FRAME_ID
    msg.accel.linear.x = a
    msg.accel.angular.z = alpha
    return msg


def decode_cmd(msg: AccelStamped) -> tuple[int, FloatArray]:
    """(tick, [a, alpha])."""
    accel = np.array([msg.accel.linear.x, msg.accel.angular.z], dtype=np.float64)
    return int(tick_of_stamp(msg.header.stamp)), accel


def _pose_array(tick: int, positions: FloatArray, yaws: FloatArray, reuse: PoseArray | None = None) -> PoseArray:
    """``reuse``: a PoseArray from an earlier call with as many poses, filled in place."""
    xs, ys = positions[:, 0].tolist(), positions[:, 1].tolist()
    yaw_list = yaws.tolist()
    if len(yaw_list) != len(xs):
        raise ValueError(f"{len(xs)} positions but {len(yaw_list)} yaws")
    if reuse is not None and len(reuse.poses) == len(xs):
        msg = reuse
    else:
        msg = PoseArray()
        msg.header.frame_id = FRAME_ID
        msg.poses = [Pose() for _ in xs]
    msg.header.stamp = stamp_of_tick(tick)
    for pose, px, py, yaw in zip(msg.poses, xs, ys, yaw_list):
        position = pose.position
        position.x = px
        position.y = py
        _set_yaw(pose.orientation, yaw)
    return msg


def _decode_pose_array(msg: PoseArray) -> tuple[int, FloatArray, FloatArray]:
    poses = msg.poses
    xy = np.empty((len(poses), 2), dtype=np.float64)
    yaws = np.empty(len(poses), dtype=np.float64)
    for k, p in enumerate(poses):
        position = p.position
        xy[k, 0] = position.x
        xy[k, 1] = position.y
        yaws[k] = quaternion_to_yaw(p.orientation)
    return int(tick_of_stamp(msg.header.stamp)), xy, yaws


def encode_target_poses(
    tick: int, positions: ArrayLike, headings: ArrayLike, reuse: PoseArray | None = None
) -> PoseArray:
    """Target positions (M, 2) and headings (M,); pose index = target id (``reuse`` as in encode_odom)."""
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    return _pose_array(tick, pos, np.asarray(headings, dtype=np.float64).reshape(pos.shape[0]), reuse)


def decode_target_poses(msg: PoseArray) -> tuple[int, FloatArray, FloatArray]:
    """(tick, positions (M, 2), headings (M,))."""
    return _decode_pose_array(msg)


def encode_viewpoints(
    tick: int, target_positions: ArrayLike, eta_angles: ArrayLike, view_distance_m: float,
    reuse: PoseArray | None = None,
) -> PoseArray:
    """Desired viewpoints: pose i at target_i + view_distance_m * [cos eta_i, sin eta_i], yaw = eta_i
    (``reuse`` as in encode_odom)."""
    pos = np.asarray(target_positions, dtype=np.float64).reshape(-1, 2)
    eta = np.asarray(eta_angles, dtype=np.float64).reshape(pos.shape[0])
    view = pos + float(view_distance_m) * np.column_stack([np.cos(eta), np.sin(eta)])
    return _pose_array(tick, view, eta, reuse)


def decode_viewpoints(msg: PoseArray) -> tuple[int, FloatArray, FloatArray]:
    """(tick, viewpoint positions (M, 2), eta_angles (M,))."""
    return _decode_pose_array(msg)


def _plain(value: object) -> object:
    """numpy scalars/arrays and tuples -> YAML-safe builtins."""
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def encode_run_config(config: Mapping[str, object]) -> String:
    """The run configuration as YAML text (keys in insertion order)."""
    return String(data=yaml.safe_dump(_plain(config), sort_keys=False, default_flow_style=None))


def decode_run_config(msg: String) -> dict:
    """The run configuration dict; MessageError if the text is not a YAML mapping."""
    try:
        config = yaml.safe_load(msg.data)
    except yaml.YAMLError as exc:
        raise MessageError(f"/run/config: not valid YAML ({exc.__class__.__name__})") from None
    if config is None:
        return {}
    if not isinstance(config, dict):
        raise MessageError(f"/run/config: expected a YAML mapping, got {type(config).__name__}")
    return config


def encode_live_trackers(
    tick: int, live: Sequence[int], reuse: Int32MultiArray | None = None
) -> Int32MultiArray:
    """The trackers the world publishes odometry for (and waits for) at ``tick`` (``reuse`` as in
    encode_odom)."""
    return encode_tick_ids(tick, sorted(int(i) for i in live), "live_trackers", reuse)


def decode_live_trackers(msg: Int32MultiArray) -> tuple[int, list[int]]:
    """(tick, live tracker ids ascending)."""
    return decode_tick_ids(msg, "live_trackers", "live trackers")
