#!/usr/bin/env python3
"""Scale: many trackers on one machine, several tracker nodes per process (docs/benchmarks.md §5).

  python scripts/bench_scale.py [--trackers 4 16 64 100] [--per-process K] [--duration 60] [--seed 1]
      [--map /work/shared/maps/warehouse.yaml] [--out DIR]

For each tracker count N: one lockstep run (launcher, no scoring) with N trackers and 2N targets,
dynamic-ellipsoid, for --duration simulated seconds, K trackers per process (--per-process; default
the launcher's automatic choice, run_params.trackers_per_process).  Reported per run:
  start-up      wall seconds from the launch until the world started (every node ready)
  RTF           simulated seconds per wall second while the world ran
  RSS           peak resident memory (VmHWM, sampled from /proc every 0.5 s) summed over every process
                of the run, and the tracker processes' sum divided by N
  coordinator   its tick time (median / p99 / max, ms; CPU and wall): its own log line `tick time over ...`
                (coordinator.node: the callback that completed a tick; its wall time includes waiting
                for a core, which the 2 cores shared by 4+ busy processes make long), and its CPU time
                per tick while the world ran (all its callbacks: decoding every odometry and target
                array too; /proc utime + stime)
  tracker CPU   CPU time of the tracker processes per tracker and tick while the world ran (MPC
                solves, message conversion, executor)
  bag           size of the bag directory
Bars (issue 14): 100 trackers complete with total RSS < 6 GB; coordinator tick < 10 ms at 100 / 200.
"""

from __future__ import annotations

import argparse
import io
import re
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from bench_support import SHARED_MAPS, cpu_seconds, group_members, stat_fields

from ellipsoid_map.cli import cli_main
from monitoring_bringup.launch.launcher import Mission, MissionConfig
from monitoring_bringup.launch.run_params import RunSettings, trackers_per_process

WAREHOUSE = SHARED_MAPS / "warehouse.yaml"
BAR_RSS_GB = 6.0
BAR_TICK_MS = 10.0
_STATS = r"median ([\d.]+) ms, p99 ([\d.]+) ms, max ([\d.]+) ms"
TICK_LINE = re.compile(rf"tick time over (\d+) ticks: {_STATS} \(wall\); CPU {_STATS}")


def peak_rss_kb(pid: int) -> int:
    """VmHWM (peak resident set) of one process in kB, 0 if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        pass
    return 0


def cpu_s(pid: int) -> float:
    """utime + stime of one process in seconds, 0 if it is gone."""
    try:
        return cpu_seconds(stat_fields(Path(f"/proc/{pid}/stat")))
    except (OSError, ValueError, IndexError):
        return 0.0


class MemorySampler(threading.Thread):
    """Peak RSS of every process of every child of a mission, and when the world ran."""

    def __init__(self, mission: Mission) -> None:
        super().__init__(daemon=True)
        self.mission = mission
        self.peak_kb: dict[tuple[str, int], int] = {}  # (child name, pid) -> VmHWM
        self.cpu_at_start: dict[str, float] = {}  # child -> CPU s when the world started
        self.cpu_last: dict[str, float] = {}  # child -> newest CPU s while the world ran
        self.launched = time.monotonic()
        self.world_start = self.world_end = 0.0
        self.stop_flag = threading.Event()

    def run(self) -> None:
        while not self.stop_flag.is_set():
            live = {n: c for n, c in list(self.mission.children.items()) if c.poll() is None}
            groups = group_members(c.pid for c in live.values())  # one pass over /proc for every child
            for name, child in live.items():
                for pid in groups[child.pid]:
                    kb = peak_rss_kb(pid)
                    self.peak_kb[(name, pid)] = max(kb, self.peak_kb.get((name, pid), 0))
            world = self.mission.world
            running = world is not None and world.poll() is None
            if world is not None and not self.world_start:
                self.world_start = time.monotonic()
                self.cpu_at_start = {n: cpu_s(c.pid) for n, c in self.mission.children.items()}
            if running:
                for name, child in list(self.mission.children.items()):
                    if child.poll() is None:
                        self.cpu_last[name] = cpu_s(child.pid)
            if world is not None and world.poll() is not None and not self.world_end:
                self.world_end = time.monotonic()
            time.sleep(0.5)

    def run_cpu(self, prefix: str) -> float:
        """CPU seconds the children named `prefix...` used while the world ran."""
        return sum(self.cpu_last.get(n, 0.0) - self.cpu_at_start.get(n, 0.0) for n in self.cpu_last
                   if n.startswith(prefix))

    def by_child(self) -> dict[str, float]:
        """Peak RSS per child (MB), its processes summed."""
        out: dict[str, float] = {}
        for (name, _pid), kb in self.peak_kb.items():
            out[name] = out.get(name, 0.0) + kb / 1024
        return out


@dataclass
class Row:
    trackers: int
    targets: int
    per_process: int
    processes: int
    completed: bool
    startup_s: float
    rtf: float
    rss_total_mb: float
    rss_per_tracker_mb: float
    rss_others_mb: float
    tick: tuple[int, tuple[float, float, float], tuple[float, float, float]] | None  # ticks, wall, CPU (ms)
    coordinator_cpu_ms: float  # per tick
    tracker_cpu_ms: float  # per tracker and tick
    bag_mb: float
    note: str = ""


def run_one(n: int, per_process: int | None, args: argparse.Namespace) -> Row:
    out = args.out / f"n{n}"
    settings = RunSettings(map_file=str(args.map), method="dynamic-ellipsoid", num_trackers=n, num_targets=2 * n,
                           duration_s=args.duration, seed=args.seed)
    # Each node its own process: the coordinator's CPU, RSS and tick-time columns are per process/log.
    mission = Mission(MissionConfig(settings=settings, out_dir=out, score=False, overwrite=True,
                                    trackers_per_process=per_process, separate_world_coordinator=True),
                      io.StringIO())
    sampler = MemorySampler(mission)
    sampler.start()
    result = mission.run()
    sampler.stop_flag.set()
    sampler.join()
    k = trackers_per_process(n, per_process)
    rss = sampler.by_child()
    tracker_mb = sum(mb for name, mb in rss.items() if name.startswith("tracker"))
    wall = (sampler.world_end or time.monotonic()) - sampler.world_start if sampler.world_start else 0.0
    ticks = _sim_ticks(out)
    rtf = (ticks * 0.125) / wall if wall > 0 else 0.0
    found = TICK_LINE.findall(_read(out / "logs" / "coordinator.log"))
    tick = None
    if found:
        count, *ms = found[-1]
        v = [float(x) for x in ms]
        tick = (int(count), (v[0], v[1], v[2]), (v[3], v[4], v[5]))
    bag_mb = sum(f.stat().st_size for f in (out / "bag").glob("*")) / 1e6 if (out / "bag").is_dir() else 0.0
    return Row(n, 2 * n, k, len(mission.children), result.completed,
               (sampler.world_start - sampler.launched) if sampler.world_start else float("nan"), rtf,
               sum(rss.values()), tracker_mb / n, sum(rss.values()) - tracker_mb, tick,
               1e3 * sampler.run_cpu("coordinator") / max(ticks, 1), 1e3 * sampler.run_cpu("tracker") / max(ticks * n, 1),
               bag_mb,
               "" if result.completed else result.stop_reason)


def _read(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except OSError:
        return ""


def _sim_ticks(out: Path) -> int:
    """Ticks the world stepped (from the recorder's status: newest sim time)."""
    from monitoring_bringup.record.recording import read_status

    status = read_status(out / "recorder_status.json")
    return 0 if status is None else int(round(status.sim_time_s / 0.125))


def table(rows: list[Row]) -> str:
    lines = ["| trackers | targets | K | processes | done | start-up s | RTF | RSS total GB | RSS per tracker MB "
             "| RSS other nodes MB | coordinator tick CPU median / p99 / max ms | tick wall ms | coordinator CPU ms / tick "
             "| tracker CPU ms / tracker-tick | bag MB |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        tick = "- | -" if r.tick is None else " | ".join(" / ".join(f"{x:.1f}" for x in v) for v in (r.tick[2], r.tick[1]))
        lines.append(f"| {r.trackers} | {r.targets} | {r.per_process} | {r.processes} | "
                     f"{'yes' if r.completed else 'no: ' + r.note} | {r.startup_s:.0f} | {r.rtf:.2f} | "
                     f"{r.rss_total_mb / 1024:.2f} | {r.rss_per_tracker_mb:.0f} | {r.rss_others_mb:.0f} | {tick} | "
                     f"{r.coordinator_cpu_ms:.1f} | {r.tracker_cpu_ms:.1f} | {r.bag_mb:.1f} |")
    return "\n".join(lines)


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--trackers", type=int, nargs="+", default=[4, 16, 64, 100])
    parser.add_argument("--per-process", type=int, default=None, help="K (default: the launcher's choice)")
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--map", type=Path, default=WAREHOUSE)
    parser.add_argument("--out", type=Path, default=Path("/tmp/bench_scale"))
    args = parser.parse_args(argv)
    rows = []
    for n in args.trackers:
        rows.append(run_one(n, args.per_process, args))
        print(table(rows[-1:]).splitlines()[-1], flush=True)
    per = f" --per-process {args.per_process}" if args.per_process is not None else ""
    print(f"\n# scale benchmark: {args.map.name}, 2 targets per tracker, lockstep, {args.duration:g} s, seed {args.seed}")
    print(f"command: python scripts/bench_scale.py --trackers {' '.join(map(str, args.trackers))}{per} "
          f"--duration {args.duration:g} --seed {args.seed}")
    print(table(rows))
    ok = True
    for r in rows:
        if r.trackers >= 100:
            tick_ok = r.tick is not None and r.tick[2][1] < BAR_TICK_MS  # CPU p99 (wall and max shown)
            rss_ok = r.completed and r.rss_total_mb / 1024 < BAR_RSS_GB
            print(f"bar at {r.trackers} trackers: completed with RSS < {BAR_RSS_GB:g} GB: {'PASS' if rss_ok else 'FAIL'}; "
                  f"coordinator tick < {BAR_TICK_MS:g} ms (CPU, p99): {'PASS' if tick_ok else 'FAIL'}")
            ok = ok and rss_ok and tick_ok
    return 0 if ok and all(r.completed for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
