"""Messages filled in place (the codecs' ``reuse``) equal fresh ones field for field, bit for bit.

The world and the coordinator refill one message per topic every tick instead of building it; the
bag must not change, so a refilled message is compared with a fresh one (repr: every field, floats
to the last bit, -0.0 apart from 0.0), after the reused message carried other content (other sizes
for the id lists).  Not the CDR bytes of serialize_message: its alignment padding is not zeroed.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from monitoring_common.codec import coordinator_msgs as cm
from monitoring_common.codec import world_msgs as wm

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False, allow_infinity=False)
angle = st.floats(min_value=-4.0, max_value=4.0, allow_nan=False)
ticks = st.integers(min_value=0, max_value=10_000_000)


def same(a: object, b: object) -> bool:
    return type(a) is type(b) and repr(a) == repr(b)


def _poses(draw_count: int) -> st.SearchStrategy:
    return st.lists(st.tuples(finite, finite, angle), min_size=draw_count, max_size=draw_count)


@settings(max_examples=40, deadline=None)
@given(tick=ticks, first=st.lists(st.tuples(finite, finite, angle), min_size=0, max_size=20), data=st.data())
def test_refilled_pose_arrays_serialise_like_fresh_ones(tick: int, first: list, data: st.DataObject) -> None:
    again = data.draw(_poses(len(first)))
    other = data.draw(st.lists(st.tuples(finite, finite, angle), min_size=0, max_size=20))
    view_m = data.draw(st.floats(min_value=0.0, max_value=3.0))
    poses_msg = view_msg = None
    for rows in (first, again, other, again):
        arr = np.asarray(rows, dtype=np.float64).reshape(-1, 3)
        poses_msg = wm.encode_target_poses(tick, arr[:, :2], arr[:, 2], poses_msg)
        assert same(poses_msg, wm.encode_target_poses(tick, arr[:, :2], arr[:, 2]))
        view_msg = wm.encode_viewpoints(tick, arr[:, :2], arr[:, 2], view_m, view_msg)
        assert same(view_msg, wm.encode_viewpoints(tick, arr[:, :2], arr[:, 2], view_m))
        tick += 1


@settings(max_examples=40, deadline=None)
@given(i=st.integers(0, 50), states=st.lists(st.tuples(finite, finite, angle, finite, finite), min_size=1, max_size=4),
       tick=ticks)
def test_refilled_odometry_serialises_like_fresh(i: int, states: list, tick: int) -> None:
    msg = None
    for k, state in enumerate(states):
        msg = wm.encode_odom(i, tick + k, np.asarray(state), msg)
        assert same(msg, wm.encode_odom(i, tick + k, np.asarray(state)))


@settings(max_examples=40, deadline=None)
@given(lists=st.lists(st.lists(st.integers(0, 2**31 - 1), max_size=30), min_size=1, max_size=5), tick=ticks)
def test_refilled_id_lists_serialise_like_fresh(lists: list, tick: int) -> None:
    assignment = live = None
    for k, ids in enumerate(lists):
        assignment = cm.encode_assignment(tick + k, ids, assignment)
        assert same(assignment, cm.encode_assignment(tick + k, ids))
        assert cm.decode_assignment(assignment) == (tick + k, ids)
        live = wm.encode_live_trackers(tick + k, ids, live)
        assert same(live, wm.encode_live_trackers(tick + k, ids))


def test_yaw_quaternion_is_the_one_formula() -> None:
    q = wm.yaw_to_quaternion(1.25)
    assert (q.x, q.y, q.z, q.w) == (0.0, 0.0, math.sin(0.625), math.cos(0.625))
