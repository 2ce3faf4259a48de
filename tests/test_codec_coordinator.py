"""Round trips of monitoring_common.codec.coordinator_msgs (assignment, visit, partition)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from std_msgs.msg import Int32MultiArray

from ellipsoid_map.errors import EllipsoidGraphsError
from monitoring_common.codec.coordinator_msgs import (
    VisitEvent,
    decode_assignment,
    decode_partition,
    decode_visit,
    encode_assignment,
    encode_partition,
    encode_visit,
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


@given(ticks, st.integers(0, 1000), st.integers(0, 1000))
def test_visit_round_trip(tick: int, tracker: int, target: int) -> None:
    event = decode_visit(encode_visit(tick, tracker, target))
    assert event == VisitEvent(tick=tick, tracker=tracker, target=target)


@given(st.lists(st.integers(min_value=-1, max_value=64), max_size=200))
def test_partition_round_trip(owners: list[int]) -> None:
    decoded = decode_partition(encode_partition(np.array(owners, dtype=np.int64)))
    assert decoded.dtype.kind == "i"
    np.testing.assert_array_equal(decoded, np.array(owners, dtype=np.int64))


def test_decoders_reject_foreign_messages() -> None:
    foreign = Int32MultiArray(data=[1, 2, 3])
    with pytest.raises(EllipsoidGraphsError, match="assignment message: layout labels"):
        decode_assignment(foreign)
    with pytest.raises(EllipsoidGraphsError, match="visit message: layout labels"):
        decode_visit(foreign)
    with pytest.raises(EllipsoidGraphsError, match="partition message: layout labels"):
        decode_partition(encode_visit(1, 2, 3))
    bad_visit = encode_visit(1, 2, 3)
    bad_visit.data = [1, 2]
    with pytest.raises(EllipsoidGraphsError, match="2 values, expected 3"):
        decode_visit(bad_visit)
