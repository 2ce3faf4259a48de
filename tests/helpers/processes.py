"""Processes of a test, found by a marker in their command line (tests only)."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path


def processes_of(marker: Path | str) -> list[tuple[int, str]]:
    """(pid, command line) of every process whose command line names `marker` (the caller excluded)."""
    ps = subprocess.run(["ps", "-ww", "-eo", "pid=,args="], capture_output=True, text=True).stdout.splitlines()
    out = []
    for line in ps:
        pid, _, args = line.strip().partition(" ")
        if str(marker) in args and int(pid) != os.getpid():
            out.append((int(pid), args))
    return out
