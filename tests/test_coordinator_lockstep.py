"""coordinator.lockstep: tick assembly (buffering, waiting, superseding) with a fake core (no ROS)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from coordinator.core import TickResult, TrackerFix
from coordinator.lockstep import TickAssembly
from helpers.causal_orders import deliver_in_random_causal_order

GRACE_S = 0.2
TIMEOUT_TICKS = 2
NUM_TARGETS = 3


class FakeCore:
    """Records what each step was given; live = has a fix."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, ...]] = []

    def step(self, tick: int, fixes: list[TrackerFix | None], target_xy: np.ndarray,
             eta_angles: np.ndarray) -> TickResult:
        seen = tuple(None if f is None else (f.odom_tick, tuple(f.xy.tolist())) for f in fixes)
        self.calls.append((tick, seen, tuple(target_xy.ravel().tolist()), tuple(eta_angles.tolist())))
        live = np.array([f is not None for f in fixes])
        return TickResult(tick, live, np.zeros(len(target_xy), dtype=int), [[] for _ in fixes], [])


def xy(tracker: int, k: int) -> np.ndarray:
    return np.array([float(tracker), float(k)])


def targets(k: int) -> np.ndarray:
    return np.full((NUM_TARGETS, 2), float(k))


def eta(k: int) -> np.ndarray:
    return np.full(NUM_TARGETS, 0.1 * k)


class Harness:
    def __init__(self, num_trackers: int = 3) -> None:
        self.core = FakeCore()
        self.now = 50.0
        self.sunk: list[int] = []
        self.a = TickAssembly(self.core, num_trackers, TIMEOUT_TICKS, GRACE_S, self._sink,
                              clock=lambda: self.now)

    def _sink(self, result: TickResult, fixes: list[TrackerFix | None]) -> None:
        assert self.core.calls[-1][0] == result.tick and len(fixes) == len(result.live)
        self.sunk.append(result.tick)

    def targets(self, k: int) -> float | None:
        self.a.on_poses(k, targets(k))
        return self.a.on_viewpoints(k, eta(k))

    def odom(self, k: int, *trackers: int) -> float | None:
        left = None
        for i in trackers:
            left = self.a.on_odom(i, k, xy(i, k))
        return left

    def ticks(self) -> list[int]:
        return [c[0] for c in self.core.calls]

    def fixes(self, tick: int) -> tuple[Any, ...]:
        return next(c[1] for c in self.core.calls if c[0] == tick)


def test_a_tick_waits_for_targets_and_every_trackers_odometry() -> None:
    h = Harness()
    h.odom(0, 0, 1, 2)
    assert h.ticks() == []  # no targets yet
    h.a.on_poses(0, targets(0))
    assert h.ticks() == []  # no viewpoints yet
    h.a.on_viewpoints(0, eta(0))
    assert h.ticks() == [0] and h.sunk == [0]
    h.targets(1)
    assert h.odom(1, 0, 1) == pytest.approx(GRACE_S)  # tracker 2 missing: wait the grace
    assert h.odom(1, 2) is None and h.ticks() == [0, 1]
    assert h.fixes(1) == ((1, (0.0, 1.0)), (1, (1.0, 1.0)), (1, (2.0, 1.0)))


def test_the_first_tick_waits_for_every_tracker() -> None:
    h = Harness()
    h.targets(0)
    assert h.odom(0, 0, 2) == pytest.approx(GRACE_S)
    h.now += GRACE_S
    assert h.a.poll() is None
    assert h.fixes(0) == ((0, (0.0, 0.0)), None, (0, (2.0, 0.0)))  # processed without tracker 1


def test_a_missing_tracker_costs_the_grace_until_it_is_no_longer_live() -> None:
    """Without the world's live set: wait for trackers live at k - 1 by their odometry."""
    h = Harness()
    h.targets(0)
    h.odom(0, 0, 1, 2)
    for k in range(1, 6):
        h.targets(k)
        left = h.odom(k, 0, 1)
        live_before = k - 1 - 0 <= TIMEOUT_TICKS  # tracker 2's newest odometry is tick 0
        if live_before:
            assert left == pytest.approx(GRACE_S) and h.ticks()[-1] == k - 1
            h.now += GRACE_S / 2
            assert h.a.poll() == pytest.approx(GRACE_S / 2)
            h.now += GRACE_S / 2
            assert h.a.poll() is None
        else:
            assert left is None  # not waited for
        assert h.ticks()[-1] == k and h.fixes(k)[2] == (0, (2.0, 0.0))


def test_the_worlds_live_set_decides_whom_to_wait_for() -> None:
    h = Harness()
    h.a.on_live(0, [0, 1, 2])
    h.targets(0)
    h.odom(0, 0, 1, 2)
    assert h.ticks() == [0]
    h.targets(1)
    h.odom(1, 0, 1)
    assert h.ticks() == [0]  # the live set of tick 1 first
    assert h.a.on_live(1, [0, 1]) is None  # the world lost tracker 2: not waited for
    assert h.ticks() == [0, 1] and h.fixes(1)[2] == (0, (2.0, 0.0))
    h.targets(2)
    h.a.on_live(2, [0, 1, 2])  # tracker 2 rejoined
    h.odom(2, 0, 1)
    assert h.ticks() == [0, 1]
    h.odom(2, 2)
    assert h.ticks() == [0, 1, 2]


def test_a_newer_tick_with_all_its_odometry_supersedes_a_waiting_one() -> None:
    h = Harness()
    h.targets(0)
    h.odom(0, 0, 1, 2)
    h.targets(1)
    h.odom(1, 0, 1)  # tracker 2's odometry 1 is lost
    h.targets(2)
    assert h.ticks() == [0]  # targets alone do not supersede
    h.odom(2, 0, 1)
    assert h.ticks() == [0]
    assert h.odom(2, 2) is None
    assert h.ticks() == [0, 1, 2]  # in order, none skipped
    assert h.fixes(1)[2] == (0, (2.0, 0.0)) and h.fixes(2)[2] == (2, (2.0, 2.0))


def test_odometry_of_a_later_tick_does_not_leak_into_an_earlier_one() -> None:
    h = Harness()
    h.targets(0)
    h.odom(0, 0, 1)
    h.odom(1, 2)  # tracker 2: no odometry 0, but already 1
    h.now += GRACE_S
    h.a.poll()
    assert h.fixes(0) == ((0, (0.0, 0.0)), (0, (1.0, 0.0)), None)


def test_duplicate_and_late_messages_change_nothing() -> None:
    h = Harness()
    h.targets(0)
    h.odom(0, 0, 1, 2)
    h.targets(0)  # duplicates of a processed tick
    h.odom(0, 0, 1, 2)
    h.odom(0, 1)
    assert h.ticks() == [0]
    h.targets(1)
    h.odom(1, 0, 1)
    h.odom(1, 1)  # a duplicate does not stand in for tracker 2
    assert h.ticks() == [0]
    h.odom(1, 2)
    h.odom(0, 2)  # late
    assert h.core.calls[1] == (1, ((1, (0.0, 1.0)), (1, (1.0, 1.0)), (1, (2.0, 1.0))),
                               tuple(targets(1).ravel()), tuple(eta(1)))
    h.targets(2)
    h.odom(2, 0, 1, 2)
    assert h.ticks() == [0, 1, 2] and h.fixes(2)[2] == (2, (2.0, 2.0))


def test_once_the_world_reports_live_sets_they_decide() -> None:
    h = Harness()
    h.targets(0)
    h.odom(0, 0, 1, 2)
    h.a.on_live(0, [0])  # late: the live set of a processed tick is not kept ...
    h.targets(1)
    h.odom(1, 0, 1, 2)
    assert h.ticks() == [0]  # ... but from now on tick k waits for the live set of k
    h.a.on_live(1, [0, 1, 2])
    assert h.ticks() == [0, 1]


def test_the_grace_counts_from_when_the_targets_were_in() -> None:
    h = Harness()
    h.odom(0, 0)
    h.now += 5.0  # odometry early does not start the grace
    assert h.targets(0) == pytest.approx(GRACE_S)
    h.now += 0.05
    assert h.odom(0, 1) == pytest.approx(GRACE_S - 0.05)


# -- any causal order of messages gives the in-order outcome ------------------------------------------

def _messages(num_ticks: int, num_trackers: int, live: list[list[int]] | None) -> list[tuple[Any, ...]]:
    out: list[tuple[Any, ...]] = []
    for k in range(num_ticks):
        out += [("poses", k), ("views", k)]
        if live is not None:
            out.append(("live", k))
        out += [("odom", k, i) for i in (range(num_trackers) if live is None else live[k])]
    return out


def _available(msg: tuple[Any, ...], processed: int, first_live_in: bool) -> bool:
    """What the real system can deliver: odometry and live set k only after tick k - 1 was processed
    (the world needs the commands of k - 1, which need assignment k - 1); targets k once k - 1 is out.
    With live sets, the first one comes before any odometry (until it is in, the coordinator uses its
    own rule; docs/coordinator.md)."""
    k = msg[1]
    if msg[0] in ("poses", "views"):
        return k - 2 <= processed
    return k - 1 <= processed and (msg[0] != "odom" or first_live_in)


def _deliver(h: Harness, msg: tuple[Any, ...], live: list[list[int]] | None) -> None:
    kind, k = msg[0], msg[1]
    if kind == "poses":
        h.a.on_poses(k, targets(k))
    elif kind == "views":
        h.a.on_viewpoints(k, eta(k))
    elif kind == "live":
        assert live is not None
        h.a.on_live(k, list(live[k]))
    else:
        h.a.on_odom(msg[2], k, xy(msg[2], k))


@settings(max_examples=100, deadline=None)
@given(
    num_ticks=st.integers(1, 6),
    world_reports_live=st.booleans(),
    data=st.data(),
)
def test_any_message_order_gives_the_in_order_outcome(
    num_ticks: int, world_reports_live: bool, data: st.DataObject
) -> None:
    """Targets ahead, trackers lost and rejoining (the world's live sets), duplicates and late repeats
    in any causal order: the core gets the same ticks with the same inputs, and nothing waits."""
    n_trackers = 3
    live = (
        [data.draw(st.lists(st.integers(0, n_trackers - 1), unique=True, max_size=n_trackers))
         for _ in range(num_ticks)]
        if world_reports_live else None
    )
    reference = Harness(n_trackers)
    for msg in _messages(num_ticks, n_trackers, live):
        _deliver(reference, msg, live)
    assert reference.ticks() == list(range(num_ticks))

    h = Harness(n_trackers)

    def available(msg: tuple[Any, ...], pending: list[tuple[Any, ...]]) -> bool:
        processed = h.ticks()[-1] if h.ticks() else -1
        return _available(msg, processed, live is None or ("live", 0) not in pending)

    deliver_in_random_causal_order(_messages(num_ticks, n_trackers, live), available,
                                   lambda msg: _deliver(h, msg, live), data)
    assert h.core.calls == reference.core.calls and h.sunk == reference.sunk


def test_the_deadline_stays_while_the_same_tick_waits() -> None:
    """The node arms its grace timer again only when `deadline` changes (a timer reset wakes the executor)."""
    h = Harness()
    assert h.a.poll() is None and h.a.deadline is None
    start = h.now
    h.targets(0)  # tick 0 now waits for every tracker's odometry
    assert h.a.deadline == start + GRACE_S
    h.now += GRACE_S / 4
    assert h.odom(0, 0) == pytest.approx(3 * GRACE_S / 4) and h.a.deadline == start + GRACE_S
    h.now += GRACE_S / 4
    assert h.odom(0, 1) == pytest.approx(GRACE_S / 2) and h.a.deadline == start + GRACE_S
    h.odom(0, 2)
    assert h.ticks() == [0] and h.a.deadline is None
    h.now += 1.0
    h.targets(1)
    assert h.a.deadline == h.now + GRACE_S
    h.now += GRACE_S
    assert h.a.poll() is None and h.a.deadline is None and h.ticks() == [0, 1]
