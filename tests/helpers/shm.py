"""Fast DDS shared-memory segments a SIGKILLed participant leaves in /dev/shm (tests only).

A participant's segment is `fastrtps_<16 hex>` with a lock file `<segment>_el` that the owner holds
(flock) while it lives; a killed owner cannot remove it.  `remove_stale` deletes the segments that
appeared since `before` and whose lock nobody holds any more, as `fastdds shm clean` would.  The
shared port segments (`fastrtps_port<N>`) are reused by every participant and stay.
"""

from __future__ import annotations

import fcntl
import os
import re
from pathlib import Path

SHM = Path("/dev/shm")
_SEGMENT = re.compile(r"^fastrtps_[0-9a-f]{16}$")


def participant_segments() -> set[str]:
    try:
        return {n for n in os.listdir(SHM) if _SEGMENT.match(n)}
    except OSError:
        return set()


def remove_stale(before: set[str]) -> list[str]:
    """Remove the new segments whose owner is gone; returns their names."""
    removed = []
    for name in sorted(participant_segments() - before):
        lock = SHM / f"{name}_el"
        try:
            fd = os.open(lock, os.O_RDWR)
        except OSError:
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue  # its owner is alive
        try:
            (SHM / name).unlink(missing_ok=True)
            lock.unlink(missing_ok=True)
            removed.append(name)
        finally:
            os.close(fd)
    return removed
