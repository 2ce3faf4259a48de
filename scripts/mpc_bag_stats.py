#!/usr/bin/env python3
"""The MPC's solve cost in a recorded run, and the same solves recomputed by this tree's controller.

  python scripts/mpc_bag_stats.py RUN_OR_BAG                      # from the bag's /tracker_<i>/mpc_stats
  python scripts/mpc_bag_stats.py RUN_OR_BAG --replay [--trackers 0 1] [--ticks N]

Without --replay: CPU per published solve (mean, median, p90, p99, sum), iterations, the CPU in
bins of solve time, cost modes and statuses (all trackers).  With --replay: each named tracker's
recorded inputs (odometry, target poses and viewpoints, assignments) go through a fresh
`TrackerLockstep` and `TrackerController` of this tree, tick by tick as the node gets them (state,
then assignment), and every solve attempt is counted, the speculative ones and the failed ones
that a retry or a fallback replaced included.  This is open loop: the states are the recorded
ones, so with the tree that recorded the bag every tick is reproduced (reported as "identical
ticks"), and with a changed controller the plans drift from the states the bag holds after the
first changed decision (docs/benchmarks.md §2 says how the figures there were made).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ellipsoid_map.cli import cli_main
from ellipsoid_map.errors import ConfigError
from monitoring_bringup.analysis.run_data import assignments_of
from monitoring_bringup.bag.reader import Bag, open_bag
from monitoring_common.codec import sim_time
from monitoring_common.codec.map_msgs import decode_free_space
from monitoring_common.codec.tracker_msgs import MpcStats, decode_mpc_stats
from monitoring_common.codec.world_msgs import decode_odom_cdr, decode_pose_array_cdr
from tracker_mpc.controller import ControlResult, TrackerController, Trajectory
from tracker_mpc.lockstep import TrackerLockstep
from tracker_mpc.nlp import NlpParameters, NlpSolution
from tracker_mpc.params import PARAM_DEFAULTS, controller_config
from tracker_mpc.target_tracking import TargetSpeedEstimator

BINS_MS = ((0.0, 2.0), (2.0, 4.0), (4.0, 8.0), (8.0, 16.0), (16.0, float("inf")))


def tracker_count(bag: Bag) -> int:
    return sum(1 for t in bag.topics if t.startswith("/tracker_") and t.endswith("/mpc_stats"))


def recorded_stats(bag: Bag, tracker: int) -> dict[int, MpcStats]:
    return {s.tick: s for s in (decode_mpc_stats(m) for _, m in bag.decoded(f"/tracker_{tracker}/mpc_stats"))}


def distribution(cpu_ms: NDArray[np.float64], iterations: NDArray[np.int64]) -> list[str]:
    """The lines of the solve-cost summary (the figures of docs/benchmarks.md §3)."""
    p = np.percentile
    lines = [f"solves {cpu_ms.size}: CPU per solve mean {cpu_ms.mean():.2f} ms, median {np.median(cpu_ms):.2f}, "
             f"p90 {p(cpu_ms, 90):.2f}, p99 {p(cpu_ms, 99):.1f}, sum {cpu_ms.sum() / 1e3:.1f} s",
             f"iterations mean {iterations.mean():.1f}, median {np.median(iterations):.0f}, "
             f"p90 {p(iterations, 90):.0f}, max {iterations.max()}"]
    for lo, hi in BINS_MS:
        sel = (cpu_ms >= lo) & (cpu_ms < hi)
        lines.append(f"  [{lo:g}, {hi:g}) ms: {int(sel.sum())} solves, {cpu_ms[sel].sum() / 1e3:.1f} CPU-s")
    return lines


@dataclass
class Replay:
    """What one tracker's replay saw."""

    answers: dict[int, ControlResult] = field(default_factory=dict)  # a crashed step (None) is not kept
    attempts: list[tuple[int, float, bool, bool]] = field(default_factory=list)  # iterations, cpu ms, ok, capped


def replay(bag: Bag, tracker: int, ticks: int | None) -> tuple[Replay, TrackerController]:
    """Feed tracker ``tracker``'s recorded inputs through this tree's lockstep and controller."""
    name = f"tracker_{tracker}"
    free_space = decode_free_space(*(bag.decoded(t)[0][1] for t in ("/map/obstacles", "/map/ellipsoids", "/map/graph")))
    controller = TrackerController(controller_config({}, sim_time.DT_S), free_space.planner)
    out = Replay()
    solve = controller._solve

    def counted(prm: NlpParameters, guess: Trajectory, max_iter: int | None = None
                ) -> tuple[NlpSolution | None, str | None]:  # every attempt, the thrown-away ones included
        sol, why = solve(prm, guess) if max_iter is None else solve(prm, guess, max_iter)
        if sol is not None:
            out.attempts.append((sol.iterations, sol.cpu_time_s * 1e3, why is None, max_iter is not None))
        return sol, why

    controller._solve = counted  # type: ignore[method-assign]

    def answer(tick: int, result: ControlResult | None, _state: object) -> None:
        if result is not None:
            out.answers[tick] = result

    speeds = TargetSpeedEstimator(float(PARAM_DEFAULTS["target_speed_mps"]), sim_time.DT_S)
    lockstep = TrackerLockstep(name, controller, speeds, 1.0, answer, logging.getLogger(name))
    inputs: dict[int, list[tuple[int, Callable[[], object]]]] = {}  # tick -> (order, call): the state before the assignment
    for m in bag.require(f"/{name}/odom"):
        tick, state = decode_odom_cdr(m.data)
        inputs.setdefault(tick, []).append((0, partial(lockstep.on_odom, tick, state)))
    for m in bag.require("/targets/poses"):
        tick, positions, headings = decode_pose_array_cdr(m.data)
        inputs.setdefault(tick, []).append((0, partial(lockstep.on_poses, tick, positions, headings)))
    for m in bag.require("/targets/viewpoints"):
        tick, _, etas = decode_pose_array_cdr(m.data)
        inputs.setdefault(tick, []).append((0, partial(lockstep.on_viewpoints, tick, etas)))
    for tick, ids in assignments_of(bag, tracker_count(bag))[tracker].items():  # every tick, old bags too
        inputs.setdefault(tick, []).append((1, partial(lockstep.on_assignment, tick, list(ids))))
    for tick in sorted(inputs):
        if ticks is not None and tick >= ticks:
            break
        for _, call in sorted(inputs[tick], key=lambda e: e[0]):
            call()
    return out, controller


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("bag", type=Path, help="run directory (with bag/), bag directory or .mcap file")
    parser.add_argument("--replay", action="store_true", help="recompute the solves with this tree's controller")
    parser.add_argument("--trackers", type=int, nargs="+", default=None, help="trackers to replay (default: all)")
    parser.add_argument("--ticks", type=int, default=None, help="replay only the first N ticks")
    args = parser.parse_args(argv)
    if args.ticks is not None and args.ticks < 1:
        raise ConfigError(f"--ticks must be >= 1 (got {args.ticks})")
    bag = open_bag(args.bag)
    count = tracker_count(bag)
    if count == 0:
        raise ConfigError(f"{args.bag}: no /tracker_<i>/mpc_stats topic in the bag")
    chosen = list(range(count)) if args.trackers is None else args.trackers
    bad = [i for i in chosen if not 0 <= i < count]
    if bad:
        raise ConfigError(f"--trackers {bad}: the bag has trackers 0..{count - 1}")
    recorded = {i: recorded_stats(bag, i) for i in range(count)}
    rows = [s for i in range(count) for s in recorded[i].values()]
    print(f"recorded ({count} trackers):")
    print("\n".join(distribution(np.array([s.solve_cpu_s * 1e3 for s in rows]), np.array([s.iterations for s in rows]))))
    print(f"  cost modes {dict(Counter(s.cost_mode for s in rows))}, statuses {dict(Counter(s.status for s in rows))}")
    if not args.replay:
        return 0
    for i in chosen:
        out, controller = replay(bag, i, args.ticks)
        res = [r.stats for r in out.answers.values()]
        same = sum(1 for t, r in out.answers.items() if t in recorded[i] and (recorded[i][t].iterations,
                   recorded[i][t].h_t, recorded[i][t].h_e) == (r.stats.iterations, r.stats.h_t, r.stats.h_e))
        att = out.attempts
        failed = [a for a in att if not a[2]]
        capped = [a for a in att if a[3]]
        print(f"replayed tracker_{i} ({len(res)} ticks, {same} identical to the recording):")
        print("\n".join("  " + line for line in distribution(np.array([s.cpu_time_s * 1e3 for s in res]),
                                                              np.array([s.iterations for s in res]))))
        print(f"  solve attempts {len(att)} (speculative and retries included), "
              f"{sum(a[1] for a in att) / 1e3:.1f} CPU-s; failed {len(failed)}, {sum(a[1] for a in failed) / 1e3:.1f} "
              f"CPU-s (iterations median {np.median([a[0] for a in failed]) if failed else 0:.0f}); "
              f"with the hard-start cap {len(capped)} ({sum(not a[2] for a in capped)} failed)")
        print(f"  fallbacks {controller.fallbacks_by_cause}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
