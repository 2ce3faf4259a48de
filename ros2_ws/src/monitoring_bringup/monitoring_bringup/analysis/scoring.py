"""Offline score of a run, from the bag only (docs/architecture.md#10-decisions-the-paper-leaves-open).

Monitoring metrics, per target and per run (all in simulated seconds):
  age       time since the target was last visited, sampled at every tick; the run
            start counts as a visit (age 0 at the first tick), as the paper's staleness.
            `age_mean_s` / `age_max_s`.
  gap       time between consecutive visits: from the last tick of one visit (a
            maximal run of ticks with the target in some tracker's viewing cone) to
            the first tick of the next; the run start counts as a visit, and the open
            interval at the end of the run counts too (a lower bound), so a target
            never visited has one gap equal to its age at the end.  `gap_mean_s` /
            `gap_max_s`.  A gap ending in a visit is one tick longer than the highest
            sampled age before it, so age_max_s <= gap_max_s <= age_max_s + dt.
  visits    visit episodes (maximal runs of visited ticks) and visited ticks.
Visits come from /coordinator/visits (what the system acted on) and are recomputed
from the recorded poses with ellipsoid_map.viewing_cone.in_viewing_cone under the run's visit rule
(compared); `monitoring_by_rule` rescores the recomputed visits under each rule.
Safety: tracker odometry samples outside the ellipsoid union, inside obstacles,
minimum clearance.  MPC: solve-time statistics and fallbacks from /tracker_<i>/mpc_stats.
Trackers lost: every interval in which the world no longer held a tracker live
(/world/live_trackers), with its last recorded command before it and the rejoin, if any.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from coordinator.visits import DEFAULT_VISIT_RULE, VISIT_RULES
from ellipsoid_map.ellipsoid import covered
from ellipsoid_map.viewing_cone import DEFAULT_HALF_ANGLE_RAD, DEFAULT_R_MAX_M, in_viewing_cone

from .run_data import RunData
from .visit_rules import events_under_rule, visit_rule_of

STATUS_NAMES = {0: "ok", 1: "fallback_shifted", 2: "fallback_brake"}


# ---------------------------------------------------------------- monitoring metrics (pure)


def visit_episodes(visited_ticks: Iterable[int]) -> list[tuple[int, int]]:
    """Maximal runs of consecutive ticks, as (first, last) pairs in order."""
    ticks = sorted(set(int(t) for t in visited_ticks))
    episodes: list[tuple[int, int]] = []
    for t in ticks:
        if episodes and t == episodes[-1][1] + 1:
            episodes[-1] = (episodes[-1][0], t)
        else:
            episodes.append((t, t))
    return episodes


def age_series(visited_ticks: Iterable[int], first_tick: int, last_tick: int, dt_s: float) -> np.ndarray:
    """Age (s) at every tick first..last: time since the newest visited tick <= it (run start = visit)."""
    ticks = np.arange(first_tick, last_tick + 1)
    seen = np.zeros(ticks.size, dtype=bool)
    seen[0] = True
    v = np.array(sorted(set(int(t) for t in visited_ticks if first_tick <= t <= last_tick)), dtype=np.int64)
    seen[v - first_tick] = True
    last_seen = np.maximum.accumulate(np.where(seen, ticks, first_tick))
    return (ticks - last_seen) * float(dt_s)


def revisit_gaps(visited_ticks: Iterable[int], first_tick: int, last_tick: int, dt_s: float) -> np.ndarray:
    """Gaps (s) between consecutive visits, run start and open end included (see module docstring)."""
    episodes = visit_episodes([first_tick, *(t for t in visited_ticks if first_tick <= t <= last_tick)])
    gaps = []
    prev_end = episodes[0][1]  # the episode holding the run start
    for start, end in episodes[1:]:
        gaps.append((start - prev_end) * float(dt_s))
        prev_end = end
    if last_tick > prev_end:
        gaps.append((last_tick - prev_end) * float(dt_s))
    return np.asarray(gaps, dtype=np.float64)


@dataclass
class TargetScore:
    target: int
    visit_episodes: int
    visited_ticks: int
    first_visit_s: float | None
    age_mean_s: float
    age_max_s: float
    gap_mean_s: float
    gap_max_s: float


@dataclass
class MonitoringScore:
    """Run-level values: age over all targets and ticks; gaps pooled over all targets."""

    age_mean_s: float
    age_max_s: float
    gap_mean_s: float
    gap_max_s: float
    visit_episodes: int
    targets_never_visited: int
    per_target: list[TargetScore]


def monitoring_score(
    visited_ticks_by_target: Sequence[Iterable[int]], first_tick: int, last_tick: int, dt_s: float
) -> MonitoringScore:
    per_target: list[TargetScore] = []
    all_ages: list[np.ndarray] = []
    all_gaps: list[np.ndarray] = []
    for j, visited in enumerate(visited_ticks_by_target):
        vt = sorted(set(int(t) for t in visited if first_tick <= t <= last_tick))
        ages = age_series(vt, first_tick, last_tick, dt_s)
        gaps = revisit_gaps(vt, first_tick, last_tick, dt_s)
        all_ages.append(ages)
        all_gaps.append(gaps)
        per_target.append(
            TargetScore(
                target=j,
                visit_episodes=len(visit_episodes(vt)),
                visited_ticks=len(vt),
                first_visit_s=(vt[0] - first_tick) * dt_s if vt else None,
                age_mean_s=float(ages.mean()),
                age_max_s=float(ages.max()),
                gap_mean_s=float(gaps.mean()) if gaps.size else 0.0,
                gap_max_s=float(gaps.max()) if gaps.size else 0.0,
            )
        )
    ages = np.concatenate(all_ages) if all_ages else np.zeros(1)
    gaps = np.concatenate(all_gaps) if all_gaps else np.zeros(0)
    return MonitoringScore(
        age_mean_s=float(ages.mean()),
        age_max_s=float(ages.max()),
        gap_mean_s=float(gaps.mean()) if gaps.size else 0.0,
        gap_max_s=float(gaps.max()) if gaps.size else 0.0,
        visit_episodes=sum(t.visit_episodes for t in per_target),
        targets_never_visited=sum(1 for t in per_target if t.visited_ticks == 0),
        per_target=per_target,
    )


# ---------------------------------------------------------------- visits from the bag


def viewing_cone(config: dict[str, Any]) -> tuple[float, float]:
    """(r_max_m, half_angle_rad) recorded in /run/config, else the contract defaults."""
    r_max = float(config.get("r_max_m", DEFAULT_R_MAX_M))
    half = config.get("view_half_angle_deg")
    return r_max, math.radians(float(half)) if half is not None else DEFAULT_HALF_ANGLE_RAD


def recomputed_visits(run: RunData) -> set[tuple[int, int, int]]:
    """(tick, tracker, target) for every tick where a recorded tracker is in a target's viewing cone."""
    r_max, half = viewing_cone(run.config)
    xy = run.tracker_states[:, :, None, :2]  # (K, N, 1, 2)
    inside = in_viewing_cone(xy, run.target_xy[:, None, :, :], run.eta[:, None, :], r_max, half)
    inside &= np.isfinite(xy[..., 0]) & np.isfinite(run.target_xy[:, None, :, 0])
    return {(int(run.ticks[k]), int(i), int(j)) for k, i, j in zip(*np.nonzero(inside))}


@dataclass
class VisitComparison:
    topic_events: int
    recomputed_events: int
    matching: int
    only_in_topic: list[tuple[int, int, int]]
    only_recomputed: list[tuple[int, int, int]]


def compare_visits(topic: set[tuple[int, int, int]], recomputed: set[tuple[int, int, int]]) -> VisitComparison:
    keep = 20  # enough to see a pattern in the JSON without flooding it
    return VisitComparison(
        topic_events=len(topic),
        recomputed_events=len(recomputed),
        matching=len(topic & recomputed),
        only_in_topic=sorted(topic - recomputed)[:keep],
        only_recomputed=sorted(recomputed - topic)[:keep],
    )


def visited_ticks_by_target(events: Iterable[tuple[int, int, int]], num_targets: int) -> list[list[int]]:
    out: list[list[int]] = [[] for _ in range(num_targets)]
    for tick, _, target in events:
        if 0 <= target < num_targets:
            out[target].append(tick)
    return out


# ---------------------------------------------------------------- safety


@dataclass
class SafetyScore:
    tracker_samples: int
    samples_outside_ellipsoids: int
    samples_inside_obstacles: int
    samples_outside_bounds: int
    min_clearance_m: float
    min_clearance_per_tracker_m: list[float | None]
    target_samples_inside_obstacles: int


def safety_score(run: RunData) -> SafetyScore:
    xy = run.tracker_states[:, :, :2]
    valid = np.isfinite(xy[..., 0])
    pts = xy[valid]
    omap = run.obstacle_map
    clearance = np.full(valid.shape, np.nan)
    if pts.size:
        clearance[valid] = omap.clearance(pts)
    per_tracker = [
        float(np.nanmin(clearance[:, i])) if valid[:, i].any() else None for i in range(run.num_trackers)
    ]
    tgt = run.target_xy.reshape(-1, 2)
    tgt = tgt[np.isfinite(tgt[:, 0])]
    return SafetyScore(
        tracker_samples=int(pts.shape[0]),
        samples_outside_ellipsoids=int((~covered(run.ellipsoids, pts)).sum()) if pts.size else 0,
        samples_inside_obstacles=int(omap.in_obstacle(pts).sum()) if pts.size else 0,
        samples_outside_bounds=int((~omap.in_bounds(pts)).sum()) if pts.size else 0,
        min_clearance_m=float(np.nanmin(clearance)) if pts.size else math.inf,
        min_clearance_per_tracker_m=per_tracker,
        target_samples_inside_obstacles=int(omap.in_obstacle(tgt).sum()) if tgt.size else 0,
    )


# ---------------------------------------------------------------- MPC statistics


@dataclass
class MpcScore:
    tracker: int | None  # None = all trackers together
    solves: int
    solve_time_mean_s: float | None
    solve_time_median_s: float | None
    solve_time_p95_s: float | None
    solve_time_max_s: float | None
    iterations_mean: float | None
    status_counts: dict[str, int]
    fallbacks_total: int
    fallbacks_by_cause: dict[str, int]


def mpc_score(stats: Sequence[Any], tracker: int | None) -> MpcScore:
    times = np.array([float(s.solve_time_s) for s in stats], dtype=np.float64)
    iters = np.array([float(s.iterations) for s in stats], dtype=np.float64)
    status = Counter(STATUS_NAMES.get(int(s.status), f"status_{int(s.status)}") for s in stats)
    causes: Counter[str] = Counter()
    total = 0
    if stats:
        last = stats[-1]  # fallback counters are cumulative per tracker
        total = int(last.fallbacks_total)
        causes.update({str(k): int(v) for k, v in dict(last.fallbacks_by_cause).items()})

    def stat(fn: Any) -> float | None:
        return float(fn(times)) if times.size else None

    return MpcScore(
        tracker=tracker,
        solves=int(times.size),
        solve_time_mean_s=stat(np.mean),
        solve_time_median_s=stat(np.median),
        solve_time_p95_s=stat(lambda t: np.percentile(t, 95)),
        solve_time_max_s=stat(np.max),
        iterations_mean=float(iters.mean()) if iters.size else None,
        status_counts=dict(sorted(status.items())),
        fallbacks_total=total,
        fallbacks_by_cause=dict(sorted(causes.items())),
    )


def combine_mpc(per_tracker: Sequence[MpcScore], stats: Sequence[Sequence[Any]]) -> MpcScore:
    flat = [s for per in stats for s in per]
    combined = mpc_score(flat, None)
    combined.fallbacks_total = sum(m.fallbacks_total for m in per_tracker)
    causes: Counter[str] = Counter()
    for m in per_tracker:
        causes.update(m.fallbacks_by_cause)
    combined.fallbacks_by_cause = dict(sorted(causes.items()))
    return combined


# ---------------------------------------------------------------- lost trackers


@dataclass
class TrackerOutage:
    """Tracker `tracker` was not live (the world stopped waiting for it) from `lost_tick` on."""

    tracker: int
    lost_tick: int  # the first tick the world no longer held it live
    lost_s: float  # sim time of that tick
    last_command_tick: int | None  # its newest recorded cmd_accel before lost_tick (None: never answered)
    rejoined_tick: int | None  # the first tick it was live again (None: not before the end)
    rejoined_s: float | None

    def describe(self) -> str:
        last = "never answered" if self.last_command_tick is None else f"last command for tick {self.last_command_tick}"
        back = ("did not rejoin" if self.rejoined_tick is None
                else f"rejoined at tick {self.rejoined_tick} ({self.rejoined_s:.3f} s)")
        return f"tracker_{self.tracker} lost at tick {self.lost_tick} ({self.lost_s:.3f} s sim time), {last}, {back}"


def tracker_outages(
    live_by_tick: Mapping[int, Sequence[int]], num_trackers: int, cmd_ticks: Sequence[Sequence[int]], dt_s: float
) -> list[TrackerOutage]:
    """Every interval a tracker was not live, in order of loss (every tracker is live before the first tick)."""
    out: list[TrackerOutage] = []
    open_: dict[int, TrackerOutage] = {}
    previous = set(range(num_trackers))
    for tick in sorted(live_by_tick):
        live = {int(i) for i in live_by_tick[tick]}
        for i in sorted(previous - live):
            before = [t for t in (cmd_ticks[i] if i < len(cmd_ticks) else ()) if t < tick]
            open_[i] = TrackerOutage(i, int(tick), tick * float(dt_s), max(before) if before else None, None, None)
            out.append(open_[i])
        for i in sorted(live - previous):
            if i in open_:
                outage = open_.pop(i)
                outage.rejoined_tick, outage.rejoined_s = int(tick), tick * float(dt_s)
        previous = live
    return out


# ---------------------------------------------------------------- the whole score


@dataclass
class RunScore:
    bag: str
    method: str
    seed: int | None
    map: str
    num_trackers: int
    num_targets: int
    first_tick: int
    last_tick: int
    sim_duration_s: float
    missing_ticks: list[int]
    viewing_cone: dict[str, float]
    monitoring: MonitoringScore  # from /coordinator/visits
    monitoring_recomputed: MonitoringScore  # from poses + in_viewing_cone, under the run's visit rule
    visits: VisitComparison
    safety: SafetyScore
    mpc: list[MpcScore] = field(default_factory=list)  # per tracker, then all together
    trackers_lost: list[TrackerOutage] | None = None  # None: the bag has no /world/live_trackers
    visit_rule: str = DEFAULT_VISIT_RULE
    monitoring_by_rule: dict[str, MonitoringScore] = field(default_factory=dict)  # recomputed, per rule

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def score_run(run: RunData) -> RunScore:
    topic = {(v.tick, v.tracker, v.target) for v in run.visits_topic}
    in_cone = recomputed_visits(run)
    rule = visit_rule_of(run.config)
    by_rule = {r: events_under_rule(in_cone, run.assignment, r) for r in VISIT_RULES}
    recomputed = by_rule[rule]
    first, last = run.first_tick, run.last_tick
    per_tracker = [mpc_score(s, i) for i, s in enumerate(run.mpc_stats)]
    r_max, half = viewing_cone(run.config)
    seed = run.config.get("seed")
    return RunScore(
        bag=str(run.bag.bag_dir),
        method=run.method,
        seed=int(seed) if seed is not None else None,
        map=str(run.config.get("map", run.obstacle_map.name)),
        num_trackers=run.num_trackers,
        num_targets=run.num_targets,
        first_tick=first,
        last_tick=last,
        sim_duration_s=(last - first) * run.dt_s,
        missing_ticks=run.missing_ticks,
        viewing_cone={"r_max_m": r_max, "half_angle_deg": math.degrees(half)},
        monitoring=monitoring_score(visited_ticks_by_target(topic, run.num_targets), first, last, run.dt_s),
        monitoring_recomputed=monitoring_score(
            visited_ticks_by_target(recomputed, run.num_targets), first, last, run.dt_s
        ),
        visits=compare_visits(topic, recomputed),
        safety=safety_score(run),
        mpc=[*per_tracker, combine_mpc(per_tracker, run.mpc_stats)],
        trackers_lost=(None if run.live_trackers is None
                       else tracker_outages(run.live_trackers, run.num_trackers, run.cmd_ticks, run.dt_s)),
        visit_rule=rule,
        monitoring_by_rule={r: monitoring_score(visited_ticks_by_target(ev, run.num_targets), first, last, run.dt_s)
                            for r, ev in by_rule.items()},
    )


# ---------------------------------------------------------------- several runs


SUMMARY_METRICS = ("age_mean_s", "age_max_s", "gap_mean_s", "gap_max_s")


def method_summary(scores: Sequence[RunScore]) -> dict[str, dict[str, Any]]:
    """Per map and method ("map/method"): run count and mean / std / min / max over runs of each
    run-level metric (maps are never pooled: their ages differ by map, not by method)."""
    groups: dict[tuple[str, str], list[RunScore]] = {}
    for s in scores:
        groups.setdefault((s.map, s.method), []).append(s)
    out: dict[str, dict[str, Any]] = {}
    for (map_name, method), runs in sorted(groups.items()):
        entry: dict[str, Any] = {"map": map_name, "method": method, "runs": len(runs), "seeds": [r.seed for r in runs]}
        for name in SUMMARY_METRICS:
            values = np.array([getattr(r.monitoring, name) for r in runs])
            entry[name] = {
                "mean": float(values.mean()),
                "std": float(values.std(ddof=1)) if values.size > 1 else 0.0,
                "min": float(values.min()),
                "max": float(values.max()),
            }
        entry["samples_inside_obstacles"] = sum(r.safety.samples_inside_obstacles for r in runs)
        entry["min_clearance_m"] = min(r.safety.min_clearance_m for r in runs)
        out[f"{map_name}/{method}"] = entry
    return out
