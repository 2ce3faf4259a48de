#!/usr/bin/env python3
"""The coordinator's per-tick work without ROS: `CoordinatorCore.step` at growing scale.

  python scripts/bench_coordinator.py [--map PATH] [--ticks 60] [--sizes 4/15,16/32,64/128,100/200]
                                      [--methods dynamic-ellipsoid,...] [--seed 0]

Warehouse map by default (../shared/maps/warehouse.yaml, the §4 scale benchmark's map).  Trackers
and targets start at random free points (seeded) and move every tick (trackers up to 0.4 m,
targets 0.04 m, a step into an obstacle is not taken), so anchors and owners change as in a run.
Prints the median, p95 and max wall time of one step per size and method, and a digest of every
result (owners, assignments, visits): two trees that compute the same thing print the same
digests (run it with PYTHONPATH pointing at another tree's coordinator package to compare).
Bar (issue 14 §4): a tick under 10 ms at 100 trackers and 200 targets.
"""

from __future__ import annotations

import argparse
import hashlib
import pickle
import sys
import time
from pathlib import Path

import numpy as np
from bench_support import SHARED_MAPS

from coordinator.assignment import METHODS, Method
from coordinator.core import CoordinatorConfig, CoordinatorCore, TrackerFix
from ellipsoid_map.cli import cli_main
from ellipsoid_map.errors import ConfigError
from ellipsoid_map.free_space import build_free_space
from ellipsoid_map.map_loading import load_map

DEFAULT_MAP = SHARED_MAPS / "warehouse.yaml"
CACHE = Path.home() / ".cache" / "ellipsoid_graphs" / "bench_coordinator"
BAR_MS = 10.0
BAR_SIZE = (100, 200)


def free_space_of(map_path: str):
    """(obstacle map, free space) of a map, decomposed once and kept in CACHE by the file's hash."""
    path = Path(map_path)
    digest = hashlib.sha256(path.read_bytes() if path.is_file() else map_path.encode()).hexdigest()[:16]
    cached = CACHE / f"{path.stem}-{digest}.pkl"
    if cached.is_file():
        with cached.open("rb") as f:
            return pickle.load(f)
    obstacle_map = load_map(map_path)
    free = build_free_space(obstacle_map)
    CACHE.mkdir(parents=True, exist_ok=True)
    tmp = cached.with_suffix(".tmp")
    with tmp.open("wb") as f:
        pickle.dump((obstacle_map, free), f)
    tmp.replace(cached)
    return obstacle_map, free


def parse_sizes(text: str) -> list[tuple[int, int]]:
    sizes = []
    for item in text.split(","):
        try:
            n, m = (int(v) for v in item.split("/"))
        except ValueError:
            raise ConfigError(f"--sizes: {item!r} is not TRACKERS/TARGETS") from None
        if n < 1 or m < 0:
            raise ConfigError(f"--sizes: {item!r} needs at least 1 tracker and no negative targets")
        sizes.append((n, m))
    return sizes


def _walk(obstacle_map, rng: np.random.Generator, xy: np.ndarray, step_m: float) -> np.ndarray:
    nxt = xy + rng.uniform(-step_m, step_m, size=xy.shape)
    ok = obstacle_map.is_free(nxt)
    return np.where(ok[:, None], nxt, xy)


def run_case(obstacle_map, free, method: str, n: int, m: int, ticks: int, seed: int) -> tuple[list[float], str]:
    """Step times (s) and the digest of every result of one case."""
    rng = np.random.default_rng(seed)
    cfg = CoordinatorConfig(method=Method.parse(method), seed=seed, num_trackers=n, num_targets=m, dt_s=0.125)
    core = CoordinatorCore(cfg, free.graph, free.planner)
    trackers = obstacle_map.sample_free(rng, n, 0.3)
    targets = obstacle_map.sample_free(rng, m, 0.3)
    eta = rng.uniform(-np.pi, np.pi, m)
    digest = hashlib.sha256()
    times = []
    for k in range(ticks):
        fixes: list[TrackerFix | None] = [TrackerFix(k, trackers[i].copy()) for i in range(n)]
        t0 = time.perf_counter()
        result = core.step(k, fixes, targets, eta)
        times.append(time.perf_counter() - t0)
        digest.update(np.asarray(result.owner_of_target, dtype=np.int64).tobytes())
        digest.update(repr((result.assignments, result.visits)).encode())
        trackers = _walk(obstacle_map, rng, trackers, 0.4)
        targets = _walk(obstacle_map, rng, targets, 0.04)
        eta = eta + rng.uniform(-0.05, 0.05, m)
    return times, digest.hexdigest()[:16]


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--map", default=str(DEFAULT_MAP))
    parser.add_argument("--ticks", type=int, default=60)
    parser.add_argument("--sizes", default="4/15,16/32,64/128,100/200")
    parser.add_argument("--methods", default=",".join(METHODS))
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.ticks < 2:
        raise ConfigError(f"--ticks: {args.ticks} must be at least 2")
    sizes = parse_sizes(args.sizes)
    methods = [Method.parse(name).value for name in args.methods.split(",")]
    obstacle_map, free = free_space_of(args.map)
    print(f"# coordinator tick: map {obstacle_map.name} ({len(free.graph.ellipsoids)} ellipsoids), "
          f"{args.ticks} ticks per case, seed {args.seed}")
    print(f"{'trackers/targets':<17}{'method':<19}{'median ms':>10}{'p95 ms':>8}{'max ms':>8}  digest")
    worst_at_bar = None
    for n, m in sizes:
        for method in methods:
            times, digest = run_case(obstacle_map, free, method, n, m, args.ticks, args.seed)
            ms = 1e3 * np.asarray(times[1:])  # the first tick includes one-off warm-up
            median, p95 = float(np.median(ms)), float(np.percentile(ms, 95))
            print(f"{f'{n}/{m}':<17}{method:<19}{median:>10.2f}{p95:>8.2f}{ms.max():>8.2f}  {digest}")
            if (n, m) == BAR_SIZE:
                worst_at_bar = max(worst_at_bar or 0.0, median)
    if worst_at_bar is not None:
        verdict = "PASS" if worst_at_bar < BAR_MS else "FAIL"
        print(f"bar: median tick < {BAR_MS:g} ms at {BAR_SIZE[0]}/{BAR_SIZE[1]} for every method: "
              f"worst {worst_at_bar:.2f} ms ({verdict})")
        return 0 if verdict == "PASS" else 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
