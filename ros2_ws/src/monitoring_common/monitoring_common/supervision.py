"""A node's side of "no node outlives its launcher" (no ROS here).

The launcher (monitoring_bringup.launch.processes) starts each node with the parent-death signal set
and its own pid in `SUPERVISOR_PID_ENV`.  `watch_supervisor` is the watchdog behind that signal:
once the launcher is gone it asks the node to stop (SIGTERM, handled like SIGINT) and, should
the node still be there `ORPHAN_STOP_S` later (stuck in a callback, ignoring signals), kills it.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time

SUPERVISOR_PID_ENV = "ELLIPSOID_GRAPHS_SUPERVISOR_PID"
ORPHAN_STOP_S = 10.0  # wall seconds an orphaned node gets to stop cleanly (the recorder closes its bag)
POLL_S = 0.5
# The launcher's "go" to a process that hosts a node to be started only once the rest of the run is ready
# (the held world in the shared process: ros_main.run_nodes(later=...), monitoring_bringup.node_host).
START_LATER_SIGNAL = signal.SIGUSR1


def supervisor_pid(environ: dict[str, str] | os._Environ[str] = os.environ) -> int | None:
    """The launcher's pid if this process was started by one (and it is our parent), else None."""
    try:
        pid = int(environ.get(SUPERVISOR_PID_ENV, ""))
    except ValueError:
        return None
    return pid if pid == os.getppid() else None


def _watch(pid: int, stop_s: float, poll_s: float) -> None:
    while os.getppid() == pid:
        time.sleep(poll_s)
    print(f"launcher (pid {pid}) is gone: stopping", file=sys.stderr, flush=True)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(stop_s)
    print(f"still running {stop_s:g} s after the launcher died: killed", file=sys.stderr, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)


def watch_supervisor(stop_s: float = ORPHAN_STOP_S, poll_s: float = POLL_S) -> threading.Thread | None:
    """Start the watchdog thread (daemon) if a launcher started us; returns it, or None."""
    pid = supervisor_pid()
    if pid is None:
        return None
    thread = threading.Thread(target=_watch, args=(pid, stop_s, poll_s), name="supervisor-watchdog", daemon=True)
    thread.start()
    return thread


def forward_hangup_as_interrupt() -> None:
    """SIGHUP (terminal closed) stops the process like Ctrl-C: it is re-raised as SIGINT
    (unless the program already handles SIGHUP itself)."""
    if signal.getsignal(signal.SIGHUP) is signal.SIG_DFL:
        signal.signal(signal.SIGHUP, lambda *_: os.kill(os.getpid(), signal.SIGINT))
