"""Round trips of monitoring_common.codec.coordinator_msgs (assignment, visits, partition)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from std_msgs.msg import Int32MultiArray, MultiArrayDimension, MultiArrayLayout

from ellipsoid_map.errors import EllipsoidGraphsError, MessageError
from monitoring_common.codec.coordinator_msgs import (
    VisitEvent,
    decode_assignment,
    decode_partition,
    decode_visits,
    encode_assignment,
    encode_partition,
    encode_visits,
)

int32 = st.integers(min_value=-(2**31), max_value=2**31 - 1)
ticks = st.integers(min_value=0, max_value=2**31 - 1)


@given(ticks, st.lists(st.integers(min_value=0, max_value=10_000), max_size=30))
def test_assignment_round_trip(tick: int, ids: list[int]) -> None:
    msg = encode_assignment(tick, ids)
    assert [d.label for d in msg.layout.dim] == ["tick", "targets"]
    assert list(msg.data) == [tick, *ids]
    assert decode_assignment(msg) == (tick, ids)


def test_assignment_empty_list_and_numpy_ids() -> None:
    assert decode_assignment(encode_assignment(7, [])) == (7, [])
    assert decode_assignment(encode_assignment(np.int64(3), np.array([4, 1, 2]))) == (3, [4, 1, 2])


pairs = st.lists(st.tuples(st.integers(0, 1000), st.integers(0, 1000)), min_size=1, max_size=120)


@given(ticks, pairs)
def test_visits_round_trip(tick: int, visits: list[tuple[int, int]]) -> None:
    msg = encode_visits(tick, visits)
    assert list(msg.data) == [tick, *(v for pair in visits for v in pair)]
    assert decode_visits(msg) == [VisitEvent(tick=tick, tracker=i, target=j) for i, j in visits]


def test_one_visit_is_the_single_visit_message_of_older_bags() -> None:
    """[tick, tracker, target] with sizes 1, 1, 1 and strides 3, 2, 1: what the coordinator wrote
    before the visits of a tick were batched (ce6b80f), so old bags decode the same."""
    old = Int32MultiArray(
        layout=MultiArrayLayout(dim=[MultiArrayDimension(label=label, size=1, stride=stride)
                                     for label, stride in (("tick", 3), ("tracker", 2), ("target", 1))]),
        data=[40, 2, 9],
    )
    assert serialize_message(encode_visits(40, [(2, 9)])) == serialize_message(old)
    assert decode_visits(old) == [VisitEvent(tick=40, tracker=2, target=9)]


@given(st.lists(st.integers(min_value=-1, max_value=64), max_size=200))
def test_partition_round_trip(owners: list[int]) -> None:
    decoded = decode_partition(encode_partition(np.array(owners, dtype=np.int64)))
    assert decoded.dtype.kind == "i"
    np.testing.assert_array_equal(decoded, np.array(owners, dtype=np.int64))


def test_decoders_reject_foreign_messages() -> None:
    foreign = Int32MultiArray(data=[1, 2, 3])
    with pytest.raises(EllipsoidGraphsError, match="assignment message: layout labels"):
        decode_assignment(foreign)
    with pytest.raises(EllipsoidGraphsError, match="visits message: layout labels"):
        decode_visits(foreign)
    with pytest.raises(EllipsoidGraphsError, match="partition message: layout labels"):
        decode_partition(encode_visits(1, [(2, 3)]))
    relabelled = encode_visits(1, [(2, 3), (4, 5)])
    relabelled.layout.dim[2].label = "targets"
    with pytest.raises(MessageError, match=r"visits message: layout labels \['tick', 'tracker', 'targets'\]"):
        decode_visits(relabelled)


@pytest.mark.parametrize("data", [[1, 2], [1, 2, 3, 4], [1], []])
def test_visits_reject_a_broken_pair(data: list[int]) -> None:
    msg = encode_visits(1, [(2, 3)])
    msg.data = data
    with pytest.raises(MessageError, match=rf"visits message: {len(data)} values, expected .*whole \(tracker, target\) pairs"):
        decode_visits(msg)


def test_visits_reject_sizes_that_do_not_match_the_data() -> None:
    msg = encode_visits(1, [(2, 3)])
    msg.data = [1, 2, 3, 4, 5]
    with pytest.raises(MessageError, match=r"visits message: layout .* for 2 visits"):
        decode_visits(msg)
    with pytest.raises(MessageError, match="visits message: no visits at tick 7"):
        encode_visits(7, [])
