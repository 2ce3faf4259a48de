"""Compare two bags topic by topic: message bytes and log times (same-seed identity checks)."""

from __future__ import annotations

from dataclasses import dataclass

from monitoring_common.contract import MPC_STATS, contract_topics

from .reader import Bag


@dataclass(frozen=True)
class TopicDiff:
    topic: str
    count_a: int
    count_b: int
    first_data_diff: int | None  # index of the first message whose bytes differ (None: all equal)
    times_equal: bool
    count_only: bool  # compared by message count alone (mpc_stats carry wall-clock solve times)
    latched: bool  # a latched topic: its log time is the newest /clock on arrival (bag/log_time.py), not compared

    @property
    def same(self) -> bool:
        if self.count_only:
            return self.count_a == self.count_b
        return self.count_a == self.count_b and self.first_data_diff is None and (self.times_equal or self.latched)


def compare_bags(a: Bag, b: Bag, count_only_leaf: str = MPC_STATS) -> tuple[list[str], list[TopicDiff]]:
    """Topics found in one bag only, and a TopicDiff per topic of both (sorted by name)."""
    only = sorted(set(a.topics) ^ set(b.topics))
    latched = {t.name for t in contract_topics(0) if t.qos_kind == "latched"}
    diffs = []
    for topic in sorted(set(a.topics) & set(b.topics)):
        ma, mb = a.messages(topic), b.messages(topic)
        count_only = topic.rsplit("/", 1)[-1] == count_only_leaf
        first = None if count_only else next(
            (k for k, (x, y) in enumerate(zip(ma, mb)) if x.data != y.data),
            None if len(ma) == len(mb) else min(len(ma), len(mb)),
        )
        times = [m.log_time_ns for m in ma] == [m.log_time_ns for m in mb]
        diffs.append(TopicDiff(topic, len(ma), len(mb), first, times, count_only, topic in latched))
    return only, diffs
