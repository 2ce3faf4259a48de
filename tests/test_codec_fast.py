"""The template-filling fast paths of the world and coordinator codecs against the generic CDR codec.

Each reference below is the encoder or decoder as it was before the fast paths (the generic
`monitoring_common.codec.cdr` writer and reader): the fast functions must give the same bytes, bit for
bit (NaN payloads and -0.0 included), and the same decoded values, and bytes of another layout (other
frames, big-endian, trailing alignment) must still decode as the generic reader decodes them.
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ellipsoid_map.errors import MessageError
from monitoring_common.codec import cdr, coordinator_msgs, world_msgs
from monitoring_common.codec.sim_time import pair_of_tick, tick_of_pair

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
ticks = st.one_of(st.integers(0, 100_000), st.integers(0, 17_179_869_000))  # sec up to int32's max
trackers = st.integers(0, 300)
text = st.text(alphabet=st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=12)


def same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal shape, dtype and bits (NaN payloads, -0.0)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def outcome(f, *args):
    """f(*args), or the type and text of what it raised (a NaN or infinite heading raises in math.sin)."""
    try:
        return f(*args)
    except Exception as exc:  # noqa: BLE001 - compared, not handled
        return type(exc), str(exc)


# ------------------------------------------------------------------ the references (generic codec)
def ref_odom(tracker: int, tick: int, state: list[float]) -> bytes:
    x, y, theta, v, omega = (float(s) for s in np.asarray(state, dtype=np.float64).reshape(5))
    f = np.zeros(cdr.ODOM_FLOATS)
    half = 0.5 * theta
    f[0], f[1], f[5], f[6] = x, y, math.sin(half), math.cos(half)
    f[cdr.POSE_FIELDS + cdr.COVARIANCE], f[cdr.POSE_FIELDS + cdr.COVARIANCE + 5] = v, omega
    return cdr.encode_odometry(pair_of_tick(tick), "map", world_msgs.tracker_frame(tracker), f)


def ref_decode_odom(data: bytes) -> tuple[int, np.ndarray]:
    stamp, _frame, _child, f = cdr.decode_odometry(data)
    qx, qy, qz, qw = f[3:7].tolist()
    v, omega = cdr.POSE_FIELDS + cdr.COVARIANCE, cdr.POSE_FIELDS + cdr.COVARIANCE + 5
    state = np.array([f[0], f[1], world_msgs.yaw_of(qx, qy, qz, qw), f[v], f[omega]], dtype=np.float64)
    return int(tick_of_pair(stamp)), state


def ref_cmd(tick: int, accel: list[float]) -> bytes:
    a, alpha = (float(u) for u in np.asarray(accel, dtype=np.float64).reshape(2))
    return cdr.encode_accel_stamped(pair_of_tick(tick), "map", np.array([a, 0.0, 0.0, 0.0, 0.0, alpha]))


def ref_decode_cmd(data: bytes) -> tuple[int, np.ndarray]:
    stamp, _frame, values = cdr.decode_accel_stamped(data)
    return int(tick_of_pair(stamp)), np.array([values[0], values[5]], dtype=np.float64)


def ref_pose_rows(positions: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    rows = np.zeros((len(positions), cdr.POSE_FIELDS))
    rows[:, 0:2] = positions[:, 0:2]
    halves = (0.5 * yaws).tolist()
    rows[:, 5] = [math.sin(h) for h in halves]
    rows[:, 6] = [math.cos(h) for h in halves]
    return rows


def ref_decode_pose_array(data: bytes) -> tuple[int, np.ndarray, np.ndarray]:
    stamp, _frame, poses = cdr.decode_pose_array(data)
    yaws = np.array([world_msgs.yaw_of(*q) for q in poses[:, 3:7].tolist()], dtype=np.float64)
    return int(tick_of_pair(stamp)), poses[:, 0:2].copy(), yaws


# ------------------------------------------------------------------ encoders
@settings(max_examples=150, deadline=None)
@given(trackers, ticks, st.lists(floats, min_size=5, max_size=5))
def test_odom_bytes_equal_the_generic_encoder(tracker, tick, state):
    want = outcome(ref_odom, tracker, tick, state)
    assert outcome(world_msgs.encode_odom_cdr, tracker, tick, state) == want
    assert outcome(world_msgs.encode_odom_cdr, tracker, tick, np.array(state)) == want


@settings(max_examples=100, deadline=None)
@given(ticks, st.lists(floats, min_size=2, max_size=2))
def test_cmd_bytes_equal_the_generic_encoder(tick, accel):
    assert world_msgs.encode_cmd_cdr(tick, accel) == ref_cmd(tick, accel)


@settings(max_examples=100, deadline=None)
@given(ticks, st.lists(st.tuples(floats, floats, floats), max_size=40), st.floats(0.0, 3.0))
def test_pose_array_bytes_equal_the_generic_encoder(tick, targets, view_distance):
    pos = np.array([t[:2] for t in targets], dtype=np.float64).reshape(-1, 2)
    yaw = np.array([t[2] for t in targets], dtype=np.float64)
    stamp = pair_of_tick(tick)

    def ref_viewpoints():
        view = pos + view_distance * np.column_stack([np.cos(yaw), np.sin(yaw)])
        return cdr.encode_pose_array(stamp, "map", ref_pose_rows(view, yaw))

    want = outcome(lambda: cdr.encode_pose_array(stamp, "map", ref_pose_rows(pos, yaw)))
    assert outcome(world_msgs.encode_target_poses_cdr, tick, pos, yaw) == want
    with np.errstate(invalid="ignore", over="ignore"):
        want = outcome(ref_viewpoints)
        assert outcome(world_msgs.encode_viewpoints_cdr, tick, pos, yaw, view_distance) == want


def test_pose_array_encoders_check_their_shapes():
    with pytest.raises(ValueError):
        world_msgs.encode_target_poses_cdr(1, np.zeros((3, 2)), np.zeros(2))
    with pytest.raises(ValueError, match="3 positions but 2 yaws"):
        world_msgs._pose_array_cdr(1, np.zeros((3, 2)), np.zeros(2))


int32s = st.integers(-(2**31), 2**31 - 1)


@settings(max_examples=100, deadline=None)
@given(ticks.filter(lambda t: t < 2**31), st.lists(int32s, max_size=40), text)
def test_int32_multiarray_bytes_equal_the_generic_encoder(tick, ids, label):
    def generic(dims, data):
        return cdr.encode_int32_multiarray(dims, np.array(data, dtype=np.int64))

    count = len(ids)
    assert coordinator_msgs.encode_tick_ids_cdr(tick, ids, label) == generic(
        (("tick", 1, 1), (label, count, count)), [tick, *ids])
    rows = [ids[i::3] for i in range(3)]
    dims = (("tick", 1, 1), ("offsets", 4, 4), ("targets", count, count))
    offsets = [0, *np.cumsum([len(r) for r in rows]).tolist()]
    assert coordinator_msgs.encode_assignments_cdr(tick, rows) == generic(dims, [tick, *offsets, *sum(rows, [])])
    pairs = list(zip(ids[::2], ids[1::2])) or [(0, 1)]
    n = len(pairs)
    dims = (("tick", 1, 1 + 2 * n), ("tracker", n, 2 * n), ("target", n, 2 * n - 1))
    assert coordinator_msgs.encode_visits_cdr(tick, pairs) == generic(dims, [tick, *sum(map(list, pairs), [])])


@pytest.mark.parametrize("value", [2**31, -(2**31) - 1, 2**40])
def test_int32_out_of_range_is_the_generic_error(value):
    with pytest.raises(MessageError, match="int32 value out of range"):
        coordinator_msgs.encode_assignment_cdr(3, [1, value])
    with pytest.raises(MessageError, match="int32 value out of range"):
        coordinator_msgs.encode_visits_cdr(3, [(0, value)])


# ------------------------------------------------------------------ decoders
@settings(max_examples=150, deadline=None)
@given(st.tuples(int32s, st.integers(0, 2**32 - 1)), st.one_of(st.just("map"), text),
       st.one_of(st.sampled_from(["tracker_0/base_link", "tracker_17/base_link"]), text),
       st.lists(floats, min_size=cdr.ODOM_FLOATS, max_size=cdr.ODOM_FLOATS), st.integers(0, 7))
def test_odom_decoder_equals_the_generic_decoder(stamp, frame, child, values, trailing):
    data = cdr.encode_odometry(stamp, frame, child, np.array(values)) + bytes(trailing)
    tick, state = world_msgs.decode_odom_cdr(data)
    want_tick, want = ref_decode_odom(data)
    assert tick == want_tick and same(state, want)


@settings(max_examples=100, deadline=None)
@given(st.tuples(int32s, st.integers(0, 2**32 - 1)), st.one_of(st.just("map"), text),
       st.lists(floats, min_size=6, max_size=6), st.integers(0, 7))
def test_cmd_decoder_equals_the_generic_decoder(stamp, frame, values, trailing):
    data = cdr.encode_accel_stamped(stamp, frame, np.array(values)) + bytes(trailing)
    tick, accel = world_msgs.decode_cmd_cdr(data)
    want_tick, want = ref_decode_cmd(data)
    assert tick == want_tick and same(accel, want)


@settings(max_examples=100, deadline=None)
@given(st.tuples(int32s, st.integers(0, 2**32 - 1)), st.one_of(st.just("map"), text),
       st.integers(0, 20).flatmap(lambda n: st.lists(st.lists(floats, min_size=7, max_size=7),
                                                     min_size=n, max_size=n)),
       st.integers(0, 7))
def test_pose_array_decoder_equals_the_generic_decoder(stamp, frame, rows, trailing):
    data = cdr.encode_pose_array(stamp, frame, np.array(rows).reshape(-1, 7)) + bytes(trailing)
    tick, xy, yaws = world_msgs.decode_pose_array_cdr(data)
    want_tick, want_xy, want_yaws = ref_decode_pose_array(data)
    assert tick == want_tick and same(xy, want_xy) and same(yaws, want_yaws)


def test_decoders_of_bad_bytes_raise_the_generic_errors():
    odom = world_msgs.encode_odom_cdr(2, 40, [1.0, 2.0, 0.5, 0.1, 0.2])
    cmd = world_msgs.encode_cmd_cdr(40, [0.1, 0.2])
    poses = world_msgs.encode_target_poses_cdr(40, np.ones((3, 2)), np.zeros(3))
    for decode, data, what in ((world_msgs.decode_odom_cdr, odom, "Odometry"),
                               (world_msgs.decode_cmd_cdr, cmd, "AccelStamped"),
                               (world_msgs.decode_pose_array_cdr, poses, "PoseArray")):
        for bad in (data[:-8], data + bytes(8), b"\x01" + data[1:], data[:30]):
            with pytest.raises(MessageError, match=what):
                decode(bad)
    bad_child = bytearray(odom)
    bad_child[24] = 0xFF  # not UTF-8
    with pytest.raises(MessageError, match="child_frame_id .* is not UTF-8"):
        world_msgs.decode_odom_cdr(bytes(bad_child))


def test_decoders_take_big_endian_and_buffers_as_the_generic_one_does():
    odom = world_msgs.encode_odom_cdr(2, 40, [1.0, 2.0, 0.5, 0.1, 0.2])
    tick, state = world_msgs.decode_odom_cdr(bytearray(odom))
    assert tick == 40 and same(state, ref_decode_odom(odom)[1])
    cmd = world_msgs.encode_cmd_cdr(41, [0.1, -0.2])
    tick, accel = world_msgs.decode_cmd_cdr(memoryview(cmd))
    assert tick == 41 and same(accel, np.array([0.1, -0.2]))


def test_the_codec_benchmark_runs_and_rejects_bad_counts():
    script = [sys.executable, str(Path(__file__).resolve().parents[1] / "scripts" / "bench_codecs.py")]
    bad = subprocess.run([*script, "--calls", "0"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr == "error: --calls and --repeat must be at least 1\n"
    ok = subprocess.run([*script, "--calls", "1", "--repeat", "1"], capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert [line.split()[0] for line in ok.stdout.splitlines()][:3] == [
        "encode_odom_cdr", "encode_target_poses_cdr", "encode_viewpoints_cdr"]
    assert all(line.endswith(" us") for line in ok.stdout.splitlines()) and len(ok.stdout.splitlines()) == 13
