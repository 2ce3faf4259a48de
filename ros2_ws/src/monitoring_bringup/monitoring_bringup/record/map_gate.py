"""The start gate of a recorded run: the world gets the map only once the recorder hears everyone.

DDS discovery of a new process can take a second or more, and it is not symmetric: our
reader may know a writer well before that writer knows our reader, and what a writer
publishes before it knows a volatile reader (/clock, plans, visits) is lost to it.  The
world starts its lockstep as soon as it has the map, so the launcher remaps the world's
/map/* inputs to `<prefix>/map/*`, and the recorder republishes there (latched) the map
messages it recorded once
  1. every contract topic has a matched publisher (our readers know every writer), and
  2. /rosout (transient-local, subscribed after every recording subscription) brought a
     log line from every node of the run: that node's /rosout writer knows our /rosout
     reader, so it has processed our earlier readers too (discovery announces a
     participant's readers in order, reliably),
plus a short settle time, or after `timeout_s` (some node never appeared, e.g. a crashed
tracker; the log names what was missing).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from monitoring_common.contract import MAP_ELLIPSOIDS, MAP_GRAPH, MAP_OBSTACLES

MAP_TOPICS = (MAP_OBSTACLES, MAP_ELLIPSOIDS, MAP_GRAPH)


def gated_name(prefix: str, topic: str) -> str:
    return prefix.rstrip("/") + topic


def logger_name(node_full_name: str) -> str:
    """The /rosout logger name of a node: '/tracker_0/tracker_mpc' -> 'tracker_0.tracker_mpc'."""
    return node_full_name.strip("/").replace("/", ".")


@dataclass
class MapGate:
    prefix: str
    timeout_s: float = 30.0
    settle_s: float = 0.5
    expected_loggers: frozenset[str] = frozenset()
    held: dict[str, bytes] = field(default_factory=dict)
    heard: set[str] = field(default_factory=set)
    opened: bool = False
    _since: float | None = None  # since when both conditions hold
    _first_check: float | None = None

    def hold(self, topic: str, data: bytes) -> None:
        if topic in MAP_TOPICS:
            self.held[topic] = data

    def heard_from(self, logger: str) -> None:
        self.heard.add(logger)

    def missing(self, unmatched_topics: Iterable[str]) -> list[str]:
        """What the gate still waits for: topics without a publisher, nodes not heard on /rosout."""
        return [*unmatched_topics, *(f"/rosout from {n}" for n in sorted(self.expected_loggers - self.heard))]

    def should_open(self, now_s: float, unmatched_topics: Iterable[str]) -> bool:
        """True once the map is held and (nothing missing for settle_s, or timeout_s passed)."""
        if self.opened or len(self.held) < len(MAP_TOPICS):
            return False
        if self._first_check is None:
            self._first_check = now_s
        if self.missing(unmatched_topics):
            self._since = None
            return now_s - self._first_check >= self.timeout_s
        if self._since is None:
            self._since = now_s
        return now_s - self._since >= self.settle_s
