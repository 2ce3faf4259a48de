"""Coordinator topics: /coordinator/assignments, /tracker_<i>/assignment, /coordinator/visits,
/coordinator/partition.

All are std_msgs/Int32MultiArray whose layout labels name the fields:
  assignments data = [tick, o_0, ..., o_N, ids...]   labels "tick", "offsets", "targets"
              (every tracker's targets of one tick; tracker i's are ids[o_i:o_(i+1)], o_0 = 0,
              o_N = len(ids); sizes and strides 1, N + 1, len(ids))
  assignment  data = [tick, target ids in visit order...]   labels "tick", "targets"
  visits      data = [tick, tracker_1, target_1, ..., tracker_n, target_n]   labels "tick", "tracker", "target"
              (every visit of one tick, n >= 1, in the core's order; sizes 1, n, n; strides
              1 + 2n, 2n, 2n - 1: the values from each field's first one on, so n = 1 is the
              single-visit message [tick, tracker, target] of older bags, byte for byte)
  partition   data = owner tracker of each ellipsoid (-1 = no static owner)   label "owner_of_ellipsoid"

The *_cdr encoders append the packed data to the cached bytes of the message's layout (`_int32_cdr`):
the bytes of `cdr.encode_int32_multiarray` (tests/test_codec_fast.py checks them byte for byte).
"""

from __future__ import annotations

import functools
import struct
from array import array
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from std_msgs.msg import Int32MultiArray, MultiArrayDimension, MultiArrayLayout

from ellipsoid_map.errors import MessageError

from . import cdr


@dataclass(frozen=True)
class VisitEvent:
    """Tracker `tracker` had target `target` in its viewing cone at tick `tick`."""

    tick: int
    tracker: int
    target: int


def _dim(label: str, size: int, stride: int) -> MultiArrayDimension:
    return MultiArrayDimension(label=label, size=size, stride=stride)


def _check_labels(labels: Sequence[str], expected: Sequence[str], what: str) -> None:
    """MessageError unless a message's layout labels (a message's or its CDR bytes') are `expected`."""
    if list(labels) != list(expected):
        raise MessageError(f"{what} message: layout labels {list(labels)}, expected {list(expected)}")


def encode_tick_ids(
    tick: int, ids: Sequence[int], label: str, reuse: Int32MultiArray | None = None
) -> Int32MultiArray:
    """[tick, ids...] with layout labels "tick" and `label` (assignments, the world's live trackers).

    ``reuse``: a message from an earlier call with the same label, filled in place (rclpy
    serialises on publish, so a published message may be refilled).
    """
    data = array("i", [int(tick)])
    data.extend(int(t) for t in ids)
    count = len(data) - 1
    if reuse is None:
        layout = MultiArrayLayout(dim=[_dim("tick", 1, 1), _dim(label, count, count)], data_offset=0)
        return Int32MultiArray(layout=layout, data=data)
    dim = reuse.layout.dim[1]
    dim.size = count
    dim.stride = count
    reuse.data = data
    return reuse


def decode_tick_ids(msg: Int32MultiArray, label: str, what: str) -> tuple[int, list[int]]:
    _check_labels([d.label for d in msg.layout.dim], ("tick", label), what)
    return _tick_and_ids(list(msg.data), what)


def _tick_and_ids(data: list[int], what: str) -> tuple[int, list[int]]:
    if not data:
        raise MessageError(f"{what} message: empty data (expected [tick, ids...])")
    return int(data[0]), [int(t) for t in data[1:]]


@functools.lru_cache(maxsize=512)
def _int32_layout(dims: tuple[cdr.Dimension, ...], count: int) -> tuple[bytes, struct.Struct]:
    """The bytes of an Int32MultiArray with layout ``dims`` (data_offset 0) up to its ``count`` values,
    which end the message, and their packer."""
    data = cdr.encode_int32_multiarray(dims, np.zeros(count, dtype=np.int64))
    return data[: len(data) - 4 * count], struct.Struct(f"<{count}i")


def _int32_cdr(dims: tuple[cdr.Dimension, ...], values: list[int]) -> bytes:
    """cdr.encode_int32_multiarray(dims, values) for a list of ints (its MessageError if one is out of int32)."""
    layout, packer = _int32_layout(dims, len(values))
    try:
        return layout + packer.pack(*values)
    except struct.error:  # out of range: the generic encoder names the value
        return cdr.encode_int32_multiarray(dims, np.array(values, dtype=np.int64))


def encode_tick_ids_cdr(tick: int, ids: Sequence[int], label: str) -> bytes:
    """encode_tick_ids's message as CDR bytes."""
    data = [int(tick)] + [int(t) for t in ids]
    count = len(data) - 1
    return _int32_cdr((("tick", 1, 1), (label, count, count)), data)


def decode_tick_ids_cdr(data: bytes, label: str, what: str) -> tuple[int, list[int]]:
    """decode_tick_ids of the CDR bytes of an Int32MultiArray."""
    dims, _offset, values = cdr.decode_int32_multiarray(data)
    _check_labels([d[0] for d in dims], ("tick", label), what)
    return _tick_and_ids(values.tolist(), what)


def encode_assignment(
    tick: int, target_ids: Sequence[int], reuse: Int32MultiArray | None = None
) -> Int32MultiArray:
    return encode_tick_ids(tick, target_ids, "targets", reuse)


def decode_assignment(msg: Int32MultiArray) -> tuple[int, list[int]]:
    return decode_tick_ids(msg, "targets", "assignment")


def encode_assignment_cdr(tick: int, target_ids: Sequence[int]) -> bytes:
    return encode_tick_ids_cdr(tick, target_ids, "targets")


def decode_assignment_cdr(data: bytes) -> tuple[int, list[int]]:
    return decode_tick_ids_cdr(data, "targets", "assignment")


_ASSIGNMENTS_LABELS = ("tick", "offsets", "targets")


def _assignments_dims(num_trackers: int, num_ids: int) -> tuple[cdr.Dimension, ...]:
    return (("tick", 1, 1), ("offsets", num_trackers + 1, num_trackers + 1), ("targets", num_ids, num_ids))


def _assignments_data(tick: int, rows: Sequence[Sequence[int]]) -> tuple[tuple[cdr.Dimension, ...], list[int]]:
    if not rows:
        raise MessageError(f"assignments message: no trackers at tick {tick}")
    offsets: list[int] = [0]
    ids: list[int] = []
    for row in rows:
        ids += (int(t) for t in row)
        offsets.append(len(ids))
    return _assignments_dims(len(rows), len(ids)), [int(tick), *offsets, *ids]


def encode_assignments(tick: int, rows: Sequence[Sequence[int]]) -> Int32MultiArray:
    """Every tracker's targets in visit order at tick `tick` (rows[i]: tracker i's) as one message."""
    dims, data = _assignments_data(tick, rows)
    layout = MultiArrayLayout(dim=[_dim(*d) for d in dims], data_offset=0)
    return Int32MultiArray(layout=layout, data=array("i", data))


def encode_assignments_cdr(tick: int, rows: Sequence[Sequence[int]]) -> bytes:
    """encode_assignments's message as CDR bytes."""
    dims, data = _assignments_data(tick, rows)
    return _int32_cdr(dims, data)


def _assignments_of(dims: list[cdr.Dimension], data: np.ndarray) -> tuple[int, np.ndarray, np.ndarray]:
    """(tick, offsets, ids) of a checked /coordinator/assignments message."""
    _check_labels([d[0] for d in dims], _ASSIGNMENTS_LABELS, "assignments")
    n = int(dims[1][1]) - 1
    if n < 1 or len(data) < n + 2:
        raise MessageError(
            f"assignments message: {len(data)} values with {n + 1} offsets, expected [tick, offsets (one more "
            "than the trackers, at least 2), targets...]"
        )
    offsets, ids = data[1 : n + 2], data[n + 2 :]
    if tuple(dims) != _assignments_dims(n, len(ids)):
        raise MessageError(
            f"assignments message: layout {dims}, expected {list(_assignments_dims(n, len(ids)))} "
            f"for {n} trackers and {len(ids)} targets"
        )
    if offsets[0] != 0 or offsets[-1] != len(ids) or (np.diff(offsets) < 0).any():
        raise MessageError(
            f"assignments message: offsets {offsets.tolist()[:12]} do not run from 0 up to {len(ids)} (the targets)"
        )
    return int(data[0]), offsets, ids


def _rows(offsets: np.ndarray, ids: np.ndarray) -> list[list[int]]:
    flat, bounds = ids.tolist(), offsets.tolist()
    return [flat[a:b] for a, b in zip(bounds[:-1], bounds[1:])]


def decode_assignments(msg: Int32MultiArray) -> tuple[int, list[list[int]]]:
    """(tick, every tracker's targets in visit order) of one /coordinator/assignments message."""
    dims = [(d.label, int(d.size), int(d.stride)) for d in msg.layout.dim]
    tick, offsets, ids = _assignments_of(dims, np.asarray(msg.data, dtype=np.int64))
    return tick, _rows(offsets, ids)


def decode_assignments_cdr(data: bytes) -> tuple[int, list[list[int]]]:
    """decode_assignments of the CDR bytes of an Int32MultiArray."""
    dims, _offset, values = cdr.decode_int32_multiarray(data)
    tick, offsets, ids = _assignments_of(dims, values)
    return tick, _rows(offsets, ids)


def decode_tracker_assignment_cdr(data: bytes, tracker: int) -> tuple[int, list[int]]:
    """(tick, tracker `tracker`'s targets in visit order) from the CDR bytes of /coordinator/assignments."""
    dims, _offset, values = cdr.decode_int32_multiarray(data)
    tick, offsets, ids = _assignments_of(dims, values)
    if not 0 <= tracker < len(offsets) - 1:
        raise MessageError(
            f"assignments message: tracker index {tracker} out of range (the message has {len(offsets) - 1} trackers)"
        )
    return tick, ids[offsets[tracker] : offsets[tracker + 1]].tolist()


def _visits_dims(n: int) -> tuple[cdr.Dimension, ...]:
    return (("tick", 1, 1 + 2 * n), ("tracker", n, 2 * n), ("target", n, 2 * n - 1))


def _visits_data(tick: int, pairs: Sequence[tuple[int, int]]) -> list[int]:
    if not pairs:
        raise MessageError(f"visits message: no visits at tick {tick} (publish only ticks with visits)")
    data = [int(tick)]
    for tracker, target in pairs:
        data += (int(tracker), int(target))
    return data


def encode_visits(tick: int, pairs: Sequence[tuple[int, int]]) -> Int32MultiArray:
    """Every (tracker, target) visit of tick `tick`, in order, as one message."""
    data = _visits_data(tick, pairs)
    layout = MultiArrayLayout(dim=[_dim(*d) for d in _visits_dims(len(pairs))], data_offset=0)
    return Int32MultiArray(layout=layout, data=array("i", data))


def encode_visits_cdr(tick: int, pairs: Sequence[tuple[int, int]]) -> bytes:
    """encode_visits's message as CDR bytes."""
    data = _visits_data(tick, pairs)
    return _int32_cdr(_visits_dims(len(pairs)), data)


def decode_visits(msg: Int32MultiArray) -> list[VisitEvent]:
    """The visits of one /coordinator/visits message (one visit in bags from before the batching)."""
    dims = [(d.label, int(d.size), int(d.stride)) for d in msg.layout.dim]
    return _visits_of(dims, [int(v) for v in msg.data])


def decode_visits_cdr(data: bytes) -> list[VisitEvent]:
    """decode_visits of the CDR bytes of an Int32MultiArray."""
    dims, _offset, values = cdr.decode_int32_multiarray(data)
    return _visits_of(dims, values.tolist())


def _visits_of(dims: list[cdr.Dimension], data: list[int]) -> list[VisitEvent]:
    _check_labels([d[0] for d in dims], ("tick", "tracker", "target"), "visits")
    if len(data) < 3 or len(data) % 2 == 0:
        raise MessageError(
            f"visits message: {len(data)} values, expected [tick, tracker, target, ...] with whole "
            "(tracker, target) pairs"
        )
    n = (len(data) - 1) // 2
    if tuple(dims) != _visits_dims(n):
        raise MessageError(f"visits message: layout {dims}, expected {list(_visits_dims(n))} for {n} visits")
    tick = int(data[0])
    return [VisitEvent(tick=tick, tracker=int(data[i]), target=int(data[i + 1])) for i in range(1, len(data), 2)]


def encode_partition(owner_of_ellipsoid: np.ndarray) -> Int32MultiArray:
    owners = [int(o) for o in np.asarray(owner_of_ellipsoid).reshape(-1)]
    layout = MultiArrayLayout(dim=[_dim("owner_of_ellipsoid", len(owners), 1)], data_offset=0)
    return Int32MultiArray(layout=layout, data=owners)


def decode_partition(msg: Int32MultiArray) -> np.ndarray:
    _check_labels([d.label for d in msg.layout.dim], ("owner_of_ellipsoid",), "partition")
    return np.asarray(list(msg.data), dtype=np.int64)
