#!/usr/bin/env python3
"""Run the paper's evaluation matrix: every map x method x seed, one full system run each.

  python scripts/run_experiments.py --maps jagged spiral --methods all --seeds 0-50 --duration 625 \\
      --out DIR [--workers N] [--executor local|ray|dask] [--scheduler ADDR] [--work-dir DIR]

Each run is scripts/run_mission.py in its own ROS domain with its own bag and score, in
DIR/runs/<map>/<method>/seedNNN (or under --work-dir on the machine that runs it); its record
goes to DIR/results/<map>/<method>/seedNNN.json and DIR/manifest.json. Rerunning the same
command resumes: finished runs are skipped. A failed run is retried once, then reported with
its log. Then: python scripts/report_experiments.py DIR.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from coordinator.visits import EXPERIMENT_VISIT_RULE, VISIT_RULES
from ellipsoid_map.cli import cli_main
from monitoring_bringup.experiments.executors import EXECUTORS, make_executor
from monitoring_bringup.experiments.matrix import build_matrix, parse_seeds, resolve_maps, resolve_methods
from monitoring_bringup.experiments.runner import DEFAULT_WORKERS, run_matrix
from monitoring_bringup.launch.run_params import read_user_params


@cli_main
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--maps", nargs="+", required=True, help="shipped map names or map files")
    p.add_argument("--methods", nargs="+", default=["all"], help="'all' or method names")
    p.add_argument("--seeds", nargs="+", required=True, help="e.g. 0-50 (inclusive), 3, 0-4,9")
    p.add_argument("--duration", type=float, default=625.0, help="simulated seconds per run")
    p.add_argument("--trackers", type=int, default=4)
    p.add_argument("--targets", type=int, default=15)
    p.add_argument("--visit-rule", default=EXPERIMENT_VISIT_RULE, choices=VISIT_RULES,
                   help=f"which cone entries count as visits (default {EXPERIMENT_VISIT_RULE}: the paper's)")
    p.add_argument("--fixed-tracker-starts", action="store_true",
                   help="the same tracker starts for every seed (default: they vary with the seed)")
    p.add_argument("--params", type=Path, default=None, help="ROS params YAML for every run")
    p.add_argument("--out", type=Path, required=True, help="results directory (created; reused to resume)")
    p.add_argument("--workers", type=int, default=DEFAULT_WORKERS,
                   help=f"parallel runs (default {DEFAULT_WORKERS}: what a 2-core machine sustains, "
                        "docs/benchmarks.md §4)")
    p.add_argument("--executor", default="local", choices=EXECUTORS)
    p.add_argument("--scheduler", default=None, help="Dask scheduler address (default: a local cluster)")
    p.add_argument("--work-dir", type=Path, default=None,
                   help="where runs write bags and logs on the machine running them (default: --out)")
    p.add_argument("--run-timeout", type=float, default=None, help="wall seconds before a run counts as failed")
    a = p.parse_args(argv)
    maps = resolve_maps(a.maps)
    methods = resolve_methods(a.methods)
    seeds = parse_seeds(a.seeds)
    params = None
    if a.params is not None:
        read_user_params(a.params)  # a bad file is reported now, not by every run
        params = str(a.params.resolve())
    specs = build_matrix(maps, methods, seeds, a.duration, num_trackers=a.trackers, num_targets=a.targets,
                         params_file=params, visit_rule=a.visit_rule, fixed_tracker_starts=a.fixed_tracker_starts)
    parameters = {"maps": maps, "methods": methods, "seeds": seeds, "duration_s": a.duration,
                  "trackers": a.trackers, "targets": a.targets, "params": params,
                  "visit_rule": a.visit_rule, "fixed_tracker_starts": a.fixed_tracker_starts, "workers": a.workers,
                  "executor": a.executor, "scheduler": a.scheduler,
                  "work_dir": str(a.work_dir) if a.work_dir else None}
    executor = make_executor(a.executor, a.workers, a.scheduler)
    summary = run_matrix(specs, a.out, executor, workers=a.workers, parameters=parameters,
                         work_root=a.work_dir, argv=sys.argv if argv is None else argv,
                         run_fn=_run_fn(a.run_timeout))
    return summary.exit_code


def _run_fn(timeout_s: float | None):  # noqa: ANN202
    from functools import partial

    from monitoring_bringup.experiments.execute import execute_run

    return execute_run if timeout_s is None else partial(execute_run, timeout_s=timeout_s)


if __name__ == "__main__":
    sys.exit(main())
