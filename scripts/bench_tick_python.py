"""Microseconds per call of the per-tick Python made faster on branch py2, old (the numpy formulas kept in
tests/helpers/tick_reference.py) against new, on inputs like a jagged mission's (docs/benchmarks.md §3,
"Bit-identical Python on the tick path").

    python scripts/bench_tick_python.py [--repeat 2000]
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from ellipsoid_map.unicycle import UnicycleLimits, braking_command, integrate_unicycle, wrap_angle  # noqa: E402
from helpers import tick_reference as ref  # type: ignore[import-not-found]  # noqa: E402
from target_sim.plants import step_plant  # noqa: E402
from target_sim.world import _checked_command  # noqa: E402
from tracker_mpc.switching import predict_target  # noqa: E402


def _us_per_call(fn: Callable[[], object], repeat: int) -> float:
    fn()
    best = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(repeat):
            fn()
        best = min(best, (time.perf_counter() - start) / repeat)
    return best * 1e6


def _cases() -> list[tuple[str, Callable[[], object], Callable[[], object]]]:
    lim = UnicycleLimits()
    w = np.array([3.2, -1.7, 0.8, 2.1, -0.4])
    u = np.array([0.6, -1.3])
    return [
        ("plant tick (world: 4 RK4 substeps, wrap)",
         lambda: ref_step_plant(w, u), lambda: step_plant(w, u, 0.125, 4)),
        ("integrate_unicycle, 1 substep (guesses)",
         lambda: ref.integrate_unicycle_substeps(w, u, 0.125, 1, lim)[-1], lambda: integrate_unicycle(w, u, 0.125, 1, lim)),
        ("braking_command",
         lambda: ref.braking_command(w, 0.125, lim), lambda: braking_command(w, 0.125, lim)),
        ("wrap_angle of one float (plants, targets)",
         lambda: ref.wrap_angle(4.1), lambda: wrap_angle(4.1)),
        ("world: command check",
         lambda: ref.command_ok(u) and u, lambda: _checked_command(0, u)),
        ("predict_target, N = 20 (controller)",
         lambda: ref.predict_target(w[:2], np.float64(0.3), np.float64(0.8), np.float64(2.0), 20, 0.125),
         lambda: predict_target(w[:2], np.float64(0.3), np.float64(0.8), np.float64(2.0), 20, 0.125)),
    ]


def ref_step_plant(w: np.ndarray, u: np.ndarray) -> np.ndarray:
    nxt = np.array(ref.integrate_unicycle_substeps(w, u, 0.125, 4, UnicycleLimits())[-1])
    nxt[2] = ref.wrap_angle(nxt[2])
    return nxt


def _bits(value: object) -> bytes:
    parts = value if isinstance(value, tuple) else (value,)
    return b"".join(np.asarray(p, dtype=np.float64).tobytes() for p in parts)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=2000)
    args = parser.parse_args()
    print(f"{'call':48s} {'old us':>8s} {'new us':>8s} {'ratio':>6s}")
    for name, old, new in _cases():
        assert _bits(old()) == _bits(new()), name
        t_old, t_new = _us_per_call(old, args.repeat), _us_per_call(new, args.repeat)
        print(f"{name:48s} {t_old:8.1f} {t_new:8.1f} {t_old / t_new:6.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
