"""The start gate of a recorded run: the world gets the map only once the recorder hears everyone.

The launcher remaps the world's /map/* inputs to `<prefix>/map/*`; the recorder republishes there
(latched) the map messages it recorded once every contract topic has a matched publisher and
/rosout brought a log line from every node of the run (plus a short settle time), or after
`timeout_s` (the log names what was missing). Why: docs/architecture.md#3-time-and-dataflow-lockstep
("Start gate").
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
