#!/usr/bin/env python3
"""MPC solve CPU time with the casadi wheel's generic BLASFEO vs the one built for this CPU (tracker_mpc.blasfeo).

  python scripts/bench_blasfeo.py [--run DIR] [--rounds 2]

The same solves on both sides: every solve attempt of a recorded run, replayed tracker by tracker from the
bag's inputs (scripts/mpc_bag_stats.py's replay; without --run a 60 s run of the default mission, seed 1,
is recorded first). The library is chosen once per process, so each round replays in two processes at
once, each pinned to its own core, one per library; the next round swaps the cores. Both see the same
machine at the same time, which is what makes the ratio hold on a shared machine. Prints CPU ms per solve
attempt for each and the ratio.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from mpc_bag_stats import replay, tracker_count

from ellipsoid_map.cli import cli_main
from ellipsoid_map.errors import ConfigError
from monitoring_bringup.bag.reader import open_bag
from tracker_mpc import blasfeo

ROOT = Path(__file__).resolve().parents[1]
RECORD = ["--map", "jagged", "--method", "dynamic-ellipsoid", "--trackers", "4", "--targets", "15", "--duration", "60",
          "--seed", "1", "--no-score"]
VARIANTS = {"casadi wheel (GENERIC)": blasfeo.WHEEL, f"this CPU ({blasfeo.TARGET}, default)": ""}


def child(run: Path) -> int:
    """One process's share: every tracker's replay, CPU ms and iterations of every solve attempt as JSON."""
    bag = open_bag(run)
    cpu: list[float] = []
    iters: list[int] = []
    for i in range(tracker_count(bag)):
        out, _ = replay(bag, i, None)
        cpu += [a[1] for a in out.attempts]
        iters += [a[0] for a in out.attempts]
    print(json.dumps({"cpu_ms": cpu, "iterations": iters, "blasfeo": blasfeo.mapped_blasfeo()}))
    return 0


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", type=Path, default=None, help="a run directory (default: record a 60 s run)")
    parser.add_argument("--rounds", type=int, default=2, help="rounds, the cores swapped each round")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        return child(args.run)
    if blasfeo.chosen_library() is None:
        raise ConfigError(f"no optimised BLASFEO here ({blasfeo.library_path()} missing or this CPU lacks "
                          f"{'/'.join(blasfeo.CPU_FEATURES)}): nothing to compare")
    cores = sorted(os.sched_getaffinity(0))[:2]
    if len(cores) < 2:
        raise ConfigError("this benchmark runs its two sides at once and needs two cores")
    with tempfile.TemporaryDirectory(prefix="bench-blasfeo-") as tmp:
        run = args.run
        if run is None:
            run = Path(tmp) / "run"
            print(f"[bench] recording: {' '.join(RECORD)} --out {run}", file=sys.stderr, flush=True)
            subprocess.run([sys.executable, str(ROOT / "scripts" / "run_mission.py"), *RECORD, "--out", str(run)],
                           check=True, stdout=subprocess.DEVNULL)
        return compare(run, args.rounds, cores)


def compare(run: Path, rounds: int, cores: list[int]) -> int:
    """The rounds on ``run``, then the table."""
    cmd = [sys.executable, __file__, "--child", "--run", str(run)]
    results: dict[str, dict[str, list]] = {name: {"cpu_ms": [], "iterations": [], "blasfeo": []} for name in VARIANTS}
    started = time.monotonic()
    for r in range(rounds):
        procs = {}
        for k, (name, choice) in enumerate(VARIANTS.items()):
            core = cores[(k + r) % 2]
            env = {**os.environ, blasfeo.BLASFEO_ENV: choice}
            procs[name] = subprocess.Popen(["taskset", "-c", str(core), *cmd], env=env, stdout=subprocess.PIPE,
                                           text=True)
        for name, proc in procs.items():
            out, _ = proc.communicate()
            if proc.returncode != 0:
                raise ConfigError(f"the {name} side exited with {proc.returncode}")
            got = json.loads(out.strip().splitlines()[-1])
            for key in results[name]:
                results[name][key] += got[key]
        print(f"[bench] round {r + 1}/{rounds}, {time.monotonic() - started:.0f} s", file=sys.stderr, flush=True)
    print(f"# BLASFEO: every solve attempt of {run} replayed x {rounds} rounds, both sides at once on cores "
          f"{cores[0]} and {cores[1]}, swapped each round")
    print("| BLASFEO | library | attempts | CPU mean ms | CPU median ms | CPU p99 ms | iterations mean | CPU ms per "
          "iteration |")
    print("|---|---|---|---|---|---|---|---|")
    means = {}
    for name, res in results.items():
        cpu, it = np.array(res["cpu_ms"]), np.array(res["iterations"])
        means[name] = (cpu.mean(), np.median(cpu))
        libs = ", ".join(sorted(set(res["blasfeo"])))
        print(f"| {name} | {libs} | {cpu.size} | {cpu.mean():.3f} | {np.median(cpu):.3f} | "
              f"{np.percentile(cpu, 99):.2f} | {it.mean():.2f} | {cpu.sum() / it.sum():.4f} |")
    (wm, wmed), (om, omed) = means.values()
    print(f"ratio (this CPU / wheel): mean {om / wm:.3f}, median {omed / wmed:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
