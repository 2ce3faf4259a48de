"""Staleness-ordered visiting and liveness (coordinator.visit_order, coordinator.liveness)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from coordinator.liveness import NEVER, live_mask, timeout_ticks
from coordinator.visit_order import SeenTimes, staleness_heuristic, visit_order


def test_long_unseen_far_target_goes_ahead_of_a_just_seen_near_one() -> None:
    seen = SeenTimes(2)
    t_now = 20.0
    seen.mark([1], t_now)  # target 1 just seen; target 0 never seen (t_seen = run start)
    dhat = np.array([30.0, 2.0])  # target 0 is far, target 1 near
    ages = seen.ages_s(t_now)
    np.testing.assert_allclose(ages, [20.0, 0.0])
    # h0 = 30 - 8 * 20 = -130 < h1 = 2: the stale far target first
    assert visit_order(np.array([0, 1]), dhat, ages, w_staleness_mps=8.0) == [0, 1]
    # without the staleness term distance alone decides
    assert visit_order(np.array([0, 1]), dhat, ages, w_staleness_mps=0.0) == [1, 0]
    # the switch happens where 30 - 20 w = 2, i.e. w = 1.4 m/s
    assert visit_order(np.array([0, 1]), dhat, ages, w_staleness_mps=1.39) == [1, 0]
    assert visit_order(np.array([0, 1]), dhat, ages, w_staleness_mps=1.41) == [0, 1]


def test_seen_times_start_at_zero_and_never_go_back() -> None:
    seen = SeenTimes(3)
    np.testing.assert_array_equal(seen.t_seen_s, [0.0, 0.0, 0.0])
    seen.mark([2], 5.0)
    seen.mark([2], 3.0)  # an older visit does not make it staler
    np.testing.assert_array_equal(seen.ages_s(6.0), [6.0, 6.0, 1.0])


def test_unreachable_last_and_ties_by_id() -> None:
    ids = np.array([7, 3, 5, 1])
    dhat = np.array([np.inf, 4.0, 4.0, 1.0])
    ages = np.zeros(4)
    assert visit_order(ids, dhat, ages, 8.0) == [1, 3, 5, 7]
    assert visit_order(np.array([], dtype=int), np.array([]), np.array([]), 8.0) == []


@given(
    st.lists(
        st.tuples(st.floats(0, 100), st.floats(0, 100)), min_size=1, max_size=12, unique_by=lambda t: t[0]
    ),
    st.floats(0, 20),
)
def test_order_is_ascending_h_permutation(rows: list[tuple[float, float]], w: float) -> None:
    dhat = np.array([r[0] for r in rows])
    ages = np.array([r[1] for r in rows])
    ids = np.arange(len(rows)) * 3 + 1
    order = visit_order(ids, dhat, ages, w)
    assert sorted(order) == sorted(ids.tolist())
    h = dict(zip(ids.tolist(), staleness_heuristic(dhat, ages, w).tolist()))
    assert all(h[a] <= h[b] for a, b in zip(order, order[1:]))


def test_liveness_window() -> None:
    assert timeout_ticks(0.5, 0.125) == 4
    assert timeout_ticks(0.3, 0.125) == 3  # a partial tick still counts as a whole one
    assert timeout_ticks(0.0, 0.125) == 0
    last = np.array([10, 6, 5, NEVER])
    np.testing.assert_array_equal(live_mask(last, 10, 4), [True, True, False, False])
    np.testing.assert_array_equal(live_mask(last, 11, 4), [True, False, False, False])
    np.testing.assert_array_equal(live_mask(last, 10, 0), [True, False, False, False])
