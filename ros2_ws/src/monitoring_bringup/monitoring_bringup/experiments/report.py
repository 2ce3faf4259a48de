"""DIR/report.md from a matrix's records: per map and method estimates with 95 % bootstrap CIs,
paired differences by seed (Wilcoxon), the paper's Fig. 5/6 as box plots of per-run values,
and the paper's claims checked one by one."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ellipsoid_map.errors import ConfigError

from ..launch.run_params import METHODS
from . import store
from .claims import ALPHA, MIN_PAIRS, Claim, paper_claims
from .stats import BOOT_RESAMPLES, BOOT_SEED, Estimate, bootstrap_ci, paired_difference

METRIC_LABELS = {"age_mean_s": "per-run mean age [s]", "age_max_s": "per-run max age [s]"}
FIGURES = {"age_mean_s": "fig5_mean_age.png", "age_max_s": "fig6_max_age.png"}


def collect_values(records: Sequence[dict[str, Any]]) -> dict[str, dict[str, dict[str, dict[int, float]]]]:
    """map -> method -> metric -> seed -> value, from the records with status ok."""
    out: dict[str, dict[str, dict[str, dict[int, float]]]] = {}
    for rec in records:
        if rec.get("status") != "ok":
            continue
        spec, metrics = rec["spec"], rec["metrics"]
        by_metric = out.setdefault(spec["map_label"], {}).setdefault(spec["method"], {})
        for metric in METRIC_LABELS:
            if metrics.get(metric) is not None:
                by_metric.setdefault(metric, {})[int(spec["seed"])] = float(metrics[metric])
    return out


def _ordered_methods(methods: Sequence[str]) -> list[str]:
    return [m for m in METHODS if m in methods] + sorted(m for m in methods if m not in METHODS)


def _ci(e: Estimate | None) -> str:
    if e is None:
        return "-"
    return f"{e.value:.2f}" + ("" if e.lo is None else f" [{e.lo:.2f}, {e.hi:.2f}]")


def _p(p: float | None) -> str:
    return "-" if p is None else (f"{p:.2g}" if p < 0.001 else f"{p:.3f}")


def estimates_table(values: dict, map_name: str) -> list[str]:
    lines = ["| method | runs | " + " | ".join(f"{k} {label}" for label in METRIC_LABELS.values()
                                               for k in ("median", "mean")) + " |",
             "|---|---|" + "---|" * (2 * len(METRIC_LABELS))]
    for method in _ordered_methods(list(values[map_name])):
        cells = []
        n = 0
        for metric in METRIC_LABELS:
            x = np.array(list(values[map_name][method].get(metric, {}).values()))
            n = max(n, x.size)
            cells += [_ci(bootstrap_ci(x, np.median)), _ci(bootstrap_ci(x, np.mean))] if x.size else ["-", "-"]
        lines.append(f"| {method} | {n} | " + " | ".join(cells) + " |")
    return lines


def paired_table(values: dict, map_name: str) -> list[str]:
    lines = ["| metric | A | B | pairs | median A - B [95 % CI] | mean A - B | A lower / B lower | Wilcoxon p |",
             "|---|---|---|---|---|---|---|---|"]
    methods = _ordered_methods(list(values[map_name]))
    for metric in METRIC_LABELS:
        for a, b in itertools.combinations(methods, 2):
            d = paired_difference(values[map_name][a].get(metric, {}), values[map_name][b].get(metric, {}))
            if d.n == 0:
                continue
            lines.append(f"| {metric} | {a} | {b} | {d.n} | {_ci(d.median_ci)} | {d.mean:.2f} | "
                         f"{d.a_lower} / {d.b_lower} | {_p(d.p_value)} |")
    return lines


def rules_table(records: Sequence[dict[str, Any]]) -> list[str]:
    """Median over runs of the per-run mean / max age, rescored under each visit rule (from the bags)."""
    cells: dict[tuple[str, str], dict[str, dict[str, list[float]]]] = {}
    for rec in records:
        by_rule = rec.get("metrics", {}).get("by_rule") if rec.get("status") == "ok" else None
        for rule, m in (by_rule or {}).items():
            entry = cells.setdefault((rec["spec"]["map_label"], rec["spec"]["method"]), {}).setdefault(rule, {})
            for metric in METRIC_LABELS:
                if m.get(metric) is not None:
                    entry.setdefault(metric, []).append(float(m[metric]))
    if not cells:
        return []
    rules = sorted({r for v in cells.values() for r in v})
    lines = ["## Rescored under each visit rule", "",
             "Median over runs of the per-run mean age / max age [s] when the recorded viewing-cone entries "
             "are counted under each rule (the runs themselves used the rule in the settings above).", "",
             "| map | method | " + " | ".join(rules) + " |", "|---|---|" + "---|" * len(rules)]
    order = {m: k for k, m in enumerate(METHODS)}
    for map_name, method in sorted(cells, key=lambda k: (k[0], order.get(k[1], len(order)), k[1])):
        row = []
        for rule in rules:
            m = cells[(map_name, method)].get(rule, {})
            row.append(" / ".join(f"{np.median(m[k]):.2f}" if m.get(k) else "-" for k in METRIC_LABELS))
        lines.append(f"| {map_name} | {method} | " + " | ".join(row) + " |")
    return lines + [""]


def claims_section(claims: list[Claim]) -> list[str]:
    lines = []
    for k, claim in enumerate(claims, 1):
        lines += [f"### Claim {k}: {claim.text}", "", f"**{claim.verdict}**", "",
                  "| map | metric | claimed lower | than | pairs | median difference [95 % CI] | Wilcoxon p | verdict |",
                  "|---|---|---|---|---|---|---|---|"]
        for c in claim.comparisons:
            d = c.diff
            diff = "-" if d is None or d.n == 0 else _ci(d.median_ci)
            lines.append(f"| {c.map} | {c.metric} | {c.better} | {c.worse} | {0 if d is None else d.n} | {diff} | "
                         f"{_p(None if d is None else d.p_value)} | {c.verdict} |")
        lines.append("")
    return lines


def boxplot_figure(values: dict, metric: str, path: Path) -> Path:
    """One panel per map, one box per method, each box over per-run values (one per seed)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    maps = sorted(values)
    fig = Figure(figsize=(4.2 * max(1, len(maps)), 4.2))
    FigureCanvasAgg(fig)
    for k, map_name in enumerate(maps):
        ax = fig.add_subplot(1, len(maps), k + 1)
        methods = _ordered_methods(list(values[map_name]))
        data = [list(values[map_name][m].get(metric, {}).values()) for m in methods]
        ax.boxplot(data, tick_labels=[f"{m}\n(n={len(v)})" for m, v in zip(methods, data)])
        for k_box, v in enumerate(data, 1):  # the runs themselves, spread sideways (deterministic)
            ax.plot(k_box + np.linspace(-0.12, 0.12, len(v)) if len(v) > 1 else [k_box] * len(v), v, ".",
                    color="0.35", markersize=3)
        ax.set_title(map_name)
        ax.set_ylabel(METRIC_LABELS[metric])
        ax.tick_params(axis="x", labelsize=6, rotation=20)
    fig.suptitle(f"{'Fig. 5' if metric == 'age_mean_s' else 'Fig. 6'}: {METRIC_LABELS[metric]}, one value per run",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    return path


def write_report(out_dir: Path) -> Path:
    """Write OUT/report.md and the figures beside it; return the report's path."""
    out_dir = Path(out_dir)
    records = store.load_results(out_dir)
    values = collect_values(records)
    if not values:
        raise ConfigError(f"{out_dir}: no finished runs in {store.RESULTS}/")
    manifest = store.read_manifest(out_dir) or {}
    params = manifest.get("parameters", {})
    failed = [r for r in records if r.get("status") != "ok"]
    sessions = manifest.get("sessions", [])
    commits = sorted({f"{s.get('commit')}{' (dirty)' if s.get('dirty') else ''}" for s in sessions})
    hosts = sorted({r.get("host", "?") for r in records})
    lines = [
        "# Experiment report", "",
        f"Source: `{out_dir}` ({len(records)} runs: {len(records) - len(failed)} ok, {len(failed)} failed); "
        f"commit(s) {', '.join(commits) or 'unknown'}; machines {', '.join(hosts)}.",
        f"Settings: duration {params.get('duration_s', '?')} s, {params.get('trackers', '?')} trackers, "
        f"{params.get('targets', '?')} targets, seeds {_seed_text(params.get('seeds'))}, visit rule "
        f"{params.get('visit_rule', '?')}, fixed tracker starts {params.get('fixed_tracker_starts', '?')}.", "",
        "Values are per run: the run's mean age (time since last visit, over all targets and ticks) and its "
        "max age (the paper's Fig. 5/6 plot the mean and max time between visits; per run the max age is "
        "within one tick of the max gap; the mean age is time-weighted: sum of g^2 / (2 * run length) "
        "over the gaps g). Intervals: 95 % percentile bootstrap "
        f"({BOOT_RESAMPLES} resamples, seed {BOOT_SEED}) of the median or mean over runs. Paired differences "
        "use the seeds both methods ran (A - B; negative = A lower = better), two-sided Wilcoxon "
        f"signed-rank test. A comparison holds at p < {ALPHA} with the claimed sign, does not hold at "
        f"p < {ALPHA} with the opposite sign, else is inconclusive (always with fewer than {MIN_PAIRS} pairs).", "",
    ]
    for map_name in sorted(values):
        lines += [f"## {map_name}", "", *estimates_table(values, map_name), "",
                  "Paired differences by seed:", "", *paired_table(values, map_name), ""]
    lines += ["## Figures (the paper's Fig. 5 and Fig. 6, per-run values)", ""]
    for metric, name in FIGURES.items():
        boxplot_figure(values, metric, out_dir / name)
        lines += [f"![{METRIC_LABELS[metric]}]({name})", ""]
    lines += rules_table(records)
    lines += ["## The paper's claims (Sec. V-D)", "", *claims_section(paper_claims(values))]
    if failed:
        lines += ["## Failed runs", ""] + [f"- {r['id']}: {r.get('reason')} (log `{r.get('log')}`)" for r in failed]
        lines.append("")
    path = out_dir / "report.md"
    path.write_text("\n".join(lines))
    return path


def _seed_text(seeds: Any) -> str:
    if not seeds:
        return "?"
    seeds = sorted(seeds)
    return f"{seeds[0]}-{seeds[-1]} ({len(seeds)})" if seeds == list(range(seeds[0], seeds[-1] + 1)) else str(seeds)
