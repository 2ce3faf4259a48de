"""What the benchmark scripts share: where the shared maps are, and reading /proc/<pid>/stat."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# ../shared/maps next to the clone, else the machine's /work/shared/maps
SHARED_MAPS = next((p for p in (ROOT.parent / "shared" / "maps", Path("/work/shared/maps")) if p.is_dir()),
                   ROOT.parent / "shared" / "maps")
CLK_TCK = os.sysconf("SC_CLK_TCK")


def stat_fields(stat_file: Path) -> list[str]:
    """Fields after the command name of a /proc stat file: [2] process group, [11] utime, [12] stime."""
    return stat_file.read_text().rsplit(")", 1)[1].split()


def cpu_seconds(fields: list[str]) -> float:
    """utime + stime of `stat_fields` in seconds."""
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def group_pids(pgid: int) -> list[int]:
    """Every process of process group `pgid` (a child and anything it started)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                if int(stat_fields(proc / "stat")[2]) == pgid:
                    pids.append(int(proc.name))
            except (OSError, IndexError, ValueError):
                continue
    return pids
