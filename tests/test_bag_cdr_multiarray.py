"""bag.cdr_multiarray and the recorder's fast tick readers give what deserialising gives."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64MultiArray, Int32MultiArray, MultiArrayDimension, MultiArrayLayout

from monitoring_bringup.bag import log_time
from monitoring_bringup.bag.cdr_multiarray import multiarray
from monitoring_common.codec import coordinator_msgs as cm
from monitoring_common.codec import tracker_msgs as tm
from monitoring_common.codec import world_msgs as wm

labels = st.text(alphabet=st.characters(codec="utf-8", exclude_characters="\x00"), max_size=12)
int32 = st.integers(-(2**31), 2**31 - 1)
float64 = st.floats(allow_nan=True, allow_infinity=True)


def _layout(names: list[str]) -> MultiArrayLayout:
    return MultiArrayLayout(dim=[MultiArrayDimension(label=n, size=k, stride=k + 1) for k, n in enumerate(names)],
                            data_offset=3)


@settings(max_examples=80, deadline=None)
@given(names=st.lists(labels, max_size=4), values=st.lists(int32, max_size=20))
def test_int32_multiarray_reads_like_deserialize(names: list[str], values: list[int]) -> None:
    data = serialize_message(Int32MultiArray(layout=_layout(names), data=values))
    back = deserialize_message(data, Int32MultiArray)
    assert multiarray(data, float64=False) == ([d.label for d in back.layout.dim], tuple(back.data))


@settings(max_examples=80, deadline=None)
@given(names=st.lists(labels, max_size=4), values=st.lists(float64, max_size=20))
def test_float64_multiarray_reads_like_deserialize(names: list[str], values: list[float]) -> None:
    data = serialize_message(Float64MultiArray(layout=_layout(names), data=values))
    labels_read, values_read = multiarray(data, float64=True)  # type: ignore[misc]
    back = deserialize_message(data, Float64MultiArray)
    assert labels_read == [d.label for d in back.layout.dim]
    assert [repr(v) for v in values_read] == [repr(v) for v in back.data]


@settings(max_examples=80, deadline=None)
@given(blob=st.binary(max_size=64))
def test_garbage_is_none_or_what_it_says(blob: bytes) -> None:
    for f64 in (False, True):
        assert multiarray(blob, float64=f64) is None or isinstance(multiarray(blob, float64=f64), tuple)


def _slow(reader, data: bytes):
    """The reader's result without its fast path (what the recorder computed before)."""
    saved = log_time._fast_tick, log_time._fast_mpc_stats_tick
    log_time._fast_tick = lambda *a, **k: None  # type: ignore[assignment]
    log_time._fast_mpc_stats_tick = lambda *a, **k: None  # type: ignore[assignment]
    try:
        return reader(data)
    except Exception as exc:  # noqa: BLE001 - compared by type
        return type(exc)
    finally:
        log_time._fast_tick, log_time._fast_mpc_stats_tick = saved


def _result(reader, data: bytes):
    try:
        return reader(data)
    except Exception as exc:  # noqa: BLE001
        return type(exc)


@settings(max_examples=80, deadline=None)
@given(tick=st.integers(0, 2**31 - 1), ids=st.lists(st.integers(0, 1000), max_size=20),
       names=st.one_of(st.none(), st.lists(st.sampled_from(["tick", "targets", "tracker", "target", "live_trackers", "x"]),
                                           max_size=4)))
def test_tick_readers_agree_with_decoding(tick: int, ids: list[int], names: list[str] | None) -> None:
    messages = [cm.encode_assignment(tick, ids), wm.encode_live_trackers(tick, ids),
                cm.encode_visits(tick, [(1, 2), *((0, i) for i in ids)]), cm.encode_assignments(tick, [ids, ids[:1]])]
    if names is not None:  # relabelled / resized: the decoders' checks must decide the same way
        messages.append(Int32MultiArray(layout=_layout(names), data=[tick, *ids]))
    for msg in messages:
        data = serialize_message(msg)
        for reader in (log_time._assignment_tick, log_time._visits_tick, log_time._live_trackers_tick,
                       log_time._assignments_tick):
            assert _result(reader, data) == _slow(reader, data)


@settings(max_examples=80, deadline=None)
@given(tick=st.integers(0, 10**6), causes=st.dictionaries(st.sampled_from(["solver_failed", "max_iter", "timeout"]),
                                                           st.integers(0, 50), max_size=3),
       poke=st.one_of(st.none(), st.tuples(st.integers(0, 13), st.sampled_from([math.nan, math.inf, 7.0, -1.0, 99.0]))))
def test_mpc_stats_tick_agrees_with_decoding(tick: int, causes: dict, poke) -> None:
    stats = tm.MpcStats(tick=tick, solve_time_s=0.004, iterations=7, status=0, fallbacks_total=1,
                        fallbacks_by_cause=causes, cost_mode="viewpoint", h_t=3, h_e=41, ellipsoids=(2, 5))
    msg = tm.encode_mpc_stats(stats)
    if poke is not None and poke[0] < len(msg.data):
        values = list(msg.data)
        values[poke[0]] = poke[1]
        msg.data = values
    data = serialize_message(msg)
    assert _result(log_time._mpc_stats_tick, data) == _slow(log_time._mpc_stats_tick, data)


@settings(max_examples=80, deadline=None)
@given(tick=st.integers(0, 2**31 - 1), values=st.lists(st.integers(0, 1000), max_size=9),
       names=st.lists(st.sampled_from(["tick", "tracker", "target", "targets"]), max_size=4))
def test_visits_from_bytes_decode_like_the_message(tick: int, values: list[int], names: list[str]) -> None:
    """decode_visits_cdr (the recorder's tick) and decode_visits (scoring) accept and reject alike."""
    for msg in (Int32MultiArray(layout=_layout(names), data=[tick, *values]),
                cm.encode_visits(tick, [(1, 2), *((0, v) for v in values)])):
        assert _result(cm.decode_visits_cdr, serialize_message(msg)) == _result(cm.decode_visits, msg)


def test_truncated_messages_fall_back() -> None:
    data = serialize_message(cm.encode_assignment(12, [3, 4, 5]))
    for cut in range(len(data)):
        parsed = multiarray(data[:cut], float64=False)
        assert parsed is None or parsed != (["tick", "targets"], (12, 3, 4, 5))
    assert log_time._assignment_tick(data) == 12


@pytest.mark.parametrize(
    "topic", ["/tracker_0/assignment", "/coordinator/assignments", "/coordinator/visits", "/world/live_trackers"])
def test_log_clock_files_by_tick(topic: str) -> None:
    msg = {"/tracker_0/assignment": cm.encode_assignment(40, [1]), "/coordinator/visits": cm.encode_visits(40, [(0, 1), (2, 3)]),
           "/coordinator/assignments": cm.encode_assignments(40, [[1], [], [0, 2]]),
           "/world/live_trackers": wm.encode_live_trackers(40, [0])}[topic]
    clock = log_time.LogClock()
    assert clock.log_time_ns(topic, "std_msgs/msg/Int32MultiArray", serialize_message(msg)) == 40 * 125_000_000
