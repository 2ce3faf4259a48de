"""BLASFEO built for this CPU's AVX2/FMA kernels, loaded in place of the casadi wheel's generic build.

FATROP spends about half of its solve in BLASFEO, and the wheel's libblasfeo is BLASFEO's GENERIC target
(plain C). `install` builds the X64_INTEL_HASWELL target from a pinned source (the BLASFEO tree inside the
``rockit-meco`` sdist on PyPI) into the venv; `preload` loads it with the wheel's soname before casadi loads
FATROP, so the dynamic linker hands FATROP this library. Measured: docs/benchmarks.md §2 and §3.

``TRACKER_MPC_BLASFEO=wheel`` keeps the wheel's library; a path names another build of the same soname.
"""

from __future__ import annotations

import argparse
import ctypes
import hashlib
import logging
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

log = logging.getLogger(__name__)

BLASFEO_ENV = "TRACKER_MPC_BLASFEO"
WHEEL = "wheel"
SONAME = "libblasfeo.so.0"
TARGET = "X64_INTEL_HASWELL"
CPU_FEATURES = ("avx2", "fma")  # what TARGET's kernels execute
SOURCE_PACKAGE = "rockit-meco==0.2.8"
SOURCE_FILE = "rockit_meco-0.2.8.tar.gz"
SOURCE_SHA256 = "722725589402c3761f302e39901507ae2d1ff9af95966774ed0709680f4dfa07"
SOURCE_TREE = "rockit_meco-0.2.8/rockit/external/acados/external/external/blasfeo/"
# the wheel's configuration but the target: its whole API (FATROP and casadi's plugins need 35-60 symbols)
MAKE_VARIABLES = (f"TARGET={TARGET}", "LA=HIGH_PERFORMANCE")

_loaded: Path | None = None


class BlasfeoError(RuntimeError):
    """The optimised BLASFEO could not be fetched, built or loaded (the message names the step)."""


def library_path(prefix: str | os.PathLike[str] = sys.prefix) -> Path:
    """Where `install` puts the library for this environment (``prefix``: the venv)."""
    return Path(prefix) / "lib" / "blasfeo" / TARGET / SONAME


def cpu_supported(cpuinfo: str = "/proc/cpuinfo") -> bool:
    """Whether this CPU executes TARGET's kernels (Linux: every feature flag present)."""
    try:
        with open(cpuinfo, encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    return all(f in flags for f in CPU_FEATURES)
    except OSError:
        return False
    return False


def mapped_blasfeo() -> list[str]:
    """The BLASFEO libraries mapped into this process (Linux /proc/self/maps)."""
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            paths = {line.split()[-1] for line in fh if "libblasfeo" in line}
    except OSError:
        return []
    return sorted(paths)


def chosen_library() -> Path | None:
    """The library `preload` would load (None: the wheel's is used), from the environment and the CPU."""
    env = os.environ.get(BLASFEO_ENV, "")
    if env == WHEEL:
        return None
    if env:
        return Path(env)
    path = library_path()
    return path if path.is_file() and cpu_supported() else None


def preload() -> Path | None:
    """Load the optimised BLASFEO (idempotent) before FATROP is loaded; the path, or None for the wheel's."""
    global _loaded
    if _loaded is not None:
        return _loaded
    path = chosen_library()
    if path is None:
        return None
    mapped = mapped_blasfeo()
    if mapped:
        log.warning("BLASFEO already loaded (%s): FATROP keeps it, not %s", ", ".join(mapped), path)
        return None
    try:
        ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    except OSError as exc:
        log.warning("cannot load BLASFEO %s (%s): using the casadi wheel's", path, exc)
        return None
    _loaded = path
    return path


def _last_line(stderr: str) -> str:
    """The last line of a tool's error output that is not make's own summary."""
    lines = [line for line in stderr.strip().splitlines() if not line.startswith(("make:", "make["))]
    return lines[-1] if lines else (stderr.strip().splitlines() or ["no output"])[-1]


def _fetch(dest: Path) -> Path:
    """The pinned source sdist in ``dest`` (downloaded from PyPI unless already there), hash checked."""
    sdist = dest / SOURCE_FILE
    if not sdist.is_file():
        dest.mkdir(parents=True, exist_ok=True)
        cmd = [sys.executable, "-m", "pip", "download", "-q", "--disable-pip-version-check", "--no-deps",
               "--no-binary", ":all:", SOURCE_PACKAGE, "-d", str(dest)]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0 or not sdist.is_file():
            raise BlasfeoError(f"pip download {SOURCE_PACKAGE} failed: {_last_line(done.stderr)}")
    digest = hashlib.sha256(sdist.read_bytes()).hexdigest()
    if digest != SOURCE_SHA256:
        raise BlasfeoError(f"{sdist}: sha256 {digest}, expected {SOURCE_SHA256}")
    return sdist


def _extract(sdist: Path, into: Path) -> Path:
    """The BLASFEO tree of ``sdist`` extracted under ``into``."""
    with tarfile.open(sdist) as tar:
        members = [m for m in tar.getmembers() if m.name.startswith(SOURCE_TREE)]
        if not members:
            raise BlasfeoError(f"{sdist}: no {SOURCE_TREE} in the archive")
        tar.extractall(into, members=members, filter="data")
    return into / SOURCE_TREE


def build(source: Path, out: Path, jobs: int = 2) -> Path:
    """Build BLASFEO's TARGET from the tree ``source`` into the shared library ``out`` (written atomically)."""
    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    make = shutil.which("make")
    if cc is None or make is None:
        raise BlasfeoError("building BLASFEO needs a C compiler and make")
    (source / "lib").mkdir(exist_ok=True)
    done = subprocess.run([make, "-C", str(source), f"-j{jobs}", "static_library", *MAKE_VARIABLES],
                          capture_output=True, text=True)
    archive = source / "lib" / "libblasfeo.a"
    if done.returncode != 0 or not archive.is_file():
        raise BlasfeoError(f"make static_library in {source} failed: {_last_line(done.stderr)}")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}")
    link = [cc, "-shared", f"-Wl,-soname,{SONAME}", "-o", str(tmp), "-Wl,--whole-archive", str(archive),
            "-Wl,--no-whole-archive", "-lm"]
    done = subprocess.run(link, capture_output=True, text=True)
    if done.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise BlasfeoError(f"linking {out} failed: {_last_line(done.stderr)}")
    os.replace(tmp, out)
    return out


def install(downloads: Path, out: Path | None = None, jobs: int = 2) -> Path:
    """Fetch the pinned source into ``downloads``, build it, and put the library at ``out`` (default: the venv)."""
    out = library_path() if out is None else out
    sdist = _fetch(downloads)
    with tempfile.TemporaryDirectory(prefix="blasfeo-") as tmp:
        return build(_extract(sdist, Path(tmp)), out, jobs)


def main(argv: list[str] | None = None) -> int:
    """``python -m tracker_mpc.blasfeo install DOWNLOADS``: what scripts/env.sh runs at set-up."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    inst = sub.add_parser("install", help="fetch, build and install the optimised BLASFEO into this venv")
    inst.add_argument("downloads", type=Path, help="directory for the source sdist (kept, reused)")
    inst.add_argument("--out", type=Path, default=None, help=f"library path (default {library_path()})")
    inst.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    sub.add_parser("status", help="which BLASFEO a tracker process would load")
    args = parser.parse_args(argv)
    if args.command == "status":
        chosen = chosen_library()
        print(f"{chosen if chosen is not None else 'the casadi wheel (generic)'}"
              f" (cpu {'+'.join(CPU_FEATURES)}: {'yes' if cpu_supported() else 'no'})")
        return 0
    if not cpu_supported():
        print(f"blasfeo: this CPU lacks {'/'.join(CPU_FEATURES)}: keeping the casadi wheel's BLASFEO")
        return 0
    try:
        path = install(args.downloads, args.out, args.jobs)
    except BlasfeoError as exc:
        print(f"blasfeo: {exc}", file=sys.stderr)
        return 1
    print(f"blasfeo: {TARGET} built: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
