"""A RunScore (and a method summary) as JSON files and readable tables."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .scoring import SUMMARY_METRICS, RunScore


def _f(value: float | None, unit: str = "", digits: int = 2) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}{unit}"


def _json_default(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON serializable: {type(value).__name__}")


def _ms(seconds: float | None) -> float | None:
    return None if seconds is None else 1e3 * seconds


def _finite(obj: Any) -> Any:
    """inf/nan -> None (JSON has neither)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def write_json(path: Path, data: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_finite(data), indent=2, default=_json_default) + "\n")
    return path


def run_table(score: RunScore) -> str:
    m, r, s, v = score.monitoring, score.monitoring_recomputed, score.safety, score.visits
    lines = [
        f"run {score.bag}",
        f"  method {score.method}, seed {score.seed}, map {score.map}, {score.num_trackers} trackers, "
        f"{score.num_targets} targets, {score.sim_duration_s:.2f} s simulated (ticks {score.first_tick}.."
        f"{score.last_tick}{', MISSING ' + str(len(score.missing_ticks)) if score.missing_ticks else ''})",
        *lost_lines(score),
        "",
        "monitoring (s of sim time; visits from /coordinator/visits)",
        f"  {'':12}{'age mean':>10}{'age max':>10}{'gap mean':>10}{'gap max':>10}{'visits':>8}{'never':>7}",
        f"  {'topic':12}{_f(m.age_mean_s):>10}{_f(m.age_max_s):>10}{_f(m.gap_mean_s):>10}{_f(m.gap_max_s):>10}"
        f"{m.visit_episodes:>8}{m.targets_never_visited:>7}",
        f"  {'recomputed':12}{_f(r.age_mean_s):>10}{_f(r.age_max_s):>10}{_f(r.gap_mean_s):>10}{_f(r.gap_max_s):>10}"
        f"{r.visit_episodes:>8}{r.targets_never_visited:>7}",
        "  rescored by visit rule (recomputed; run's rule " + score.visit_rule + "): " + ", ".join(
            f"{rule} age mean {_f(ms.age_mean_s)} max {_f(ms.age_max_s)}" for rule, ms in score.monitoring_by_rule.items()),
        f"  visit events: {v.topic_events} on the topic, {v.recomputed_events} recomputed from poses "
        f"(cone r {score.viewing_cone['r_max_m']:g} m, half angle {score.viewing_cone['half_angle_deg']:g} deg), "
        f"{v.matching} in both",
        "",
        f"  {'target':>6}{'visits':>8}{'first [s]':>11}{'age mean':>10}{'age max':>10}{'gap mean':>10}{'gap max':>10}",
    ]
    for t in m.per_target:
        lines.append(
            f"  {t.target:>6}{t.visit_episodes:>8}{_f(t.first_visit_s):>11}{_f(t.age_mean_s):>10}"
            f"{_f(t.age_max_s):>10}{_f(t.gap_mean_s):>10}{_f(t.gap_max_s):>10}"
        )
    lines += [
        "",
        f"safety ({s.tracker_samples} tracker samples)",
        f"  outside the ellipsoid union {s.samples_outside_ellipsoids}, inside obstacles "
        f"{s.samples_inside_obstacles}, outside bounds {s.samples_outside_bounds}, min clearance "
        f"{_f(s.min_clearance_m, ' m', 3)}",
        f"  per tracker min clearance: {', '.join(_f(c, ' m', 3) for c in s.min_clearance_per_tracker_m)}",
        f"  target samples inside obstacles {s.target_samples_inside_obstacles} (targets may cut corners)",
        "",
        "MPC solves",
        f"  {'tracker':>8}{'solves':>8}{'mean ms':>9}{'median':>8}{'p95':>8}{'max':>8}{'iters':>7}"
        f"{'fallbacks':>11}  status",
    ]
    for q in score.mpc:
        name = "all" if q.tracker is None else str(q.tracker)
        status = ", ".join(f"{k} {n}" for k, n in q.status_counts.items()) or "-"
        lines.append(
            f"  {name:>8}{q.solves:>8}{_f(_ms(q.solve_time_mean_s), digits=1):>9}"
            f"{_f(_ms(q.solve_time_median_s), digits=1):>8}{_f(_ms(q.solve_time_p95_s), digits=1):>8}"
            f"{_f(_ms(q.solve_time_max_s), digits=1):>8}{_f(q.iterations_mean, digits=1):>7}"
            f"{q.fallbacks_total:>11}  {status}"
        )
    return "\n".join(lines) + "\n"


def lost_lines(score: RunScore) -> list[str]:
    """The trackers the world lost (held not live), one line each."""
    if score.trackers_lost is None:
        return ["  trackers lost: not recorded (the bag has no /world/live_trackers)"]
    if not score.trackers_lost:
        return ["  trackers lost: none"]
    return [f"  trackers lost: {len(score.trackers_lost)}"] + [f"    {o.describe()}" for o in score.trackers_lost]


def summary_table(summary: dict[str, dict[str, Any]]) -> str:
    head = f"{'map/method':<30}{'runs':>5}" + "".join(f"{name:>30}" for name in SUMMARY_METRICS)
    lines = ["per map and method summary over runs (mean ± std [min, max], s)", head]
    for key, entry in summary.items():
        cells = "".join(
            f"{entry[n]['mean']:>8.2f} ±{entry[n]['std']:>5.2f} [{entry[n]['min']:.2f}, {entry[n]['max']:.2f}]"
            .rjust(30)
            for n in SUMMARY_METRICS
        )
        lines.append(f"{key:<30}{entry['runs']:>5}{cells}")
    return "\n".join(lines) + "\n"


def runs_table(scores: Sequence[RunScore]) -> str:
    lines = [f"{'method':<20}{'seed':>6}{'age mean':>10}{'age max':>10}{'gap mean':>10}{'gap max':>10}"
             f"{'in obst.':>9}  bag"]
    for s in scores:
        m = s.monitoring
        lines.append(
            f"{s.method:<20}{str(s.seed):>6}{_f(m.age_mean_s):>10}{_f(m.age_max_s):>10}{_f(m.gap_mean_s):>10}"
            f"{_f(m.gap_max_s):>10}{s.safety.samples_inside_obstacles:>9}  {s.bag}"
        )
    return "\n".join(lines) + "\n"
