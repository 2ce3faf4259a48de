#!/usr/bin/env python3
"""Benchmark decomposition + bridging + graph per map: shipped, Nav2 maps, generated SLAM arenas and mazes.

Per map: lattice spacing (adaptive default), ellipsoids, Monte-Carlo coverage
of free space by the union (fixed seed), graph components before (the original
pipeline: whole image, spacing 1 m / 2 m in 3D, every touching pair an
edge, no bridging) and
after (bridged, MPC-usable edges only) against the free space's own regions,
edges removed as unusable by the MPC, bridging seeds, and wall seconds (best
of --repeat) of the decomposition, of bridging (`connect`, which builds the
final graph too; total = decomposition + bridging) and of one graph build
alone on the final ellipsoids, and the whole of map load + decomposition +
bridging + graph once in a fresh process (numba's cache load included; the
imports are not).  Optional baseline on the
2D maps: the same IRIS loop with the MVIE solved by cvxpy + Clarabel.
Writes a Markdown table (--out) for docs/benchmarks.md.

    flock /tmp/heavy.lock .venv/bin/python scripts/bench_map.py --out docs/benchmarks/map.md
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from bench_support import SHARED_MAPS

from ellipsoid_map.cli import cli_main
from ellipsoid_map.connectivity import connect, free_raster
from ellipsoid_map.decomposition import DecompositionOptions, auto_spacing, decompose
from ellipsoid_map.ellipsoid import Ellipsoid, covered
from ellipsoid_map.graph import build_graph
from ellipsoid_map.iris import IrisOptions
from ellipsoid_map.map_loading import load_map
from ellipsoid_map.synthetic_maps import maze, rooms_3d, slam_arena

SHARED = SHARED_MAPS
OLD_SPACING = {2: 1.0, 3: 2.0}  # the defaults before the adaptive spacing
MAPS = ["jagged", "spiral", "depot", "box3d", str(SHARED / "warehouse.yaml"),
        "gen:arena0", "gen:arena1", "gen:arena2", "gen:maze0", "gen:maze1"]


def cvxpy_mvie(a: np.ndarray, b: np.ndarray, _start: Ellipsoid) -> Ellipsoid:
    import cvxpy as cp

    dim = a.shape[1]
    c = cp.Variable((dim, dim), PSD=True)
    d = cp.Variable(dim)
    cons = [cp.norm(c @ a[i]) + a[i] @ d <= b[i] for i in range(len(b))]
    cp.Problem(cp.Maximize(cp.log_det(c)), cons).solve(solver=cp.CLARABEL)
    return Ellipsoid.from_affine(c.value, d.value)  # type: ignore[arg-type]


def coverage(obstacle_map, ellipsoids, samples: int) -> float:
    rng = np.random.default_rng(12345)
    pts = obstacle_map.sample_free(rng, samples)
    return float(covered(ellipsoids, pts).mean())


def resolve(name: str, workdir: Path) -> str:
    """``gen:arenaK`` / ``gen:mazeK`` / ``gen:roomsK`` (3D): a generated map with seed K (written to workdir)."""
    if not name.startswith("gen:"):
        return name
    kind, seed = name[4:].rstrip("0123456789"), int(name[4:].lstrip("abcdefghijklmnopqrstuvwxyz"))
    makers: dict[str, Callable[..., Path]] = {"arena": slam_arena, "maze": maze, "rooms": rooms_3d}
    make = makers[kind]
    return str(make(workdir / f"{kind}{seed}.yaml", seed=seed))


def fresh(path: str) -> float:
    """Seconds of load_map + decompose + connect in a new process (the first call pays numba's cache load)."""
    code = ("import time, json, sys\n"
            "from ellipsoid_map.map_loading import load_map\n"
            "from ellipsoid_map.decomposition import decompose\n"
            "from ellipsoid_map.connectivity import connect\n"
            "t0 = time.perf_counter(); m = load_map(sys.argv[1]); connect(m, decompose(m))\n"
            "print(json.dumps(time.perf_counter() - t0))\n")
    out = subprocess.run([sys.executable, "-c", code, path], capture_output=True, text=True, check=True)
    return float(json.loads(out.stdout.strip().splitlines()[-1]))


def measure(name: str, path: str, repeat: int, samples: int, baseline: bool) -> dict:
    obstacle_map = load_map(path)
    spacing = auto_spacing(obstacle_map)
    best = {"dec": np.inf, "bridge": np.inf, "graph": np.inf}
    for _ in range(repeat):
        t0 = time.perf_counter()
        ellipsoids = decompose(obstacle_map, spacing)
        t1 = time.perf_counter()
        raster = free_raster(obstacle_map)
        graph, report = connect(obstacle_map, ellipsoids, raster)
        t2 = time.perf_counter()
        final = build_graph(graph.ellipsoids, warn=False)  # the graph step alone, on the final ellipsoids
        t3 = time.perf_counter()
        for key, dt in (("dec", t1 - t0), ("bridge", t2 - t1), ("graph", t3 - t2)):
            best[key] = min(best[key], dt)
    # the original pipeline: the whole image, spacing 1 m (2 m in 3D), every touching pair an edge, no bridging
    old_map = load_map(path, crop_margin_m=0)
    old = decompose(old_map, OLD_SPACING[obstacle_map.dim])
    before = build_graph(old, edge_level=1.0, warn=False)
    row = dict(
        name=name if not name.startswith(str(SHARED)) else Path(name).stem, dim=obstacle_map.dim,
        spacing=spacing, n_before=len(old), n=final.size, edges=len(final.edges),
        comps_before=len(before.components()), comps=len(final.components()), free=report.free_components,
        cov_before=coverage(old_map, old, samples), coverage=coverage(obstacle_map, final.ellipsoids, samples),
        unusable=report.unusable_edges, bridges=report.bridging_seeds, dropped=report.dropped, **best, base=None,
        fresh=fresh(path),
    )
    if baseline and obstacle_map.dim == 2:
        opts = DecompositionOptions(spacing_m=spacing, iris=IrisOptions(mvie=cvxpy_mvie))
        t0 = time.perf_counter()
        decompose(obstacle_map, options=opts)
        row["base"] = time.perf_counter() - t0
    return row


@cli_main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", nargs="*", default=MAPS, help="names, files, or gen:arenaK / gen:mazeK")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--baseline", action="store_true", help="also time the cvxpy-MVIE baseline (2D maps)")
    ap.add_argument("--out", type=Path)
    args = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.maps:
            if name.startswith(str(SHARED)) and not Path(name).exists():
                print(f"{name}: not present, skipped", file=sys.stderr)
                continue
            r = measure(name, resolve(name, Path(tmp)), args.repeat, args.samples, args.baseline)
            rows.append(r)
            print(f"{r['name']}: d {r['spacing']:.3f} m, {r['n_before']} -> {r['n']} ellipsoids, components "
                  f"{r['comps_before']} -> {r['comps']} (free regions {r['free']}), coverage {r['cov_before']:.3f} -> "
                  f"{r['coverage']:.3f}, unusable edges removed {r['unusable']}, bridging seeds {r['bridges']}, "
                  f"dropped {r['dropped']}, decomposition {r['dec']:.3f} s, bridging + graph {r['bridge']:.3f} s, "
                  f"(graph alone {r['graph']:.3f} s), fresh process {r['fresh']:.3f} s" + (f", baseline {r['base']:.2f} s" if r["base"] else ""), flush=True)
    if args.out:
        lines = [
            f"Machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
            f"best of {args.repeat}; coverage from {args.samples} uniform free samples (seed 12345); "
            "'before' = the original pipeline: whole image, spacing 1 m (3D: 2 m), every touching pair "
            "an edge, no bridging; 'fresh process' = map load + decomposition + bridging + graph, once, in a "
            "new process (numba cache load included, imports not).",
            "",
            "| map | dim | spacing m | ellipsoids before -> after | components before -> after | free regions "
            "| coverage before -> after | unusable edges removed | bridging seeds | dropped | decomposition s "
            "| bridging + graph s | graph alone s | total s | fresh process s |" + (" cvxpy baseline s |" if args.baseline else ""),
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|" + ("---|" if args.baseline else ""),
        ]
        for r in rows:
            total = r["dec"] + r["bridge"]
            base = (f" {r['base']:.2f} |" if r["base"] else " - |") if args.baseline else ""
            lines.append(
                f"| {r['name']} | {r['dim']} | {r['spacing']:.3f} | {r['n_before']} -> {r['n']} | "
                f"{r['comps_before']} -> {r['comps']} | {r['free']} | {r['cov_before']:.3f} -> {r['coverage']:.3f} | "
                f"{r['unusable']} | {r['bridges']} | {r['dropped']} | {r['dec']:.3f} | {r['bridge']:.3f} | "
                f"{r['graph']:.3f} | {total:.3f} | {r['fresh']:.3f} |{base}"
            )
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text("\n".join(lines) + "\n")
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
