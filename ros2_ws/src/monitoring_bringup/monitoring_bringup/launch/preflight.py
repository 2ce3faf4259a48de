"""Everything a run can be refused for, checked in the launcher's process before any node starts.

`check_run` takes the run settings and the merged params YAML and raises ConfigError (one line)
for: a bad `--out`, a ROS domain id outside ROS's range, more trackers than the machine's memory
holds, a parameter that is unknown (nearest valid name suggested), of the wrong type or out of
range for the node that reads it, a params section that matches no node of the run, a map that
does not load, is not 2D or leaves no free space, and agents that do not fit on the map.  It
returns the notes the user should see (a free space split into regions, unknown parameters under
`--allow-unknown-params`).  The checks use the nodes' own parameter tables and config records,
so a value passes here exactly when the node accepts it (docs/reliability.md, "Data and inputs").
"""

from __future__ import annotations

import contextlib
import difflib
import logging
import math
import os
import re
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ellipsoid_map.errors import ConfigError
from monitoring_common.middleware_sched import chosen_sched
from monitoring_common.ros_params import Param, checked, type_problem

from .run_params import SHARED, TRACKER_SECTION, RunSettings
from .run_params import trackers_per_process as resolve_per_process

# Fast DDS maps domain d to UDP ports 7400 + 250 d + offsets (up to +11 per participant pair used
# here), which must stay <= 65535: d <= 232.  ROS 2 documents 0..101 as safe next to the Linux
# ephemeral port range; 102..232 work unless another program holds those ports.
DOMAIN_ID_MAX = 232
# Resident memory of one node process, rounded up from RSS measured mid-run (spiral, 2 trackers;
# docs/run_tools.md): tracker 182 MB, map 222, world 163, coordinator 158, recorder 81 MB.
NODE_MEMORY_MB = 190
SEPARATE_OTHER_PROCESSES = 4  # recorder, map, coordinator, world, each alone (--separate-world-coordinator)
# The default layout has the recorder alone and the map node, coordinator and world in one node_host process:
# 250 MB resident mid-run on jagged (4 trackers, 15 targets; VmHWM from /proc), rounded up as above.
SHARED_HOST_MB = 320
# A tracker host (--trackers-per-process K > 1): one process of about NODE_MEMORY_MB plus this much per
# further tracker node in it: about 8 MB measured (docs/benchmarks.md §5, peak RSS at 16 and 64 trackers on
# the warehouse map), doubled for larger maps and longer runs.
HOSTED_TRACKER_MB = 15
ROS_GENERIC = {"use_sim_time", "start_type_description_service"}  # declared by every rclpy node


@dataclass(frozen=True)
class NodeParams:
    """One node of a run: its full name and its parameter table (monitoring_common.ros_params)."""

    fqn: str
    table: tuple[Param, ...]

    @property
    def params(self) -> dict[str, Param]:
        return {p.name: p for p in self.table}


def check_out_dir(out: Path, overwrite: bool, run_entries: Iterable[str]) -> None:
    """`--out` is a new or empty directory, or a previous run (replaced only with --overwrite)."""
    out = Path(out)
    probe = out
    while not probe.exists() and probe != probe.parent:
        if probe.is_symlink():  # dangling or looping link
            raise ConfigError(f"--out {out}: {probe} is a broken symlink or a symlink loop")
        probe = probe.parent
    if probe != out and not probe.is_dir():
        raise ConfigError(f"--out {out}: {probe} is not a directory")
    if probe == out and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    if str(probe.resolve()).startswith(("/proc", "/sys")):
        raise ConfigError(f"--out {out}: {probe} is a kernel file system (/proc, /sys), not for files")
    if os.statvfs(probe).f_flag & os.ST_RDONLY:
        raise ConfigError(f"--out {out}: {probe} is on a read-only file system")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out}: {probe} is not writable")
    if probe != out:
        return
    entries = {p.name for p in out.iterdir()}
    ours = entries & set(run_entries)
    if entries and not ours:
        raise ConfigError(f"--out {out}: holds other files and is not a run directory; "
                          "choose a new or empty directory")
    bag = out / "bag"
    if bag.is_dir() and any(bag.iterdir()) and not overwrite:
        raise ConfigError(f"{out}: already holds a run (bag/ exists); choose another --out or --overwrite")


def check_domain_id(domain_id: int | None, source: str = "--domain-id") -> None:
    if domain_id is not None and not 0 <= domain_id <= DOMAIN_ID_MAX:
        raise ConfigError(f"{source} {domain_id}: must be in 0..{DOMAIN_ID_MAX} (Fast DDS port rule; "
                          "0..101 is safe everywhere)")


def domain_id_from_env(env: Mapping[str, str] = os.environ) -> int | None:
    """ROS_DOMAIN_ID of the environment, checked (None if unset or empty)."""
    text = env.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return None
    if not text.isdigit():
        raise ConfigError(f"ROS_DOMAIN_ID={text!r}: expected an integer in 0..{DOMAIN_ID_MAX}")
    check_domain_id(int(text), "ROS_DOMAIN_ID")
    return int(text)


def mem_available_mb() -> float:
    """MemAvailable from /proc/meminfo (inf where unknown)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) / 1024
    except (OSError, ValueError, IndexError):
        pass
    return math.inf


def memory_needed_mb(num_trackers: int, per_process: int = 1, separate: bool = False) -> float:
    """Resident memory of a run: the processes other than the trackers' (`separate`: the map node, coordinator
    and world each in its own), NODE_MEMORY_MB per tracker process, HOSTED_TRACKER_MB per tracker beyond
    the first of each tracker host."""
    others = SEPARATE_OTHER_PROCESSES * NODE_MEMORY_MB if separate else NODE_MEMORY_MB + SHARED_HOST_MB
    hosts = math.ceil(num_trackers / per_process)
    return others + hosts * NODE_MEMORY_MB + (num_trackers - hosts) * HOSTED_TRACKER_MB


def check_trackers(num_trackers: int, available_mb: float | None = None, per_process: int = 1,
                   separate: bool = False) -> None:
    """Refuse a run whose processes would not fit in memory (K = `per_process` trackers per process;
    `separate`: --separate-world-coordinator)."""
    available = mem_available_mb() if available_mb is None else available_mb
    need = memory_needed_mb(num_trackers, per_process, separate)
    if need > available:
        most = max((n for n in range(num_trackers)
                    if memory_needed_mb(n, min(per_process, max(n, 1)), separate) <= available), default=0)
        how = ("one process per tracker; --trackers-per-process K shares them" if per_process == 1
               else f"{per_process} trackers per process")
        raise ConfigError(
            f"--trackers {num_trackers}: needs about {need / 1024:.1f} GiB ({NODE_MEMORY_MB} MB per node process"
            f"{f', {HOSTED_TRACKER_MB} MB per further tracker in a process' if per_process > 1 else ''}), "
            f"{available / 1024:.1f} GiB available: at most {most} trackers here ({how})"
        )


# -- parameters -----------------------------------------------------------------------------------


def run_nodes(num_trackers: int) -> list[NodeParams]:
    """The nodes of a run with their parameter tables (imported from the nodes themselves)."""
    from coordinator.node import NODE_NAME as COORDINATOR
    from coordinator.node import PARAMS as COORDINATOR_PARAMS
    from map_publisher.node import NODE_NAME as MAP_NODE
    from map_publisher.node import PARAMS as MAP_PARAMS
    from target_sim.node import NODE_NAME as WORLD
    from target_sim.node import PARAMS as WORLD_PARAMS
    from tracker_mpc.params import PARAMS as TRACKER_PARAMS

    from ..record.recorder_node import PARAMS as RECORDER_PARAMS

    nodes = [
        NodeParams("/recorder", RECORDER_PARAMS),
        NodeParams(f"/{MAP_NODE}", MAP_PARAMS),
        NodeParams(f"/{COORDINATOR}", COORDINATOR_PARAMS),
        NodeParams(f"/{WORLD}", WORLD_PARAMS),
    ]
    nodes += [NodeParams(f"/tracker_{i}/tracker_mpc", TRACKER_PARAMS) for i in range(num_trackers)]
    return nodes


def section_pattern(section: str) -> re.Pattern[str]:
    """The node names a params-file section applies to (rcl rules: `/**` any, `*` one token)."""
    key = section if section.startswith("/") else "/" + section
    parts = []
    for token in re.split(r"(\*\*|\*)", key):
        parts.append(".*" if token == "**" else "[^/]*" if token == "*" else re.escape(token))
    return re.compile("".join(parts) + r"\Z")


def _nearest(word: str, options: Iterable[str]) -> str:
    close = difflib.get_close_matches(word, sorted(set(options)), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _type_problem(value: Any, param: Param) -> str:
    """'' if the node declaring ``param`` accepts ``value`` from a params file, else what was expected."""
    if isinstance(value, list) and not value:
        return "expected a non-empty list"  # rcl cannot type an empty YAML list
    return type_problem(param, value)


def check_params(params: Mapping[str, Any], num_trackers: int, source: str,
                 allow_unknown: bool = False) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Check the merged params YAML against the run's nodes.

    Returns (the values each node will see, by full node name; notes for the user).
    """
    nodes = run_nodes(num_trackers)
    notes: list[str] = []
    values: dict[str, dict[str, Any]] = {n.fqn: {} for n in nodes}
    for section, body in params.items():
        pattern = section_pattern(str(section))
        matched = [n for n in nodes if pattern.match(n.fqn)]
        if not matched:
            raise ConfigError(f"{source}: section {section!r} matches no node of this run "
                              f"({', '.join(n.fqn for n in nodes[:5])}, ...){_nearest(str(section), _sections(nodes))}")
        for name, value in body["ros__parameters"].items():
            if name in ROS_GENERIC or str(name).startswith("qos_overrides."):
                continue
            readers = [n for n in matched if name in n.params]
            # A wildcard section (/** ...) feeds several nodes, each taking what it declares; a named
            # node must declare every name of its section.
            if not readers or "*" not in str(section) and len(readers) < len(matched):
                known = {k for n in matched for k in n.params}
                text = f"{source}: {section}.{name}: unknown parameter{_nearest(str(name), known)}"
                if not allow_unknown:
                    raise ConfigError(text + " (or run with --allow-unknown-params)")
                notes.append(f"warning: {text} (ignored)")
            for node in readers:
                problem = _type_problem(value, node.params[name])
                if problem:
                    raise ConfigError(f"{source}: {section}.{name} = {value!r}: {problem} ({node.fqn})")
                values[node.fqn][name] = value
    _check_ranges(nodes, values, source)
    return values, notes


def _sections(nodes: list[NodeParams]) -> list[str]:
    return [SHARED, TRACKER_SECTION, *(n.fqn.lstrip("/") for n in nodes)]


def _check_ranges(nodes: list[NodeParams], values: dict[str, dict[str, Any]], source: str) -> None:
    """Each node's values against its table (types, ranges), then its config record's own checks."""
    from coordinator.node import config_from_values
    from monitoring_common.codec.sim_time import DT_S
    from tracker_mpc.params import controller_config

    builders: dict[str, Callable[[dict[str, Any]], object]] = {
        "/coordinator": config_from_values, "/tracker_mpc": lambda v: controller_config(v, DT_S)}
    seen: list[tuple[tuple[Param, ...], dict[str, Any]]] = []  # same table and values: checked once
    for node in nodes:
        mine = values[node.fqn]
        if (node.table, mine) in seen:
            continue
        seen.append((node.table, mine))
        try:
            checked(node.fqn.rsplit("/", 1)[-1], node.table, mine)
            build = builders.get(node.fqn) or builders.get(node.fqn[node.fqn.rfind("/"):])
            if build is not None:
                build(mine)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {exc} ({node.fqn})") from None


def world_values(values: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """The world's parameters (defaults filled in) as the world node will read them."""
    from target_sim.node import NODE_NAME, PARAMS

    return checked(NODE_NAME, PARAMS, values["/world"])


# -- map ------------------------------------------------------------------------------------------


def check_map(settings: RunSettings, world: dict[str, Any], map_node: dict[str, Any]) -> list[str]:
    """Load the map, decompose it as the map node will, and place the agents as the world will."""
    from ellipsoid_map.free_space import build_free_space
    from ellipsoid_map.map_loading import CROP_MARGIN_M, load_map
    from target_sim.node import world_config
    from target_sim.world import World

    if not settings.map_file.strip():
        raise ConfigError("--map is empty: give a shipped map name (jagged, spiral, depot) or a map file")
    obstacle_map = load_map(settings.map_file, strict=bool(map_node.get("strict", settings.strict)),
                            crop_margin_m=float(map_node.get("crop_margin_m", CROP_MARGIN_M)))
    if obstacle_map.dim != 2:
        raise ConfigError(f"--map {settings.map_file}: map '{obstacle_map.name}' is {obstacle_map.dim}D; "
                          "the world simulates 2D maps only (jagged, spiral, depot or a 2D map file)")
    with collected_warnings("ellipsoid_map", "target_sim") as notes:  # shown as notes, not as log lines
        free_space = build_free_space(obstacle_map, float(settings.lattice_spacing) or None)
        World.from_free_space(world_config(world), free_space)  # agents fit: same draws as the world
    return list(dict.fromkeys(notes))


@contextlib.contextmanager
def collected_warnings(*loggers: str) -> Iterator[list[str]]:
    """The warnings these loggers emit inside the block, as a list, instead of on the console."""
    notes: list[str] = []

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            notes.append(record.getMessage())

    handler = Collect(logging.WARNING)
    saved = []
    for name in loggers:
        lg = logging.getLogger(name)
        saved.append((lg, lg.propagate))
        lg.addHandler(handler)
        lg.propagate = False
    try:
        yield notes
    finally:
        for lg, propagate in saved:
            lg.removeHandler(handler)
            lg.propagate = propagate


def check_run(settings: RunSettings, params: Mapping[str, Any], source: str, *, out_dir: Path,
              overwrite: bool, run_entries: Iterable[str], domain_id: int | None,
              allow_unknown: bool = False, trackers_per_process: int | None = None,
              separate_world_coordinator: bool = False) -> list[str]:
    """Every check above, cheapest first; returns the notes to show."""
    settings.validate()
    per_process = resolve_per_process(settings.num_trackers, trackers_per_process)
    check_out_dir(out_dir, overwrite, run_entries)
    check_domain_id(domain_id)
    chosen_sched()  # MONITORING_MIDDLEWARE_SCHED, which every node process inherits
    check_trackers(settings.num_trackers, per_process=per_process, separate=separate_world_coordinator)
    values, notes = check_params(params, settings.num_trackers, source, allow_unknown)
    spacing = values["/map_node"].get("lattice_spacing", settings.lattice_spacing)
    if not spacing >= 0:
        raise ConfigError(f"{source}: lattice_spacing {spacing}: must be >= 0 m (0 = adapt to the map)")
    mapped = RunSettings(**{**settings.__dict__, "lattice_spacing": float(spacing)})
    return notes + check_map(mapped, world_values(values), values["/map_node"])
