#!/usr/bin/env python3
"""Run the whole system (map, world, coordinator, trackers, recorder), record it, score it.

  python scripts/run_mission.py --map jagged --method dynamic-ellipsoid --trackers 4 --targets 15 \\
      --duration 625 --seed 1 --out runs/demo [--realtime] [--params FILE] [--trackers-per-process K] \\
      [--separate-world-coordinator]

OUT gets params.yaml, logs/<node>.log, bag/ (rosbag2 MCAP), score/ (score.json, score.txt, figures,
animation.gif).  Ctrl-C stops every node and leaves a closed bag.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from coordinator.visits import DEFAULT_VISIT_RULE, VISIT_RULES
from ellipsoid_map.cli import cli_main
from monitoring_bringup.launch.launcher import MissionConfig, MissionResult, run_mission
from monitoring_bringup.launch.run_params import (
    AUTO_TRACKERS_PER_PROCESS,
    METHODS,
    RunSettings,
)


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--map", required=True, help="jagged | spiral | depot | a 2D map file")
    parser.add_argument("--method", default="dynamic-ellipsoid", choices=METHODS)
    parser.add_argument("--trackers", type=int, default=4)
    parser.add_argument("--targets", type=int, default=15)
    parser.add_argument("--duration", type=float, default=625.0, help="simulated seconds")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", required=True, type=Path, help="run directory (created)")
    parser.add_argument("--realtime", action="store_true", help="advance at wall rate instead of lockstep")
    parser.add_argument("--visit-rule", default=DEFAULT_VISIT_RULE, choices=VISIT_RULES,
                        help="which viewing-cone entries count as visits (docs/coordinator.md)")
    parser.add_argument("--fixed-tracker-starts", action="store_true",
                        help="the same tracker starts for every seed (targets still vary with the seed)")
    parser.add_argument("--params", type=Path, default=None, help="ROS params YAML merged over the defaults")
    parser.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: a free one)")
    parser.add_argument("--no-score", action="store_true", help="do not score the run at the end")
    parser.add_argument("--no-animation", action="store_true", help="score without animation.gif")
    parser.add_argument("--overwrite", action="store_true", help="replace a previous run in --out")
    parser.add_argument("--strict", action="store_true", help="reject messy map polygons instead of repairing them")
    parser.add_argument("--tolerate-lost", action="store_true",
                        help="exit 0 even if a tracker was lost (crashed or hung); the summary still names it")
    parser.add_argument("--allow-unknown-params", action="store_true",
                        help="warn about unknown --params keys instead of refusing the run")
    parser.add_argument("--trackers-per-process", type=int, default=None, metavar="K",
                        help="K tracker nodes per process on one executor (default: one process per "
                             f"core, at most {AUTO_TRACKERS_PER_PROCESS} trackers each; K = 1 gives every "
                             "tracker its own process); bags are the same for any K")
    parser.add_argument("--separate-world-coordinator", action="store_true",
                        help="the map node, the coordinator and the world each in its own process (default: "
                             "the three in one process, one executor); bags are the same either way")
    return parser.parse_args(argv)


@cli_main
def main(argv: list[str] | None = None) -> int:
    a = parse_args(argv)
    settings = RunSettings(map_file=a.map, method=a.method, num_trackers=a.trackers, num_targets=a.targets,
                           duration_s=a.duration, seed=a.seed, realtime=a.realtime, strict=a.strict,
                           visit_rule=a.visit_rule, fixed_tracker_starts=a.fixed_tracker_starts)
    cfg = MissionConfig(settings=settings, out_dir=a.out, params_file=a.params, domain_id=a.domain_id,
                        score=not a.no_score, animation=not a.no_animation, overwrite=a.overwrite,
                        tolerate_lost=a.tolerate_lost, allow_unknown_params=a.allow_unknown_params,
                        trackers_per_process=a.trackers_per_process,
                        separate_world_coordinator=a.separate_world_coordinator)
    result = run_mission(cfg)
    try:
        _print_summary(result)
    except OSError:  # the terminal is gone (SIGHUP): nobody to tell, and exit at once with the run's code
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115
    return result.exit_code


def _print_summary(result: MissionResult) -> None:
    print(f"bag:      {result.bag_dir}")
    out = result.score_outputs
    if out is not None:
        print(out.table, end="")
        print(f"score:    {out.json_path}  (table {out.table_path})")
        for f in out.figures:
            print(f"picture:  {f}")
    elif result.interrupted:
        print(f"score it: python scripts/score_run.py {result.out_dir}")
    print(f"logs:     {result.out_dir / 'logs'}")
    if result.crashed:
        print(f"crashed:  {', '.join(result.crashed)}")
    for line in result.lost:
        print(f"lost:     {line}")


if __name__ == "__main__":
    sys.exit(main())
