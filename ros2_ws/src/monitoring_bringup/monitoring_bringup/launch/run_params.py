"""The params YAML of a run (docs/architecture.md §5): shared values under `/**`, node sections,
and the user's `--params FILE` merged on top."""

from __future__ import annotations

import errno
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from coordinator.assignment import METHODS
from coordinator.visits import DEFAULT_VISIT_RULE, VISIT_RULES
from ellipsoid_map.errors import ConfigError
from monitoring_common.ros_params import R_MAX_M, VIEW_HALF_ANGLE_DEG

SHARED = "/**"


@dataclass(frozen=True)
class RunSettings:
    map_file: str
    method: str
    num_trackers: int
    num_targets: int
    duration_s: float
    seed: int
    realtime: bool = False
    lattice_spacing: float = 0.0  # 0 = the map node adapts it to the map (ellipsoid_map.decomposition.auto_spacing)
    strict: bool = False  # map node: reject messy polygons instead of repairing them
    visit_rule: str = DEFAULT_VISIT_RULE
    fixed_tracker_starts: bool = False  # tracker starts from FIXED_TRACKER_START_SEED, not the run seed

    def validate(self) -> None:
        if self.visit_rule not in VISIT_RULES:
            raise ConfigError(f"--visit-rule {self.visit_rule!r}: expected one of {', '.join(VISIT_RULES)}")
        if self.method not in METHODS:
            raise ConfigError(f"--method {self.method!r}: expected one of {', '.join(METHODS)}")
        if self.num_trackers < 1:
            raise ConfigError(f"--trackers {self.num_trackers}: need at least 1")
        if self.num_targets < 1:
            raise ConfigError(f"--targets {self.num_targets}: need at least 1")
        if not self.duration_s > 0:
            raise ConfigError(f"--duration {self.duration_s}: must be > 0 s")
        if not 0 <= self.seed < 2**63:
            raise ConfigError(f"--seed {self.seed}: must be in 0..2^63-1")
        if not self.lattice_spacing >= 0:
            raise ConfigError(f"lattice_spacing {self.lattice_spacing}: must be >= 0 m (0 = adapt to the map)")


# Lockstep runs are reproducible only if no wall-clock grace decides anything: DDS discovery of
# a new process can take seconds on a loaded machine, so the coordinator's wait for odometry
# and a tracker's wait for its assignment are made long enough to matter only when a node died.
LOCKSTEP_GRACE_S = 10.0
TRACKER_SECTION = "/**/tracker_mpc"  # every tracker, whatever its /tracker_<i> namespace


FIXED_TRACKER_START_SEED = 0

# Trackers per process (--trackers-per-process K; docs/run_tools.md).  Unset: the trackers share one
# process per core (one per tracker when there are no more trackers than cores), or more processes
# when a process would get more than AUTO_TRACKERS_PER_PROCESS nodes, in even blocks (docs/benchmarks.md
# §3: the 4-tracker run on 2 cores with K = 2; §5: memory and speed by K).
AUTO_TRACKERS_PER_PROCESS = 25


def trackers_per_process(num_trackers: int, wanted: int | None) -> int:
    """K for a run: `wanted` checked against the run's trackers (ConfigError, one line), or the automatic choice."""
    if wanted is None:
        hosts = max(os.cpu_count() or 1, math.ceil(num_trackers / AUTO_TRACKERS_PER_PROCESS))
        return max(1, math.ceil(num_trackers / hosts))
    if wanted < 1:
        raise ConfigError(f"--trackers-per-process {wanted}: need at least 1")
    if wanted > num_trackers:
        raise ConfigError(f"--trackers-per-process {wanted}: more than the run's {num_trackers} trackers")
    return wanted


def tracker_groups(num_trackers: int, per_process: int) -> list[list[int]]:
    """Tracker indices per process: consecutive blocks of `per_process` (the last may be smaller)."""
    return [list(range(a, min(a + per_process, num_trackers))) for a in range(0, num_trackers, per_process)]


def base_params(s: RunSettings) -> dict[str, Any]:
    # use_sim_time for the world only (it records it in /run/config: the run's time is /clock). No node
    # of the system reads ROS time (stamps come from ticks, timers run on steady clocks), and rclpy gives
    # a node with use_sim_time a /clock subscription: a reader of every tick's /clock and an executor
    # wake-up per tick in that node, for nothing (docs/benchmarks.md §3).
    world: dict[str, Any] = {"realtime": bool(s.realtime), "use_sim_time": True}
    if s.fixed_tracker_starts:
        world["tracker_start_seed"] = FIXED_TRACKER_START_SEED
    graces: dict[str, Any] = {}
    if not s.realtime:
        graces = {
            "coordinator": {"ros__parameters": {"odom_grace_s": LOCKSTEP_GRACE_S}},
            TRACKER_SECTION: {"ros__parameters": {"assignment_grace_s": LOCKSTEP_GRACE_S}},
        }
    return {
        SHARED: {
            "ros__parameters": {
                "map_file": s.map_file,
                "lattice_spacing": float(s.lattice_spacing),
                "num_trackers": int(s.num_trackers),
                "num_targets": int(s.num_targets),
                "seed": int(s.seed),
                "method": s.method,
                "duration_s": float(s.duration_s),
                # viewing cone: read by the coordinator, recorded by the world in /run/config
                R_MAX_M.name: R_MAX_M.default,
                VIEW_HALF_ANGLE_DEG.name: VIEW_HALF_ANGLE_DEG.default,
                "visit_rule": s.visit_rule,  # read by the coordinator, recorded by the world
            }
        },
        "world": {"ros__parameters": world},
        "map_node": {"ros__parameters": {"strict": bool(s.strict)}},
        **graces,
    }


def read_text_file(path: Path) -> str:
    """The text of a user's file; ConfigError naming the file (missing, symlink loop, binary...)."""
    try:
        return Path(path).read_text()
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ConfigError(f"{path}: symlink loop") from None
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a text file (binary content)") from None


def yaml_file(path: Path) -> Any:
    """A user's YAML file parsed; ConfigError with the line and column of a syntax error."""
    try:
        return yaml.safe_load(read_text_file(path))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        what = getattr(exc, "problem", None) or exc.__class__.__name__
        raise ConfigError(f"{path}: {where}not valid YAML ({what})") from None


def read_user_params(path: Path) -> dict[str, Any]:
    """A ROS 2 params file: {node or /**: {ros__parameters: {...}}}; ConfigError naming the problem."""
    doc = yaml_file(Path(path))
    if doc is None:
        return {}
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a mapping of node names to {{ros__parameters: ...}}")
    for node, section in doc.items():
        if not isinstance(section, dict) or set(section) != {"ros__parameters"}:
            raise ConfigError(f"{path}: section {node!r} must contain exactly 'ros__parameters'")
        if not isinstance(section["ros__parameters"], dict):
            raise ConfigError(f"{path}: {node}.ros__parameters must be a mapping")
    return doc


CLI_OWNED = {"map_file": "--map", "num_trackers": "--trackers", "num_targets": "--targets", "seed": "--seed",
             "method": "--method", "duration_s": "--duration",
             "visit_rule": "--visit-rule", "use_sim_time": "(the launcher's: true for the world only)"}


def merge_params(base: dict[str, Any], user: dict[str, Any], source: str = "--params") -> dict[str, Any]:
    """User values win, per node section and parameter name, except the run settings the command line owns."""
    for node, sec in user.items():
        for name in sec["ros__parameters"]:
            if name in CLI_OWNED:
                raise ConfigError(f"{source}: {node}.{name} is set by the launcher; use {CLI_OWNED[name]}")
    out = {node: {"ros__parameters": dict(sec["ros__parameters"])} for node, sec in base.items()}
    for node, sec in user.items():
        out.setdefault(node, {"ros__parameters": {}})["ros__parameters"].update(sec["ros__parameters"])
    return out


def write_params(path: Path, params: dict[str, Any]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(params, sort_keys=False))
    return path
