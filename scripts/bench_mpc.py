#!/usr/bin/env python3
"""Benchmark the tracker MPC: the paper's IPOPT configuration vs the fast default, same closed-loop runs.

For each map, start/goal pairs whose planned route crosses at least five
ellipsoids are drawn from a seed; every configuration drives the same pairs
(start at rest, goal = a static target's viewing cone) against the RK4 plant,
interleaved run by run so both see the same machine load.  Reported: per-solve
wall time (median, p90, p99, max; a tick's solves summed), iterations, time to
goal, constraint satisfaction (worst RK4-substep level in the tick's ellipsoid
union, bound violations, obstacle hits) and fallbacks; then the MPC bars (docs/benchmarks.md#2-mpc-solve-time-the-papers-ipopt-configuration-vs-the-fast-default).

    python scripts/bench_mpc.py                       # writes docs/benchmarks/tracker_mpc.md
    python scripts/bench_mpc.py --runs 2 --no-write   # quick look
    python scripts/bench_mpc.py --second-target --out docs/benchmarks/tracker_mpc_second_target.md

--second-target gives every run a second target (the next pair's goal; the paper's l^2 after h_t,
on in every configuration that has it) and adds `default-first-only`, the default with the
second-target term switched off, so the term's cost shows against the same runs.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import casadi
import numpy as np

from ellipsoid_map.cli import cli_main
from ellipsoid_map.errors import ConfigError
from ellipsoid_map.free_space import FreeSpace, build_free_space
from ellipsoid_map.map_loading import load_map
from tracker_mpc.closed_loop import run_closed_loop, start_goal_pairs, static_target
from tracker_mpc.controller import ControllerConfig, TrackerController
from tracker_mpc.nlp import MpcConfig

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "docs" / "benchmarks" / "tracker_mpc.md"

PREVIOUS = "previous-default"
BEFORE = "default-rules-before"
BARS = {"median_ms": 2.0, "p99_ms": 8.0, "speedup": 8.0, "time_to_goal": 0.05}  # issue 14 section 2
CONFIGS: dict[str, tuple[str, MpcConfig]] = {
    "ipopt-paper": (
        "IPOPT with its default options (the paper's solver), Hermite-Simpson collocation with the "
        "collocation equations as NLP constraints, casadi functions uncompiled",
        MpcConfig(solver="ipopt", collocation="hermite_simpson", codegen=False, ipopt_paper_defaults=True),
    ),
    "default": (
        "FATROP (structure-exploiting interior point), the same collocation equations solved in closed form "
        "(hermite_simpson_explicit), the whole solver compiled to C and called through ctypes "
        "(tracker_mpc.fatrop_c), three ellipsoid rows per interval picked by 0/1 factors (`fixed_rows`: the rows "
        "per stage never change, so FATROP's solver is never re-created), no iterative refinement, tol 3e-4",
        MpcConfig(),
    ),
    PREVIOUS: (
        "the default before this change: the same compiled solver, one row per point and ellipsoid, switched-off "
        "rows dropped by an infinite bound (FATROP's solver re-created whenever the rows per stage change), "
        "FATROP's iterative refinement, tol 1e-4",
        MpcConfig(fixed_rows=False, iterative_refinement=True, tol=1e-4),
    ),
    BEFORE: (
        "the default with the controller's solve rules before the hard-start iteration cap and the second-target "
        "hold (`ControllerConfig(hard_start_max_iter=0, second_term_hold=False)`; docs/tracker_mpc.md)",
        MpcConfig(),
    ),
}
CONTROLLER_RULES: dict[str, dict[str, Any]] = {BEFORE: {"hard_start_max_iter": 0, "second_term_hold": False}}
EXTRA_CONFIGS: dict[str, tuple[str, MpcConfig]] = {
    "casadi-nlpsol": ("the default through casadi's nlpsol on the NLP functions compiled to C (no ctypes)",
                      MpcConfig(compiled_solver=False)),
    "fixed-rows-only": ("the previous default with `fixed_rows` only (iterative refinement, tol 1e-4)",
                        MpcConfig(iterative_refinement=True, tol=1e-4)),
    "fixed-rows-no-refinement": ("the previous default with `fixed_rows` and no iterative refinement (tol 1e-4)",
                                 MpcConfig(tol=1e-4)),
    "fatrop-uncompiled": ("the default without compiled functions", MpcConfig(codegen=False)),
    "ipopt-explicit-compiled": (
        "IPOPT on the default's transcription with compiled functions (isolates the solver's share)",
        MpcConfig(solver="ipopt", codegen=True),
    ),
}


@dataclass
class RunResult:
    solve_ms: list[float] = field(default_factory=list)
    cpu_ms: list[float] = field(default_factory=list)
    iterations: list[int] = field(default_factory=list)
    visit_tick: int | None = None
    ticks: int = 0
    max_level: float = 0.0
    bound_violations: int = 0
    obstacle_hits: int = 0
    fallbacks: dict[str, int] = field(default_factory=dict)
    ellipsoids_used: int = 0


FIRST_ONLY = "default-first-only"


def run_one(ctl: TrackerController, fs: FreeSpace, pair, max_ticks: int, second=None) -> RunResult:
    start, goal, heading, eta = pair
    ctl.reset()
    before = dict(ctl.fallbacks_by_cause)
    targets = static_target(goal, eta)
    if second is not None:
        first, other = targets, static_target(second[1], second[3])
        targets = lambda k: [*first(k), *other(k)]  # noqa: E731
    log = run_closed_loop(ctl, np.array([start[0], start[1], heading, 0.0, 0.0]), targets,
                          max_ticks, stop_on_visit=True)
    states = np.array(log.states)
    return RunResult(
        solve_ms=list(log.solve_times_s() * 1e3),
        cpu_ms=list(log.cpu_times_s() * 1e3),
        iterations=list(log.iterations()),
        visit_tick=log.visit_tick,
        ticks=log.ticks,
        max_level=float(max(log.max_level)),
        bound_violations=int(sum(not ok for ok in log.bounds_ok)),
        obstacle_hits=int(fs.obstacle_map.in_obstacle(states[:, :2]).sum()),
        fallbacks={c: ctl.fallbacks_by_cause[c] - before.get(c, 0) for c in ctl.fallbacks_by_cause},
        ellipsoids_used=len(log.ellipsoids_visited()),
    )


def summarize(runs: list[RunResult]) -> dict:
    ms = np.concatenate([r.solve_ms for r in runs])
    its = np.concatenate([r.iterations for r in runs])
    cpu = np.concatenate([r.cpu_ms for r in runs])
    return {
        "cpu_median": float(np.median(cpu)),
        "cpu_p99": float(np.percentile(cpu, 99)),
        "solves": int(ms.size),
        "median": float(np.median(ms)),
        "p90": float(np.percentile(ms, 90)),
        "p99": float(np.percentile(ms, 99)),
        "max": float(ms.max()),
        "it_median": float(np.median(its)),
        "it_p99": float(np.percentile(its, 99)),
        "it_max": int(its.max()),
        "reached": sum(r.visit_tick is not None for r in runs),
        "runs": len(runs),
        "max_level": max(r.max_level for r in runs),
        "bound_violations": sum(r.bound_violations for r in runs),
        "obstacle_hits": sum(r.obstacle_hits for r in runs),
        "fallbacks": sum(sum(r.fallbacks.values()) for r in runs),
    }


def before_lines(results: dict) -> list[str]:
    """The default against the same solver with the controller's solve rules before (same runs)."""
    now = [r for pc in results.values() for r in pc["default"]]
    old = [r for pc in results.values() for r in pc[BEFORE]]
    d, b = summarize(now), summarize(old)
    mean_it = (float(np.mean(np.concatenate([r.iterations for r in now]))),
               float(np.mean(np.concatenate([r.iterations for r in old]))))
    pairs = [(a, c) for a, c in zip(old, now) if a.visit_tick is not None and c.visit_tick is not None]
    per_run = [100.0 * (c.visit_tick - a.visit_tick) / a.visit_tick for a, c in pairs]
    return [
        f"- against `{BEFORE}` (the same solver, the controller's rules before): median {d['median']:.2f} / "
        f"{b['median']:.2f} ms, p99 {d['p99']:.2f} / {b['p99']:.2f} ms, CPU p99 {d['cpu_p99']:.2f} / "
        f"{b['cpu_p99']:.2f} ms, iterations mean {mean_it[0]:.2f} / {mean_it[1]:.2f}, max {d['it_max']} / "
        f"{b['it_max']}; goals {d['reached']}/{d['runs']} / {b['reached']}/{b['runs']}; time to goal per run "
        f"{min(per_run, default=0):+.1f} % to {max(per_run, default=0):+.1f} % over the {len(pairs)} both reached, "
        f"{sum(a.visit_tick == c.visit_tick for a, c in pairs)} at exactly the same tick",
    ]


def machine() -> str:
    model = "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model}, {os.cpu_count()} cores, Python {platform.python_version()}, casadi {casadi.__version__}"  # type: ignore[attr-defined]


def load() -> str:
    try:
        return " ".join(f"{v:.2f}" for v in os.getloadavg())
    except OSError:
        return "n/a"


def table(rows: list[tuple[str, dict]]) -> list[str]:
    out = [
        "| map | config | solves | median ms | p90 ms | p99 ms | max ms | CPU median / p99 ms | iters median / p99 / max |"
        " goals reached | worst level | bound viol. | obstacle hits | fallbacks |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, s in rows:
        out.append(
            f"| {label} | {s['solves']} | {s['median']:.2f} | {s['p90']:.2f} | {s['p99']:.2f} | {s['max']:.1f} | "
            f"{s['cpu_median']:.2f} / {s['cpu_p99']:.2f} | {s['it_median']:.0f} / {s['it_p99']:.0f} / {s['it_max']} | {s['reached']}/{s['runs']} | "
            f"{s['max_level']:.4f} | {s['bound_violations']} | {s['obstacle_hits']} | {s['fallbacks']} |"
        )
    return out


def report(results: dict, configs: dict, args: argparse.Namespace, command: str, load_before: str,
           load_after: str, elapsed_s: float) -> str:
    lines = [
        "# tracker_mpc benchmark: the paper's IPOPT configuration vs the fast default",
        "",
        f"Command (from the repository root, after `source scripts/env.sh`): `{command}`",
        "",
        f"Machine: {machine()}. Load average (1/5/15 min) before: {load_before}, after: {load_after} "
        f"(the machine was shared with other work; wall times include that). Run time {elapsed_s:.0f} s.",
        "",
        f"Runs: {args.runs} start/goal pairs per map (seed {args.seed}; routes of at least 5 ellipsoids; start at "
        f"rest with a random heading; goal = the viewing cone of a static target with a random viewing "
        f"direction), at most {args.max_ticks} ticks of 0.125 s each, every configuration on the same pairs, "
        "interleaved run by run.  A solve time is the wall time of one tick's solves (a retry or a braking "
        "solve included); CPU = the solving thread's CPU time over the same span, which other processes on the "
        "machine do not inflate (the wall times do: their tails mostly measure the load).  Worst level: the largest (x-m)^T M (x-m) of any RK4 substep (10 per tick) in the "
        "better of the tick's two constraint ellipsoids (<= 1 is inside their union).",
        *(["", "Second target (`--second-target`): every run also has a second static target, the next "
            "pair's goal, as the second of the visit order; the configurations use the paper's l^2 term for it "
            f"after h_t except `{FIRST_ONLY}`. A run still ends at the first target's viewing cone."]
          if args.second_target else []),
        "",
        "Configurations:",
    ]
    for name, (text, _) in configs.items():
        lines.append(f"- `{name}`: {text}.")
    lines += [""]
    rows = []
    for map_name, per_config in results.items():
        for name in configs:
            rows.append((f"{map_name} | {name}", summarize(per_config[name])))
    lines += table(rows)
    lines += ["", "## Against the MPC bars", ""]
    all_default = [r for pc in results.values() for r in pc["default"]]
    all_paper = [r for pc in results.values() for r in pc["ipopt-paper"]]
    all_prev = [r for pc in results.values() for r in pc[PREVIOUS]]
    d, p, q = summarize(all_default), summarize(all_paper), summarize(all_prev)
    speed_median = p["median"] / d["median"]
    speed_p99 = p["p99"] / d["p99"]
    both = [(a, b) for a, b in zip(all_paper, all_default) if a.visit_tick is not None and b.visit_tick is not None]
    ttg_paper = sum(a.visit_tick for a, _ in both) * 0.125
    ttg_default = sum(b.visit_tick for _, b in both) * 0.125
    per_run = [100.0 * (b.visit_tick - a.visit_tick) / a.visit_tick for a, b in both]
    prev_pairs = list(zip(all_prev, all_default))
    prev_both = [(a, b) for a, b in prev_pairs if a.visit_tick is not None and b.visit_tick is not None]
    per_run_prev = [100.0 * (b.visit_tick - a.visit_tick) / a.visit_tick for a, b in prev_both]
    within = sum(abs(x) <= 100.0 * BARS["time_to_goal"] for x in per_run_prev)
    same_goals = all((a.visit_tick is None) == (b.visit_tick is None) for a, b in prev_pairs)

    def safe(s: dict) -> bool:
        return s["max_level"] <= 1.0 and s["bound_violations"] == 0 and s["obstacle_hits"] == 0

    def mark(ok: bool) -> str:
        return "met" if ok else "NOT met"

    lines += [
        "Both maps pooled (bars of issue 14 section 2):",
        "",
        f"- default median solve {d['median']:.2f} ms (bar <= {BARS['median_ms']:g} ms): "
        f"{mark(d['median'] <= BARS['median_ms'])}; previous default {q['median']:.2f} ms",
        f"- default p99 solve {d['p99']:.2f} ms (bar <= {BARS['p99_ms']:g} ms): {mark(d['p99'] <= BARS['p99_ms'])} "
        f"(CPU time: median {d['cpu_median']:.2f} ms, p99 {d['cpu_p99']:.2f} ms); previous default {q['p99']:.2f} ms",
        f"- speed-up over the paper's IPOPT configuration: {speed_median:.1f}x at the median, {speed_p99:.1f}x at "
        f"the p99 (bar >= {BARS['speedup']:g}x at the median): {mark(speed_median >= BARS['speedup'])}; "
        f"previous default {p['median'] / q['median']:.1f}x, {p['p99'] / q['p99']:.1f}x",
        f"- constraint satisfaction: default worst level {d['max_level']:.4f}, {d['bound_violations']} bound "
        f"violations, {d['obstacle_hits']} obstacle hits; previous default {q['max_level']:.4f}, "
        f"{q['bound_violations']}, {q['obstacle_hits']}; IPOPT {p['max_level']:.4f}, {p['bound_violations']}, "
        f"{p['obstacle_hits']} (bar: 0 violations, 0 hits): {mark(safe(d) and safe(q) and safe(p))}",
        f"- goals reached: default {d['reached']}/{d['runs']}, previous default {q['reached']}/{q['runs']}, IPOPT "
        f"{p['reached']}/{p['runs']} (bar: the same runs as the previous default): {mark(same_goals)}",
        f"- time to goal against the previous default, per run: {min(per_run_prev, default=0):+.1f} % to "
        f"{max(per_run_prev, default=0):+.1f} %, {within} of {len(prev_both)} runs within "
        f"{100 * BARS['time_to_goal']:g} % (bar: all): {mark(within == len(prev_both) and same_goals)}; "
        f"{sum(a.visit_tick == b.visit_tick for a, b in prev_both)} at exactly the same tick",
        f"- time to goal against IPOPT over the {len(both)} runs both finished: IPOPT {ttg_paper:.1f} s, default "
        f"{ttg_default:.1f} s ({100.0 * (ttg_default - ttg_paper) / max(ttg_paper, 1e-9):+.1f} %; per run "
        f"{min(per_run, default=0):+.1f} % to {max(per_run, default=0):+.1f} %); "
        f"{sum(a.visit_tick == b.visit_tick for a, b in both)} of {len(both)} at exactly the same tick (a run "
        "differs when, at a route or switching decision, the solvers land in different local optima)",
        "",
        *before_lines(results),
        "",
        "Per map (default; speed-up = IPOPT / default at the median and at the p99):",
        "",
    ]
    for map_name, per_config in results.items():
        dm, pm, qm = (summarize(per_config[n]) for n in ("default", "ipopt-paper", PREVIOUS))
        lines.append(f"- {map_name}: median {dm['median']:.2f} ms, p99 {dm['p99']:.2f} ms, "
                     f"{pm['median'] / dm['median']:.1f}x / {pm['p99'] / dm['p99']:.1f}x; previous default "
                     f"{qm['median']:.2f} / {qm['p99']:.2f} ms, {pm['median'] / qm['median']:.1f}x / "
                     f"{pm['p99'] / qm['p99']:.1f}x")
    lines += [
        "",
        "Per run (ticks to the viewing cone; '-' = not reached within the tick budget):",
        "",
        "| map | run | route ellipsoids used | " + " | ".join(configs) + " |",
        "|---|---|---|" + "---|" * len(configs),
    ]
    for map_name, per_config in results.items():
        for i in range(len(per_config["default"])):
            cells = [str(per_config[n][i].visit_tick) if per_config[n][i].visit_tick is not None else "-" for n in configs]
            lines.append(f"| {map_name} | {i} | {per_config['default'][i].ellipsoids_used} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


@cli_main
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--maps", nargs="+", default=["jagged", "spiral"])
    parser.add_argument("--runs", type=int, default=8, help="start/goal pairs per map")
    parser.add_argument("--seed", type=int, default=2)
    parser.add_argument("--max-ticks", type=int, default=400)
    parser.add_argument("--extra", action="store_true", help="also the uncompiled and IPOPT-compiled variants")
    parser.add_argument("--second-target", action="store_true",
                        help="every run gets a second target; adds the default with that term off")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--no-write", action="store_true", help="print the report instead of writing it")
    args = parser.parse_args(argv)
    if args.runs < 1 or args.max_ticks < 1:
        raise ConfigError(f"--runs and --max-ticks must be >= 1 (got {args.runs}, {args.max_ticks})")
    command = " ".join(["python scripts/bench_mpc.py", *(sys.argv[1:] if argv is None else argv)])
    configs = dict(CONFIGS)
    if args.extra:
        configs.update(EXTRA_CONFIGS)
    if args.second_target:
        configs[FIRST_ONLY] = ("the default with `second_target` off (l^2 = the first target again)", MpcConfig())
    started = time.monotonic()
    load_before = load()
    spaces = {}
    for name in args.maps:
        print(f"[bench] building the free space of '{name}'", file=sys.stderr, flush=True)
        spaces[name] = build_free_space(load_map(name))
    results: dict[str, dict[str, list[RunResult]]] = {}
    total = len(args.maps) * args.runs * len(configs)
    done = 0
    for map_name, fs in spaces.items():
        print(f"[bench] {map_name}: building the controllers (compiling on first use)", file=sys.stderr, flush=True)
        controllers = {n: TrackerController(ControllerConfig(mpc=cfg, second_target=n != FIRST_ONLY,
                                                             **CONTROLLER_RULES.get(n, {})), fs.planner)
                       for n, (_, cfg) in configs.items()}
        results[map_name] = {n: [] for n in configs}
        pairs = start_goal_pairs(fs, args.seed, args.runs)
        for i, pair in enumerate(pairs):
            second = pairs[(i + 1) % len(pairs)] if args.second_target and len(pairs) > 1 else None
            for name, ctl in controllers.items():
                r = run_one(ctl, fs, pair, args.max_ticks, second)
                results[map_name][name].append(r)
                done += 1
                print(f"[bench] {done}/{total} {map_name} run {i} {name}: goal at tick {r.visit_tick}, "
                      f"median {np.median(r.solve_ms):.1f} ms, max {max(r.solve_ms):.1f} ms, "
                      f"worst level {r.max_level:.4f}", file=sys.stderr, flush=True)
    text = report(results, configs, args, command, load_before, load(), time.monotonic() - started)
    if args.no_write:
        print(text)
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"[bench] wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
