"""target_sim.lockstep: waiting, misses, lost and rejoin (lockstep and realtime bookkeeping)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from target_sim.lockstep import EventKind, LockstepGate, RealtimeHold

U = np.array([0.5, -0.5])


def test_tick_completes_when_every_live_tracker_answered() -> None:
    g = LockstepGate(3, lost_after=3)
    g.begin_tick(0)
    assert not g.complete and g.pending == {0, 1, 2}
    assert g.on_command(1, 0, U) is None
    assert g.on_command(1, 0, 2 * U) is None  # duplicate ignored
    g.on_command(0, 0, U)
    assert not g.complete
    g.on_command(2, 0, U)
    assert g.complete
    cmds = g.commands()
    assert sorted(cmds) == [0, 1, 2]
    np.testing.assert_array_equal(cmds[1], U)  # the first answer counts


def test_stale_and_future_commands_are_ignored() -> None:
    g = LockstepGate(1)
    g.begin_tick(5)
    assert g.on_command(0, 4, U) is None and not g.complete
    assert g.on_command(0, 6, U) is None and not g.complete
    assert g.on_command(7, 5, U) is None  # unknown tracker
    g.on_command(0, 5, U)
    assert g.complete


def test_misses_then_lost_then_rejoin() -> None:
    g = LockstepGate(2, lost_after=3)
    for k in range(3):
        g.begin_tick(k)
        g.on_command(0, k, U)
        events = g.expire()
        assert events[0].kind is EventKind.MISSED and events[0].tracker == 1
        assert events[0].consecutive_misses == k + 1
        assert sorted(g.commands()) == [0]  # tracker 1 brakes
    assert [e.kind for e in events] == [EventKind.MISSED, EventKind.LOST]
    assert g.live == [0] and g.lost == {1}
    g.begin_tick(3)
    assert g.pending == {0}  # the lost tracker is not waited for
    event = g.on_command(1, 0, U)  # any stamp from a lost tracker is a rejoin
    assert event is not None and event.kind is EventKind.REJOINED and event.tick == 3
    assert g.pending == {0}  # waited for again only from the next tick
    g.on_command(0, 3, U)
    assert g.complete
    g.begin_tick(4)
    assert g.pending == {0, 1}


def test_an_answer_resets_the_miss_count() -> None:
    g = LockstepGate(1, lost_after=2)
    g.begin_tick(0)
    g.expire()
    g.begin_tick(1)
    g.on_command(0, 1, U)
    g.begin_tick(2)
    events = g.expire()
    assert [e.kind for e in events] == [EventKind.MISSED] and events[0].consecutive_misses == 1


@settings(max_examples=100, deadline=None)
@given(answers=st.lists(st.booleans(), min_size=1, max_size=40), lost_after=st.integers(1, 5))
def test_lost_exactly_after_lost_after_consecutive_misses(answers: list[bool], lost_after: int) -> None:
    g = LockstepGate(1, lost_after=lost_after)
    run = 0
    for k, answered in enumerate(answers):
        g.begin_tick(k)
        was_lost = 0 in g.lost
        if answered:
            g.on_command(0, k, U)
            run = 0
        if was_lost:
            assert not answered or 0 not in g.lost  # an answer while lost rejoins
            continue
        if not answered:
            g.expire()
            run += 1
        assert (0 in g.lost) == (run >= lost_after)
        if 0 in g.lost:
            run = 0


def test_realtime_hold_uses_the_newest_command_until_it_goes_stale() -> None:
    h = RealtimeHold(2, cmd_timeout_s=1.0, startup_timeout_s=10.0, start_time_s=0.0, lost_after=2)
    cmds, events = h.commands(0, 5.0)
    assert cmds == {} and events == []  # start-up: nothing yet, no miss before startup_timeout_s
    h.on_command(0, 0, U, 5.0)
    h.on_command(0, 1, 2 * U, 5.5)
    cmds, events = h.commands(3, 6.0)
    np.testing.assert_array_equal(cmds[0], 2 * U)  # zero-order hold of the newest
    assert 1 not in cmds and events == []
    cmds, events = h.commands(10, 10.5)  # tracker 1 0.5 s past the start-up timeout; tracker 0 stale 5 s
    assert cmds == {}
    kinds = {(e.tracker, e.kind) for e in events}
    assert (0, EventKind.LOST) in kinds and (1, EventKind.MISSED) in kinds
    assert h.live == [1]
    event = h.on_command(0, 10, U, 11.0)
    assert event is not None and event.kind is EventKind.REJOINED and event.tick == 10
    cmds, events = h.commands(11, 11.1)  # tracker 1: its second timeout interval -> lost
    np.testing.assert_array_equal(cmds[0], U)
    assert [(e.tracker, e.kind) for e in events] == [(1, EventKind.MISSED), (1, EventKind.LOST)]
    assert h.live == [0]
    _, events = h.commands(12, 11.9)
    assert events == []  # no repeated events


def test_command_for_the_next_tick_counts_when_that_tick_begins() -> None:
    """With its odometry k+1 published early, a tracker may answer k+1 before the world moved on."""
    g = LockstepGate(2)
    g.begin_tick(0)
    g.on_command(0, 0, U)
    assert g.on_command(0, 1, 2 * U) is None and g.pending == {1}  # kept, not a tick-0 answer
    assert g.on_command(0, 1, 3 * U) is None  # a duplicate: the first answer counts
    g.on_command(1, 0, U)
    assert g.complete
    np.testing.assert_array_equal(g.commands()[0], U)
    assert g.begin_tick(1) == [0]
    assert g.pending == {1}
    np.testing.assert_array_equal(g.commands()[0], 2 * U)
    assert g.begin_tick(2) == []  # kept commands are for one tick only
    assert g.pending == {0, 1}


def test_kept_command_is_dropped_if_the_tick_does_not_follow() -> None:
    g = LockstepGate(1)
    g.begin_tick(3)
    g.on_command(0, 4, U)
    assert g.begin_tick(7) == [] and g.pending == {0}
