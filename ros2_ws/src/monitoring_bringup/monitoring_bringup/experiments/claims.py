"""The paper's claims (Sec. V-D), each checked on paired per-run values: holds / does not hold /
inconclusive at this n.

A comparison "A beats B on metric m on map M" (lower ages are better) *holds* when the
Wilcoxon signed-rank p-value of the paired differences A - B by seed is below ALPHA and their
median is negative; it *does not hold* when p < ALPHA and the median is positive (B is
significantly better); otherwise it is *inconclusive at this n* (also when fewer than MIN_PAIRS
seeds pair up: with n <= 5 no outcome can reach p < 0.05 two-sided). A claim made of several
comparisons holds when all hold, does not hold when any does not, and is inconclusive otherwise.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from .stats import PairedDifference, paired_difference

ALPHA = 0.05
MIN_PAIRS = 6
HOLDS, FAILS, INCONCLUSIVE = "holds", "does not hold", "inconclusive at this n"

# per map -> method -> metric -> seed -> value
Values = Mapping[str, Mapping[str, Mapping[str, Mapping[int, float]]]]


@dataclass(frozen=True)
class Comparison:
    map: str
    metric: str
    better: str  # the method claimed to be lower
    worse: str
    diff: PairedDifference | None  # None when a method or map has no runs
    verdict: str


@dataclass
class Claim:
    text: str
    comparisons: list[Comparison] = field(default_factory=list)

    @property
    def verdict(self) -> str:
        verdicts = [c.verdict for c in self.comparisons]
        if not verdicts:
            return INCONCLUSIVE
        if FAILS in verdicts:
            return FAILS
        return HOLDS if all(v == HOLDS for v in verdicts) else INCONCLUSIVE


def judge(diff: PairedDifference | None) -> str:
    """Verdict on "a beats b" from the paired difference a - b."""
    if diff is None or diff.n < MIN_PAIRS or diff.p_value is None or diff.p_value >= ALPHA or diff.median is None:
        return INCONCLUSIVE
    lower = diff.median < 0 or (diff.median == 0 and (diff.mean or 0.0) < 0)
    return HOLDS if lower else FAILS


def compare(values: Values, map_name: str, metric: str, better: str, worse: str) -> Comparison:
    by_method = values.get(map_name, {})
    if better not in by_method or worse not in by_method:
        return Comparison(map_name, metric, better, worse, None, INCONCLUSIVE)
    diff = paired_difference(by_method[better].get(metric, {}), by_method[worse].get(metric, {}))
    return Comparison(map_name, metric, better, worse, diff, judge(diff))


METRICS = ("age_mean_s", "age_max_s")


def paper_claims(values: Values, jagged: str = "jagged", spiral: str = "spiral") -> list[Claim]:
    """The three claims of Sec. V-D on the maps named `jagged` and `spiral`."""
    maps = (jagged, spiral)
    dyn = Claim("dynamic assignment beats static on both maps (ellipsoid: dynamic vs static, "
                "Voronoi: dynamic vs static; mean and max age)")
    for m in maps:
        for metric in METRICS:
            dyn.comparisons.append(compare(values, m, metric, "dynamic-ellipsoid", "static-ellipsoid"))
            dyn.comparisons.append(compare(values, m, metric, "dynamic-voronoi", "static-voronoi"))
    ell = Claim("dynamic-ellipsoid beats dynamic-Voronoi on both metrics on both maps")
    for m in maps:
        for metric in METRICS:
            ell.comparisons.append(compare(values, m, metric, "dynamic-ellipsoid", "dynamic-voronoi"))
    stat = Claim("static-ellipsoid is slightly worse than static-Voronoi on Spiral and better on Jagged "
                 "(direction only; mean and max age)")
    for metric in METRICS:
        stat.comparisons.append(compare(values, spiral, metric, "static-voronoi", "static-ellipsoid"))
        stat.comparisons.append(compare(values, jagged, metric, "static-ellipsoid", "static-voronoi"))
    return [dyn, ell, stat]
