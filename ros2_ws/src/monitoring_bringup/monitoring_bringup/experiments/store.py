"""The results directory of a matrix: one JSON per finished run, the manifest, written atomically.

OUT/results/<map>/<method>/seedNNN.json   a run's record (status ok or failed, host, wall time, score)
OUT/manifest.json                        commit, parameters, every run's status, machine and wall time
A file is written to a temporary name and renamed, so a killed driver or run leaves either the
old or the new file, never half of one.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

from ellipsoid_map.errors import ConfigError

RESULTS = "results"
MANIFEST = "manifest.json"


def write_json_atomic(path: Path, data: Any) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=1, allow_nan=False)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    return path


def result_path(out: Path, run_id: str) -> Path:
    return Path(out) / RESULTS / f"{run_id}.json"


def read_result(out: Path, run_id: str) -> dict[str, Any] | None:
    """The stored record of a run, or None if there is none (or it is unreadable: run it again)."""
    try:
        return json.loads(result_path(out, run_id).read_text())
    except (OSError, ValueError):
        return None


def load_results(out: Path) -> list[dict[str, Any]]:
    """Every finished run's record under OUT/results (sorted by id)."""
    root = Path(out) / RESULTS
    if not root.is_dir():
        raise ConfigError(f"{out}: no {RESULTS}/ directory (not an output of run_experiments.py)")
    records = []
    for p in sorted(root.rglob("seed*.json")):
        try:
            records.append(json.loads(p.read_text()))
        except ValueError:
            raise ConfigError(f"{p}: not valid JSON") from None
    return records


def read_manifest(out: Path) -> dict[str, Any] | None:
    p = Path(out) / MANIFEST
    if not p.exists():
        return None
    try:
        return json.loads(p.read_text())
    except ValueError:
        raise ConfigError(f"{p}: not valid JSON; move it away to start a new matrix") from None


def git_commit(repo: Path) -> dict[str, Any]:
    """HEAD and whether the worktree has uncommitted changes (None if not a git checkout)."""
    def git(*args: str) -> str | None:
        try:
            return subprocess.run(["git", "-C", str(repo), *args], capture_output=True, text=True,
                                  timeout=10, check=True).stdout.strip()
        except (OSError, subprocess.SubprocessError):
            return None
    head = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--untracked-files=no")
    return {"commit": head, "dirty": bool(status) if status is not None else None}
