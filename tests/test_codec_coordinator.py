"""Round trips of monitoring_common.codec.coordinator_msgs (assignments, assignment, visits, partition)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from rclpy.serialization import serialize_message
from std_msgs.msg import Int32MultiArray, MultiArrayDimension, MultiArrayLayout

from ellipsoid_map.errors import EllipsoidGraphsError, MessageError
from monitoring_common.codec import cdr
from monitoring_common.codec.coordinator_msgs import (
    VisitEvent,
    decode_assignment,
    decode_assignments,
    decode_assignments_cdr,
    decode_partition,
    decode_tracker_assignment_cdr,
    decode_visits,
    encode_assignment,
    encode_assignments,
    encode_assignments_cdr,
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


rows = st.lists(st.lists(st.integers(min_value=0, max_value=10_000), max_size=8), min_size=1, max_size=40)


@given(ticks, rows)
def test_assignments_round_trip_as_message_and_bytes(tick: int, assignments: list[list[int]]) -> None:
    msg = encode_assignments(tick, assignments)
    n, m = len(assignments), sum(map(len, assignments))
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [
        ("tick", 1, 1), ("offsets", n + 1, n + 1), ("targets", m, m)]
    assert list(msg.data)[: n + 2] == [tick, 0, *np.cumsum([len(r) for r in assignments]).tolist()]
    assert decode_assignments(msg) == (tick, assignments)
    raw = encode_assignments_cdr(tick, assignments)  # the same bytes as the message: tests/test_cdr.py
    assert decode_assignments_cdr(raw) == (tick, assignments)
    for i, row in enumerate(assignments):
        assert decode_tracker_assignment_cdr(raw, i) == (tick, row)


def _assignments_bytes(dims: list[tuple[str, int, int]], data: list[int]) -> bytes:
    return cdr.encode_int32_multiarray(dims, np.array(data, dtype=np.int64))


def test_assignments_reject_wrong_labels() -> None:
    with pytest.raises(MessageError, match=r"assignments message: layout labels \['tick', 'targets'\], expected "
                                           r"\['tick', 'offsets', 'targets'\]"):
        decode_assignments(encode_assignment(3, [1, 2]))
    relabelled = encode_assignments(3, [[1], [2]])
    relabelled.layout.dim[1].label = "counts"
    with pytest.raises(MessageError, match=r"assignments message: layout labels \['tick', 'counts', 'targets'\]"):
        decode_assignments(relabelled)
    with pytest.raises(MessageError, match=r"assignments message: layout labels \['tick', 'tracker', 'target'\]"):
        decode_assignments_cdr(_assignments_bytes([("tick", 1, 3), ("tracker", 1, 2), ("target", 1, 1)], [1, 2, 3]))


@pytest.mark.parametrize(
    ("dims", "data", "match"),
    [
        # a size that does not match the data
        ([("tick", 1, 1), ("offsets", 3, 3), ("targets", 2, 2)], [5, 0, 1, 3, 7, 8, 9],
         r"layout .* expected .*for 2 trackers and 3 targets"),
        ([("tick", 1, 1), ("offsets", 3, 3), ("targets", 3, 3)], [5, 0, 1], r"3 values with 3 offsets"),
        ([("tick", 1, 1), ("offsets", 1, 1), ("targets", 0, 0)], [5, 0], r"2 values with 1 offsets"),
        ([("tick", 2, 2), ("offsets", 2, 2), ("targets", 1, 1)], [5, 0, 1, 7], r"layout .* for 1 trackers"),
        # offsets that do not split the targets
        ([("tick", 1, 1), ("offsets", 3, 3), ("targets", 2, 2)], [5, 0, 2, 1, 7, 8], r"offsets \[0, 2, 1\] do not run"),
        ([("tick", 1, 1), ("offsets", 2, 2), ("targets", 2, 2)], [5, 1, 2, 7, 8], r"offsets \[1, 2\] do not run"),
        ([("tick", 1, 1), ("offsets", 2, 2), ("targets", 2, 2)], [5, 0, 1, 7, 8], r"offsets \[0, 1\] do not run"),
    ],
)
def test_assignments_reject_wrong_sizes(dims: list[tuple[str, int, int]], data: list[int], match: str) -> None:
    raw = _assignments_bytes(dims, data)
    with pytest.raises(MessageError, match="assignments message: " + match):
        decode_assignments_cdr(raw)
    with pytest.raises(MessageError, match="assignments message: " + match):
        decode_tracker_assignment_cdr(raw, 0)
    msg = Int32MultiArray(layout=MultiArrayLayout(dim=[MultiArrayDimension(label=a, size=b, stride=c)
                                                       for a, b, c in dims]), data=data)
    with pytest.raises(MessageError, match="assignments message: " + match):
        decode_assignments(msg)


@pytest.mark.parametrize("tracker", [-1, 3, 100])
def test_assignments_reject_a_tracker_index_out_of_range(tracker: int) -> None:
    raw = encode_assignments_cdr(9, [[1], [], [2, 3]])
    with pytest.raises(MessageError, match=rf"assignments message: tracker index {tracker} out of range "
                                           r"\(the message has 3 trackers\)"):
        decode_tracker_assignment_cdr(raw, tracker)


def test_assignments_need_a_tracker() -> None:
    with pytest.raises(MessageError, match="assignments message: no trackers at tick 4"):
        encode_assignments_cdr(4, [])
