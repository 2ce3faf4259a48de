#!/usr/bin/env python3
"""Throughput of the experiment runner (runs per hour) at 1, 2, 3 parallel runs on this machine.

  python scripts/bench_experiments.py [--workers 1 2 3] [--duration 60] [--rounds 1] [--out FILE.md]

For each parallelism w: w x rounds full runs (jagged, the four methods in turn, distinct seeds)
through the local executor, timed from submission to the last record; runs/hour = runs / wall.
Run it under `flock /tmp/heavy.lock` on a shared machine.
"""

from __future__ import annotations

import argparse
import io
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

from ellipsoid_map.cli import cli_main
from monitoring_bringup.experiments.executors import LocalExecutor
from monitoring_bringup.experiments.matrix import RunSpec
from monitoring_bringup.experiments.runner import run_matrix
from monitoring_bringup.experiments.store import load_results
from monitoring_bringup.launch.run_params import METHODS


@cli_main
def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2, 3])
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--rounds", type=int, default=1, help="batches of w runs per parallelism")
    p.add_argument("--out", type=Path, default=None, help="also write the table to this markdown file")
    a = p.parse_args(argv)
    load0 = os.getloadavg()
    rows = []
    seed = 0
    for w in a.workers:
        n = w * a.rounds
        specs = []
        for _ in range(n):
            specs.append(RunSpec("jagged", "jagged", METHODS[seed % len(METHODS)], seed, a.duration))
            seed += 1
        with tempfile.TemporaryDirectory(prefix=f"bench_exp_w{w}_") as tmp:
            t0 = time.monotonic()
            summary = run_matrix(specs, Path(tmp), LocalExecutor(w), workers=w, parameters={"bench": True},
                                 stream=io.StringIO())
            wall = time.monotonic() - t0
            recs = load_results(Path(tmp))
        per_run = [r["wall_s"] for r in recs]
        rows.append((w, n, summary.ok, wall, 3600 * summary.ok / wall, sum(per_run) / len(per_run)))
        print(f"w={w}: {summary.ok}/{n} ok in {wall:.1f} s -> {rows[-1][4]:.0f} runs/h", file=sys.stderr)
    load1 = os.getloadavg()
    lines = [
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}; "
        f"load average before {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}, after {load1[0]:.2f} {load1[1]:.2f} "
        f"{load1[2]:.2f}. Runs: jagged, 4 trackers, 15 targets, {a.duration:g} s simulated, lockstep, scored "
        "without animation.",
        "",
        "| parallel runs | runs | ok | wall s | runs/hour | mean wall per run s |",
        "|---|---|---|---|---|---|",
        *(f"| {w} | {n} | {ok} | {wall:.1f} | {rate:.0f} | {per:.1f} |" for w, n, ok, wall, rate, per in rows),
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out is not None:
        a.out.write_text(f"`python scripts/bench_experiments.py {' '.join(argv or sys.argv[1:])}`\n\n" + text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
