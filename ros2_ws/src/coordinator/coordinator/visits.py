"""Which viewing-cone entries count as visits (the visit rules), used online by the coordinator and
offline by the scorer; the cone itself is ellipsoid_map.viewing_cone."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np

from ellipsoid_map.errors import ConfigError
from ellipsoid_map.viewing_cone import DEFAULT_HALF_ANGLE_RAD, DEFAULT_R_MAX_M, in_viewing_cone
from monitoring_common.ros_params import VISIT_RULE, VISIT_RULES

# Which cone entries count as a visit (paper Sec. V-C: a tracker's current target, the first of its
# visit order). `current`: only that one; `assigned`: any target assigned to the tracker; `any`: any
# tracker in any target's cone (the geometry alone). The coordinator marks t_seen and publishes
# /coordinator/visits under the rule; the scorer rescores a bag under each (docs/coordinator.md).
# VISIT_RULES is defined with the shared visit_rule parameter (monitoring_common.ros_params).
DEFAULT_VISIT_RULE: str = VISIT_RULE.default  # single runs; the experiment runner uses EXPERIMENT_VISIT_RULE
EXPERIMENT_VISIT_RULE = "current"


def check_visit_rule(rule: str) -> str:
    if rule not in VISIT_RULES:
        raise ConfigError(f"visit_rule {rule!r}: expected one of {', '.join(VISIT_RULES)}")
    return rule


def counts_as_visit(rule: str, target: int, following: Sequence[int]) -> bool:
    """Whether a tracker in `target`'s cone visits it under `rule`; `following` = the targets of the
    assignment the tracker is following, in visit order."""
    if rule == "any":
        return True
    if rule == "current":
        return len(following) > 0 and int(following[0]) == target
    return target in following


def counted_visits(pairs: Iterable[tuple[int, int]], following: Sequence[Sequence[int]],
                   rule: str) -> list[tuple[int, int]]:
    """The (tracker, target) pairs that count under `rule`; following[i] = tracker i's assignment."""
    return [(i, j) for i, j in pairs if counts_as_visit(rule, j, following[i] if i < len(following) else ())]


def detect_visits(
    tracker_xy: np.ndarray,
    tracker_fresh: np.ndarray,
    target_xy: np.ndarray,
    eta_angles: np.ndarray,
    r_max_m: float = DEFAULT_R_MAX_M,
    half_angle_rad: float = DEFAULT_HALF_ANGLE_RAD,
) -> list[tuple[int, int]]:
    """(tracker, target) pairs in the viewing cone, sorted; only trackers whose position is fresh count.

    Any tracker visiting any target counts (not only the target's owner): a
    visit is a property of the geometry, which is what the scorer measures.
    """
    trackers = np.asarray(tracker_xy, dtype=np.float64).reshape(-1, 2)
    targets = np.asarray(target_xy, dtype=np.float64).reshape(-1, 2)
    fresh = np.asarray(tracker_fresh, dtype=bool).reshape(-1)
    if trackers.shape[0] == 0 or targets.shape[0] == 0:
        return []
    inside = in_viewing_cone(
        trackers[:, None, :], targets[None, :, :], np.asarray(eta_angles)[None, :], r_max_m, half_angle_rad
    )
    inside &= fresh[:, None]
    return [(int(i), int(j)) for i, j in zip(*np.nonzero(inside))]
