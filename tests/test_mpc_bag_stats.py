"""scripts/mpc_bag_stats.py refuses bad input with one line and exit 2 (its figures: docs/benchmarks.md §2, §3)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "mpc_bag_stats.py"


@pytest.mark.parametrize("args, message", [
    (["{tmp}/nothing"], "nothing"),
    (["{tmp}", "--ticks", "0"], "--ticks must be >= 1"),
])
def test_bad_input_is_one_line(tmp_path: Path, args: list[str], message: str) -> None:
    run = subprocess.run([sys.executable, str(SCRIPT), *(a.format(tmp=tmp_path) for a in args)],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], run.stderr
    assert "Traceback" not in run.stderr
