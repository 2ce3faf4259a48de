"""The coordinator's tick assembly: which tick is processed when, with which tracker positions.

Pure bookkeeping around `CoordinatorCore` (no ROS; the wall clock is passed in), so the node only
converts messages and the protocol is unit-testable (docs/coordinator.md, docs/architecture.md §3).

Tick k is processed, in order and none skipped, once poses k and viewpoints k are in and the
odometry k of every tracker awaited at k (`liveness.awaited_odometry`) is in; or `grace_s` wall
seconds after poses and viewpoints k were in; or at once when a newer tick has all its odometry
(superseded; targets alone do not count, the world publishes them early).  Each tracker's
position is its newest odometry at or before k.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from .core import TickResult, TrackerFix
from .liveness import NEVER, awaited_odometry

FloatArray = NDArray[np.float64]


class Core(Protocol):
    """What the assembly needs of `CoordinatorCore` (a fake in the unit tests)."""

    def step(
        self, tick: int, fixes: list[TrackerFix | None], target_xy: np.ndarray, eta_angles: np.ndarray
    ) -> TickResult: ...


# Called for every processed tick, before the next one is processed: (result, the fixes it used).
TickSink = Callable[[TickResult, list["TrackerFix | None"]], None]


@dataclass
class _TickInputs:
    target_xy: FloatArray | None = None
    eta: FloatArray | None = None
    complete_since: float | None = None  # wall time (monotonic) when poses and viewpoints were both in


@dataclass
class _OdomBuffer:
    """Newest tracker positions by tick (a few ticks kept; liveness needs only the newest)."""

    by_tick: dict[int, FloatArray] = field(default_factory=dict)

    def newest_at_or_before(self, tick: int) -> tuple[int, FloatArray] | None:
        ticks = [t for t in self.by_tick if t <= tick]
        if not ticks:
            return None
        t = max(ticks)
        return t, self.by_tick[t]

    def prune_before(self, tick: int) -> None:
        newest = self.newest_at_or_before(tick)
        self.by_tick = {t: xy for t, xy in self.by_tick.items() if t >= tick or (newest and t == newest[0])}


class TickAssembly:
    """Buffers the coordinator's inputs by tick and hands each tick to the core when it is due."""

    def __init__(
        self,
        core: Core,
        num_trackers: int,
        odom_timeout_ticks: int,
        grace_s: float,
        on_tick: TickSink,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._core = core
        self._num_trackers = int(num_trackers)
        self._timeout_ticks = int(odom_timeout_ticks)
        self._grace_s = float(grace_s)
        self._on_tick = on_tick
        self._clock = clock
        self._inputs: dict[int, _TickInputs] = {}
        self._odom = [_OdomBuffer() for _ in range(self._num_trackers)]
        self.last_tick = -1
        self._world_live: dict[int, list[int]] = {}  # tick -> trackers the world holds live
        self._world_reports_live = False
        # When the tick that `poll` last said waits stops waiting for its odometry (wall time, the clock's);
        # None: no tick waits.  The same for every poll while the same tick waits.
        self.deadline: float | None = None

    # -- inputs: each records the message and returns what `poll` returns -------------------------

    def on_odom(self, tracker: int, tick: int, xy: FloatArray) -> float | None:
        self._odom[tracker].by_tick[tick] = np.asarray(xy, dtype=np.float64)
        return self.poll()

    def on_poses(self, tick: int, target_xy: FloatArray) -> float | None:
        if tick > self.last_tick:
            self._tick_inputs(tick).target_xy = np.asarray(target_xy, dtype=np.float64)
        return self.poll()

    def on_viewpoints(self, tick: int, eta: FloatArray) -> float | None:
        if tick > self.last_tick:
            self._tick_inputs(tick).eta = np.asarray(eta, dtype=np.float64)
        return self.poll()

    def on_live(self, tick: int, live: list[int]) -> float | None:
        """The world's live set at ``tick`` (/world/live_trackers); from the first one on, it decides."""
        self._world_reports_live = True
        if tick > self.last_tick:
            self._world_live[tick] = live
        return self.poll()

    def _tick_inputs(self, tick: int) -> _TickInputs:
        return self._inputs.setdefault(tick, _TickInputs())

    # -- processing --------------------------------------------------------------------------------

    def _newest_odom_ticks(self, tick: int) -> NDArray[np.int64]:
        newest = [buf.newest_at_or_before(tick) for buf in self._odom]
        return np.array([n[0] if n is not None else NEVER for n in newest], dtype=np.int64)

    def _odom_complete(self, tick: int) -> bool:
        expected = awaited_odometry(
            self._num_trackers, tick, self._world_live, self._world_reports_live,
            lambda: self._newest_odom_ticks(tick - 1), self._timeout_ticks, self.last_tick < 0,
        )
        return expected is not None and all(tick in self._odom[i].by_tick for i in expected)

    def poll(self) -> float | None:
        """Process every tick that is due; returns the wall seconds the next tick may still wait for
        odometry (call again then), or None if no tick waits."""
        now = self._clock()
        complete = sorted(
            t for t, inp in self._inputs.items() if inp.target_xy is not None and inp.eta is not None
        )
        for k, tick in enumerate(complete):
            inputs = self._inputs[tick]
            if inputs.complete_since is None:
                inputs.complete_since = now
            # A newer tick with its odometry in: do not hold this one back.  (Targets alone do not count:
            # the world publishes tick k+1's targets as soon as tick k is out.)
            superseded = any(self._odom_complete(t) for t in complete[k + 1 :])
            waited_out = now - inputs.complete_since >= self._grace_s
            if not (superseded or waited_out or self._odom_complete(tick)):
                self.deadline = inputs.complete_since + self._grace_s
                return self._grace_s - (now - inputs.complete_since)
            self._process(tick, inputs)
        self.deadline = None
        return None

    def _process(self, tick: int, inputs: _TickInputs) -> None:
        assert inputs.target_xy is not None and inputs.eta is not None
        fixes: list[TrackerFix | None] = []
        for buf in self._odom:
            newest = buf.newest_at_or_before(tick)
            fixes.append(None if newest is None else TrackerFix(odom_tick=newest[0], xy=newest[1]))
        result = self._core.step(tick, fixes, inputs.target_xy, inputs.eta)
        self._on_tick(result, fixes)
        self.last_tick = tick
        self._inputs = {t: inp for t, inp in self._inputs.items() if t > tick}
        self._world_live = {t: ids for t, ids in self._world_live.items() if t > tick}
        for buf in self._odom:
            buf.prune_before(tick)
