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
    data = list(msg.data)
    if not data:
        raise MessageError(f"{what} message: empty data (expected [tick, ids...])")
    return int(data[0]), [int(t) for t in data[1:]]


def encode_assignment(
    tick: int, target_ids: Sequence[int], reuse: Int32MultiArray | None = None
) -> Int32MultiArray:
    return encode_tick_ids(tick, target_ids, "targets", reuse)


def decode_assignment(msg: Int32MultiArray) -> tuple[int, list[int]]:
    return decode_tick_ids(msg, "targets", "assignment")


def encode_visit(tick: int, tracker: int, target: int) -> Int32MultiArray:
    layout = MultiArrayLayout(
        dim=[_dim("tick", 1, 3), _dim("tracker", 1, 2), _dim("target", 1, 1)], data_offset=0
    )
    return Int32MultiArray(layout=layout, data=array("i", (int(tick), int(tracker), int(target))))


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
