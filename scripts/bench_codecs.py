#!/usr/bin/env python3
"""CPU per call of the world's and the coordinator's lockstep message codecs (no ROS).

  python scripts/bench_codecs.py [--calls 5000] [--repeat 5]

Times each encoder and decoder the world, the coordinator and the trackers call every tick with
inputs of the 4-tracker, 15-target run (timeit, best of --repeat x --calls, one core) and prints
microseconds per call.  The script uses only the codecs' public functions, so the same file run with
another tree's interpreter measures that tree (docs/benchmarks.md §3).  Run it under the heavy lock.
"""

from __future__ import annotations

import argparse
import sys
import timeit

import numpy as np

from ellipsoid_map.cli import cli_main


def cases() -> dict[str, object]:
    from monitoring_common.codec import coordinator_msgs as cm
    from monitoring_common.codec import sim_time
    from monitoring_common.codec import world_msgs as wm

    rng = np.random.default_rng(0)
    state, pos, yaw, eta = rng.normal(size=5), rng.normal(size=(15, 2)), rng.normal(size=15), rng.normal(size=15)
    odom = wm.encode_odom_cdr(2, 1234, state)
    cmd = wm.encode_cmd_cdr(1234, np.array([0.3, -0.2]))
    poses = wm.encode_target_poses_cdr(1234, pos, yaw)
    live = wm.encode_live_trackers_cdr(1234, [0, 1, 2, 3])
    rows = [[1, 5, 7, 9], [2, 3], [0, 4, 6, 8, 10, 11], [12, 13, 14]]
    return {
        "encode_odom_cdr": lambda: wm.encode_odom_cdr(2, 1234, state),
        "encode_target_poses_cdr": lambda: wm.encode_target_poses_cdr(1234, pos, yaw),
        "encode_viewpoints_cdr": lambda: wm.encode_viewpoints_cdr(1234, pos, eta, 1.5),
        "encode_live_trackers_cdr": lambda: wm.encode_live_trackers_cdr(1234, [0, 1, 2, 3]),
        "clock_cdr_of_tick": lambda: sim_time.clock_cdr_of_tick(1234),
        "encode_cmd_cdr": lambda: wm.encode_cmd_cdr(1234, np.array([0.3, -0.2])),
        "decode_cmd_cdr": lambda: wm.decode_cmd_cdr(cmd),
        "decode_odom_cdr": lambda: wm.decode_odom_cdr(odom),
        "decode_pose_array_cdr": lambda: wm.decode_pose_array_cdr(poses),
        "decode_live_trackers_cdr": lambda: wm.decode_live_trackers_cdr(live),
        "encode_assignments_cdr": lambda: cm.encode_assignments_cdr(1234, rows),
        "encode_assignment_cdr": lambda: cm.encode_assignment_cdr(1234, rows[0]),
        "encode_visits_cdr": lambda: cm.encode_visits_cdr(1234, [(0, 1), (2, 3)]),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000, help="calls per timing (default 5000)")
    parser.add_argument("--repeat", type=int, default=5, help="timings, the best is printed (default 5)")
    args = parser.parse_args(argv)
    if args.calls < 1 or args.repeat < 1:
        print("error: --calls and --repeat must be at least 1", file=sys.stderr)
        return 2
    for name, call in cases().items():
        best = min(timeit.repeat(call, number=args.calls, repeat=args.repeat)) / args.calls  # type: ignore[arg-type]
        print(f"{name:28s} {best * 1e6:7.2f} us")
    return 0


if __name__ == "__main__":
    sys.exit(cli_main(main)())
