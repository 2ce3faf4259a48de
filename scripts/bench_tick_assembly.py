"""CPU of the coordinator's tick assembly (coordinator.lockstep, no ROS) per tick: the world's live set,
both target arrays and N odometry messages in random order, with a core that does nothing, so only the
bookkeeping the node runs on every message is timed (docs/benchmarks.md §5).

    python scripts/bench_tick_assembly.py [--trackers 100] [--targets 200] [--ticks 300]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from coordinator.core import TrackerFix
from coordinator.lockstep import TickAssembly


class _IdleCore:
    def step(self, tick: int, fixes: list[TrackerFix | None], target_xy: np.ndarray, eta_angles: np.ndarray) -> None:
        return None


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trackers", type=int, default=100)
    parser.add_argument("--targets", type=int, default=200)
    parser.add_argument("--ticks", type=int, default=300)
    args = parser.parse_args()
    n = args.trackers
    assembly = TickAssembly(_IdleCore(), n, 4, 10.0, lambda result, fixes: None, clock=lambda: 0.0)  # type: ignore[arg-type]
    xy, eta, rng = np.zeros((args.targets, 2)), np.zeros(args.targets), np.random.default_rng(0)
    start = time.process_time()
    for k in range(args.ticks):
        assembly.on_live(k, list(range(n)))
        assembly.on_poses(k, xy)
        assembly.on_viewpoints(k, eta)
        for i in rng.permutation(n):
            assembly.on_odom(int(i), k, np.zeros(2))
        if assembly.last_tick != k:
            raise SystemExit(f"tick {k} was not processed")
    per_tick = 1e3 * (time.process_time() - start) / args.ticks
    print(f"tick assembly: {per_tick:.2f} ms CPU per tick at {n} trackers / {args.targets} targets ({args.ticks} ticks)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
