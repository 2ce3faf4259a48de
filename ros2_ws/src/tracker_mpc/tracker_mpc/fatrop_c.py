"""The compiled FATROP solver (`codegen.compiled_fatrop_solver`) called through ctypes, without casadi.

Each `CompiledFatrop` owns one memory slot of the library and preallocated input, output and work
arrays, so a solve is one foreign call: no DM conversions, no dict of arguments, no stats dict.
Options are set per slot and applied before every solve; the work arrays are zeroed by the library
before each call, so a solve depends only on its inputs.  Why: docs/tracker_mpc.md#solvers.
"""

from __future__ import annotations

import ctypes
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .codegen import FATROP_TIMINGS

FloatArray = NDArray[np.float64]
_P = ctypes.POINTER(ctypes.c_double)
_INT = ctypes.c_longlong  # casadi_int
_LIBRARIES: dict[Path, ctypes.CDLL] = {}
_LOCK = threading.Lock()  # the generated driver keeps some scratch in static arrays: one solve at a time


@dataclass(frozen=True)
class FatropResult:
    x: FloatArray  # primal solution (a view of the slot's output buffer: copy to keep)
    f: float
    g: FloatArray  # constraint values at x (view)
    iterations: int
    success: bool
    return_status: int


class CompiledFatrop:
    """One solver slot of a compiled FATROP library for an NLP with the given sizes."""

    def __init__(self, library: Path, prefix: str, n_var: int, n_param: int, n_g: int, tol: float,
                 mu_init: float, max_iter: int, print_level: int = 0, it_ref: int = -1) -> None:
        with _LOCK:
            lib = _LIBRARIES.get(library)
            if lib is None:
                lib = _LIBRARIES[library] = ctypes.CDLL(str(library))
                getattr(lib, f"{prefix}_incref")()  # never dropped: the slots live as long as the process
        self._lib = lib
        work = getattr(lib, f"{prefix}_work")
        work.argtypes = [ctypes.POINTER(_INT)] * 4
        sizes = [_INT() for _ in range(4)]
        work(*[ctypes.byref(s) for s in sizes])
        sz_arg, sz_res, sz_iw, sz_w = (s.value for s in sizes)
        checkout = getattr(lib, f"{prefix}_checkout")
        checkout.restype = ctypes.c_int
        with _LOCK:
            self._mem = int(checkout())
        if self._mem < 0:
            raise RuntimeError(f"no free solver slot in {library.name}")
        self._release = getattr(lib, f"{prefix}_release")
        self._reset = getattr(lib, f"{prefix}_reset")
        self._creations = getattr(lib, f"{prefix}_creations_count")
        self._creations.restype = ctypes.c_longlong
        self._timings = getattr(lib, f"{prefix}_timings")
        self._timings.argtypes = [ctypes.c_int, ctypes.c_void_p]
        self._timing_buf = np.zeros(len(FATROP_TIMINGS))
        self._run = getattr(lib, f"{prefix}_run")
        self._run.restype = ctypes.c_int
        self._run.argtypes = [ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p,
                              _INT, _INT, ctypes.c_void_p]
        set_options = getattr(lib, f"{prefix}_set_options")
        set_options.argtypes = [ctypes.c_int, ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_int, ctypes.c_int]
        self._set_options = set_options
        self._options = [float(tol), float(mu_init), int(max_iter), int(print_level), int(it_ref)]
        set_options(self._mem, *self._options)
        # inputs x0, p, lbx, ubx, lbg, ubg (lam_x0, lam_g0 left NULL = 0); outputs x, f, g (the rest NULL)
        self.x0, self.p = np.zeros(n_var), np.zeros(n_param)
        self.lbx, self.ubx = np.zeros(n_var), np.zeros(n_var)
        self.lbg, self.ubg = np.zeros(n_g), np.zeros(n_g)
        self._x, self._f, self._g = np.zeros(n_var), np.zeros(1), np.zeros(n_g)
        self._iw, self._w = np.zeros(sz_iw, dtype=np.int64), np.zeros(sz_w)
        self._stats = np.zeros(3, dtype=np.int32)
        self._arg = (_P * sz_arg)()
        self._res = (_P * sz_res)()
        for i, a in enumerate((self.x0, self.p, self.lbx, self.ubx, self.lbg, self.ubg)):
            self._arg[i] = a.ctypes.data_as(_P)
        for i, a in enumerate((self._x, self._f, self._g)):
            self._res[i] = a.ctypes.data_as(_P)
        self._call = (self._mem, ctypes.addressof(self._arg), ctypes.addressof(self._res), self._iw.ctypes.data,
                      self._w.ctypes.data, self._iw.size, self._w.size, self._stats.ctypes.data)

    def solve(self) -> FatropResult:
        """Solve from the current contents of x0, p, lbx, ubx, lbg, ubg (fill them in place)."""
        with _LOCK:
            self._run(*self._call)
        it, ok, status = self._stats.tolist()
        return FatropResult(self._x, float(self._f[0]), self._g, it, bool(ok), status)

    def set_max_iter(self, max_iter: int) -> None:
        """The iteration cap of the following solves (applied to the solver object at its next solve)."""
        if int(max_iter) != self._options[2]:
            self._options[2] = int(max_iter)
            with _LOCK:
                self._set_options(self._mem, *self._options)

    def timings(self) -> dict[str, float]:
        """FATROP's own timers of the last solve (s), named as `codegen.FATROP_TIMINGS` (profiling)."""
        with _LOCK:
            self._timings(self._mem, self._timing_buf.ctypes.data)
        return dict(zip(FATROP_TIMINGS, self._timing_buf.tolist()))

    def creations(self) -> int:
        """FATROP solver objects created so far by this library (every slot of the process)."""
        with _LOCK:
            return int(self._creations())

    def reset(self) -> None:
        """Drop this slot's FATROP solver; the next solve builds a fresh one (about 0.5 ms)."""
        with _LOCK:
            self._reset(self._mem)

    def __del__(self) -> None:
        try:
            with _LOCK:
                self._reset(self._mem)
                self._release(self._mem)
        except Exception:  # noqa: BLE001 - interpreter shutdown: nothing left to free
            pass
