#!/usr/bin/env python3
"""Benchmark the decomposition + graph on every shipped map (issue 2 §8).

Per map: ellipsoid count, Monte-Carlo coverage of free space by the union
(fixed seed), decomposition and graph wall seconds (best of --repeat).
Baseline in the same run, on the 2D maps: the same IRIS loop with the MVIE
solved by cvxpy + Clarabel (a generic conic solver, as IRIS does with Mosek),
reported as a speed ratio.  Writes a Markdown table (--out) for docs/benchmarks.md.

    bash scripts/bench.sh map   # or: .venv/bin/python scripts/bench_map.py --out docs/benchmarks/map.md
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

from ellipsoid_map.cli import cli_main
from ellipsoid_map.decomposition import DecompositionOptions, decompose
from ellipsoid_map.ellipsoid import Ellipsoid, covered
from ellipsoid_map.graph import build_graph
from ellipsoid_map.iris import IrisOptions
from ellipsoid_map.map_loading import load_map

MAPS = ["jagged", "spiral", "depot", "box3d"]


def cvxpy_mvie(a: np.ndarray, b: np.ndarray, _start: Ellipsoid) -> Ellipsoid:
    import cvxpy as cp

    dim = a.shape[1]
    c = cp.Variable((dim, dim), PSD=True)
    d = cp.Variable(dim)
    cons = [cp.norm(c @ a[i]) + a[i] @ d <= b[i] for i in range(len(b))]
    cp.Problem(cp.Maximize(cp.log_det(c)), cons).solve(solver=cp.CLARABEL)
    return Ellipsoid.from_affine(c.value, d.value)


def progress(label: str):  # type: ignore[no-untyped-def]
    def show(done: int, total: int) -> None:
        sys.stderr.write(f"\r  {label}: seeds {done}/{total}   ")
        sys.stderr.flush()

    return show


def coverage(obstacle_map, ellipsoids, samples: int) -> float:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(12345)
    pts = obstacle_map.sample_free(rng, samples)
    return float(covered(ellipsoids, pts).mean())


@cli_main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="*", default=MAPS)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    rows = []
    for name in args.maps:
        obstacle_map = load_map(name)
        spacing = 1.0 if obstacle_map.dim == 2 else 2.0
        best_dec, best_graph = np.inf, np.inf
        for r in range(args.repeat):
            t0 = time.perf_counter()
            ellipsoids = decompose(obstacle_map, spacing, progress=progress(f"{name} run {r + 1}"))
            t1 = time.perf_counter()
            graph = build_graph(ellipsoids)
            t2 = time.perf_counter()
            best_dec, best_graph = min(best_dec, t1 - t0), min(best_graph, t2 - t1)
        cov = coverage(obstacle_map, ellipsoids, args.samples)
        base = None
        if not args.no_baseline and obstacle_map.dim == 2:
            opts = DecompositionOptions(spacing_m=spacing, iris=IrisOptions(mvie=cvxpy_mvie))
            t0 = time.perf_counter()
            decompose(obstacle_map, options=opts, progress=progress(f"{name} baseline"))
            base = time.perf_counter() - t0
        sys.stderr.write("\n")
        rows.append(
            dict(
                name=name, dim=obstacle_map.dim, pieces=len(obstacle_map.convex_obstacles), n=len(ellipsoids),
                edges=len(graph.edges), components=len(graph.components()), coverage=cov,
                dec=best_dec, graph=best_graph, base=base,
            )
        )
        print(
            f"{name}: {len(ellipsoids)} ellipsoids, {len(graph.edges)} edges, coverage {cov:.3f}, "
            f"decomposition {best_dec:.3f} s, graph {best_graph:.3f} s"
            + (f", baseline (cvxpy MVIE) {base:.2f} s = {base / best_dec:.1f}x slower" if base else ""),
            flush=True,
        )
    if args.out:
        lines = [
            f"Machine: {platform.processor() or platform.machine()}, {platform.python_version()}, "
            f"best of {args.repeat}; coverage from {args.samples} uniform free samples (seed 12345).",
            "",
            "| map | dim | convex pieces | ellipsoids | edges | components | coverage | decomposition s | graph s | total s | baseline (cvxpy MVIE) s | speed-up |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            base = f"{r['base']:.2f} | {r['base'] / r['dec']:.1f}x" if r["base"] else "- | -"
            lines.append(
                f"| {r['name']} | {r['dim']} | {r['pieces']} | {r['n']} | {r['edges']} | {r['components']} | "
                f"{r['coverage']:.3f} | {r['dec']:.3f} | {r['graph']:.3f} | {r['dec'] + r['graph']:.3f} | {base} |"
            )
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("\n".join(lines) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
