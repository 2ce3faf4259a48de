"""World topics: /tracker_<i>/odom, /tracker_<i>/cmd_accel, /targets/poses, /targets/viewpoints, /run/config,
/world/live_trackers (std_msgs/Int32MultiArray [tick, live tracker ids...], labels "tick", "live_trackers").

Every stamp is `sim_time.stamp_of_tick(tick)` and every frame is "map"
(docs/architecture.md §4).  2D states are float64 numpy arrays:
tracker state = [x, y, theta, v, omega], command = [a, alpha].
Headings travel as yaw quaternions, so decoded angles are wrapped to (-pi, pi].

The *_cdr functions of the lockstep topics fill a template of the message's bytes with
`struct.pack_into` and read the fields of the usual layout (little-endian, frame "map") directly;
their bytes and values are those of the generic `cdr` encoders and decoders (tests/test_codec_fast.py
checks this byte for byte), and bytes of any other layout take the generic decoder.
"""

from __future__ import annotations

import functools
import math
import struct
from collections.abc import Mapping, Sequence

import numpy as np
import yaml
from geometry_msgs.msg import AccelStamped, Pose, PoseArray, Quaternion
from nav_msgs.msg import Odometry
from numpy.typing import ArrayLike, NDArray
from std_msgs.msg import Int32MultiArray, String

from ellipsoid_map.errors import MessageError

from . import cdr
from .coordinator_msgs import decode_tick_ids, decode_tick_ids_cdr, encode_tick_ids, encode_tick_ids_cdr
from .sim_time import pair_of_tick, stamp_of_tick, tick_of_pair, tick_of_stamp

FRAME_ID = "map"
FloatArray = NDArray[np.float64]


def yaw_to_quaternion(yaw: float) -> Quaternion:
    """Rotation by ``yaw`` about +z (REP 103)."""
    q = Quaternion(x=0.0, y=0.0)
    _set_yaw(q, yaw)
    return q


def quaternion_to_yaw(q: Quaternion) -> float:
    """Yaw (rotation about +z) of a quaternion, in (-pi, pi]."""
    return yaw_of(q.x, q.y, q.z, q.w)


def yaw_of(x: float, y: float, z: float, w: float) -> float:
    """quaternion_to_yaw of the components."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _yaws_of_rows(poses: FloatArray) -> FloatArray:
    """Yaw of each (n, 7) pose row [x, y, z, qx, qy, qz, qw] (math.atan2, as quaternion_to_yaw)."""
    q = poses[:, 3:7].tolist()
    return np.array([yaw_of(x, y, z, w) for x, y, z, w in q], dtype=np.float64)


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


def _quaternion_zw(yaw: float) -> tuple[float, float]:
    """(z, w) of the rotation by ``yaw`` about +z (x = y = 0): the one formula of every yaw quaternion written
    one pose at a time (math.sin/cos of Python floats)."""
    half = 0.5 * yaw
    return math.sin(half), math.cos(half)


def _set_yaw(q: Quaternion, yaw: float) -> None:
    """q = yaw_to_quaternion(yaw), in place (x and y stay 0)."""
    q.z, q.w = _quaternion_zw(float(yaw))


# Odometry floats (cdr.encode_odometry): pose 0..6, pose covariance, twist linear x, angular z.
_ODOM_V = cdr.POSE_FIELDS + cdr.COVARIANCE
_ODOM_OMEGA = _ODOM_V + 5


_STAMP = struct.Struct("<iI")  # header.stamp, right after the encapsulation
_U32 = struct.Struct("<I")
_LE = b"\x00\x01\x00\x00"  # little-endian plain CDR encapsulation
_FRAME_AT = cdr.ENCAPSULATION + _STAMP.size  # header.frame_id's length, then its bytes
_FRAME = _U32.pack(len(FRAME_ID) + 1) + FRAME_ID.encode() + b"\x00"  # FRAME_ID as a CDR string
_AFTER_FRAME = _FRAME_AT + len(_FRAME)
_ODOM_POSE = struct.Struct("<2d24x2d")  # pose x, y, (z, qx, qy,) qz, qw
_ODOM_TWIST = struct.Struct("<d32xd")  # twist linear x, (y, z, angular x, y,) angular z
_ODOM_READ = struct.Struct("<2d8x4d")  # pose x, y, (z,) qx, qy, qz, qw
_F64 = struct.Struct("<d")


@functools.lru_cache(maxsize=256)
def _odom_template(tracker_index: int) -> tuple[bytes, int]:
    """Tracker ``tracker_index``'s Odometry bytes at stamp 0 with every float 0, and where the floats start."""
    data = cdr.encode_odometry((0, 0), FRAME_ID, tracker_frame(tracker_index), np.zeros(cdr.ODOM_FLOATS))
    return data, len(data) - 8 * cdr.ODOM_FLOATS


def encode_odom_cdr(tracker_index: int, tick: int, state: ArrayLike) -> bytes:
    """encode_odom's message as CDR bytes (Publisher.publish takes them as they are)."""
    x, y, theta, v, omega = np.asarray(state, dtype=np.float64).reshape(5).tolist()
    template, at = _odom_template(int(tracker_index))
    buf = bytearray(template)
    _STAMP.pack_into(buf, cdr.ENCAPSULATION, *pair_of_tick(tick))
    _ODOM_POSE.pack_into(buf, at, x, y, *_quaternion_zw(theta))
    _ODOM_TWIST.pack_into(buf, at + 8 * _ODOM_V, v, omega)
    return bytes(buf)


@functools.lru_cache(maxsize=256)
def _utf8_string(raw: bytes) -> bool:
    """Whether ``raw`` (a CDR string's bytes without the NUL) decodes as UTF-8 and holds no NUL."""
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return b"\x00" not in raw


def _odom_floats_at(data: bytes) -> int | None:
    """Where the 85 floats of an Odometry in the usual layout (little-endian, frame FRAME_ID, a UTF-8
    child frame, nothing after the floats but alignment) start; None: read it with cdr.decode_odometry."""
    if type(data) is not bytes or data[: cdr.ENCAPSULATION] != _LE or data[_FRAME_AT:_AFTER_FRAME] != _FRAME:
        return None
    if len(data) < _AFTER_FRAME + 4:
        return None
    child = _U32.unpack_from(data, _AFTER_FRAME)[0]
    end = _AFTER_FRAME + 4 + child  # past the child frame's NUL
    if child < 1 or end > len(data) or data[end - 1] != 0 or not _utf8_string(data[_AFTER_FRAME + 4 : end - 1]):
        return None
    at = end + (-(end - cdr.ENCAPSULATION) % 8)
    if not 0 <= len(data) - (at + 8 * cdr.ODOM_FLOATS) < 8:
        return None
    return at


def decode_odom_cdr(data: bytes) -> tuple[int, FloatArray]:
    """decode_odom of the CDR bytes of an Odometry."""
    at = _odom_floats_at(data)
    if at is None:
        stamp, _frame, _child, f = cdr.decode_odometry(data)
        qx, qy, qz, qw = f[3:7].tolist()
        x, y, v, omega = f[0], f[1], f[_ODOM_V], f[_ODOM_OMEGA]
    else:
        stamp = _STAMP.unpack_from(data, cdr.ENCAPSULATION)
        x, y, qx, qy, qz, qw = _ODOM_READ.unpack_from(data, at)
        v = _F64.unpack_from(data, at + 8 * _ODOM_V)[0]
        omega = _F64.unpack_from(data, at + 8 * _ODOM_OMEGA)[0]
    state = np.array([x, y, yaw_of(qx, qy, qz, qw), v, omega], dtype=np.float64)
    return int(tick_of_pair(stamp)), state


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


_CMD_FLOATS = struct.Struct("<d32xd")  # linear x, (y, z, angular x, y,) angular z


@functools.lru_cache(maxsize=1)
def _cmd_template() -> bytes:
    """AccelStamped bytes with frame FRAME_ID at stamp 0 and zero accel (its 6 floats end the message)."""
    return cdr.encode_accel_stamped((0, 0), FRAME_ID, np.zeros(cdr.TWIST_FIELDS))


def encode_cmd_cdr(tick: int, accel: ArrayLike) -> bytes:
    """encode_cmd's message as CDR bytes."""
    a, alpha = np.asarray(accel, dtype=np.float64).reshape(2).tolist()
    buf = bytearray(_cmd_template())
    _STAMP.pack_into(buf, cdr.ENCAPSULATION, *pair_of_tick(tick))
    _CMD_FLOATS.pack_into(buf, len(buf) - 8 * cdr.TWIST_FIELDS, a, alpha)
    return bytes(buf)


def decode_cmd_cdr(data: bytes) -> tuple[int, FloatArray]:
    """decode_cmd of the CDR bytes of an AccelStamped."""
    size = len(_cmd_template())
    if (type(data) is bytes and len(data) == size and data[: cdr.ENCAPSULATION] == _LE
            and data[_FRAME_AT:_AFTER_FRAME] == _FRAME):
        stamp = _STAMP.unpack_from(data, cdr.ENCAPSULATION)
        a, alpha = _CMD_FLOATS.unpack_from(data, size - 8 * cdr.TWIST_FIELDS)
    else:
        stamp, _frame, values = cdr.decode_accel_stamped(data)
        a, alpha = values[0], values[5]
    return int(tick_of_pair(stamp)), np.array([a, alpha], dtype=np.float64)


@functools.lru_cache(maxsize=64)
def _pose_array_template(n: int) -> tuple[bytes, struct.Struct]:
    """A PoseArray of ``n`` poses (frame FRAME_ID, stamp 0, zero poses) and the packer of its poses'
    x, y, qz, qw (the rest stays 0), which end the message."""
    data = cdr.encode_pose_array((0, 0), FRAME_ID, np.zeros((n, cdr.POSE_FIELDS)))
    return data, struct.Struct("<" + "2d24x2d" * n)


def _pose_array_cdr(tick: int, positions: FloatArray, yaws: FloatArray) -> bytes:
    """The CDR bytes of _pose_array's message: pose i at positions[i] (n, 2) with yaw yaws[i] (the
    quaternion of _quaternion_zw, as _set_yaw)."""
    if len(yaws) != len(positions):
        raise ValueError(f"{len(positions)} positions but {len(yaws)} yaws")
    template, packer = _pose_array_template(len(positions))
    buf = bytearray(template)
    _STAMP.pack_into(buf, cdr.ENCAPSULATION, *pair_of_tick(tick))
    values: list[float] = []
    for (x, y), yaw in zip(positions[:, 0:2].tolist(), yaws.tolist()):  # float64 (both callers)
        values += (x, y, *_quaternion_zw(yaw))
    packer.pack_into(buf, len(template) - packer.size, *values)
    return bytes(buf)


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


def encode_target_poses_cdr(tick: int, positions: ArrayLike, headings: ArrayLike) -> bytes:
    """encode_target_poses's message as CDR bytes."""
    pos = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    yaws = np.asarray(headings, dtype=np.float64).reshape(pos.shape[0])
    return _pose_array_cdr(tick, pos, yaws)


# Where the poses of a PoseArray with frame FRAME_ID start (after the pose count at _AFTER_FRAME, aligned to 8).
_POSES_AT = len(_pose_array_template(1)[0]) - 8 * cdr.POSE_FIELDS


def decode_pose_array_cdr(data: bytes) -> tuple[int, FloatArray, FloatArray]:
    """decode_target_poses / decode_viewpoints of the CDR bytes of a PoseArray: (tick, (M, 2), yaws (M,))."""
    n = 0
    if (type(data) is bytes and len(data) > _POSES_AT and data[: cdr.ENCAPSULATION] == _LE
            and data[_FRAME_AT:_AFTER_FRAME] == _FRAME):
        n = _U32.unpack_from(data, _AFTER_FRAME)[0]
    if n and 0 <= len(data) - (_POSES_AT + 8 * cdr.POSE_FIELDS * n) < 8:
        stamp = _STAMP.unpack_from(data, cdr.ENCAPSULATION)
        poses = np.frombuffer(data, dtype="<f8", count=n * cdr.POSE_FIELDS, offset=_POSES_AT)
        poses = poses.reshape(n, cdr.POSE_FIELDS)
    else:
        stamp, _frame, poses = cdr.decode_pose_array(data)
    return int(tick_of_pair(stamp)), poses[:, 0:2].astype(np.float64), _yaws_of_rows(poses)


def encode_viewpoints(
    tick: int, target_positions: ArrayLike, eta_angles: ArrayLike, view_distance_m: float,
    reuse: PoseArray | None = None,
) -> PoseArray:
    """Desired viewpoints: pose i at target_i + view_distance_m * [cos eta_i, sin eta_i], yaw = eta_i
    (``reuse`` as in encode_odom)."""
    view, eta = _viewpoints(target_positions, eta_angles, view_distance_m)
    return _pose_array(tick, view, eta, reuse)


def _viewpoints(target_positions: ArrayLike, eta_angles: ArrayLike, view_distance_m: float) -> tuple[FloatArray, FloatArray]:
    pos = np.asarray(target_positions, dtype=np.float64).reshape(-1, 2)
    eta = np.asarray(eta_angles, dtype=np.float64).reshape(pos.shape[0])
    return pos + float(view_distance_m) * np.column_stack([np.cos(eta), np.sin(eta)]), eta


def encode_viewpoints_cdr(
    tick: int, target_positions: ArrayLike, eta_angles: ArrayLike, view_distance_m: float
) -> bytes:
    """encode_viewpoints's message as CDR bytes."""
    view, eta = _viewpoints(target_positions, eta_angles, view_distance_m)
    return _pose_array_cdr(tick, view, eta)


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


def encode_live_trackers_cdr(tick: int, live: Sequence[int]) -> bytes:
    """encode_live_trackers's message as CDR bytes."""
    return encode_tick_ids_cdr(tick, sorted(int(i) for i in live), "live_trackers")


def decode_live_trackers_cdr(data: bytes) -> tuple[int, list[int]]:
    """decode_live_trackers of the CDR bytes of an Int32MultiArray."""
    return decode_tick_ids_cdr(data, "live_trackers", "live trackers")
