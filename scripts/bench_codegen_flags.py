#!/usr/bin/env python3
"""MPC solve CPU time with the compiled solver built portably (-O2) vs for this CPU (-march=native).

  python scripts/bench_codegen_flags.py [--map jagged] [--runs 8] [--seed 1] [--max-ticks 400]

The same closed-loop runs (tracker_mpc.closed_loop, start/goal pairs from the seed) with the
default FATROP controller (the whole solver compiled, tracker_mpc.codegen.compiled_fatrop_solver), once
per flag set, in one process; prints CPU ms per solve and the ratio.  Both libraries are compiled on
first use and cached (the cache key includes the flags).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from ellipsoid_map.cli import cli_main
from ellipsoid_map.free_space import build_free_space
from ellipsoid_map.map_loading import load_map
from tracker_mpc import codegen
from tracker_mpc.closed_loop import run_closed_loop, start_goal_pairs, static_target
from tracker_mpc.controller import ControllerConfig, TrackerController
from tracker_mpc.nlp import MpcConfig

VARIANTS = {"portable -O2": codegen.PORTABLE_FLAGS, "-O2 -march=native (default)": codegen.COMPILER_FLAGS}


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--map", default="jagged")
    parser.add_argument("--runs", type=int, default=8)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--max-ticks", type=int, default=400)
    args = parser.parse_args(argv)
    fs = build_free_space(load_map(args.map))
    pairs = start_goal_pairs(fs, args.seed, args.runs)
    default_flags = codegen.COMPILER_FLAGS
    results: dict[str, tuple[float, float, float]] = {}
    for name, flags in VARIANTS.items():
        codegen.COMPILER_FLAGS = flags  # what MpcNlp compiles with (a benchmark-only switch)
        try:
            ctl = TrackerController(ControllerConfig(mpc=MpcConfig()), fs.planner)
        finally:
            codegen.COMPILER_FLAGS = default_flags
        cpu: list[float] = []
        iters: list[int] = []
        started = time.monotonic()
        for i, (start, goal, heading, eta) in enumerate(pairs):
            ctl.reset()
            log = run_closed_loop(ctl, np.array([start[0], start[1], heading, 0.0, 0.0]), static_target(goal, eta),
                                  args.max_ticks, stop_on_visit=True)
            cpu += list(log.cpu_times_s() * 1e3)
            iters += list(log.iterations())
            print(f"[bench] {name}: run {i + 1}/{len(pairs)}, {time.monotonic() - started:.0f} s",
                  file=sys.stderr, flush=True)
        results[name] = (float(np.mean(cpu)), float(np.median(cpu)), float(np.mean(iters)))
    print(f"# MPC CPU per solve by compiler flags: {args.map}, {args.runs} closed-loop runs, seed {args.seed}")
    print(f"command: python scripts/bench_codegen_flags.py --map {args.map} --runs {args.runs} --seed {args.seed}")
    print(f"{'flags':<30}{'mean ms':>9}{'median ms':>11}{'iterations':>12}")
    for name, (mean, median, it) in results.items():
        print(f"{name:<30}{mean:>9.3f}{median:>11.3f}{it:>12.1f}")
    (base, _, _), (native, _, _) = results.values()
    print(f"native / portable mean CPU per solve: {native / base:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
