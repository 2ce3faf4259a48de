"""One tracker's per-tick lockstep protocol: when tick k is solved, for which targets, when it is answered.

Pure bookkeeping around the controller (no ROS; the wall clock is passed in), so the node only
converts messages and the protocol is unit-testable (docs/tracker_mpc.md, docs/architecture.md §3).

Tick k is complete once odom k, poses k and viewpoints k are in; only the newest complete tick is
solved, older ones are stale.  A complete tick is first solved speculatively for the assignment
before k (`_Speculation`, with a controller checkpoint to undo it), also when assignment k is
already in, so the sequence of solves depends only on the data.  It is answered when assignment k
is in (the speculative result if it steers for the same targets, or for the same first target when
the step did not read the second one, else restore and solve again, on a fresh solver instance if
the first target changed) or `grace_s` wall seconds after it was
complete with the newest assignment at or before k.  A gap in the ticks resets the warm start.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .controller import ControlResult, TargetObservation
from .target_tracking import TargetSpeedEstimator

FloatArray = NDArray[np.float64]


class Log(Protocol):
    """Where the protocol reports (an rclpy logger, or a list-collecting fake in tests)."""

    def warning(self, message: str) -> Any: ...

    def error(self, message: str) -> Any: ...


class _Solver(Protocol):
    def renew_solver(self) -> None: ...

    def replenish(self) -> None: ...


class _Config(Protocol):
    @property
    def second_target(self) -> bool: ...


class Controller(Protocol):
    """What the protocol needs of `TrackerController` (a fake in the unit tests)."""

    @property
    def config(self) -> _Config: ...

    @property
    def nlp(self) -> _Solver: ...

    def checkpoint(self) -> Any: ...

    def restore(self, checkpoint: Any) -> None: ...

    def reset(self) -> None: ...

    def step(self, state: FloatArray, targets: Sequence[TargetObservation]) -> ControlResult: ...


# The answer of a tick: (tick, the controller's result or None to brake, the tracker's state at that tick).
AnswerSink = Callable[[int, "ControlResult | None", FloatArray], None]


@dataclass
class _Targets:
    positions: FloatArray
    headings: FloatArray


@dataclass
class _Speculation:
    """Tick k solved before assignment k arrived, for the first targets of the assignment before it."""

    tick: int
    steered: tuple[int, ...]
    checkpoint: Any
    result: ControlResult | None


class TrackerLockstep:
    """Buffers one tracker's inputs by tick and drives the controller through speculate / answer / prune."""

    def __init__(
        self,
        name: str,
        controller: Controller,
        speeds: TargetSpeedEstimator,
        grace_s: float,
        answer: AnswerSink,
        log: Log,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._name = name
        self._controller = controller
        self._speeds = speeds
        self._grace_s = float(grace_s)
        self._answer = answer
        self._log = log
        self._clock = clock
        self._odom: dict[int, FloatArray] = {}
        self._poses: dict[int, _Targets] = {}
        self._etas: dict[int, FloatArray] = {}
        self._assignments: dict[int, list[int]] = {}
        self._complete_since: dict[int, float] = {}
        self.last_tick = -1
        self._speculation: _Speculation | None = None
        self._speeds_tick = -1
        self._speeds_now: FloatArray = np.zeros(0)

    # ------------------------------------------------------------------ inputs
    # Each records the input (inputs of solved ticks are stale and ignored) and returns what `poll` returns.

    def on_odom(self, tick: int, state: FloatArray) -> float | None:
        if tick > self.last_tick:
            self._odom[tick] = state
        return self.poll()

    def on_poses(self, tick: int, positions: FloatArray, headings: FloatArray) -> float | None:
        if tick > self.last_tick:
            self._poses[tick] = _Targets(np.asarray(positions), np.asarray(headings))
        return self.poll()

    def on_viewpoints(self, tick: int, etas: FloatArray) -> float | None:
        if tick > self.last_tick:
            self._etas[tick] = np.asarray(etas)
        return self.poll()

    def on_assignment(self, tick: int, ids: list[int]) -> float | None:
        self._assignments[tick] = ids
        return self.poll()

    # ------------------------------------------------------------------ lockstep
    def poll(self) -> float | None:
        """Speculate and answer what can be; returns the wall seconds the newest complete tick still
        waits for its assignment (call again then), or None if nothing waits."""
        ready = sorted(t for t in self._odom if t > self.last_tick and t in self._poses and t in self._etas)
        if not ready:
            return None
        tick = ready[-1]  # the newest complete tick; older ones are stale
        # Solve first for the first target of the assignment before k (usually assignment k's too), so
        # the work overlaps the coordinator's; answer when assignment k confirms it (see _solve).
        self._speculate(tick)
        if tick in self._assignments:
            self._solve(tick, self._assignments[tick])
            return None
        since = self._complete_since.setdefault(tick, self._clock())
        left_s = self._grace_s - (self._clock() - since)
        if left_s > 0:
            return left_s
        older = [t for t in self._assignments if t <= tick]
        if older:
            self._log.warning(
                f"{self._name}: no assignment for tick {tick} after {self._grace_s:.1f} s; "
                f"using the one of tick {max(older)}"
            )
        self._solve(tick, self._assignment_for(tick))
        return None

    def _assignment_for(self, tick: int) -> list[int]:
        older = [t for t in self._assignments if t <= tick]
        return self._assignments[max(older)] if older else []

    def _speculate(self, tick: int) -> None:
        """Solve tick k for the newest assignment before k, keeping the controller's state to undo."""
        if self._speculation is not None:
            if self._speculation.tick == tick:
                return
            self._controller.restore(self._speculation.checkpoint)  # never answered
        self._prepare(tick)
        ids = self._assignment_for(tick - 1)
        checkpoint = self._controller.checkpoint()
        self._speculation = _Speculation(tick, self._steered(tick, ids), checkpoint, self._step(tick, ids))

    def _solve(self, tick: int, ids: list[int]) -> None:
        """Answer tick k with assignment ``ids``: the speculative result if it was solved for the same
        steered targets (the controller uses no other), else undo it and solve again.

        Determinism: every tick is solved speculatively first, even when assignment k is already in, so
        the sequence of solves (and the solver's internal memory, which a solve changes) depends only on
        the data, not on which message arrived first.  A new first target gets a fresh solver instance
        (FATROP's memory of the old problem made the new one slower; docs/tracker_mpc.md).
        """
        spec, self._speculation = self._speculation, None
        assert spec is not None and spec.tick == tick, "poll speculates before it solves"
        steered = self._steered(tick, ids)
        if spec.steered == steered or (spec.steered[:1] == steered[:1] and spec.result is not None
                                       and not spec.result.second_read):
            result = spec.result  # solved for the same targets, or the second one did not enter the step
        else:
            self._controller.restore(spec.checkpoint)
            if spec.steered[:1] != steered[:1]:
                self._controller.nlp.renew_solver()
            result = self._step(tick, ids)
        self._answer(tick, result, self._odom[tick])
        self.last_tick = tick
        self._prune(tick)
        self._controller.nlp.replenish()  # after the command went out: the world is not kept waiting

    def _prepare(self, tick: int) -> None:
        """What happens once per tick before its first solve (target speeds, the reset after a gap)."""
        if self._speeds_tick == tick:
            return
        self._speeds_tick, self._speeds_now = tick, self._speeds.update(tick, self._poses[tick].positions)
        if self.last_tick >= 0 and tick != self.last_tick + 1:
            self._controller.reset()  # the plant did not follow our last plan (missed or lost ticks)

    def _known(self, tick: int, target_id: int) -> bool:
        return 0 <= target_id < len(self._poses[tick].positions) and target_id < len(self._etas[tick])

    def _steered(self, tick: int, ids: list[int]) -> tuple[int, ...]:
        """The targets the controller steers for: the first two known ones (the first only without
        second_target)."""
        keep = 2 if self._controller.config.second_target else 1
        return tuple(t for t in ids if self._known(tick, t))[:keep]

    def _step(self, tick: int, ids: list[int]) -> ControlResult | None:
        """One controller step for tick k with the assigned ``ids`` (None: it raised; brake)."""
        state = self._odom[tick]
        targets = self._poses[tick]
        etas = self._etas[tick]
        speeds = self._speeds_now
        observations = []
        for target_id in ids:
            if not self._known(tick, target_id):
                self._log.warning(f"{self._name}: assignment names unknown target {target_id}; ignored")
                continue
            observations.append(
                TargetObservation(
                    position=targets.positions[target_id],
                    heading_rad=float(targets.headings[target_id]),
                    eta_rad=float(etas[target_id]),
                    speed_mps=float(speeds[target_id]),
                )
            )
        try:
            return self._controller.step(state, observations)
        except Exception as exc:  # noqa: BLE001 - a controller bug must not stall the lockstep: brake and say so
            self._log.error(f"{self._name}: controller failed at tick {tick}: {exc!r}; braking")
            return None

    def _prune(self, tick: int) -> None:
        """Drop inputs of solved ticks; keep the newest assignment at or before ``tick`` (the grace
        fallback)."""
        for buf in (self._odom, self._poses, self._etas, self._complete_since):
            for t in [t for t in buf if t <= tick]:
                del buf[t]
        newest = max((t for t in self._assignments if t <= tick), default=None)
        for t in [t for t in self._assignments if t < tick and t != newest]:
            del self._assignments[t]
