"""scripts/decompose_map.py: the JSON export, the PNG, one-line errors, nothing overwritten."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from ellipsoid_map.ellipsoid import Ellipsoid
from ellipsoid_map.map_loading import load_map
from ellipsoid_map.synthetic_maps import slam_arena

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "decompose_map.py"
DATA = REPO / "tests" / "data" / "maps"


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True, timeout=300)


def test_export_holds_the_graph_and_the_summary(tmp_path: Path) -> None:
    map_file = slam_arena(tmp_path / "arena.yaml", seed=2)
    out, png = tmp_path / "d.json", tmp_path / "d.png"
    proc = run(map_file, "--out", out, "--png", png)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(out.read_text())
    assert set(doc) == {"map", "bounds", "ellipsoids", "edges", "components", "free_components", "seconds", "warnings"}
    m = load_map(map_file)
    np.testing.assert_allclose(doc["bounds"], m.bounds)
    ells = [Ellipsoid(np.array(e["center"]), np.array(e["shape"])) for e in doc["ellipsoids"]]
    assert ells and all(not m.in_obstacle(e.center[None])[0] for e in ells)
    n = len(ells)
    assert all(0 <= i < j < n and w >= 0 for i, j, w in doc["edges"])
    assert sorted(k for c in doc["components"] for k in c) == list(range(n))
    assert len(doc["components"]) == doc["free_components"] == 1
    assert doc["seconds"] > 0 and isinstance(doc["warnings"], list)
    line = proc.stdout.strip()
    assert "\n" not in line and f"{n} ellipsoids" in line and "1 graph component(s) for 1 free region(s)" in line
    assert png.stat().st_size > 0


def test_repairs_are_listed_in_the_warnings(tmp_path: Path) -> None:
    out = tmp_path / "w.json"
    proc = run(DATA / "bad_self_intersecting.yaml", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert any("obstacles[1]" in w and "even-odd" in w for w in json.loads(out.read_text())["warnings"])


def test_bad_input_is_one_line_and_nothing_is_overwritten(tmp_path: Path) -> None:
    out = tmp_path / "keep.json"
    out.write_text("precious")
    proc = run("jagged", "--out", out)
    assert proc.returncode == 2 and proc.stderr.strip().count("\n") == 0
    assert "already exists (not overwritten)" in proc.stderr and out.read_text() == "precious"
    proc = run(DATA / "bad_self_intersecting.yaml", "--out", tmp_path / "x.json", "--strict")
    assert proc.returncode == 2 and "polygon is self-intersecting" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.json").exists()
    proc = run("jagged", "--spacing", "0", "--out", tmp_path / "y.json")
    assert proc.returncode == 2 and "--spacing: must be > 0" in proc.stderr
