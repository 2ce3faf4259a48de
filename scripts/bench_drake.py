#!/usr/bin/env python3
"""Benchmark our IRIS decomposition (paper Alg. 1) against Drake's IRIS on the same pieces, seeds and bounds.

Per map, in one run: our `decompose` (in this process, the project venv) and
the same loop through `pydrake.geometry.optimization.Iris` +
`HPolyhedron.MaximumVolumeInscribedEllipsoid` (a worker subprocess in the
optional Drake venv, `bash scripts/drake_env.sh`): the map's convex obstacle
pieces, the same free seed lattice in the same (clearance) order, the same
bounds, the same culling (a seed inside an earlier ellipsoid is skipped) and
the same stop rule (8 iterations, 2 % relative volume growth, seed contained).
Reported per map: ellipsoids, coverage of the union (the same Monte Carlo free
samples for both), graph components (our `build_graph` on each set, MPC edge
level), wall seconds (best of --repeat, warm) and the ratio Drake / ours.
The project never imports Drake: only the worker does, in its own venv.

    flock /tmp/heavy.lock .venv/bin/python scripts/bench_drake.py --out docs/benchmarks/drake.md
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DRAKE_PYTHON = ROOT / ".venv-drake" / "bin" / "python"
# the stop rule of ellipsoid_map.iris.IrisOptions, given to Drake too
ITERATIONS, REL_TOL = 8, 0.02
ROOMS_3D = [f"gen:rooms{k}" for k in range(4)]  # generated 3D maps (synthetic_maps.rooms_3d) besides box3d


# ----------------------------------------------------------------------------- Drake side (Drake venv)


def drake_decompose(pieces: list[np.ndarray], seeds: np.ndarray, radii: np.ndarray, bounds: np.ndarray,
                    repeat: int) -> dict:
    """Alg. 1 with Drake's IRIS: returns centres, shapes (M of (x-m)^T M (x-m) <= 1), failures, best seconds."""
    opt = importlib.import_module("pydrake.geometry.optimization")
    obstacles = [opt.VPolytope(np.asarray(p, dtype=float).T) for p in pieces]
    domain = opt.HPolyhedron.MakeBox(bounds[:, 0], bounds[:, 1])
    best, out = np.inf, {}
    for _ in range(repeat):
        t0 = time.perf_counter()
        remaining = np.ones(len(seeds), dtype=bool)
        centers, shapes, failures = [], [], 0
        for k in range(len(seeds)):
            if not remaining[k]:
                continue
            remaining[k] = False
            options = opt.IrisOptions()
            options.require_sample_point_is_contained = True
            options.iteration_limit = ITERATIONS
            options.relative_termination_threshold = REL_TOL
            options.termination_threshold = 0.0  # only the relative rule, as ours
            options.starting_ellipse = opt.Hyperellipsoid.MakeHypersphere(float(radii[k]), seeds[k])
            try:
                ell = opt.Iris(obstacles, seeds[k], domain, options).MaximumVolumeInscribedEllipsoid()
            except Exception:  # noqa: BLE001 - a seed Drake cannot inflate is skipped, as ours skips
                failures += 1
                continue
            a = ell.A()
            m, c = a.T @ a, ell.center()
            centers.append(c)
            shapes.append(m)
            idx = np.flatnonzero(remaining)
            if idx.size:
                diff = seeds[idx] - c
                remaining[idx[np.einsum("ni,ij,nj->n", diff, m, diff) <= 1.0 + 1e-9]] = False
        seconds = time.perf_counter() - t0
        if seconds < best:
            best = seconds
            out = dict(centers=np.array(centers), shapes=np.array(shapes), failures=failures)
    out["seconds"] = best
    return out


def worker(job: Path, result: Path, repeat: int) -> int:
    data = np.load(job)
    pieces = [data[f"piece{k}"] for k in range(int(data["n_pieces"]))]
    res = drake_decompose(pieces, data["seeds"], data["radii"], data["bounds"], repeat)
    version = importlib.import_module("importlib.metadata").version("drake")
    np.savez(result, centers=res["centers"], shapes=res["shapes"], failures=res["failures"],
             seconds=res["seconds"], version=version)
    return 0


# ----------------------------------------------------------------------------- our side (project venv)


def drake_available(python: Path = DRAKE_PYTHON) -> bool:
    return python.exists()


def run_drake(python: Path, pieces, seeds, radii, bounds, repeat: int, workdir: Path) -> dict:
    job, result = workdir / "job.npz", workdir / "result.npz"
    np.savez(job, n_pieces=len(pieces), seeds=seeds, radii=radii, bounds=bounds,
             **{f"piece{k}": p for k, p in enumerate(pieces)})
    proc = subprocess.run([str(python), __file__, "--worker", str(job), str(result), "--repeat", str(repeat)],
                          capture_output=True, text=True, env={**os.environ, "PYTHONPATH": ""})
    if proc.returncode != 0:
        raise RuntimeError(f"Drake worker failed: {proc.stderr.strip().splitlines()[-1:]}")
    data = np.load(result)
    return {k: data[k] for k in data.files}


def measure(name: str, path: str, repeat: int, samples: int, python: Path, workdir: Path) -> dict:
    from ellipsoid_map.connectivity import connect
    from ellipsoid_map.decomposition import auto_spacing, decompose, free_lattice_points
    from ellipsoid_map.ellipsoid import Ellipsoid, covered
    from ellipsoid_map.graph import build_graph
    from ellipsoid_map.map_loading import load_map

    obstacle_map = load_map(path)
    spacing = auto_spacing(obstacle_map)
    seeds = free_lattice_points(obstacle_map, spacing)
    seeds = seeds[np.argsort(-obstacle_map.clearance(seeds), kind="stable")]  # decompose's order
    radii = np.minimum(1e-3, 0.5 * obstacle_map.clearance(seeds))  # our start ball
    pieces = [np.asarray(p, dtype=float) for p in obstacle_map.convex_obstacles]
    ours_s = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        ours = decompose(obstacle_map, spacing)
        ours_s = min(ours_s, time.perf_counter() - t0)
    t0 = time.perf_counter()
    bridged, _ = connect(obstacle_map, ours)  # our whole pipeline (not part of the ratio)
    bridge_s = time.perf_counter() - t0
    drake = run_drake(python, pieces, seeds, radii, obstacle_map.bounds, repeat, workdir)
    theirs = [Ellipsoid(c, m) for c, m in zip(drake["centers"], drake["shapes"])]
    pts = obstacle_map.sample_free(np.random.default_rng(12345), samples)  # the same samples for both
    return dict(
        name=Path(name).stem if "/" in name else name, dim=obstacle_map.dim, pieces=len(pieces), seeds=len(seeds),
        n_ours=len(ours), n_drake=len(theirs), failures=int(drake["failures"]),
        cov_ours=float(covered(ours, pts).mean()), cov_drake=float(covered(theirs, pts).mean()) if theirs else 0.0,
        comp_ours=len(build_graph(ours, warn=False).components()),
        comp_drake=len(build_graph(theirs, warn=False).components()) if theirs else 0,
        ours_s=ours_s, drake_s=float(drake["seconds"]), version=str(drake["version"]),
        n_bridged=bridged.size, cov_bridged=float(covered(bridged.ellipsoids, pts).mean()),
        comp_bridged=len(bridged.components()), bridged_s=ours_s + bridge_s,
    )


def verdict(r: dict, bar: float) -> str:
    ok = r["drake_s"] / r["ours_s"] >= bar and r["cov_ours"] >= r["cov_drake"] - 1e-12
    return "PASS" if ok else "FAIL"


def table(rows: list[dict], repeat: int, samples: int, bar: float) -> list[str]:
    lines = [
        f"Machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}, "
        f"Drake {rows[0]['version'] if rows else '?'}; best of {repeat} (warm); coverage from {samples} uniform "
        f"free samples (seed 12345, the same for both); bar: Drake / ours >= {bar:g} at coverage >= Drake's.",
        "",
        "| map | dim | pieces | seeds | ellipsoids ours / Drake | coverage ours / Drake | components ours / Drake "
        "| Drake failed seeds | ours s | Drake s | Drake / ours | bar "
        "| ours + bridging: ellipsoids / coverage / components / s |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['name']} | {r['dim']} | {r['pieces']} | {r['seeds']} | {r['n_ours']} / {r['n_drake']} | "
            f"{r['cov_ours']:.3f} / {r['cov_drake']:.3f} | {r['comp_ours']} / {r['comp_drake']} | {r['failures']} | "
            f"{r['ours_s']:.3f} | {r['drake_s']:.3f} | {r['drake_s'] / r['ours_s']:.1f}x | {verdict(r, bar)} | "
            f"{r['n_bridged']} / {r['cov_bridged']:.3f} / {r['comp_bridged']} / {r['bridged_s']:.2f} |"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:  # Drake venv: no project imports
        ap = argparse.ArgumentParser()
        ap.add_argument("--worker", nargs=2, type=Path)
        ap.add_argument("--repeat", type=int, default=1)
        a = ap.parse_args(argv)
        return worker(a.worker[0], a.worker[1], a.repeat)
    return _compare(argv)


def _compare(argv: list[str]) -> int:
    from ellipsoid_map.cli import cli_main
    from ellipsoid_map.errors import ConfigError

    @cli_main
    def run(argv: list[str]) -> int:
        sys.path.insert(0, str(ROOT / "scripts"))
        bench_map = importlib.import_module("bench_map")  # the same maps and generated-map names
        shared, resolve = bench_map.SHARED, bench_map.resolve

        ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
        ap.add_argument("--maps", nargs="*", default=bench_map.MAPS + ROOMS_3D,
                        help="names, files, or gen:arenaK / gen:mazeK / gen:roomsK")
        ap.add_argument("--repeat", type=int, default=3)
        ap.add_argument("--samples", type=int, default=20000)
        ap.add_argument("--bar", type=float, default=10.0, help="required Drake / ours time ratio")
        ap.add_argument("--drake-python", type=Path, default=DRAKE_PYTHON)
        ap.add_argument("--out", type=Path, help="Markdown table to write (must not exist)")
        args = ap.parse_args(argv)
        if not drake_available(args.drake_python):
            raise ConfigError(f"--drake-python {args.drake_python}: not found (run: bash scripts/drake_env.sh)")
        if args.out is not None and args.out.exists():
            raise ConfigError(f"--out {args.out}: already exists (not overwritten)")
        if args.repeat < 1:
            raise ConfigError(f"--repeat {args.repeat}: must be >= 1")
        from ellipsoid_map.decomposition import decompose
        from ellipsoid_map.map_loading import load_map

        t0 = time.perf_counter()
        decompose(load_map("jagged"), 4.0)  # numba cache load, so the first map is not charged for it
        print(f"warm-up (numba cache load + a coarse decomposition): {time.perf_counter() - t0:.2f} s", flush=True)
        rows = []
        with tempfile.TemporaryDirectory() as tmp:
            for name in args.maps:
                if name.startswith(str(shared)) and not Path(name).exists():
                    print(f"{name}: not present, skipped", file=sys.stderr)
                    continue
                r = measure(name, resolve(name, Path(tmp)), args.repeat, args.samples, args.drake_python, Path(tmp))
                rows.append(r)
                print(" | ".join(table([r], args.repeat, args.samples, args.bar)[-1].split("|")[1:-1]), flush=True)
        lines = table(rows, args.repeat, args.samples, args.bar)
        print("\n".join(lines))
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text("\n".join(lines) + "\n")
            print(f"wrote {args.out}")
        print(json.dumps({r["name"]: round(r["drake_s"] / r["ours_s"], 2) for r in rows}))
        return 0

    return run(argv)


if __name__ == "__main__":
    raise SystemExit(main())
