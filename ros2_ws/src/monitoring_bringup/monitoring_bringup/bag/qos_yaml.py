"""QoS profiles <-> the rosbag2 (metadata version 9) `offered_qos_profiles` form.

A profile is stored as a dict with lower-case policy names and durations as
{sec, nsec}; an MCAP channel carries the YAML text of the list under the
metadata key `offered_qos_profiles`, exactly as rosbag2 writes it.  DDS
discovery does not transmit history and depth, so a publisher seen only by
discovery is recorded with history `unknown`, depth 0 (as rosbag2 does); the
recorder fills both in from the contract for the contract topics.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import yaml
from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from ellipsoid_map.errors import BagError

INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE, written as sec 9223372036, nsec 854775807
REPLAY_DEFAULT_DEPTH = 10  # for profiles recorded from discovery only (history unknown, depth 0)

QosDict = dict[str, Any]


def _duration_dict(d: Duration) -> dict[str, int]:
    ns = int(d.nanoseconds)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _duration_of(d: Any, field: str) -> Duration:
    try:
        ns = int(d["sec"]) * 1_000_000_000 + int(d["nsec"])
    except (KeyError, TypeError, ValueError):
        raise BagError(f"offered_qos_profiles: field {field!r} is not a {{sec, nsec}} duration: {d!r}") from None
    return Duration(nanoseconds=min(ns, INFINITE_NS))


def profile_to_dict(profile: QoSProfile) -> QosDict:
    """A QoSProfile (or a discovery endpoint's profile) as a rosbag2 v9 dict."""
    return {
        "history": HistoryPolicy(profile.history).name.lower(),
        "depth": int(profile.depth),
        "reliability": ReliabilityPolicy(profile.reliability).name.lower(),
        "durability": DurabilityPolicy(profile.durability).name.lower(),
        "deadline": _duration_dict(profile.deadline),
        "lifespan": _duration_dict(profile.lifespan),
        "liveliness": LivelinessPolicy(profile.liveliness).name.lower(),
        "liveliness_lease_duration": _duration_dict(profile.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def _policy(enum: Any, d: QosDict, field: str) -> Any:
    value = d.get(field)
    try:
        if isinstance(value, int):
            return enum(value)
        return enum[str(value).upper()]
    except (KeyError, ValueError):
        names = ", ".join(m.name.lower() for m in enum)
        raise BagError(f"offered_qos_profiles: {field} {value!r} is not one of {names}") from None


def dict_to_profile(d: QosDict) -> QoSProfile:
    """A recorded profile as a QoSProfile a publisher can use.

    `unknown`/`system_default` history or depth 0 (discovery-only record) becomes
    keep-last with REPLAY_DEFAULT_DEPTH; 0 and infinite durations mean "not set".
    """
    history = _policy(HistoryPolicy, d, "history")
    depth = int(d.get("depth", 0) or 0)
    if history not in (HistoryPolicy.KEEP_LAST, HistoryPolicy.KEEP_ALL) or (
        history == HistoryPolicy.KEEP_LAST and depth <= 0
    ):
        history, depth = HistoryPolicy.KEEP_LAST, REPLAY_DEFAULT_DEPTH
    profile = QoSProfile(
        history=history,
        depth=max(depth, 1),
        reliability=_policy(ReliabilityPolicy, d, "reliability"),
        durability=_policy(DurabilityPolicy, d, "durability"),
    )
    for field in ("deadline", "lifespan", "liveliness_lease_duration"):
        if field in d:
            dur = _duration_of(d[field], field)
            if 0 < dur.nanoseconds < INFINITE_NS:
                setattr(profile, field, dur)
    if "liveliness" in d:
        liveliness = _policy(LivelinessPolicy, d, "liveliness")
        if liveliness in (LivelinessPolicy.AUTOMATIC, LivelinessPolicy.MANUAL_BY_TOPIC):
            profile.liveliness = liveliness
    return profile


def dump_profiles(profiles: Sequence[QosDict]) -> str:
    """YAML text of a profile list (MCAP channel metadata value)."""
    if not profiles:
        return ""
    return yaml.safe_dump(list(profiles), sort_keys=False, default_flow_style=False).strip()


def parse_profiles(text_or_list: str | Sequence[QosDict] | None) -> list[QosDict]:
    """The profile list from YAML text (MCAP) or an already-parsed list (metadata.yaml)."""
    if not text_or_list:
        return []
    if isinstance(text_or_list, str):
        try:
            loaded = yaml.safe_load(text_or_list)
        except yaml.YAMLError as exc:
            raise BagError(f"offered_qos_profiles: not valid YAML ({exc.__class__.__name__})") from None
    else:
        loaded = list(text_or_list)
    if loaded is None:
        return []
    if not isinstance(loaded, list) or not all(isinstance(p, dict) for p in loaded):
        raise BagError(f"offered_qos_profiles: expected a list of mappings, got {type(loaded).__name__}")
    return loaded


def replay_profile(profiles: Sequence[QosDict], fallback: QoSProfile | None = None) -> QoSProfile:
    """One publisher profile matching every recorded publisher of a topic.

    Like rosbag2 play: transient-local only if every recorded publisher was
    (so latched topics replay latched), reliable only if every one was; history
    and depth from the first profile that states them.
    """
    if not profiles:
        return fallback if fallback is not None else QoSProfile(depth=REPLAY_DEFAULT_DEPTH)
    parsed = [dict_to_profile(p) for p in profiles]
    stated = [p for p, d in zip(parsed, profiles, strict=True) if int(d.get("depth", 0) or 0) > 0]
    base = stated[0] if stated else parsed[0]
    all_reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in parsed)
    all_latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in parsed)
    base.reliability = ReliabilityPolicy.RELIABLE if all_reliable else ReliabilityPolicy.BEST_EFFORT
    base.durability = DurabilityPolicy.TRANSIENT_LOCAL if all_latched else DurabilityPolicy.VOLATILE
    return base


def recording_profile(publisher_profiles: Sequence[QoSProfile], depth: int) -> QoSProfile:
    """A subscription profile compatible with every offered publisher profile.

    A transient-local reader only matches transient-local writers, a reliable
    reader only reliable writers: ask for the strongest policy all offer.
    """
    reliable = bool(publisher_profiles) and all(
        p.reliability == ReliabilityPolicy.RELIABLE for p in publisher_profiles
    )
    latched = bool(publisher_profiles) and all(
        p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publisher_profiles
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=int(depth),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )
