"""The visit rule of a recorded run, and cone entries filtered by a rule offline (the scorer).

The rule itself is coordinator.visits (one definition for the coordinator and the scorer). What a
tracker follows at tick k is the newest assignment it was sent before k (k-1 in a lockstep run),
as in the coordinator.
"""

from __future__ import annotations

import bisect
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from coordinator.visits import DEFAULT_VISIT_RULE, check_visit_rule, counts_as_visit
from ellipsoid_map.errors import BagError, ConfigError


def visit_rule_of(config: Mapping[str, Any]) -> str:
    """The rule recorded in /run/config (bags from before the rule existed: the old rule, `any`)."""
    rule = config.get("visit_rule") or DEFAULT_VISIT_RULE
    try:
        return check_visit_rule(str(rule))
    except ConfigError as exc:
        raise BagError(f"/run/config: {exc}") from None


def events_under_rule(events: Iterable[tuple[int, int, int]], assignment: Sequence[Mapping[int, Sequence[int]]],
                      rule: str) -> set[tuple[int, int, int]]:
    """The (tick, tracker, target) cone entries that count under `rule`; assignment[i] = tick -> targets."""
    check_visit_rule(rule)
    ticks = [sorted(a) for a in assignment]
    out = set()
    for tick, i, j in events:
        following: Sequence[int] = ()
        if rule != "any" and i < len(ticks):
            k = bisect.bisect_left(ticks[i], tick) - 1  # newest assignment strictly before this tick
            if k >= 0:
                following = assignment[i][ticks[i][k]]
        if counts_as_visit(rule, j, following):
            out.add((tick, i, j))
    return out
