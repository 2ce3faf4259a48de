"""scripts/bench_map.py's fresh-process measure: a new process loads, decomposes and bridges a map and
reports its seconds (numba's cache load included)."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_fresh_process_measure_reports_the_seconds_of_a_real_run(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        bench_map = importlib.import_module("bench_map")
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    path = bench_map.resolve("gen:maze1", tmp_path)
    assert Path(path).exists()
    seconds = bench_map.fresh(path)
    assert 0.0 < seconds < 120.0
