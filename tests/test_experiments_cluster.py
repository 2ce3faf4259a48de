"""The experiment matrix through a Dask LocalCluster gives the local executor's results (real runs)."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from coordinator.visits import EXPERIMENT_VISIT_RULE
from monitoring_bringup.experiments import store
from monitoring_bringup.experiments.executors import make_executor
from monitoring_bringup.experiments.matrix import build_matrix
from monitoring_bringup.experiments.runner import run_matrix


def _comparable(rec: dict) -> dict:
    score = rec["score"]
    return {"metrics": rec["metrics"], "monitoring": score["monitoring"],
            "recomputed": score["monitoring_recomputed"], "ticks": (score["first_tick"], score["last_tick"]),
            "visits": score["visits"]["topic_events"]}


@pytest.mark.slow
@pytest.mark.ros
def test_dask_cluster_matches_the_local_executor(tmp_path: Path, ros_env: dict[str, str]) -> None:
    # the paper's visit rule: the coordinator's t_seen then depends on the previous assignment too
    specs = build_matrix({"jagged": "jagged"}, ["dynamic-ellipsoid", "static-voronoi"], [0, 1], 10.0,
                         visit_rule=EXPERIMENT_VISIT_RULE)
    results = {}
    for name in ("local", "dask"):
        out = tmp_path / name
        summary = run_matrix(specs, out, make_executor(name, 2), workers=2, parameters={"executor": name},
                             stream=io.StringIO())
        assert summary.ok == 4, summary.failed
        results[name] = {r["id"]: r for r in store.load_results(out)}
    assert sorted(results["dask"]) == sorted(s.run_id for s in specs)
    for run_id, rec in results["local"].items():
        other = results["dask"][run_id]
        assert _comparable(other) == _comparable(rec), run_id
        assert Path(other["run_dir"]).is_relative_to(tmp_path / "dask")  # results came back to --out
        assert other["pid"] != rec["pid"]  # ran in a Dask worker process, not the driver
        assert rec["score"]["visit_rule"] == "current" and set(rec["metrics"]["by_rule"]) == {
            "current", "assigned", "any"}
