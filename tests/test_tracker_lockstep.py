"""tracker_mpc.lockstep: speculate / checkpoint / restore / prune per tick with a fake controller (no ROS)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from helpers.causal_orders import deliver_in_random_causal_order
from tracker_mpc.controller import TargetObservation
from tracker_mpc.lockstep import TrackerLockstep
from tracker_mpc.target_tracking import TargetSpeedEstimator

DT_S = 0.125
GRACE_S = 1.0
NUM_TARGETS = 4
UNKNOWN = 7  # a target id the poses do not have


class FakeNlp:
    def __init__(self, trace: list[tuple[Any, ...]], owner: FakeController) -> None:
        self._trace = trace
        self._owner = owner

    def renew_solver(self) -> None:
        self._trace.append(("renew",))
        self._owner.solver_memory = 0

    def replenish(self) -> None:
        self._trace.append(("replenish",))


class FakeResult(tuple):  # type: ignore[type-arg]
    """The fake's result: a tuple with ControlResult's second_read."""

    second_read: bool = True


class FakeController:
    """Stands in for TrackerController: a result that depends on the inputs, the controller's state
    (saved by checkpoint, undone by restore, cleared by reset) and the solver's memory (which, like
    FATROP's, restore does not undo and renew_solver clears), and a trace of every call."""

    def __init__(self, trace: list[tuple[Any, ...]], second_target: bool = True,
                 fail_at: frozenset[int] = frozenset()) -> None:
        self.config = SimpleNamespace(second_target=second_target)
        self.reads_second = True  # what the results say of ControlResult.second_read
        self.nlp = FakeNlp(trace, self)
        self.memory = 0
        self.solver_memory = 0
        self._trace = trace
        self._fail_at = fail_at
        self._checkpoints = 0

    def checkpoint(self) -> tuple[int, int]:
        self._checkpoints += 1
        return (self._checkpoints, self.memory)

    def restore(self, checkpoint: tuple[int, int]) -> None:
        self._trace.append(("restore", checkpoint[0]))
        self.memory = checkpoint[1]

    def reset(self) -> None:
        self._trace.append(("reset",))
        self.memory = 0

    def step(self, state: np.ndarray, targets: Sequence[TargetObservation]) -> Any:
        tick = int(state[0])
        seen = tuple((float(t.position[0]), round(t.speed_mps, 9), t.eta_rad) for t in targets)
        self._trace.append(("step", tick, seen))
        if tick in self._fail_at:
            raise RuntimeError("injected")
        self.memory = 31 * self.memory + tick + len(seen) + 1
        self.solver_memory += 1
        result = FakeResult((tick, seen, self.memory, self.solver_memory))
        result.second_read = self.reads_second
        return result


def state(k: int) -> np.ndarray:
    return np.array([float(k), 0.0, 0.0, 0.0, 0.0])


def poses(k: int) -> tuple[np.ndarray, np.ndarray]:
    """Target j at x = 10 j + (j + 1) k dt: target speeds j + 1 m/s once two poses are in."""
    j = np.arange(NUM_TARGETS, dtype=np.float64)
    xy = np.stack([10 * j + (j + 1) * k * DT_S, np.zeros(NUM_TARGETS)], axis=1)
    return xy, 0.1 * j


def ids_of(seen: tuple[tuple[float, float, float], ...]) -> list[int]:
    """The target ids a fake step observed (from their x, see `poses`)."""
    return [int(x // 10) for x, _speed, _eta in seen]


def etas(k: int) -> np.ndarray:
    return 0.01 * k + 0.2 * np.arange(NUM_TARGETS)


@dataclass
class Log:
    lines: list[tuple[str, str]] = field(default_factory=list)

    def warning(self, message: str) -> None:
        self.lines.append(("warning", message))

    def error(self, message: str) -> None:
        self.lines.append(("error", message))


class Harness:
    """One protocol with a fake controller, a settable wall clock, the answers and the call trace."""

    def __init__(self, second_target: bool = True, fail_at: frozenset[int] = frozenset()) -> None:
        self.trace: list[tuple[Any, ...]] = []
        self.controller = FakeController(self.trace, second_target, fail_at)
        self.answers: list[tuple[int, Any]] = []
        self.log = Log()
        self.now = 100.0
        self.p = TrackerLockstep("tracker_0", self.controller, TargetSpeedEstimator(0.5, DT_S), GRACE_S,
                                 self._answer, self.log, clock=lambda: self.now)

    def _answer(self, tick: int, result: Any, st: np.ndarray) -> None:
        assert int(st[0]) == tick
        self.answers.append((tick, result))
        self.trace.append(("answer", tick))

    def world(self, k: int) -> float | None:
        """poses, viewpoints and odom of tick k (the state last)."""
        self.p.on_poses(k, *poses(k))
        self.p.on_viewpoints(k, etas(k))
        return self.p.on_odom(k, state(k))

    def assign(self, k: int, ids: list[int]) -> float | None:
        return self.p.on_assignment(k, ids)

    def steps(self) -> list[tuple[Any, ...]]:
        return [e for e in self.trace if e[0] == "step"]


def _tick_zero(h: Harness, ids: list[int]) -> None:
    h.assign(0, ids)
    h.world(0)
    assert [a[0] for a in h.answers] == [0]
    h.trace.clear()


def test_state_before_assignment_waits_then_answers_with_the_speculative_result() -> None:
    h = Harness()
    _tick_zero(h, [1, 2])
    left = h.world(1)
    assert left == pytest.approx(GRACE_S)  # complete, waiting for assignment 1
    assert h.answers[1:] == []
    assert [s[1:] for s in h.steps()] == [(1, h.steps()[0][2])] and len(h.steps()[0][2]) == 2
    speculative = h.controller.memory
    assert h.assign(1, [1, 2, 0]) is None  # same first two targets: the speculative result stands
    assert h.answers[-1] == (1, (1, h.steps()[0][2], speculative, 2))
    # no second solve; the spare solver is built after the answer went out
    assert [e[0] for e in h.trace] == ["step", "answer", "replenish"]


def test_early_assignment_still_solves_for_the_previous_one_first() -> None:
    """Assignment k before state k: the same solves as state first (determinism of the solver's memory)."""
    early, late = Harness(), Harness()
    for h in (early, late):
        _tick_zero(h, [1, 2])
    assert early.assign(1, [3, 1]) is None  # nothing complete yet
    assert early.trace == [] and early.answers[1:] == []
    early.world(1)
    late.world(1)
    late.assign(1, [3, 1])
    assert early.trace == late.trace and early.answers == late.answers
    assert [e[0] for e in early.trace] == ["step", "restore", "renew", "step", "answer", "replenish"]


def test_changed_first_target_restores_renews_and_solves_again() -> None:
    h = Harness()
    _tick_zero(h, [1, 2])
    before = h.controller.memory
    h.world(1)
    spec_cp = h.controller._checkpoints
    h.assign(1, [2, 1])
    assert [e[0] for e in h.trace] == ["step", "restore", "renew", "step", "answer", "replenish"]
    assert h.trace[1] == ("restore", spec_cp)
    first, second = h.steps()
    assert ids_of(first[2]) == [1, 2] and ids_of(second[2]) == [2, 1]
    tick, seen, memory, solver_memory = h.answers[-1][1]
    assert (tick, seen) == (1, second[2])
    assert memory == 31 * before + 1 + 2 + 1  # computed from the restored state, not the speculative one
    assert solver_memory == 1  # on the fresh solver


def test_changed_second_target_restores_on_the_same_solver() -> None:
    h = Harness()
    _tick_zero(h, [1, 2])
    h.world(1)
    h.assign(1, [1, 3])
    assert [e[0] for e in h.trace] == ["step", "restore", "step", "answer", "replenish"]
    assert h.answers[-1][1][3] == 3  # tick 0, the speculation and the re-solve on one solver


def test_a_second_target_the_step_did_not_read_keeps_the_speculative_result() -> None:
    h = Harness()
    h.controller.reads_second = False  # e.g. waypoint mode: the second target never enters the setup
    _tick_zero(h, [1, 2])
    h.world(1)
    h.assign(1, [1, 3])
    assert [e[0] for e in h.trace] == ["step", "answer", "replenish"]
    assert h.answers[-1][1] == (1, h.steps()[0][2], h.controller.memory, 2)
    h.trace.clear()
    h.world(2)
    h.assign(2, [1])  # no second target at all: the same
    assert [e[0] for e in h.trace] == ["step", "answer", "replenish"]
    h.trace.clear()
    h.world(3)
    h.assign(3, [2, 1])  # a new first target is solved again whatever the step read
    assert [e[0] for e in h.trace] == ["step", "restore", "renew", "step", "answer", "replenish"]


def test_without_second_target_only_the_first_target_counts() -> None:
    h = Harness(second_target=False)
    _tick_zero(h, [1, 2])
    h.world(1)
    h.assign(1, [1, 3])
    assert [e[0] for e in h.trace] == ["step", "answer", "replenish"]
    assert h.answers[-1][1][1] == h.steps()[0][2] and len(h.steps()[0][2]) == 2  # both still observed


def test_no_assignment_within_the_grace_answers_with_the_newest_one() -> None:
    h = Harness()
    _tick_zero(h, [1, 2])
    h.world(1)
    h.now += 0.4
    assert h.p.poll() == pytest.approx(GRACE_S - 0.4)
    h.now += 0.6
    assert h.p.poll() is None
    assert [a[0] for a in h.answers] == [0, 1] and h.log.lines == [
        ("warning", "tracker_0: no assignment for tick 1 after 1.0 s; using the one of tick 0")
    ]
    assert [e[0] for e in h.trace] == ["step", "answer", "replenish"]  # speculated for assignment 0
    h.assign(1, [3])  # late: tick 1 is answered
    assert [a[0] for a in h.answers] == [0, 1]
    h.world(2)  # tick 2 speculates for assignment 1, which did arrive
    assert ids_of(h.steps()[-1][2]) == [3]


def test_no_assignment_at_all_steers_for_nothing() -> None:
    h = Harness()
    h.world(0)
    h.now += GRACE_S
    h.p.poll()
    assert h.answers == [(0, (0, (), 1, 1))] and h.log.lines == []  # nothing older to name


def test_stale_and_duplicate_messages_change_nothing() -> None:
    h = Harness()
    _tick_zero(h, [1, 2])
    h.world(1)
    assert h.world(1) == pytest.approx(GRACE_S)  # duplicates of the waiting tick: no second speculation
    assert len(h.steps()) == 1
    h.assign(1, [1, 2])
    h.assign(1, [1, 2])  # duplicate after the answer
    h.world(1)  # late inputs of an answered tick
    h.world(0)
    assert [a[0] for a in h.answers] == [0, 1] and len(h.steps()) == 1
    h.world(2)
    assert [s[1] for s in h.steps()] == [1, 2]


def test_only_the_newest_complete_tick_is_solved_and_a_gap_resets() -> None:
    """The world braked this tracker at tick 2 (no answer in time) and published tick 3."""
    h = Harness()
    _tick_zero(h, [1, 2])
    h.world(1)
    h.assign(1, [1, 2])
    h.trace.clear()
    h.world(2)
    spec_2 = h.controller._checkpoints
    h.world(3)
    assert [e[0] for e in h.trace] == ["step", "restore", "reset", "step"]
    assert h.trace[1] == ("restore", spec_2) and [s[1] for s in h.steps()] == [2, 3]
    h.assign(2, [1, 2])  # tick 2 is not answered any more
    assert [a[0] for a in h.answers] == [0, 1]
    h.assign(3, [1, 2])
    assert [a[0] for a in h.answers] == [0, 1, 3]


def test_a_controller_failure_brakes_and_the_lockstep_goes_on() -> None:
    h = Harness(fail_at=frozenset({1}))
    _tick_zero(h, [1, 2])
    h.world(1)
    h.assign(1, [1, 2])
    assert h.answers[-1] == (1, None)  # None: the node publishes a braking command
    assert h.log.lines == [
        ("error", "tracker_0: controller failed at tick 1: RuntimeError('injected'); braking")
    ]
    h.world(2)
    h.assign(2, [1, 2])
    assert h.answers[-1][0] == 2 and h.answers[-1][1] is not None


def test_unknown_targets_are_ignored_with_a_warning() -> None:
    h = Harness()
    _tick_zero(h, [UNKNOWN, 1])
    assert len(h.answers[0][1][1]) == 1
    assert ("warning", f"tracker_0: assignment names unknown target {UNKNOWN}; ignored") in h.log.lines


def test_target_speeds_come_from_consecutive_poses() -> None:
    h = Harness()
    _tick_zero(h, [0, 3])
    h.world(1)
    h.assign(1, [0, 3])
    speeds = [s[1] for s in h.answers[-1][1][1]]
    assert speeds == pytest.approx([1.0, 4.0]) and [s[1] for s in h.answers[0][1][1]] == [0.5, 0.5]


# -- any causal order of messages gives the in-order outcome ------------------------------------------

def _messages(num_ticks: int) -> list[tuple[str, int]]:
    return [(kind, k) for k in range(num_ticks) for kind in ("poses", "views", "odom", "assign")]


def _available(msg: tuple[str, int], answered: int) -> bool:
    """What the real system can deliver: odom k and assignment k only after this tracker answered
    k - 1 (the world steps, the coordinator needs odom k); targets k already once tick k - 1 is out."""
    kind, k = msg
    return k - 1 <= answered if kind in ("odom", "assign") else k - 2 <= answered


def _deliver(h: Harness, msg: tuple[str, int], assignments: list[list[int]]) -> None:
    kind, k = msg
    if kind == "poses":
        h.p.on_poses(k, *poses(k))
    elif kind == "views":
        h.p.on_viewpoints(k, etas(k))
    elif kind == "odom":
        h.p.on_odom(k, state(k))
    else:
        h.p.on_assignment(k, list(assignments[k]))


def _outcome(h: Harness) -> tuple[object, ...]:
    return (h.answers, h.trace, h.log.lines, h.controller.memory)


@settings(max_examples=100, deadline=None)
@given(
    assignments=st.lists(
        st.lists(st.sampled_from([0, 1, 2, 3, UNKNOWN]), max_size=3), min_size=1, max_size=6
    ),
    second_target=st.booleans(),
    data=st.data(),
)
def test_any_message_order_gives_the_in_order_outcome(
    assignments: list[list[int]], second_target: bool, data: st.DataObject
) -> None:
    """Early assignments, targets ahead, duplicates and late repeats in any causal order: the same
    answers, the same controller calls in the same order (so the same solver memory), the same logs."""
    n = len(assignments)
    fail_at = frozenset(data.draw(st.sets(st.integers(0, n - 1), max_size=1)))
    reference = Harness(second_target, fail_at)
    for msg in _messages(n):
        _deliver(reference, msg, assignments)
    assert [a[0] for a in reference.answers] == list(range(n))

    h = Harness(second_target, fail_at)

    def available(msg: tuple[str, int], _pending: list[tuple[str, int]]) -> bool:
        return _available(msg, h.answers[-1][0] if h.answers else -1)

    deliver_in_random_causal_order(_messages(n), available, lambda msg: _deliver(h, msg, assignments), data)
    assert _outcome(h) == _outcome(reference)
