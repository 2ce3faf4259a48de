"""What the benchmark scripts share: where the shared maps are, and reading /proc/<pid>/stat."""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# ../shared/maps next to the clone, else the machine's /work/shared/maps
SHARED_MAPS = next((p for p in (ROOT.parent / "shared" / "maps", Path("/work/shared/maps")) if p.is_dir()),
                   ROOT.parent / "shared" / "maps")
CLK_TCK = os.sysconf("SC_CLK_TCK")


def stat_fields(stat_file: Path | str) -> list[str]:
    """Fields after the command name of a /proc stat file: [2] process group, [11] utime, [12] stime."""
    fd = os.open(stat_file, os.O_RDONLY)
    try:
        return os.read(fd, 4096).decode().rsplit(")", 1)[1].split()
    finally:
        os.close(fd)


def cpu_seconds(fields: list[str]) -> float:
    """utime + stime of `stat_fields` in seconds."""
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def group_members(pgids: Iterable[int]) -> dict[int, list[int]]:
    """Every process of each process group in `pgids` (a child and anything it started), in one pass over /proc."""
    members: dict[int, list[int]] = {g: [] for g in pgids}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                group = int(stat_fields(f"/proc/{name}/stat")[2])
            except (OSError, IndexError, ValueError):
                continue
            if group in members:
                members[group].append(int(name))
    return members
