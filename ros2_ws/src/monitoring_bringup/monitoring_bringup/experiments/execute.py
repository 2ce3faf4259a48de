"""One run of the matrix on whatever machine executes it: scripts/run_mission.py as a subprocess.

`execute_run` is what an executor calls (locally in a thread, or on a Dask worker): it
runs the whole system in its own process tree (the launcher claims a free ROS domain
machine-wide, so parallel runs on a node never share one), then returns a plain dict
(the record) with the outcome, the machine, the wall time and the score, which the
driver stores. A previous attempt's directory is moved aside, never deleted.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

from .matrix import RunSpec

RUN_MISSION = Path(__file__).resolve().parents[5] / "scripts" / "run_mission.py"
LAUNCHER_LOG = "logs/launcher.log"  # stdout + stderr of run_mission.py, beside the node logs of the run
# (logs/ is a run directory's own entry, so the launcher accepts the directory, and --overwrite keeps it)
ATTEMPTS_DIR = "attempts"  # <work>/attempts/<run id>/attemptN: earlier attempts, kept for their logs


_RUNNING: set[subprocess.Popen] = set()
_RUNNING_LOCK = threading.Lock()


def _die_with_parent() -> None:
    """In the child: SIGTERM when the thread that started it dies (a killed driver stops its runs;
    the launcher turns SIGTERM into a clean stop)."""
    ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def interrupt_running() -> int:
    """SIGINT to every run this process started (each launcher then stops its nodes, closing the bag)."""
    with _RUNNING_LOCK:
        procs = list(_RUNNING)
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    return len(procs)


def run_dir_of(work_root: Path, spec: RunSpec) -> Path:
    return Path(work_root) / "runs" / spec.run_id


def _move_aside(run_dir: Path, work_root: Path, spec: RunSpec) -> Path | None:
    if not run_dir.exists():
        return None
    base = Path(work_root) / ATTEMPTS_DIR / spec.run_id
    base.mkdir(parents=True, exist_ok=True)
    n = 1
    while (base / f"attempt{n}").exists():
        n += 1
    run_dir.rename(base / f"attempt{n}")
    return base / f"attempt{n}"


def monitoring_metrics(score: dict[str, Any]) -> dict[str, Any]:
    """The run-level numbers the report uses, from a score.json dict."""
    m = score["monitoring"]
    out = {k: m[k] for k in ("age_mean_s", "age_max_s", "gap_mean_s", "gap_max_s", "visit_episodes",
                             "targets_never_visited")}
    out["visit_rule"] = score.get("visit_rule")
    out["by_rule"] = {rule: {k: ms[k] for k in ("age_mean_s", "age_max_s", "gap_mean_s", "gap_max_s")}
                      for rule, ms in score.get("monitoring_by_rule", {}).items()}
    out["sim_duration_s"] = score.get("sim_duration_s")
    out["samples_inside_obstacles"] = score.get("safety", {}).get("samples_inside_obstacles")
    return out


def execute_run(spec_dict: dict[str, Any], work_root: str, python: str = sys.executable,
                timeout_s: float | None = None) -> dict[str, Any]:
    """Run one mission into <work_root>/runs/<id>; return its record (never raises for a failed run)."""
    spec = RunSpec.from_dict(spec_dict)
    if not RUN_MISSION.is_file():  # the package must be the repository's (editable) install
        return {"id": spec.run_id, "spec": spec.to_dict(), "host": socket.gethostname(), "status": "failed",
                "reason": f"{RUN_MISSION} not found (install the repository with scripts/env.sh)", "wall_s": 0.0}
    work = Path(work_root)
    run_dir = run_dir_of(work, spec)
    previous = _move_aside(run_dir, work, spec)
    log = run_dir / LAUNCHER_LOG
    log.parent.mkdir(parents=True)
    cmd = [python, str(RUN_MISSION), *spec.mission_args(), "--out", str(run_dir), "--overwrite", "--no-animation"]
    t0 = time.monotonic()
    record: dict[str, Any] = {"id": spec.run_id, "spec": spec.to_dict(), "host": socket.gethostname(),
                              "pid": os.getpid(), "run_dir": str(run_dir), "log": str(log),
                              "previous_attempt": str(previous) if previous else None}
    with open(log, "w") as fh:
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                preexec_fn=_die_with_parent)
        with _RUNNING_LOCK:
            _RUNNING.add(proc)
        try:
            code = proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGINT)  # the launcher closes the bag; then it is a failed run
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
            code = -1
        finally:
            with _RUNNING_LOCK:
                _RUNNING.discard(proc)
    record["wall_s"] = round(time.monotonic() - t0, 3)
    record["exit_code"] = code
    score_path = run_dir / "score" / "score.json"
    if code == 0 and score_path.is_file():
        score = json.loads(score_path.read_text())
        record.update(status="ok", metrics=monitoring_metrics(score), score=score)
    else:
        reason = "timed out" if code == -1 else f"run_mission exit {code}"
        if code == 0:
            reason = "no score/score.json"
        record.update(status="failed", reason=reason, tail=_tail(log))
    return record


def _tail(path: Path, lines: int = 8) -> list[str]:
    try:
        return path.read_text(errors="replace").splitlines()[-lines:]
    except OSError:
        return []
