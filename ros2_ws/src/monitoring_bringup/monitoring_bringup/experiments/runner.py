"""The driver of a matrix: skip finished runs, submit the rest, retry a failure once, store each
record as it arrives, keep the manifest current and print progress (done/total, failures, ETA).

`run_fn(spec_dict, work_root) -> record` does one run (execute.execute_run; tests pass a fake).
Only the driver writes into OUT, one file at a time and atomically, so a run killed on a worker
or a driver killed mid-way leaves every stored result intact; rerunning resumes.
"""

from __future__ import annotations

import datetime as dt
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from ellipsoid_map.errors import ConfigError

from . import store
from .execute import execute_run, interrupt_running
from .matrix import RunSpec

MAX_ATTEMPTS = 2  # a failed run is retried once
# Parallel runs on one machine: measured on the project's 2-core machine (docs/benchmarks.md §4).
DEFAULT_WORKERS = 2


@dataclass
class MatrixSummary:
    total: int
    skipped: int
    ok: int
    failed: list[dict[str, Any]] = field(default_factory=list)  # final records of runs that failed twice
    interrupted: bool = False

    @property
    def exit_code(self) -> int:
        if self.interrupted:
            return 130
        return 1 if self.failed else 0


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat(timespec="seconds")


def _fmt_s(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rem = divmod(seconds, 3600)
    return f"{h}h{rem // 60:02d}m" if h else f"{rem // 60}m{rem % 60:02d}s"


class Progress:
    """A line per finished attempt: [done/total] failures, ETA from this session's rate."""

    def __init__(self, stream: IO[str], total: int, done: int, workers: int, clock: Callable[[], float]) -> None:
        self.stream, self.total, self.done, self.workers, self.clock = stream, total, done, workers, clock
        self.failures = 0
        self.finished_here = 0
        self.t0 = clock()

    def line(self, record: dict[str, Any], final: bool) -> None:
        self.finished_here += int(final)
        elapsed = self.clock() - self.t0
        left = self.total - self.done
        eta = "-" if not self.finished_here else _fmt_s(elapsed / self.finished_here * left)
        what = "ok" if record.get("status") == "ok" else ("FAILED" if final else "failed, retrying")
        extra = "" if record.get("status") == "ok" else f" ({record.get('reason', '?')}; log {record.get('log')})"
        print(f"[{self.done}/{self.total}] failures {self.failures}  ETA {eta}  | {record['id']} {what} "
              f"in {record.get('wall_s', 0):.0f} s on {record.get('host', '?')}{extra}", file=self.stream, flush=True)


class Manifest:
    """OUT/manifest.json: parameters, the sessions (commit, host, command) and every run's outcome."""

    def __init__(self, out: Path, parameters: dict[str, Any], session: dict[str, Any]) -> None:
        self.out = out
        old = store.read_manifest(out) or {}
        self.data: dict[str, Any] = {"parameters": parameters, "sessions": [*old.get("sessions", []), session],
                               "runs": dict(old.get("runs", {}))}

    def record(self, rec: dict[str, Any], attempt: int) -> None:
        entry = {k: rec.get(k) for k in ("status", "host", "wall_s", "exit_code", "log", "run_dir")}
        entry["attempts"] = attempt
        if rec.get("status") != "ok":
            entry["reason"] = rec.get("reason")
        self.data["runs"][rec["id"]] = entry
        self.save()

    def save(self) -> None:
        self.data["updated"] = _now()
        store.write_json_atomic(self.out / store.MANIFEST, self.data)


def split_done(specs: list[RunSpec], out: Path) -> tuple[list[RunSpec], list[RunSpec]]:
    """(to run, already finished). A stored run with other settings than asked is refused."""
    todo, done = [], []
    for spec in specs:
        rec = store.read_result(out, spec.run_id)
        if rec is None or rec.get("status") != "ok":
            todo.append(spec)
            continue
        if rec.get("spec") != spec.to_dict():
            diff = {k: (v, spec.to_dict()[k]) for k, v in rec.get("spec", {}).items() if spec.to_dict().get(k) != v}
            raise ConfigError(f"{store.result_path(out, spec.run_id)}: finished with other settings "
                              f"({', '.join(f'{k} {a!r} vs {b!r}' for k, (a, b) in diff.items())}); "
                              "use another --out")
        done.append(spec)
    return todo, done


def run_matrix(
    specs: list[RunSpec],
    out: Path,
    executor: Any,
    *,
    workers: int,
    parameters: dict[str, Any],
    work_root: Path | None = None,
    run_fn: Callable[..., dict[str, Any]] = execute_run,
    stream: IO[str] = sys.stderr,
    clock: Callable[[], float] = time.monotonic,
    repo: Path | None = None,
    argv: list[str] | None = None,
) -> MatrixSummary:
    """Run every spec not yet finished in OUT; see the module docstring."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    work = str(work_root if work_root is not None else out)
    todo, done = split_done(specs, out)
    session = {"started": _now(), "driver_host": socket.gethostname(), "argv": argv,
               **store.git_commit(repo or Path(__file__).resolve().parents[5])}
    manifest = Manifest(out, parameters, session)
    manifest.save()
    summary = MatrixSummary(total=len(specs), skipped=len(done), ok=len(done))
    progress = Progress(stream, len(specs), len(done), workers, clock)
    print(f"{len(specs)} runs, {len(done)} already finished, {len(todo)} to run with {workers} in parallel; "
          f"results in {out}", file=stream, flush=True)
    attempts: dict[Any, tuple[RunSpec, int]] = {}
    for spec in todo:
        attempts[executor.submit(run_fn, spec.to_dict(), work)] = (spec, 1)
    try:
        while attempts:
            for fut in executor.as_completed(list(attempts)):
                spec, n = attempts.pop(fut)
                try:
                    rec = fut.result()
                except Exception as exc:  # noqa: BLE001 (a worker that died: a failed attempt)
                    rec = {"id": spec.run_id, "spec": spec.to_dict(), "status": "failed",
                           "reason": f"worker error: {exc.__class__.__name__}: {exc}", "wall_s": 0.0}
                rec["attempt"] = n
                final = rec.get("status") == "ok" or n >= MAX_ATTEMPTS
                store.write_json_atomic(store.result_path(out, spec.run_id), rec)
                manifest.record(rec, n)
                if rec.get("status") == "ok":
                    summary.ok += 1
                    progress.done += 1
                elif final:
                    summary.failed.append(rec)
                    progress.done += 1
                    progress.failures += 1
                progress.line(rec, final)
                if not final:
                    attempts[executor.submit(run_fn, spec.to_dict(), work)] = (spec, n + 1)
                    break  # as_completed's set is fixed: start again with the retry included
    except KeyboardInterrupt:
        summary.interrupted = True
        interrupt_running()
        print("interrupted: finished runs are kept; run the same command again to resume", file=stream, flush=True)
    finally:
        executor.close()
    manifest.data["sessions"][-1]["finished"] = _now()
    manifest.save()
    for rec in summary.failed:
        print(f"failed twice: {rec['id']} ({rec.get('reason')}); log {rec.get('log')}", file=stream)
    print(f"done: {summary.ok}/{summary.total} ok, {len(summary.failed)} failed; manifest {out / store.MANIFEST}",
          file=stream, flush=True)
    return summary
