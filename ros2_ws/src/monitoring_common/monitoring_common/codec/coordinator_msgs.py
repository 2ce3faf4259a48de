"""Coordinator topics: /tracker_<i>/assignment, /coordinator/visits, /coordinator/partition.

All three are std_msgs/Int32MultiArray whose layout labels name the fields:
  assignment  data = [tick, target ids in visit order...]   labels "tick", "targets"
  visits      data = [tick, tracker_1, target_1, ..., tracker_n, target_n]   labels "tick", "tracker", "target"
              (every visit of one tick, n >= 1, in the core's order; sizes 1, n, n; strides
              1 + 2n, 2n, 2n - 1: the values from each field's first one on, so n = 1 is the
              single-visit message [tick, tracker, target] of older bags, byte for byte)
  partition   data = owner tracker of each ellipsoid (-1 = no static owner)   label "owner_of_ellipsoid"
"""

from __future__ import annotations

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


def encode_tick_ids_cdr(tick: int, ids: Sequence[int], label: str) -> bytes:
    """encode_tick_ids's message as CDR bytes."""
    data = [int(tick)] + [int(t) for t in ids]
    count = len(data) - 1
    return cdr.encode_int32_multiarray((("tick", 1, 1), (label, count, count)), np.array(data, dtype=np.int64))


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
    return cdr.encode_int32_multiarray(_visits_dims(len(pairs)), np.array(data, dtype=np.int64))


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
