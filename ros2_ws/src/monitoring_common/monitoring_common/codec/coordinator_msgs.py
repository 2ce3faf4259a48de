"""Coordinator topics: /tracker_<i>/assignment, /coordinator/visits, /coordinator/partition.

All three are std_msgs/Int32MultiArray whose layout labels name the fields:
  assignment  data = [tick, target ids in visit order...]   labels "tick", "targets"
  visit       data = [tick, tracker, target]                labels "tick", "tracker", "target"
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


def _check_labels(msg: Int32MultiArray, expected: Sequence[str], what: str) -> None:
    labels = [d.label for d in msg.layout.dim]
    if labels != list(expected):
        raise MessageError(f"{what} message: layout labels {labels}, expected {list(expected)}")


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
    _check_labels(msg, ("tick", label), what)
    return _tick_and_ids(list(msg.data), what)


def _tick_and_ids(data: list[int], what: str) -> tuple[int, list[int]]:
    if not data:
        raise MessageError(f"{what} message: empty data (expected [tick, ids...])")
    return int(data[0]), [int(t) for t in data[1:]]


def _check_cdr_labels(dims: list[cdr.Dimension], expected: Sequence[str], what: str) -> None:
    labels = [d[0] for d in dims]
    if labels != list(expected):
        raise MessageError(f"{what} message: layout labels {labels}, expected {list(expected)}")


def encode_tick_ids_cdr(tick: int, ids: Sequence[int], label: str) -> bytes:
    """encode_tick_ids's message as CDR bytes."""
    data = [int(tick)] + [int(t) for t in ids]
    count = len(data) - 1
    return cdr.encode_int32_multiarray((("tick", 1, 1), (label, count, count)), np.array(data, dtype=np.int64))


def decode_tick_ids_cdr(data: bytes, label: str, what: str) -> tuple[int, list[int]]:
    """decode_tick_ids of the CDR bytes of an Int32MultiArray."""
    dims, _offset, values = cdr.decode_int32_multiarray(data)
    _check_cdr_labels(dims, ("tick", label), what)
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


_VISIT_DIMS = (("tick", 1, 3), ("tracker", 1, 2), ("target", 1, 1))


def encode_visit(tick: int, tracker: int, target: int) -> Int32MultiArray:
    layout = MultiArrayLayout(dim=[_dim(*d) for d in _VISIT_DIMS], data_offset=0)
    return Int32MultiArray(layout=layout, data=array("i", (int(tick), int(tracker), int(target))))


def encode_visit_cdr(tick: int, tracker: int, target: int) -> bytes:
    """encode_visit's message as CDR bytes."""
    return cdr.encode_int32_multiarray(_VISIT_DIMS, np.array([int(tick), int(tracker), int(target)], dtype=np.int64))


def decode_visit(msg: Int32MultiArray) -> VisitEvent:
    _check_labels(msg, ("tick", "tracker", "target"), "visit")
    data = list(msg.data)
    if len(data) != 3:
        raise MessageError(f"visit message: {len(data)} values, expected 3 [tick, tracker, target]")
    return VisitEvent(tick=int(data[0]), tracker=int(data[1]), target=int(data[2]))


def encode_partition(owner_of_ellipsoid: np.ndarray) -> Int32MultiArray:
    owners = [int(o) for o in np.asarray(owner_of_ellipsoid).reshape(-1)]
    layout = MultiArrayLayout(dim=[_dim("owner_of_ellipsoid", len(owners), 1)], data_offset=0)
    return Int32MultiArray(layout=layout, data=owners)


def decode_partition(msg: Int32MultiArray) -> np.ndarray:
    _check_labels(msg, ("owner_of_ellipsoid",), "partition")
    return np.asarray(list(msg.data), dtype=np.int64)
