"""monitoring_common.codec.cdr and the codecs' bytes variants against rclpy's serialization.

`rclpy.serialization.serialize_message` leaves CDR padding bytes unwritten (whatever the buffer held)
and may end in an alignment it does not fill, so the comparison with it masks exactly the padding
ranges our writer reports, and checks ours are zero.  What goes on the wire is checked against a real
publisher in tests/test_cdr_wire.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import AccelStamped, Pose, PoseArray, PoseStamped
from hypothesis import given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry, Path
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray, Int32MultiArray, MultiArrayDimension

from ellipsoid_map.errors import MessageError
from monitoring_common.codec import cdr, coordinator_msgs, sim_time, tracker_msgs, world_msgs

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
# frame ids of every length mod 8 (alignment), unicode, and long ones
text = st.text(alphabet=st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)), max_size=12)
frames = st.one_of(text, st.text(alphabet="ab", min_size=60, max_size=300))
stamps = st.tuples(st.integers(-(2**31), 2**31 - 1), st.integers(0, 2**32 - 1))
pose_rows = st.integers(0, 6).flatmap(
    lambda n: st.lists(st.lists(floats, min_size=7, max_size=7), min_size=n, max_size=n)
)
dims = st.lists(
    st.tuples(text, st.integers(0, 2**32 - 1), st.integers(0, 2**32 - 1)), max_size=4
)


def assert_same_bytes(ours: bytes, pads: list[tuple[int, int]], msg: object) -> None:
    """ours == serialize_message(msg) but for the padding ranges (zero in ours) and a final alignment,
    and rclpy reads our bytes back as that message."""
    for start, end in pads:
        assert 0 < end - start < 8 and not any(ours[start:end])
    _masked_equal(ours, pads, serialize_message(msg))
    _masked_equal(ours, pads, serialize_message(deserialize_message(ours, type(msg))))


def _masked_equal(ours: bytes, pads: list[tuple[int, int]], theirs: bytes) -> None:
    assert len(ours) <= len(theirs) < len(ours) + 8
    mask = np.ones(len(ours), dtype=bool)
    for start, end in pads:
        mask[start:end] = False
    a, b = np.frombuffer(ours, np.uint8), np.frombuffer(theirs[: len(ours)], np.uint8)
    assert np.array_equal(a[mask], b[mask])


def _pose(row: list[float]) -> Pose:
    p = Pose()
    p.position.x, p.position.y, p.position.z = row[0:3]
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = row[3:7]
    return p


def _rows_equal(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a.view(np.uint64), b.view(np.uint64))  # NaN payloads too


@settings(max_examples=150, deadline=None)
@given(stamps, frames, pose_rows)
def test_pose_array(stamp, frame, rows):
    msg = PoseArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame
    msg.poses = [_pose(r) for r in rows]
    arr = np.array(rows, dtype=np.float64).reshape(-1, 7)
    pads: list = []
    ours = cdr.encode_pose_array(stamp, frame, arr, pads)
    assert_same_bytes(ours, pads, msg)
    for data in (ours, serialize_message(msg)):
        got_stamp, got_frame, got = cdr.decode_pose_array(data)
        assert (got_stamp, got_frame) == (stamp, frame) and _rows_equal(got, arr)


@settings(max_examples=100, deadline=None)
@given(stamps, frames, st.data())
def test_path(stamp, frame, data):
    rows = data.draw(pose_rows)
    n = len(rows)
    pose_stamps = data.draw(st.lists(stamps, min_size=n, max_size=n))
    pose_frames = data.draw(st.lists(frames, min_size=n, max_size=n))
    msg = Path()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame
    for r, s, f in zip(rows, pose_stamps, pose_frames):
        ps = PoseStamped(pose=_pose(r))
        ps.header.stamp.sec, ps.header.stamp.nanosec = s
        ps.header.frame_id = f
        msg.poses.append(ps)
    arr = np.array(rows, dtype=np.float64).reshape(-1, 7)
    pads: list = []
    ours = cdr.encode_path(stamp, frame, pose_stamps, pose_frames, arr, pads)
    assert_same_bytes(ours, pads, msg)
    for raw in (ours, serialize_message(msg)):
        got = cdr.decode_path(raw)
        assert (got.stamp, got.frame_id, got.pose_stamps, got.pose_frames) == (stamp, frame, pose_stamps, pose_frames)
        assert _rows_equal(got.poses, arr)


@settings(max_examples=150, deadline=None)
@given(stamps, frames, frames, st.integers(0, 45), st.data())
def test_path_of_one_frame_is_the_writers_bytes(stamp, frame, pose_frame, n, data):
    """encode_path's record-array path for poses of one frame (the tracker's plan) writes byte for byte
    what the per-field CdrWriter calls write (the path taken when pads are collected)."""
    rows = np.array(data.draw(st.lists(st.lists(floats, min_size=7, max_size=7), min_size=n, max_size=n)),
                    dtype=np.float64).reshape(n, 7)
    pose_stamps = data.draw(st.lists(stamps, min_size=n, max_size=n))
    fast = cdr.encode_path(stamp, frame, pose_stamps, [pose_frame] * n, rows)
    assert fast == cdr.encode_path(stamp, frame, pose_stamps, [pose_frame] * n, rows, pads=[])


def test_path_stamp_out_of_range_raises():
    rows = np.zeros((3, 7))
    with pytest.raises(MessageError, match="stamp out of range"):
        cdr.encode_path((0, 0), "map", [(0, 0), (0, 0), (2**31, 0)], ["map"] * 3, rows)
    with pytest.raises(MessageError, match="stamp out of range"):
        cdr.encode_path((0, 0), "map", [(0, 0), (0, -1), (0, 0)], ["map"] * 3, rows)


@settings(max_examples=100, deadline=None)
@given(stamps, frames, frames, st.lists(floats, min_size=cdr.ODOM_FLOATS, max_size=cdr.ODOM_FLOATS))
def test_odometry(stamp, frame, child, values):
    msg = Odometry()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id, msg.child_frame_id = frame, child
    msg.pose.pose = _pose(values[0:7])
    msg.pose.covariance = values[7:43]
    t = msg.twist.twist
    t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = values[43:49]
    msg.twist.covariance = values[49:85]
    pads: list = []
    ours = cdr.encode_odometry(stamp, frame, child, np.array(values), pads)
    assert_same_bytes(ours, pads, msg)
    for raw in (ours, serialize_message(msg)):
        s, f, c, got = cdr.decode_odometry(raw)
        assert (s, f, c) == (stamp, frame, child) and _rows_equal(got, np.array(values))


@settings(max_examples=100, deadline=None)
@given(stamps, frames, st.lists(floats, min_size=6, max_size=6))
def test_accel_stamped(stamp, frame, values):
    msg = AccelStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    msg.header.frame_id = frame
    a = msg.accel
    a.linear.x, a.linear.y, a.linear.z, a.angular.x, a.angular.y, a.angular.z = values
    pads: list = []
    ours = cdr.encode_accel_stamped(stamp, frame, np.array(values), pads)
    assert_same_bytes(ours, pads, msg)
    for raw in (ours, serialize_message(msg)):
        s, f, got = cdr.decode_accel_stamped(raw)
        assert (s, f) == (stamp, frame) and _rows_equal(got, np.array(values))


def _layout(msg, dim_list, offset):
    msg.layout.dim = [MultiArrayDimension(label=lb, size=sz, stride=sd) for lb, sz, sd in dim_list]
    msg.layout.data_offset = offset


MULTIARRAYS = {
    "int32": (Int32MultiArray, st.integers(-(2**31), 2**31 - 1), np.int64,
              cdr.encode_int32_multiarray, cdr.decode_int32_multiarray),
    "float64": (Float64MultiArray, floats, np.float64, cdr.encode_float64_multiarray, cdr.decode_float64_multiarray),
}


@pytest.mark.parametrize("kind", sorted(MULTIARRAYS))
@settings(max_examples=150, deadline=None)
@given(dim_list=dims, offset=st.integers(0, 2**32 - 1), data=st.data())
def test_multiarrays(kind, dim_list, offset, data):
    cls, element, dtype, encode, decode = MULTIARRAYS[kind]
    values = data.draw(st.lists(element, max_size=20))
    msg = cls(data=values)
    _layout(msg, dim_list, offset)
    pads: list = []
    ours = encode(dim_list, np.array(values, dtype=dtype), offset, pads)
    assert_same_bytes(ours, pads, msg)
    for raw in (ours, serialize_message(msg)):
        d, o, got = decode(raw)
        assert (d, o) == (dim_list, offset)
        if kind == "float64":
            assert _rows_equal(got, np.array(values, dtype=np.float64))  # NaN payloads too
        else:
            assert got.tolist() == values


@given(stamps)
def test_clock(stamp):
    msg = Clock()
    msg.clock.sec, msg.clock.nanosec = stamp
    assert cdr.encode_clock(stamp) == serialize_message(msg)
    assert cdr.decode_clock(serialize_message(msg)) == stamp


def test_big_endian_is_read():
    # PoseArray, frame "m", one pose, big-endian encapsulation (00 00)
    body = bytearray(b"\x00\x00\x00\x00")
    body += (3).to_bytes(4, "big", signed=True) + (5).to_bytes(4, "big")
    body += (2).to_bytes(4, "big") + b"m\x00" + b"\x00\x00"
    body += (1).to_bytes(4, "big")
    body += bytes(4)  # align to 8
    body += np.arange(7, dtype=">f8").tobytes()
    stamp, frame, poses = cdr.decode_pose_array(bytes(body))
    assert (stamp, frame) == ((3, 5), "m") and poses.tolist() == [list(range(7))]


# ------------------------------------------------------------------ the codecs' bytes variants
ticks = st.integers(0, 100_000)
angles = st.floats(-10.0, 10.0, allow_nan=False)


@settings(max_examples=80, deadline=None)
@given(ticks, st.integers(0, 200), st.lists(finite, min_size=5, max_size=5))
def test_odom_bytes_are_the_message(tick, tracker, state):
    msg = world_msgs.encode_odom(tracker, tick, state)
    raw = world_msgs.encode_odom_cdr(tracker, tick, state)
    assert_same_bytes(raw, _pads_of(world_msgs.encode_odom_cdr, tracker, tick, state), msg)
    t, got = world_msgs.decode_odom_cdr(raw)
    t2, want = world_msgs.decode_odom(msg)
    assert t == t2 == tick and _rows_equal(got, want)


def _pads_of(encode, *args):
    """The padding ranges of the bytes `encode(*args)` builds (collected by a CdrWriter; the codecs'
    cached templates are built again for it)."""
    for template in (world_msgs._odom_template, world_msgs._cmd_template, world_msgs._pose_array_template,
                     coordinator_msgs._int32_layout):
        template.cache_clear()
    pads: list = []
    original = cdr.CdrWriter.__init__

    def collecting(self, _pads=None):
        original(self, pads)

    cdr.CdrWriter.__init__ = collecting
    try:
        encode(*args)
    finally:
        cdr.CdrWriter.__init__ = original
    return pads


@settings(max_examples=80, deadline=None)
@given(ticks, st.lists(st.tuples(finite, finite, angles), max_size=30), st.floats(0.0, 3.0))
def test_pose_arrays_bytes_are_the_messages(tick, targets, view_distance):
    pos = np.array([t[:2] for t in targets], dtype=np.float64).reshape(-1, 2)
    yaw = np.array([t[2] for t in targets], dtype=np.float64)
    for build, build_cdr, args in (
        (world_msgs.encode_target_poses, world_msgs.encode_target_poses_cdr, (tick, pos, yaw)),
        (world_msgs.encode_viewpoints, world_msgs.encode_viewpoints_cdr, (tick, pos, yaw, view_distance)),
    ):
        msg = build(*args)
        raw = build_cdr(*args)
        assert_same_bytes(raw, _pads_of(build_cdr, *args), msg)
        t, xy, yaws = world_msgs.decode_pose_array_cdr(raw)
        t2, xy2, yaws2 = world_msgs.decode_target_poses(msg)
        assert t == t2 == tick and _rows_equal(xy, xy2) and _rows_equal(yaws, yaws2)


@settings(max_examples=60, deadline=None)
@given(ticks, st.lists(finite, min_size=2, max_size=2))
def test_cmd_bytes_are_the_message(tick, accel):
    msg = world_msgs.encode_cmd(tick, accel)
    raw = world_msgs.encode_cmd_cdr(tick, accel)
    assert_same_bytes(raw, _pads_of(world_msgs.encode_cmd_cdr, tick, accel), msg)
    assert world_msgs.decode_cmd_cdr(raw)[0] == tick
    assert _rows_equal(world_msgs.decode_cmd_cdr(raw)[1], world_msgs.decode_cmd(msg)[1])


@settings(max_examples=60, deadline=None)
@given(ticks, st.lists(st.integers(0, 500), max_size=40))
def test_tick_ids_bytes_are_the_messages(tick, ids):
    cases = (
        (coordinator_msgs.encode_assignment, coordinator_msgs.encode_assignment_cdr, (tick, ids)),
        (world_msgs.encode_live_trackers, world_msgs.encode_live_trackers_cdr, (tick, ids)),
    )
    for build, build_cdr, args in cases:
        msg, raw = build(*args), build_cdr(*args)
        assert_same_bytes(raw, _pads_of(build_cdr, *args), msg)
    assert coordinator_msgs.decode_assignment_cdr(cases[0][1](tick, ids)) == (tick, ids)
    assert world_msgs.decode_live_trackers_cdr(cases[1][1](tick, ids)) == (tick, sorted(ids))
    visits = [(3, 7), *((i % 100, i) for i in ids)]
    raw = coordinator_msgs.encode_visits_cdr(tick, visits)
    assert_same_bytes(raw, _pads_of(coordinator_msgs.encode_visits_cdr, tick, visits),
                      coordinator_msgs.encode_visits(tick, visits))
    rows = [ids[i::3] for i in range(3)]
    raw = coordinator_msgs.encode_assignments_cdr(tick, rows)
    assert_same_bytes(raw, _pads_of(coordinator_msgs.encode_assignments_cdr, tick, rows),
                      coordinator_msgs.encode_assignments(tick, rows))
    assert coordinator_msgs.decode_assignments_cdr(raw) == (tick, rows)


@settings(max_examples=40, deadline=None)
@given(ticks, st.integers(1, 41), st.data())
def test_plan_and_stats_bytes_are_the_messages(tick, n, data):
    states = np.array(data.draw(st.lists(st.tuples(finite, finite, angles), min_size=n, max_size=n)))
    msg = tracker_msgs.encode_plan(tick, states)
    raw = tracker_msgs.encode_plan_cdr(tick, states)
    assert_same_bytes(raw, _pads_of(tracker_msgs.encode_plan_cdr, tick, states), msg)
    stats = tracker_msgs.MpcStats(
        tick=tick, solve_time_s=data.draw(floats), iterations=7, status=1, fallbacks_total=2,
        fallbacks_by_cause={"max_iter": 2}, cost_mode="viewpoint", h_t=3, h_e=41, ellipsoids=(4, -1),
    )
    raw = tracker_msgs.encode_mpc_stats_cdr(stats)
    msg = tracker_msgs.encode_mpc_stats(stats)
    assert_same_bytes(raw, _pads_of(tracker_msgs.encode_mpc_stats_cdr, stats), msg)


def test_clock_bytes_are_the_message():
    assert sim_time.clock_cdr_of_tick(12345) == serialize_message(sim_time.clock_of_tick(12345))


# ------------------------------------------------------------------ corrupt and truncated bytes
def test_truncated_bytes_raise_a_clear_error():
    raw = world_msgs.encode_target_poses_cdr(7, np.ones((3, 2)), np.zeros(3))
    for cut in (len(raw) - 1, len(raw) - 56, 30, 13, 6):
        with pytest.raises(MessageError, match=r"PoseArray: (truncated at byte \d+ reading|poses claims 3 elements)"):
            cdr.decode_pose_array(raw[:cut])
    odom = world_msgs.encode_odom_cdr(0, 1, [1, 2, 3, 4, 5])
    with pytest.raises(MessageError, match=r"Odometry: truncated at byte \d+ reading pose, twist"):
        world_msgs.decode_odom_cdr(odom[:-8])
    plan = tracker_msgs.encode_plan_cdr(1, np.zeros((3, 3)))
    with pytest.raises(MessageError, match=r"Path: truncated at byte \d+ reading poses\[2\]\.pose"):
        cdr.decode_path(plan[:-8])


def test_corrupt_bytes_raise_a_clear_error():
    with pytest.raises(MessageError, match="PoseArray: not plain CDR .*encapsulation header missing"):
        cdr.decode_pose_array(b"")
    with pytest.raises(MessageError, match=r"AccelStamped: not plain CDR \(encapsulation header 00030000\)"):
        cdr.decode_accel_stamped(b"\x00\x03\x00\x00" + bytes(60))
    raw = bytearray(coordinator_msgs.encode_assignment_cdr(5, [1, 2]))
    raw[4:8] = (10**6).to_bytes(4, "little")  # a corrupt dimension count
    with pytest.raises(MessageError, match=r"Int32MultiArray: layout.dim claims 1000000 elements"):
        coordinator_msgs.decode_assignment_cdr(bytes(raw))
    raw = bytearray(coordinator_msgs.encode_assignment_cdr(5, [1, 2]))
    raw[12:13] = b"\xff"  # inside the label "tick": not UTF-8
    with pytest.raises(MessageError, match=r"layout.dim\[0\].label at byte \d+ is not UTF-8"):
        coordinator_msgs.decode_assignment_cdr(bytes(raw))
    raw = bytearray(coordinator_msgs.encode_assignment_cdr(5, [1, 2]))
    raw[16] = 0x41  # the label's NUL
    with pytest.raises(MessageError, match="is not a NUL-terminated string"):
        coordinator_msgs.decode_assignment_cdr(bytes(raw))
    with pytest.raises(MessageError, match=r"assignment message: layout labels \['tick', 'live_trackers'\]"):
        coordinator_msgs.decode_assignment_cdr(world_msgs.encode_live_trackers_cdr(3, [0]))
    with pytest.raises(MessageError, match=r"Clock: \d+ bytes left after the message"):
        cdr.decode_clock(world_msgs.encode_cmd_cdr(1, [0, 0]))
    with pytest.raises(MessageError, match=r"assignment message: empty data"):
        coordinator_msgs.decode_assignment_cdr(cdr.encode_int32_multiarray((("tick", 1, 1), ("targets", 0, 0)), []))


def test_bad_values_raise_a_clear_error():
    with pytest.raises(MessageError, match=r"PoseArray: poses must be \(n, 7\), got shape \(2, 3\)"):
        cdr.encode_pose_array((0, 0), "map", np.zeros((2, 3)))
    with pytest.raises(MessageError, match=r"CDR: string 'a\\x00b' contains a NUL"):
        cdr.encode_pose_array((0, 0), "a\x00b", np.zeros((0, 7)))
    with pytest.raises(MessageError, match=r"int32 value out of range"):
        cdr.encode_int32_multiarray((), [2**31])
    with pytest.raises(MessageError, match=r"plan: states must be \(N\+1, >= 3\)"):
        tracker_msgs.encode_plan_cdr(0, np.zeros((4, 2)))
    assert math.isnan(cdr.decode_float64_multiarray(cdr.encode_float64_multiarray((), [math.nan]))[2][0])
