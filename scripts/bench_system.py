#!/usr/bin/env python3
"""Whole-system speed: 4 trackers, 15 targets, lockstep, simulated seconds per wall second.

  python scripts/bench_system.py [--duration 625] [--seed 1] [--map jagged] [--out DIR] \\
      [--trackers-per-process K] [--separate-world-coordinator]

Runs the launcher (no scoring) and samples the CPU time of every thread of every node from
/proc while the world runs.  Split of the run's time:
  MPC solves     sum of solve_cpu_s (CPU time) of /tracker_<i>/mpc_stats (from the bag); the wall
                 time of the solves (solve_time_s) is printed too: it also counts preemption
  Python         CPU of each node's main thread (Python, rclpy executor, message conversion,
                 planning; for trackers minus the solve time)
  middleware     CPU of the other threads (Fast DDS transport and event threads)
  waiting        2 cores x wall time minus all the CPU above (lockstep latency, idle cores)
  own process    the benchmark's own CPU (launcher and the /proc sampler), printed apart: it is in 'waiting'
Bar: >= 10x real time (a 625 s run in <= 62.5 s wall; docs/benchmarks.md §3).  The baseline in the same run is real time.
"""

from __future__ import annotations

import argparse
import io
import math
import os
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

from bench_support import cpu_seconds, group_members, stat_fields

from ellipsoid_map.cli import cli_main
from monitoring_bringup.launch.launcher import Mission, MissionConfig
from monitoring_bringup.launch.run_params import RunSettings
from monitoring_common.codec.tracker_msgs import MpcStats

BAR_RTF = 10.0


MEMBERS_EVERY_S = 2.0  # while the world runs, the children's processes are re-listed (a pass over /proc) this often


class Sampler(threading.Thread):
    """Keeps the newest CPU reading of every thread of every child while the world runs.

    Before the world starts every poll lists each child's processes; during the run only every
    MEMBERS_EVERY_S, and a poll reads just the known threads' stat files, so that the sampler takes
    little CPU from the system it measures (docs/benchmarks.md §3)."""

    def __init__(self, mission: Mission) -> None:
        super().__init__(daemon=True)
        self.mission = mission
        self.cpu: dict[str, dict[int, tuple[str, float]]] = defaultdict(dict)
        self.start_cpu: dict[str, dict[int, float]] = {}
        self.world_start = self.world_end = 0.0
        self.own_cpu = [0.0, 0.0]  # this process's CPU s (launcher and sampler) at the world's start and end
        self.stop_flag = threading.Event()
        self._members: dict[str, list[int]] = {}
        self._listed = 0.0

    def thread_cpu(self, name: str) -> dict[int, tuple[str, float]]:
        """tid -> ("main" or "other", CPU seconds) of every thread of every process of child `name`."""
        out: dict[int, tuple[str, float]] = {}
        for member in self._members.get(name, []):
            try:
                tids = os.listdir(f"/proc/{member}/task")
            except OSError:
                continue
            for t in tids:
                try:
                    cpu = cpu_seconds(stat_fields(f"/proc/{member}/task/{t}/stat"))
                except (OSError, IndexError, ValueError):
                    continue
                out[int(t)] = ("main" if int(t) == member else "other", cpu)
        return out

    def run(self) -> None:
        while not self.stop_flag.is_set():
            world = self.mission.world
            children = dict(self.mission.children)
            now = time.monotonic()
            if not self.world_start or now - self._listed >= MEMBERS_EVERY_S or set(children) - set(self._members):
                groups = group_members(c.pid for c in children.values())
                self._members = {n: groups.get(c.pid, []) for n, c in children.items()}
                self._listed = now
            readings = {n: self.thread_cpu(n) for n, c in children.items() if c.poll() is None}
            if world is not None and not self.world_start:
                self.world_start = now
                self.own_cpu[0] = time.process_time()
                # CPU spent before the world started (start-up, solver build) is not run time: also
                # that of threads and processes already gone (a compiler of the MPC code cache).
                self.start_cpu = {n: {t: c for t, (_, c) in {**self.cpu[n], **readings.get(n, {})}.items()}
                                  for n in children}
            for name, reading in readings.items():
                self.cpu[name].update(reading)
            if world is not None and world.poll() is not None and not self.world_end:
                self.world_end = time.monotonic()
                self.own_cpu[1] = time.process_time()
            time.sleep(0.25)

    def run_cpu(self, name: str) -> tuple[float, float]:
        """(main-thread CPU s, other-thread CPU s) of a node during the run."""
        before = self.start_cpu.get(name, {})
        main = other = 0.0
        for tid, (kind, cpu) in self.cpu[name].items():
            used = cpu - before.get(tid, 0.0)
            if kind == "main":
                main += used
            else:
                other += used
        return main, other


def _cpu_of(stats: MpcStats) -> float:
    """CPU seconds of a tick's solves; the wall time for bags without the CPU column (decoded as NaN)."""
    return stats.solve_cpu_s if math.isfinite(stats.solve_cpu_s) else stats.solve_time_s


def _hosted(name: str) -> list[int]:
    """Tracker indices a process runs: `tracker_<i>` or a host `trackers_<a>-<b>`; [] for other nodes."""
    if name.startswith("tracker_"):
        return [int(name.split("_")[1])]
    if name.startswith("trackers_"):
        first, last = name.split("_")[1].split("-")
        return list(range(int(first), int(last) + 1))
    return []


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=625.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--map", default="jagged")
    parser.add_argument("--out", type=Path, default=Path("/tmp/bench_system"))
    parser.add_argument("--trackers-per-process", type=int, default=None, metavar="K",
                        help="tracker nodes per process (default: the launcher's choice, one process per core: "
                             "2 for 4 trackers on 2 cores)")
    parser.add_argument("--separate-world-coordinator", action="store_true",
                        help="map, coordinator and world each in its own process (default: one shared process)")
    args = parser.parse_args(argv)
    out = args.out / f"run_{int(time.time())}"
    settings = RunSettings(map_file=args.map, method="dynamic-ellipsoid", num_trackers=4, num_targets=15,
                           duration_s=args.duration, seed=args.seed)
    mission = Mission(MissionConfig(settings=settings, out_dir=out, score=False,
                                    trackers_per_process=args.trackers_per_process,
                                    separate_world_coordinator=args.separate_world_coordinator), io.StringIO())
    sampler = Sampler(mission)
    sampler.start()
    result = mission.run()
    sampler.stop_flag.set()
    sampler.join()
    if not result.completed:
        print(f"run did not complete ({result.stop_reason}); logs in {out / 'logs'}", file=sys.stderr)
        return 1
    from monitoring_bringup.analysis.run_data import load_run

    run = load_run(out, with_plans=False)
    wall = sampler.world_end - sampler.world_start
    ticks = len(run.ticks)
    sim = (ticks - 1) * run.dt_s
    rtf = sim / wall
    solve = [sum(_cpu_of(s) for s in per) for per in run.mpc_stats]
    rows = []
    total_cpu = 0.0
    for name in mission.children:
        main_cpu, other_cpu = sampler.run_cpu(name)
        total_cpu += main_cpu + other_cpu
        mpc = sum(solve[i] for i in _hosted(name))
        rows.append((name, mpc, main_cpu - mpc, other_cpu))
    cores = os.cpu_count() or 1
    mpc_all = sum(r[1] for r in rows)
    py_all = sum(r[2] for r in rows)
    mw_all = sum(r[3] for r in rows)
    waiting = cores * wall - total_cpu
    print(f"# system benchmark: {args.map}, 4 trackers, 15 targets, lockstep, seed {args.seed}, "
          f"trackers per process {args.trackers_per_process or 'auto'}, map/coordinator/world "
          f"{'separate' if args.separate_world_coordinator else 'in one process'}")
    k = f" --trackers-per-process {args.trackers_per_process}" if args.trackers_per_process else ""
    k += " --separate-world-coordinator" if args.separate_world_coordinator else ""
    print(f"command: python scripts/bench_system.py --duration {args.duration:g} --seed {args.seed} --map {args.map}{k}")
    print(f"simulated {sim:.1f} s ({ticks} ticks) in {wall:.1f} s wall -> {rtf:.2f}x real time "
          f"(bar {BAR_RTF:g}x: {'PASS' if rtf >= BAR_RTF else 'FAIL'}); {1e3 * wall / ticks:.1f} ms wall per tick")
    w = max(12, *(len(r[0]) + 1 for r in rows))
    print(f"{'process':<{w}}{'MPC solve s':>12}{'Python s':>10}{'middleware s':>14}   (CPU seconds during the run)")
    for name, mpc, py, mw in rows:
        print(f"{name:<{w}}{mpc:>12.1f}{py:>10.1f}{mw:>14.1f}")
    print(f"{'all':<{w}}{mpc_all:>12.1f}{py_all:>10.1f}{mw_all:>14.1f}")
    budget = cores * wall
    print(f"share of {cores} cores x {wall:.1f} s = {budget:.1f} core-s: MPC {100 * mpc_all / budget:.0f}%, "
          f"Python {100 * py_all / budget:.0f}%, middleware {100 * mw_all / budget:.0f}%, "
          f"waiting/idle {100 * waiting / budget:.0f}%")
    if mpc_all > 0:  # the same seed solves the same problems: their CPU time gauges the machine's speed
        print(f"wall per MPC CPU-second: {wall / mpc_all:.3f} (the MPC's work is fixed by the seed; its CPU time "
              f"moves with this machine's speed)")
    own = sampler.own_cpu[1] - sampler.own_cpu[0]
    print(f"this benchmark's own process (launcher, sampler): {own:.1f} CPU-s during the run, in waiting/idle")
    stats = [s for per in run.mpc_stats for s in per]
    for label, times in (("wall", sorted(float(s.solve_time_s) for s in stats)),
                         ("CPU", sorted(_cpu_of(s) for s in stats))):
        if times:
            print(f"MPC solve time per tick ({label}): mean {1e3 * sum(times) / len(times):.1f} ms, "
                  f"median {1e3 * times[len(times) // 2]:.1f} ms, max {1e3 * times[-1]:.1f} ms over {len(times)} ticks")
    print(f"bag: {result.bag_dir}")
    return 0 if rtf >= BAR_RTF else 1


if __name__ == "__main__":
    sys.exit(main())
