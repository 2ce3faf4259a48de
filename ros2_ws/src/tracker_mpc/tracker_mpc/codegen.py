"""Compile an NLP's casadi oracle functions to C once and reuse the shared library (a disk cache).

The cache key hashes the generated source, the compiler flags and the CPU's feature flags; processes
starting together share one compile through a file lock; portable flags are used if the compiler
rejects -march=native. Why and what it saves: docs/tracker_mpc.md#solvers.
"""

from __future__ import annotations

import fcntl
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

log = logging.getLogger(__name__)

CACHE_ENV = "TRACKER_MPC_CACHE_DIR"
COMPILER_FLAGS: tuple[str, ...] = ("-O2", "-march=native", "-fPIC", "-shared")
PORTABLE_FLAGS = ("-O2", "-fPIC", "-shared")


def cpu_signature() -> str:
    """This CPU's feature flags (Linux /proc/cpuinfo), else the platform's processor name."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.startswith(("flags", "Features")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return f"{platform.machine()} {platform.processor()}"


def cache_dir() -> Path:
    """$TRACKER_MPC_CACHE_DIR, else $XDG_CACHE_HOME/ellipsoid_graphs/tracker_mpc, else ~/.cache/..."""
    env = os.environ.get(CACHE_ENV)
    if env:
        return Path(env)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "ellipsoid_graphs" / "tracker_mpc"


def compiler() -> str | None:
    return shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")


def compiled_library(solver: ca.Function, tag: str) -> Path | None:
    """Path of a shared library with ``solver``'s NLP functions (compiled now or taken from the cache).

    Returns None (the caller keeps the uncompiled solver) when no C compiler
    is available or compilation fails; the reason is logged.
    """
    cc = compiler()
    if cc is None:
        log.warning("no C compiler found: the MPC runs without compiled functions (slower)")
        return None
    try:
        return _compiled_library(solver, tag, cc)
    except OSError as exc:  # unwritable cache, full disk, ...: run uncompiled rather than not at all
        log.warning("cannot use the MPC code cache %s (%s); running uncompiled", cache_dir(), exc)
        return None


def _compiled_library(solver: ca.Function, tag: str, cc: str) -> Path | None:
    directory = cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="tracker_mpc_cg_") as tmp:
        name = f"{tag}_nlp"
        cwd = os.getcwd()
        try:
            os.chdir(tmp)  # generate_dependencies writes into the working directory
            solver.generate_dependencies(f"{name}.c")
        finally:
            os.chdir(cwd)
        source = Path(tmp) / f"{name}.c"
        key = source.read_bytes() + " ".join(COMPILER_FLAGS).encode() + cpu_signature().encode()
        digest = hashlib.sha256(key).hexdigest()[:16]
        target = directory / f"{tag}_{digest}.so"
        if target.exists():
            return target
        with open(directory / f"{tag}_{digest}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be compiling the same source
            if target.exists():
                return target
            log.info("compiling the MPC's NLP functions (one-time, cached in %s)", directory)
            partial = Path(tmp) / f"{name}.so"
            result = subprocess.run(
                [cc, *COMPILER_FLAGS, str(source), "-o", str(partial)], capture_output=True, text=True
            )
            if result.returncode != 0 and "march" in result.stderr:  # a compiler without -march=native
                result = subprocess.run(
                    [cc, *PORTABLE_FLAGS, str(source), "-o", str(partial)], capture_output=True, text=True
                )
            if result.returncode != 0:
                log.warning("compiling the MPC functions failed (%s); running uncompiled", result.stderr[-300:])
                return None
            staged = directory / f".{target.name}.{os.getpid()}"
            shutil.copyfile(partial, staged)
            os.replace(staged, target)  # atomic: readers never see a half-written library
    return target
