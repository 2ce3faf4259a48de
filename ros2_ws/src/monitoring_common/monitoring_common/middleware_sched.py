"""Fast DDS's own threads under SCHED_BATCH, so that a waking middleware thread does not preempt a
running solve or tick (no ROS here; docs/architecture.md §3, numbers in docs/benchmarks.md §3).

Linux does not let a SCHED_BATCH thread preempt the running thread when it wakes; it runs at the
next scheduler tick or when a CPU is free.  Fast DDS wakes its event and receive threads
(`dds.ev.<n>`, `dds.shm.<port>`, `dds.udp.<port>`) for every message, acknowledgement and heartbeat,
thousands of times a second in a run.  SCHED_BATCH needs no privilege and changes no computed value.
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Callable, Mapping
from pathlib import Path

from ellipsoid_map.errors import ConfigError

MIDDLEWARE_SCHED_ENV = "MONITORING_MIDDLEWARE_SCHED"  # batch (default) | normal: the policy of dds.* threads
MIDDLEWARE_SCHEDS = ("batch", "normal")
THREAD_PREFIX = "dds."  # the names Fast DDS gives its threads
RESCAN_S = 1.0  # wall seconds between scans for new threads (Fast DDS starts receive threads as peers appear)
TASK_DIR = Path("/proc/self/task")

Setter = Callable[[int], None]


def chosen_sched(environ: Mapping[str, str] = os.environ) -> str:
    """The policy named by MONITORING_MIDDLEWARE_SCHED (default batch); ConfigError for anything else."""
    value = environ.get(MIDDLEWARE_SCHED_ENV, "batch")
    if value not in MIDDLEWARE_SCHEDS:
        raise ConfigError(f"{MIDDLEWARE_SCHED_ENV}={value!r}: expected one of {', '.join(MIDDLEWARE_SCHEDS)}")
    return value


def set_batch(tid: int) -> None:
    """SCHED_BATCH (priority 0) for one thread of this process."""
    os.sched_setscheduler(tid, os.SCHED_BATCH, os.sched_param(0))


def batch_new_threads(done: set[int], task_dir: Path = TASK_DIR, prefix: str = THREAD_PREFIX,
                      setter: Setter = set_batch) -> list[int]:
    """Put the threads named ``prefix``* that are not in ``done`` under SCHED_BATCH; returns their ids
    (added to ``done``).  A thread that ended meanwhile is skipped; a refused change raises OSError."""
    changed = []
    for entry in task_dir.iterdir():
        try:
            tid = int(entry.name)
        except ValueError:
            continue
        if tid in done:
            continue
        try:
            name = (entry / "comm").read_text().strip()
        except OSError:  # the thread ended
            continue
        if not name.startswith(prefix):
            continue
        try:
            setter(tid)
        except ProcessLookupError:  # ended between the read and the change
            continue
        done.add(tid)
        changed.append(tid)
    return changed


def _rescan(stop: threading.Event, period_s: float, task_dir: Path, setter: Setter) -> None:
    done: set[int] = set()
    while True:
        try:
            batch_new_threads(done, task_dir, THREAD_PREFIX, setter)
        except OSError as exc:  # e.g. a container that forbids it: say so once and leave the threads alone
            print(f"warning: middleware threads stay at their scheduling policy: {exc}", file=sys.stderr, flush=True)
            return
        if stop.wait(period_s):
            return


def start_middleware_sched(environ: Mapping[str, str] = os.environ, period_s: float = RESCAN_S,
                           task_dir: Path = TASK_DIR, setter: Setter = set_batch) -> threading.Event | None:
    """Keep this process's middleware threads under SCHED_BATCH (a daemon thread rescans every
    ``period_s``) unless MONITORING_MIDDLEWARE_SCHED=normal; returns the event that stops it, or None."""
    if chosen_sched(environ) == "normal" or not task_dir.is_dir():
        return None
    stop = threading.Event()
    threading.Thread(target=_rescan, args=(stop, period_s, task_dir, setter), name="middleware-sched",
                     daemon=True).start()
    return stop
