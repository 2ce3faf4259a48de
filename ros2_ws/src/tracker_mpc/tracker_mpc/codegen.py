"""Compile an NLP's casadi functions to C once and reuse the shared library (a disk cache).

`compiled_library`: the oracle functions (cost, constraints, derivatives), loaded back by casadi's
nlpsol.  `compiled_fatrop_solver`: the whole FATROP solver (casadi's generated driver plus those
functions, linked against the wheel's libfatrop), called through ctypes by `tracker_mpc.fatrop_c`.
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
import re
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Sequence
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
    return _compile_cached(lambda name: solver.generate_dependencies(f"{name}.c"), f"{tag}_nlp", tag, cc, ())


def _compile_cached(generate: Callable[[str], object], name: str, tag: str, cc: str,
                    link: Sequence[str], patch: Callable[[str], str] | None = None) -> Path | None:
    """Generate ``name``.c in a scratch directory, optionally ``patch`` it, compile it with ``link`` flags
    appended (or take the cached library of the same source, flags and CPU)."""
    directory = cache_dir()
    directory.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="tracker_mpc_cg_") as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)  # casadi's generators write into the working directory
            generate(name)
        finally:
            os.chdir(cwd)
        source = Path(tmp) / f"{name}.c"
        if patch is not None:
            source.write_text(patch(source.read_text()))
        key = source.read_bytes() + " ".join([*COMPILER_FLAGS, *link]).encode() + cpu_signature().encode()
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
                [cc, *COMPILER_FLAGS, str(source), "-o", str(partial), *link], capture_output=True, text=True
            )
            if result.returncode != 0 and "march" in result.stderr:  # a compiler without -march=native
                result = subprocess.run(
                    [cc, *PORTABLE_FLAGS, str(source), "-o", str(partial), *link], capture_output=True, text=True
                )
            if result.returncode != 0:
                log.warning("compiling the MPC functions failed (%s); running uncompiled", result.stderr[-300:])
                return None
            staged = directory / f".{target.name}.{os.getpid()}"
            shutil.copyfile(partial, staged)
            os.replace(staged, target)  # atomic: readers never see a half-written library
    return target


# ---------------------------------------------------------------------- the whole FATROP solver in C
MAX_SOLVER_SLOTS = 256  # memory slots of one compiled solver library (one per MpcNlp in a process)
FATROP_OPTIONS = ("tol", "mu_init", "max_iter", "print_level")  # set per call from the slot's values
FATROP_TIMINGS = ("total", "initialization", "compute_sd", "eval_hess", "eval_jac", "eval_grad", "eval_obj",
                  "eval_cv", "duinf")  # FATROP's timers, `<prefix>_timings` (compute_sd: the Riccati recursion)
_OPTION_BLOCK = re.compile(r"int new_solver = \(d->solver == 0\);\n(\s*)casadi_fatrop_presolve\(d\);\n"
                           r"\s*if \(new_solver\) \{\n(?P<body>(?:\s*fatrop_ocp_c_set_option_\w+\(d->solver, "
                           r"\"\w+\", [^;]+\);\n)+)\s*\}")


CREATE_CALL = "d->solver = fatrop_ocp_c_create("
# A projection of the whole constraint Jacobian onto the identity blocks, followed by a check with an empty body:
# dead work in every Jacobian evaluation (removed when present).
DEAD_IDENTITY_CHECK = """  casadi_project(d->a, p->sp_a, d->I, p->Isp, d->pv);
  for (i=0;i<p->Isp[2+p->Isp[1]];++i) {
    if (d->I[i]!=1.0) {
    }
  }
"""
PRESOLVE_DEF = "void casadi_fatrop_presolve(struct casadi_fatrop_data* d) {"


class SolverPatchError(RuntimeError):
    """casadi generated a FATROP driver this module does not know how to patch (another casadi version)."""


def patch_fatrop_source(source: str, prefix: str) -> str:
    """casadi's generated FATROP driver, changed in two ways, plus the entry point `<prefix>_run`.

    1. Options are set before every solve, from per-slot values (`<prefix>_set_options`).  The generated
       code sets them only when it creates the FATROP solver, but `casadi_fatrop_presolve` re-creates
       that solver whenever the number of active inequality rows per stage changes (an ellipsoid row
       switched on or off), and the re-created one runs with FATROP's defaults (tol 1e-8, max_iter 1000).
    2. `<prefix>_run` zeroes the work vectors before each call: left over from the previous solve they
       change the result, so a solve would depend on the solves before it.

    Options are applied only to a solver object that does not have them yet (a new one, or after
    `<prefix>_set_options`), and a dead projection in the Jacobian evaluation is dropped
    (`DEAD_IDENTITY_CHECK`).  `<prefix>_timings` reads FATROP's own timers (profiling).
    """
    match = _OPTION_BLOCK.search(source)
    if match is None or len(_OPTION_BLOCK.findall(source)) != 1:
        raise SolverPatchError("the generated FATROP driver does not have the expected option block")
    names = re.findall(r'"(\w+)"', match.group("body"))
    if sorted(names) != sorted(FATROP_OPTIONS):
        raise SolverPatchError(f"unexpected FATROP options in the generated driver: {names}")
    indent = match.group(1)
    applied = (f"{prefix}_created = 0;\n{indent}casadi_fatrop_presolve(d);\n{indent}"
               f"{prefix}_apply_options(d->solver, mem);")
    out = source[: match.start()] + applied + source[match.end():]
    for anchor, replacement in ((CREATE_CALL, f"{prefix}_created = 1;\n    ++{prefix}_creations;\n    {CREATE_CALL}"),
                                (PRESOLVE_DEF, f"static int {prefix}_created;  /* presolve made a new FATROP solver */\n"
                                               f"static long long {prefix}_creations;  /* FATROP solvers made */\n"
                                               f"{PRESOLVE_DEF}")):
        if out.count(anchor) != 1:
            raise SolverPatchError(f"the generated FATROP driver does not have one '{anchor}'")
        out = out.replace(anchor, replacement)
    out = out.replace(DEAD_IDENTITY_CHECK, "", 1)
    helpers = f"""
static double {prefix}_opt_tol[CASADI_MAX_NUM_THREADS];
static double {prefix}_opt_mu_init[CASADI_MAX_NUM_THREADS];
static int {prefix}_opt_max_iter[CASADI_MAX_NUM_THREADS];
static int {prefix}_opt_print_level[CASADI_MAX_NUM_THREADS];
static int {prefix}_opt_it_ref[CASADI_MAX_NUM_THREADS];
static int {prefix}_configured[CASADI_MAX_NUM_THREADS];
static void {prefix}_apply_options(struct FatropOcpCSolver* s, int mem) {{
  if ({prefix}_configured[mem] && !{prefix}_created) return;  /* this solver object has the options already */
  {prefix}_configured[mem] = 1;
  if ({prefix}_opt_it_ref[mem] >= 0) fatrop_ocp_c_set_option_bool(s, "linsol_it_ref", {prefix}_opt_it_ref[mem]);
  fatrop_ocp_c_set_option_double(s, "tol", {prefix}_opt_tol[mem]);
  fatrop_ocp_c_set_option_double(s, "mu_init", {prefix}_opt_mu_init[mem]);
  fatrop_ocp_c_set_option_int(s, "max_iter", {prefix}_opt_max_iter[mem]);
  fatrop_ocp_c_set_option_int(s, "print_level", {prefix}_opt_print_level[mem]);
}}
"""
    anchor = "static int casadi_f0("
    if out.count(anchor) != 1:
        raise SolverPatchError("the generated FATROP driver has no single casadi_f0")
    out = out.replace(anchor, helpers + anchor)
    out += f"""
#include <string.h>
CASADI_SYMBOL_EXPORT void {prefix}_set_options(int mem, double tol, double mu_init, int max_iter, int print_level,
                                                int it_ref) {{
  {prefix}_opt_tol[mem] = tol; {prefix}_opt_mu_init[mem] = mu_init;
  {prefix}_opt_max_iter[mem] = max_iter; {prefix}_opt_print_level[mem] = print_level;
  {prefix}_opt_it_ref[mem] = it_ref; {prefix}_configured[mem] = 0;
}}
/* One solve on slot mem from zeroed work vectors; stats = [iterations, success, return status]. */
CASADI_SYMBOL_EXPORT int {prefix}_run(int mem, const casadi_real** arg, casadi_real** res, casadi_int* iw,
                                      casadi_real* w, casadi_int n_iw, casadi_int n_w, int* stats) {{
  int rc;
  memset(iw, 0, n_iw * sizeof(casadi_int));
  memset(w, 0, n_w * sizeof(casadi_real));
  rc = casadi_f0(arg, res, iw, w, mem);
  stats[0] = casadi_f0_mem[mem].stats.iterations_count;
  stats[1] = casadi_f0_mem[mem].success;
  stats[2] = casadi_f0_mem[mem].return_status;
  return rc;
}}
/* How many FATROP solver objects this library has created (all slots). */
CASADI_SYMBOL_EXPORT long long {prefix}_creations_count(void) {{ return {prefix}_creations; }}
/* FATROP's own timers of slot mem's last solve (seconds), in the order of FATROP_TIMINGS. */
CASADI_SYMBOL_EXPORT void {prefix}_timings(int mem, double* out) {{
  const struct casadi_fatrop_data* d = &casadi_f0_mem[mem];
  out[0] = d->stats.time_total; out[1] = d->stats.initialization_time; out[2] = d->stats.compute_sd_time;
  out[3] = d->stats.eval_hess_time; out[4] = d->stats.eval_jac_time; out[5] = d->stats.eval_grad_time;
  out[6] = d->stats.eval_obj_time; out[7] = d->stats.eval_cv_time; out[8] = d->stats.duinf_time;
}}
/* Drop slot mem's FATROP solver: the next solve starts a fresh one. */
CASADI_SYMBOL_EXPORT void {prefix}_reset(int mem) {{
  casadi_fatrop_free_mem(&casadi_f0_mem[mem]);
  {prefix}_configured[mem] = 0;
}}
"""
    return out


def compiled_fatrop_solver(solver: ca.Function, tag: str) -> Path | None:
    """Path of a shared library with the whole FATROP ``solver`` (its name is the C prefix), or None
    (the reason logged): no compiler, an unwritable cache, a failed compile or an unexpected driver."""
    cc = compiler()
    if cc is None:
        log.warning("no C compiler found: the MPC runs without compiled functions (slower)")
        return None
    casadi_dir = Path(ca.__file__).resolve().parent
    link = (f"-DCASADI_MAX_NUM_THREADS={MAX_SOLVER_SLOTS}", f"-I{casadi_dir / 'include'}", f"-L{casadi_dir}",
            "-lfatrop", f"-Wl,-rpath,{casadi_dir}")
    prefix = solver.name()
    try:
        return _compile_cached(lambda name: solver.generate(f"{name}.c", {"with_header": False}), prefix, tag, cc,
                               link, lambda src: patch_fatrop_source(src, prefix))
    except SolverPatchError as exc:
        log.warning("cannot compile the whole FATROP solver (%s); using casadi's", exc)
        return None
    except OSError as exc:
        log.warning("cannot use the MPC code cache %s (%s); using casadi's solver", cache_dir(), exc)
        return None
