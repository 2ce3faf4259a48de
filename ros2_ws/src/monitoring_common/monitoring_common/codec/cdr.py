"""Plain CDR (XCDR1) bytes of the hot contract messages, without rclpy message objects (no ROS import).

rclpy's `Publisher.publish` takes these bytes as they are and a `raw=True` subscription hands them
over, so the nodes skip rclpy's field-by-field conversion of every pose (docs/architecture.md §3).
The bytes are those the Fast DDS publish path puts on the wire for the same message: little-endian
encapsulation `00 01 00 00`, every primitive aligned to its size relative to the byte after the
encapsulation, zero padding, an empty sequence of float64 not aligned, no trailing padding
(tests/test_cdr.py checks this against `rclpy.serialization` and a real publisher).  Readers accept
both byte orders and raise `MessageError` naming the type and offset on short or malformed bytes.

Types: std_msgs/Header-led messages (geometry_msgs/PoseArray, AccelStamped, nav_msgs/Path, Odometry),
std_msgs/Int32MultiArray and Float64MultiArray, rosgraph_msgs/Clock.  Poses travel as (n, 7) float64
rows [x, y, z, qx, qy, qz, qw]; a stamp as (sec, nanosec).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import chain

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ellipsoid_map.errors import MessageError

ENCAPSULATION = 4  # bytes before the CDR body
_HEADER_LE = b"\x00\x01\x00\x00"
_CDR_BE, _CDR_LE = 0x00, 0x01
POSE_FIELDS = 7  # x, y, z, qx, qy, qz, qw
COVARIANCE = 36
TWIST_FIELDS = 6  # linear x y z, angular x y z
ODOM_FLOATS = POSE_FIELDS + COVARIANCE + TWIST_FIELDS + COVARIANCE
_ZEROS = bytes(8)
_U32 = struct.Struct("<I")
_TIME = struct.Struct("<iI")

FloatArray = NDArray[np.float64]
Stamp = tuple[int, int]  # (sec, nanosec)
Dimension = tuple[str, int, int]  # MultiArrayDimension (label, size, stride)


class CdrWriter:
    """Appends CDR primitives to a buffer that starts with the little-endian encapsulation.

    ``pads``: a list that collects the (start, end) byte range of every padding (the tests read it).
    """

    __slots__ = ("buf", "pads")

    def __init__(self, pads: list[tuple[int, int]] | None = None) -> None:
        self.buf = bytearray(_HEADER_LE)
        self.pads = pads

    def align(self, size: int) -> None:
        pad = -(len(self.buf) - ENCAPSULATION) % size
        if pad:
            if self.pads is not None:
                self.pads.append((len(self.buf), len(self.buf) + pad))
            self.buf += _ZEROS[:pad]

    def u32(self, value: int) -> None:
        self.align(4)
        self.buf += _U32.pack(value)

    def stamp(self, stamp: Stamp) -> None:
        self.align(4)
        self.buf += _TIME.pack(*stamp)

    def string(self, text: str) -> None:
        raw = text.encode("utf-8")
        if b"\x00" in raw:
            raise MessageError(f"CDR: string {text!r} contains a NUL (a ROS string cannot)")
        self.u32(len(raw) + 1)
        self.buf += raw
        self.buf += b"\x00"

    def header(self, stamp: Stamp, frame_id: str) -> None:
        self.stamp(stamp)
        self.string(frame_id)

    def float64s(self, values: FloatArray) -> None:
        """A run of float64 (a fixed array or consecutive float64 fields); nothing for none."""
        if values.size:
            self.align(8)
            self.buf += values.astype("<f8", copy=False).tobytes()

    def int32s(self, values: ArrayLike) -> None:
        data = np.asarray(values)
        if data.size:
            if data.dtype != np.dtype("<i4"):
                if data.min() < -(2**31) or data.max() >= 2**31:
                    raise MessageError(f"CDR: int32 value out of range in {data.tolist()[:8]}")
                data = data.astype("<i4")
            self.align(4)
            self.buf += data.tobytes()

    def bytes(self) -> bytes:
        return bytes(self.buf)


class CdrReader:
    """Reads CDR primitives from serialized bytes; MessageError (naming ``what``) on short data."""

    __slots__ = ("buf", "pos", "what", "_end", "_u32", "_time")

    def __init__(self, data: bytes | bytearray | memoryview, what: str) -> None:
        self.buf = data if isinstance(data, bytes) else bytes(data)
        self.what = what
        if len(self.buf) < ENCAPSULATION or self.buf[0] != 0x00 or self.buf[1] not in (_CDR_BE, _CDR_LE):
            raise MessageError(f"{what}: not plain CDR (encapsulation header {self.buf[:4].hex() or 'missing'})")
        self._end = "<" if self.buf[1] == _CDR_LE else ">"
        self._u32 = struct.Struct(self._end + "I")
        self._time = struct.Struct(self._end + "iI")
        self.pos = ENCAPSULATION

    def _need(self, size: int, field: str) -> int:
        start = self.pos
        if start + size > len(self.buf):
            raise MessageError(
                f"{self.what}: truncated at byte {start} reading {field} ({size} bytes needed, "
                f"{len(self.buf) - start} left)"
            )
        self.pos = start + size
        return start

    def align(self, size: int) -> None:
        self.pos += -(self.pos - ENCAPSULATION) % size

    def u32(self, field: str) -> int:
        self.align(4)
        return self._u32.unpack_from(self.buf, self._need(4, field))[0]

    def count(self, field: str, item_size: int) -> int:
        """A sequence length, checked against the bytes left (a corrupt length cannot allocate)."""
        n = self.u32(field)
        if n * item_size > len(self.buf) - self.pos:
            raise MessageError(
                f"{self.what}: {field} claims {n} elements at byte {self.pos - 4}, "
                f"only {len(self.buf) - self.pos} bytes left"
            )
        return n

    def stamp(self, field: str = "header.stamp") -> Stamp:
        self.align(4)
        sec, nanosec = self._time.unpack_from(self.buf, self._need(8, field))
        return int(sec), int(nanosec)

    def string(self, field: str) -> str:
        length = self.count(field, 1)
        start = self._need(length, field)
        if length < 1 or self.buf[start + length - 1] != 0:
            raise MessageError(f"{self.what}: {field} at byte {start} is not a NUL-terminated string")
        try:
            return self.buf[start : start + length - 1].decode("utf-8")
        except UnicodeDecodeError:
            raise MessageError(f"{self.what}: {field} at byte {start} is not UTF-8") from None

    def header(self) -> tuple[Stamp, str]:
        return self.stamp(), self.string("header.frame_id")

    def float64s(self, n: int, field: str) -> FloatArray:
        if n == 0:
            return np.empty(0, dtype=np.float64)
        self.align(8)
        start = self._need(8 * n, field)
        return np.frombuffer(self.buf, dtype=self._end + "f8", count=n, offset=start).astype(np.float64)

    def int32s(self, n: int, field: str) -> NDArray[np.int32]:
        if n == 0:
            return np.empty(0, dtype=np.int32)
        self.align(4)
        start = self._need(4 * n, field)
        return np.frombuffer(self.buf, dtype=self._end + "i4", count=n, offset=start).astype(np.int32)

    def done(self) -> None:
        """MessageError if more bytes are left than a final alignment explains (a message of another type).

        (`rclpy.serialization.serialize_message` may end in up to 7 bytes of alignment it does not fill.)"""
        left = len(self.buf) - self.pos
        if left >= 8:
            raise MessageError(f"{self.what}: {left} bytes left after the message at byte {self.pos}")


def _poses(poses: ArrayLike, what: str) -> FloatArray:
    rows = np.asarray(poses, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != POSE_FIELDS:
        raise MessageError(f"{what}: poses must be (n, {POSE_FIELDS}), got shape {rows.shape}")
    return rows


# ------------------------------------------------------------------ geometry_msgs/PoseArray
def encode_pose_array(stamp: Stamp, frame_id: str, poses: ArrayLike, pads: list | None = None) -> bytes:
    """PoseArray bytes; ``poses`` (n, 7)."""
    rows = _poses(poses, "PoseArray")
    w = CdrWriter(pads)
    w.header(stamp, frame_id)
    w.u32(rows.shape[0])
    w.float64s(rows)
    return w.bytes()


def decode_pose_array(data: bytes) -> tuple[Stamp, str, FloatArray]:
    """(stamp, frame_id, poses (n, 7))."""
    r = CdrReader(data, "PoseArray")
    stamp, frame = r.header()
    n = r.count("poses", 8 * POSE_FIELDS)
    poses = r.float64s(n * POSE_FIELDS, "poses").reshape(n, POSE_FIELDS)
    r.done()
    return stamp, frame, poses


# ------------------------------------------------------------------ nav_msgs/Path
@dataclass(frozen=True)
class PathData:
    stamp: Stamp
    frame_id: str
    pose_stamps: list[Stamp]
    pose_frames: list[str]
    poses: FloatArray  # (n, 7)


def encode_path(
    stamp: Stamp, frame_id: str, pose_stamps: Sequence[Stamp], pose_frames: Sequence[str], poses: ArrayLike,
    pads: list | None = None,
) -> bytes:
    """Path bytes: PoseStamped j = (pose_stamps[j], pose_frames[j], poses[j])."""
    rows = _poses(poses, "Path")
    if not len(pose_stamps) == len(pose_frames) == rows.shape[0]:
        raise MessageError(
            f"Path: {len(pose_stamps)} stamps, {len(pose_frames)} frames, {rows.shape[0]} poses"
        )
    w = CdrWriter(pads)
    w.header(stamp, frame_id)
    w.u32(rows.shape[0])
    n = rows.shape[0]
    if n == 0:
        return w.bytes()
    w.header(pose_stamps[0], pose_frames[0])
    w.float64s(rows[0])
    frame = pose_frames[0]
    if w.pads is None and n > 1 and all(f == frame for f in pose_frames):
        w.buf += _same_frame_poses(pose_stamps[1:], frame, rows[1:])  # the tracker's plan: one frame
        return w.bytes()
    for j in range(1, n):
        w.header(pose_stamps[j], pose_frames[j])
        w.float64s(rows[j])
    return w.bytes()


def _pose_record(frame_id: str) -> np.dtype:
    """One PoseStamped with header frame ``frame_id`` as a record starting 8-aligned (stamp, frame, pose):
    the same bytes CdrWriter.header + float64s write there, padding zero."""
    size = len(frame_id.encode("utf-8")) + 1
    poses_at = -(-(12 + size) // 8) * 8
    return np.dtype({"names": ["sec", "nanosec", "length", "frame", "pose"],
                     "formats": ["<i4", "<u4", "<u4", f"S{size}", ("<f8", POSE_FIELDS)],
                     "offsets": [0, 4, 8, 12, poses_at], "itemsize": poses_at + 8 * POSE_FIELDS})


_RECORDS: dict[str, np.dtype] = {}
_STAMP_LOW = np.array([-(2**31), 0], dtype=np.int64)


def _same_frame_poses(stamps: Sequence[Stamp], frame_id: str, rows: FloatArray) -> bytes:
    """The bytes of PoseStamped elements that follow an earlier one (so each starts 8-aligned, after its
    float64s), all with header frame ``frame_id``: one numpy record array instead of writer calls per field."""
    record = _RECORDS.get(frame_id)  # (the frame passed CdrWriter.string with the first pose)
    if record is None:
        record = _RECORDS.setdefault(frame_id, _pose_record(frame_id))
    pairs = np.fromiter(chain.from_iterable(stamps), dtype=np.int64, count=2 * len(stamps)).reshape(-1, 2)
    if ((pairs - _STAMP_LOW).view(np.uint64) >= 2**32).any():  # sec an int32, nanosec a uint32
        raise MessageError(f"CDR: stamp out of range in {pairs.tolist()[:4]}")
    out = np.zeros(rows.shape[0], dtype=record)
    out["sec"] = pairs[:, 0]
    out["nanosec"] = pairs[:, 1]
    raw = frame_id.encode("utf-8")
    out["length"] = len(raw) + 1
    out["frame"] = raw
    out["pose"] = rows
    return out.tobytes()


def decode_path(data: bytes) -> PathData:
    r = CdrReader(data, "Path")
    stamp, frame = r.header()
    n = r.count("poses", 8 + 4 + 8 * POSE_FIELDS)
    stamps, frames = [], []
    poses = np.empty((n, POSE_FIELDS), dtype=np.float64)
    for j in range(n):
        stamps.append(r.stamp(f"poses[{j}].header.stamp"))
        frames.append(r.string(f"poses[{j}].header.frame_id"))
        poses[j] = r.float64s(POSE_FIELDS, f"poses[{j}].pose")
    r.done()
    return PathData(stamp, frame, stamps, frames, poses)


def _fixed_floats(values: ArrayLike, size: int, what: str) -> FloatArray:
    """``values`` as a flat float64 array of exactly ``size`` entries (a fixed-size message body)."""
    flat = np.asarray(values, dtype=np.float64).reshape(-1)
    if flat.size != size:
        raise MessageError(f"{what}: {flat.size} floats, expected {size}")
    return flat


# ------------------------------------------------------------------ nav_msgs/Odometry
def encode_odometry(
    stamp: Stamp, frame_id: str, child_frame_id: str, floats: ArrayLike, pads: list | None = None
) -> bytes:
    """Odometry bytes; ``floats`` (85,): pose (7), pose covariance (36), twist (6), twist covariance (36)."""
    w = CdrWriter(pads)
    w.header(stamp, frame_id)
    w.string(child_frame_id)
    w.float64s(_fixed_floats(floats, ODOM_FLOATS, "Odometry"))
    return w.bytes()


def decode_odometry(data: bytes) -> tuple[Stamp, str, str, FloatArray]:
    """(stamp, frame_id, child_frame_id, floats (85,)) as encode_odometry takes them."""
    r = CdrReader(data, "Odometry")
    stamp, frame = r.header()
    child = r.string("child_frame_id")
    values = r.float64s(ODOM_FLOATS, "pose, twist and covariances")
    r.done()
    return stamp, frame, child, values


# ------------------------------------------------------------------ geometry_msgs/AccelStamped
def encode_accel_stamped(stamp: Stamp, frame_id: str, accel: ArrayLike, pads: list | None = None) -> bytes:
    """AccelStamped bytes; ``accel`` (6,): linear x y z, angular x y z."""
    w = CdrWriter(pads)
    w.header(stamp, frame_id)
    w.float64s(_fixed_floats(accel, TWIST_FIELDS, "AccelStamped"))
    return w.bytes()


def decode_accel_stamped(data: bytes) -> tuple[Stamp, str, FloatArray]:
    r = CdrReader(data, "AccelStamped")
    stamp, frame = r.header()
    values = r.float64s(TWIST_FIELDS, "accel")
    r.done()
    return stamp, frame, values


# ------------------------------------------------------------------ std_msgs/{Int32,Float64}MultiArray
def _layout(w: CdrWriter, dims: Sequence[Dimension], data_offset: int) -> None:
    w.u32(len(dims))
    for label, size, stride in dims:
        w.string(label)
        w.u32(size)
        w.u32(stride)
    w.u32(data_offset)


def _read_layout(r: CdrReader) -> tuple[list[Dimension], int]:
    n = r.count("layout.dim", 12)
    dims = []
    for j in range(n):
        label = r.string(f"layout.dim[{j}].label")
        dims.append((label, r.u32(f"layout.dim[{j}].size"), r.u32(f"layout.dim[{j}].stride")))
    return dims, r.u32("layout.data_offset")


def encode_int32_multiarray(
    dims: Sequence[Dimension], data: ArrayLike, data_offset: int = 0, pads: list | None = None
) -> bytes:
    values = np.asarray(data).reshape(-1)
    w = CdrWriter(pads)
    _layout(w, dims, data_offset)
    w.u32(values.size)
    w.int32s(values)
    return w.bytes()


def decode_int32_multiarray(data: bytes) -> tuple[list[Dimension], int, NDArray[np.int32]]:
    """(dims, data_offset, data)."""
    r = CdrReader(data, "Int32MultiArray")
    dims, offset = _read_layout(r)
    values = r.int32s(r.count("data", 4), "data")
    r.done()
    return dims, offset, values


def encode_float64_multiarray(
    dims: Sequence[Dimension], data: ArrayLike, data_offset: int = 0, pads: list | None = None
) -> bytes:
    values = np.asarray(data, dtype=np.float64).reshape(-1)
    w = CdrWriter(pads)
    _layout(w, dims, data_offset)
    w.u32(values.size)
    w.float64s(values)
    return w.bytes()


def decode_float64_multiarray(data: bytes) -> tuple[list[Dimension], int, FloatArray]:
    r = CdrReader(data, "Float64MultiArray")
    dims, offset = _read_layout(r)
    values = r.float64s(r.count("data", 8), "data")
    r.done()
    return dims, offset, values


# ------------------------------------------------------------------ rosgraph_msgs/Clock
def encode_clock(stamp: Stamp) -> bytes:
    return _HEADER_LE + _TIME.pack(*stamp)


def decode_clock(data: bytes) -> Stamp:
    r = CdrReader(data, "Clock")
    stamp = r.stamp("clock")
    r.done()
    return stamp
