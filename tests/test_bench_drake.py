"""scripts/bench_drake.py: bad input is one line and exit 2; with the optional Drake venv (bash
scripts/drake_env.sh) the comparison runs on a small generated map (skipped cleanly without it)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "bench_drake.py"
DRAKE_PYTHON = ROOT / ".venv-drake" / "bin" / "python"


def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=timeout)


def test_missing_drake_venv_is_one_line_and_exit_2(tmp_path: Path) -> None:
    proc = run("--drake-python", str(tmp_path / "nope" / "python"), "--maps", "jagged")
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"error: --drake-python {tmp_path / 'nope' / 'python'}: not found (run: bash scripts/drake_env.sh)"]


def test_existing_out_is_not_overwritten(tmp_path: Path) -> None:
    out = tmp_path / "table.md"
    out.write_text("keep me\n")
    fake = tmp_path / "python"
    fake.write_text("")
    proc = run("--drake-python", str(fake), "--out", str(out))
    assert proc.returncode == 2 and "already exists (not overwritten)" in proc.stderr
    assert out.read_text() == "keep me\n"


def test_bad_repeat_is_rejected(tmp_path: Path) -> None:
    fake = tmp_path / "python"
    fake.write_text("")
    proc = run("--drake-python", str(fake), "--repeat", "0")
    assert proc.returncode == 2 and "--repeat 0: must be >= 1" in proc.stderr


@pytest.mark.skipif(not DRAKE_PYTHON.exists(), reason="no Drake venv (bash scripts/drake_env.sh)")
def test_drake_comparison_on_a_generated_maze(tmp_path: Path) -> None:
    out = tmp_path / "drake.md"
    proc = run("--maps", "gen:maze1", "--repeat", "1", "--samples", "2000", "--out", str(out), timeout=300)
    assert proc.returncode == 0, proc.stderr
    rows = [line for line in out.read_text().splitlines() if line.startswith("| gen:maze1 |")]
    assert len(rows) == 1
    cells = [c.strip() for c in rows[0].strip("|").split("|")]
    ours, theirs = (int(x) for x in cells[4].split(" / "))
    cov_ours, cov_drake = (float(x) for x in cells[5].split(" / "))
    assert ours > 10 and theirs > 10  # both decomposed the maze
    assert 0.5 < cov_ours <= 1.0 and 0.5 < cov_drake <= 1.0
    assert float(cells[9]) > 0 and cells[11] in ("PASS", "FAIL")
