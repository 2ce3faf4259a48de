"""A stand-in for execute_run (tests only): a deterministic record from the spec, no processes.

FAKE_FAIL_ONCE / FAKE_FAIL_ALWAYS (env, comma-separated run ids) make runs fail; a marker file in
the work root counts attempts. FAKE_SLEEP_S delays every run.
"""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path
from typing import Any

METHOD_OFFSET = {"dynamic-ellipsoid": 0.0, "dynamic-voronoi": 1.0, "static-ellipsoid": 2.0, "static-voronoi": 3.0}


def fake_metrics(spec: dict[str, Any]) -> dict[str, Any]:
    base = 10.0 + METHOD_OFFSET.get(spec["method"], 5.0) + 0.1 * (spec["seed"] % 7)
    by_rule = {"current": {"age_mean_s": base, "age_max_s": 4 * base},
               "any": {"age_mean_s": base - 1.0, "age_max_s": 4 * base - 2.0}}
    return {"age_mean_s": base, "age_max_s": 4 * base, "gap_mean_s": base, "gap_max_s": 4 * base,
            "visit_rule": "current", "by_rule": by_rule}


def fake_run(spec: dict[str, Any], work_root: str) -> dict[str, Any]:
    run_id = f"{spec['map_label']}/{spec['method']}/seed{spec['seed']:03d}"
    marks = Path(work_root) / "attempts" / run_id
    marks.mkdir(parents=True, exist_ok=True)
    n = len(list(marks.iterdir())) + 1
    (marks / f"attempt{n}").write_text("")
    time.sleep(float(os.environ.get("FAKE_SLEEP_S", "0")))
    log = str(marks / f"attempt{n}")
    rec = {"id": run_id, "spec": spec, "host": socket.gethostname(), "wall_s": 0.01, "log": log}
    fail_once = run_id in os.environ.get("FAKE_FAIL_ONCE", "").split(",") and n == 1
    if fail_once or run_id in os.environ.get("FAKE_FAIL_ALWAYS", "").split(","):
        return {**rec, "status": "failed", "reason": "fake failure"}
    return {**rec, "status": "ok", "metrics": fake_metrics(spec)}
