"""Who the world waits for, and what counts as missed, lost and rejoined (docs/architecture.md §3).

Pure bookkeeping (no ROS, no clocks: callers pass wall times in), so the node stays thin and the
protocol is unit-testable.

Lockstep (`LockstepGate`): at tick k the world waits for the command stamped k of every live
tracker.  On the wall-clock timeout each tracker still pending misses (it brakes this step);
`lost_after` consecutive misses mark it lost: no longer waited for, odometry no longer published.
Any command from a lost tracker, whatever its stamp, is a rejoin: it is live again from the next
tick.  Stale or duplicate commands are ignored.  A command stamped k+1 that comes while the world
still waits at tick k (a tracker whose odometry k+1 was published early answers it at once) is kept
and counts as soon as tick k+1 begins.

Realtime (`RealtimeHold`): the world steps at wall rate with the newest command of each tracker
(zero-order hold).  A tracker whose newest command is older than the timeout brakes; each
further timeout interval without a command is one more miss, and `lost_after` misses mark it lost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class EventKind(str, Enum):
    MISSED = "missed"
    LOST = "lost"
    REJOINED = "rejoined"


@dataclass(frozen=True)
class TrackerEvent:
    kind: EventKind
    tracker: int
    tick: int
    consecutive_misses: int


@dataclass
class LockstepGate:
    num_trackers: int
    lost_after: int = 3
    tick: int = -1
    lost: set[int] = field(default_factory=set)
    pending: set[int] = field(default_factory=set)
    _commands: dict[int, FloatArray] = field(default_factory=dict)
    _misses: dict[int, int] = field(default_factory=dict)
    _ahead: dict[int, FloatArray] = field(default_factory=dict)  # commands stamped tick + 1

    @property
    def live(self) -> list[int]:
        return [i for i in range(self.num_trackers) if i not in self.lost]

    @property
    def complete(self) -> bool:
        """Every tracker waited for at this tick has answered."""
        return not self.pending

    def begin_tick(self, tick: int) -> list[int]:
        """Wait for every live tracker at ``tick``; returns the trackers already answered (early commands)."""
        ahead = self._ahead if int(tick) == self.tick + 1 else {}
        self.tick = int(tick)
        self.pending = set(self.live)
        self._commands = {}
        self._ahead = {}
        answered = []
        for i in sorted(ahead):
            if i in self.pending:
                self._accept(i, ahead[i])
                answered.append(i)
        return answered

    def _accept(self, tracker: int, accel: FloatArray) -> None:
        self._commands[tracker] = np.asarray(accel, dtype=np.float64)
        self.pending.discard(tracker)
        self._misses[tracker] = 0

    def on_command(self, tracker: int, tick: int, accel: FloatArray) -> TrackerEvent | None:
        """Record a command; returns a REJOINED event for a lost tracker, else None."""
        if not 0 <= tracker < self.num_trackers:
            return None
        if tracker in self.lost:
            self.lost.discard(tracker)
            self._misses[tracker] = 0
            return TrackerEvent(EventKind.REJOINED, tracker, self.tick, 0)
        if tick == self.tick + 1 and self.tick >= 0:
            self._ahead.setdefault(tracker, np.asarray(accel, dtype=np.float64))  # counts when tick + 1 begins
            return None
        if tick != self.tick or tracker not in self.pending:
            return None  # stale (an earlier tick), further ahead, or a duplicate
        self._accept(tracker, accel)
        return None

    def expire(self) -> list[TrackerEvent]:
        """The timeout passed: every pending tracker misses this tick (and may become lost)."""
        events: list[TrackerEvent] = []
        for i in sorted(self.pending):
            misses = self._misses.get(i, 0) + 1
            self._misses[i] = misses
            events.append(TrackerEvent(EventKind.MISSED, i, self.tick, misses))
            if misses >= self.lost_after:
                self.lost.add(i)
                events.append(TrackerEvent(EventKind.LOST, i, self.tick, misses))
        self.pending = set()
        return events

    def commands(self) -> dict[int, FloatArray]:
        """The commands received for this tick (trackers without one brake)."""
        return dict(self._commands)


@dataclass
class RealtimeHold:
    num_trackers: int
    cmd_timeout_s: float
    startup_timeout_s: float
    start_time_s: float
    lost_after: int = 3
    lost: set[int] = field(default_factory=set)
    _newest: dict[int, FloatArray] = field(default_factory=dict)
    _received_s: dict[int, float] = field(default_factory=dict)
    _misses: dict[int, int] = field(default_factory=dict)

    @property
    def live(self) -> list[int]:
        return [i for i in range(self.num_trackers) if i not in self.lost]

    def on_command(
        self, tracker: int, world_tick: int, accel: FloatArray, now_s: float
    ) -> TrackerEvent | None:
        """Hold the newest command (whatever its stamp); REJOINED event (at ``world_tick``) if lost."""
        if not 0 <= tracker < self.num_trackers:
            return None
        self._newest[tracker] = np.asarray(accel, dtype=np.float64)
        self._received_s[tracker] = now_s
        self._misses[tracker] = 0
        if tracker in self.lost:
            self.lost.discard(tracker)
            return TrackerEvent(EventKind.REJOINED, tracker, int(world_tick), 0)
        return None

    def commands(self, tick: int, now_s: float) -> tuple[dict[int, FloatArray], list[TrackerEvent]]:
        """Newest fresh command of each live tracker, and the miss/lost events at this tick."""
        out: dict[int, FloatArray] = {}
        events: list[TrackerEvent] = []
        for i in self.live:
            if i in self._received_s:
                age, limit = now_s - self._received_s[i], self.cmd_timeout_s
            else:
                age, limit = now_s - self.start_time_s, self.startup_timeout_s
            if age <= limit:
                if i in self._newest:
                    out[i] = self._newest[i]
                continue
            if i in self._received_s:
                misses = int(age // limit)
            else:  # past the start-up timeout, then one more miss per command timeout
                misses = 1 + int((age - limit) // self.cmd_timeout_s)
            if misses > self._misses.get(i, 0):
                self._misses[i] = misses
                events.append(TrackerEvent(EventKind.MISSED, i, tick, misses))
                if misses >= self.lost_after:
                    self.lost.add(i)
                    events.append(TrackerEvent(EventKind.LOST, i, tick, misses))
        return out, events
