"""Replay plan of a bag: which message goes out when (wall seconds after the start).

Messages go out in log-time order (topic order, then file order on ties);
message i is due at (t_i - t_0) / rate wall seconds; rate None = as fast as possible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ellipsoid_map.errors import ConfigError

from ..bag.qos_yaml import QosDict
from ..bag.reader import Bag


def parse_rate(text: str | float) -> float | None:
    """'1', '2.5' (times real time) or 'max' (as fast as possible) -> factor or None."""
    if isinstance(text, str) and text.strip().lower() in ("max", "inf", "fast"):
        return None
    try:
        rate = float(text)
    except (TypeError, ValueError):
        raise ConfigError(f"replay rate {text!r}: expected a positive number or 'max'") from None
    if not math.isfinite(rate) or rate <= 0:
        raise ConfigError(f"replay rate {text!r}: expected a positive number or 'max'")
    return rate


@dataclass(frozen=True)
class ReplayItem:
    topic: str
    data: bytes
    due_s: float  # wall seconds after the replay start


@dataclass(frozen=True)
class ReplayTopic:
    name: str
    type_name: str
    offered_qos_profiles: list[QosDict]


@dataclass(frozen=True)
class ReplayPlan:
    topics: list[ReplayTopic]
    items: list[ReplayItem]

    @property
    def duration_s(self) -> float:
        return self.items[-1].due_s if self.items else 0.0


def due_times(log_times_ns: list[int], rate: float | None) -> list[float]:
    """Wall offsets of messages with these (sorted) log times."""
    if not log_times_ns:
        return []
    if rate is None:
        return [0.0] * len(log_times_ns)
    t0 = log_times_ns[0]
    return [(t - t0) * 1e-9 / rate for t in log_times_ns]


def plan_replay(bag: Bag, rate: float | None, topics: list[str] | None = None) -> ReplayPlan:
    """The replay of `bag` (all topics, or only `topics`)."""
    wanted = set(topics) if topics else None
    if wanted is not None:
        unknown = sorted(wanted - set(bag.topics))
        if unknown:
            raise ConfigError(f"{bag.mcap_path}: no topic {', '.join(unknown)} in the bag")
    ordered = [(t, m) for t, m in bag.in_log_order() if wanted is None or t in wanted]
    due = due_times([m.log_time_ns for _, m in ordered], rate)
    items = [ReplayItem(t, m.data, d) for (t, m), d in zip(ordered, due, strict=True)]
    chosen = [
        ReplayTopic(t.name, t.type_name, t.offered_qos_profiles)
        for t in bag.topics.values()
        if wanted is None or t.name in wanted
    ]
    return ReplayPlan(chosen, items)
