"""The experiment runner without ROS: matrix, resume, retry, atomic records, manifest, bad input."""

from __future__ import annotations

import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ellipsoid_map.errors import ConfigError
from helpers.fake_runs import fake_metrics, fake_run
from monitoring_bringup.experiments import store
from monitoring_bringup.experiments.execute import execute_run
from monitoring_bringup.experiments.executors import LocalExecutor, make_executor
from monitoring_bringup.experiments.matrix import (
    RunSpec,
    build_matrix,
    parse_seeds,
    resolve_maps,
    resolve_methods,
)
from monitoring_bringup.experiments.runner import run_matrix
from monitoring_bringup.launch.run_params import METHODS

REPO = Path(__file__).resolve().parents[1]
RUN_EXPERIMENTS = REPO / "scripts" / "run_experiments.py"
TESTS = Path(__file__).resolve().parent


def test_seeds_and_methods_parse() -> None:
    assert parse_seeds("0-50") == list(range(51))
    assert parse_seeds(["0-2,9", "4"]) == [0, 1, 2, 4, 9]
    assert resolve_methods(["all"]) == list(METHODS)
    for bad, match in [("5-1", "range is empty"), ("a", "expected N or A-B"), ("1-", "expected N")]:
        with pytest.raises(ConfigError, match=match):
            parse_seeds(bad)
    with pytest.raises(ConfigError, match="--methods 'nope'"):
        resolve_methods(["nope"])


def test_maps_accept_files_and_refuse_bad_ones(tmp_path: Path) -> None:
    src = Path(__import__("ellipsoid_map.map_loading", fromlist=["x"]).shipped_map_path("jagged"))
    copy = tmp_path / "my_map.yaml"
    copy.write_text(src.read_text())
    assert resolve_maps(["spiral", str(copy)]) == {"spiral": "spiral", "my_map": str(copy.resolve())}
    with pytest.raises(ConfigError, match="--maps nowhere.yaml: .*not found"):
        resolve_maps(["nowhere.yaml"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("bounds: 3\n")
    with pytest.raises(ConfigError, match="--maps .*bad.yaml"):
        resolve_maps([str(bad)])


def test_run_ids_pair_methods_by_seed() -> None:
    specs = build_matrix({"jagged": "jagged"}, ["dynamic-ellipsoid", "static-voronoi"], [0, 1], 10.0)
    assert [s.run_id for s in specs] == ["jagged/dynamic-ellipsoid/seed000", "jagged/static-voronoi/seed000",
                                         "jagged/dynamic-ellipsoid/seed001", "jagged/static-voronoi/seed001"]
    args = RunSpec("m", "/x/m.yaml", "static-ellipsoid", 3, 12.5, visit_rule="current",
                   fixed_tracker_starts=True).mission_args()
    assert args[:6] == ["--map", "/x/m.yaml", "--method", "static-ellipsoid", "--seed", "3"]
    assert "--fixed-tracker-starts" in args and args[args.index("--visit-rule") + 1] == "current"


def _matrix(tmp_path: Path, seeds: list[int] = [0, 1, 2]) -> list[RunSpec]:  # noqa: B006
    return build_matrix({"jagged": "jagged", "spiral": "spiral"}, ["dynamic-ellipsoid", "static-voronoi"],
                        seeds, 10.0)


def _run(specs: list[RunSpec], out: Path, workers: int = 2) -> tuple[object, str]:
    stream = io.StringIO()
    summary = run_matrix(specs, out, LocalExecutor(workers), workers=workers, parameters={"p": 1},
                         run_fn=fake_run, stream=stream)
    return summary, stream.getvalue()


def test_matrix_runs_every_run_and_resumes(tmp_path: Path) -> None:
    specs = _matrix(tmp_path)
    summary, text = _run(specs[:5], tmp_path / "out")
    assert summary.ok == 5 and summary.exit_code == 0
    assert "[5/5] failures 0" in text and "ETA" in text
    first = {p: p.read_text() for p in (tmp_path / "out" / "results").rglob("*.json")}
    summary, text = _run(specs, tmp_path / "out")  # the whole matrix: 5 skipped, 7 run
    assert (summary.total, summary.skipped, summary.ok) == (12, 5, 12)
    assert "12 runs, 5 already finished, 7 to run" in text
    assert all(p.read_text() == t for p, t in first.items())  # finished records untouched
    records = store.load_results(tmp_path / "out")
    assert [r["id"] for r in records] == sorted(s.run_id for s in specs)
    assert all(r["metrics"] == fake_metrics(r["spec"]) for r in records)
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert len(manifest["sessions"]) == 2 and manifest["sessions"][0]["commit"]
    assert set(manifest["runs"]) == {s.run_id for s in specs}
    assert all(r["host"] and r["wall_s"] is not None for r in manifest["runs"].values())


def test_a_failed_run_is_retried_once_then_reported(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    specs = _matrix(tmp_path, seeds=[0])
    monkeypatch.setenv("FAKE_FAIL_ONCE", specs[0].run_id)
    monkeypatch.setenv("FAKE_FAIL_ALWAYS", specs[1].run_id)
    summary, text = _run(specs, tmp_path / "out")
    assert summary.ok == 3 and [r["id"] for r in summary.failed] == [specs[1].run_id]
    assert summary.exit_code == 1
    assert f"{specs[0].run_id} failed, retrying" in text
    assert f"failed twice: {specs[1].run_id} (fake failure); log " in text
    rec = store.read_result(tmp_path / "out", specs[1].run_id)
    assert rec["status"] == "failed" and rec["attempt"] == 2 and Path(rec["log"]).name == "attempt2"
    assert store.read_result(tmp_path / "out", specs[0].run_id)["attempt"] == 2
    # a later session retries only the failed run
    monkeypatch.delenv("FAKE_FAIL_ALWAYS")
    summary, text = _run(specs, tmp_path / "out")
    assert (summary.skipped, summary.ok, summary.failed) == (3, 4, [])


def test_a_worker_exception_is_a_failed_attempt(tmp_path: Path) -> None:
    calls = []

    def flaky(spec: dict, work: str) -> dict:
        calls.append(spec["seed"])
        if calls.count(spec["seed"]) == 1 and spec["seed"] == 1:
            raise RuntimeError("worker lost")
        return fake_run(spec, work)

    specs = build_matrix({"jagged": "jagged"}, ["dynamic-ellipsoid"], [0, 1, 2], 10.0)
    summary = run_matrix(specs, tmp_path / "o", LocalExecutor(1), workers=1, parameters={}, run_fn=flaky,
                         stream=io.StringIO())
    assert summary.ok == 3 and sorted(calls) == [0, 1, 1, 2]


def test_other_settings_in_the_same_out_are_refused(tmp_path: Path) -> None:
    specs = _matrix(tmp_path, seeds=[0])
    _run(specs, tmp_path / "out")
    longer = build_matrix({"jagged": "jagged"}, ["dynamic-ellipsoid"], [0], 20.0)
    with pytest.raises(ConfigError, match=r"seed000.json: finished with other settings \(duration_s 10.0 vs 20.0\)"):
        _run(longer, tmp_path / "out")


def test_a_killed_driver_leaves_valid_records_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "out"
    code = f"""
import io, sys
sys.path.insert(0, {str(TESTS)!r})
from helpers.fake_runs import fake_run
from monitoring_bringup.experiments.executors import LocalExecutor
from monitoring_bringup.experiments.matrix import build_matrix
from monitoring_bringup.experiments.runner import run_matrix
specs = build_matrix({{"jagged": "jagged"}}, ["dynamic-ellipsoid"], list(range(40)), 10.0)
run_matrix(specs, {str(out)!r}, LocalExecutor(2), workers=2, parameters={{}}, run_fn=fake_run, stream=sys.stdout)
"""
    env = {**os.environ, "FAKE_SLEEP_S": "0.05"}
    proc = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and len(list((out / "results").rglob("*.json"))) < 6:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)
    proc.stdout.close()
    records = store.load_results(out)  # every stored record parses
    assert 6 <= len(records) < 40 and all(r["status"] == "ok" for r in records)
    assert not list(out.rglob("*.tmp")) or all(p.name.startswith(".") for p in out.rglob("*.tmp"))
    specs = build_matrix({"jagged": "jagged"}, ["dynamic-ellipsoid"], list(range(40)), 10.0)
    summary, _ = _run(specs, out)
    assert summary.skipped == len(records) and summary.ok == 40


def test_execute_run_reports_a_failed_mission_with_its_log(tmp_path: Path) -> None:
    bad = tmp_path / "bad_params.yaml"
    bad.write_text("[1, 2]\n")  # run_mission rejects it before starting any node
    spec = RunSpec("jagged", "jagged", "dynamic-ellipsoid", 0, 5.0, params_file=str(bad))
    rec = execute_run(spec.to_dict(), str(tmp_path))
    assert rec["status"] == "failed" and rec["exit_code"] == 2 and rec["reason"] == "run_mission exit 2"
    assert "bad_params.yaml" in Path(rec["log"]).read_text()
    again = execute_run(spec.to_dict(), str(tmp_path))  # the first attempt is moved aside, not deleted
    assert Path(again["previous_attempt"], "logs", "launcher.log").read_text() == Path(rec["log"]).read_text()


def test_bad_input_is_one_line_exit_2(tmp_path: Path) -> None:
    cases = [
        (["--maps", "nowhere.yaml", "--seeds", "0"], "error: --maps nowhere.yaml: "),
        (["--maps", "jagged", "--seeds", "3-1"], "error: --seeds '3-1': the range is empty"),
        (["--maps", "jagged", "--seeds", "0", "--methods", "x"], "error: --methods 'x'"),
        (["--maps", "jagged", "--seeds", "0", "--executor", "ray"], "error: --executor ray: not supported"),
        (["--maps", "jagged", "--seeds", "0", "--workers", "0"], "error: --workers 0: need at least 1"),
        (["--maps", "jagged", "--seeds", "0", "--scheduler", "tcp://x:1"], "error: --scheduler needs --executor dask"),
        (["--maps", "jagged", "--seeds", "0", "--duration", "-1"], "error: --duration -1.0: must be > 0 s"),
    ]
    for args, expected in cases:
        res = subprocess.run([sys.executable, str(RUN_EXPERIMENTS), *args, "--out", str(tmp_path / "o")],
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 2, (args, res.stderr)
        assert res.stderr.startswith(expected) and res.stderr.count("\n") == 1, res.stderr
    assert not (tmp_path / "o").exists()
    with pytest.raises(ConfigError, match="--executor 'x'"):
        make_executor("x", 1)
