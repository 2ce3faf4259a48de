"""The files rendered from the node parameter tables: packaged params YAMLs and the docs' tables.

``scripts/gen_params.py`` rewrites them; a test checks they are current (``stale()`` is empty).
Docs hold each table between ``<!-- params:<key> -->`` and ``<!-- /params -->``.
"""

from __future__ import annotations

import re
from pathlib import Path

from monitoring_common.ros_params import SHARED, Param, markdown_table, params_yaml

ROOT = Path(__file__).resolve().parents[5]
RUN_PARAMS = ("map_file", "lattice_spacing", "num_trackers", "num_targets", "seed", "method", "duration_s")

_WORLD_HEADER = """Defaults of the `world` node's own parameters (generated from target_sim/node.py PARAMS by
scripts/gen_params.py; a test keeps them current). The run parameters (map_file, lattice_spacing,
num_trackers, num_targets, seed, method, duration_s) come from the launcher's params YAML under
`/**`, use_sim_time (true) from its world section. Unset array parameters: eta_offsets_rad (-> 0), tracker_initial_poses /
target_initial_poses (-> random free poses from the seed); give them as flat lists,
e.g. [x0, y0, th0, x1, y1, th1]."""
_TRACKER_HEADER = """Default parameters of the tracker_mpc node (one process per tracker, namespace
/tracker_<i>), generated from tracker_mpc/params.py PARAMS by scripts/gen_params.py (a test keeps
it current). Use: python -m tracker_mpc.node --ros-args -r __ns:=/tracker_0 --params-file <this file>
-p tracker_index:=0"""
_COORDINATOR_HEADER = """Default parameters of the `coordinator` node (python -m coordinator.node --ros-args
--params-file <this>), generated from coordinator/node.py PARAMS by scripts/gen_params.py (a test
keeps it current). The launcher's run YAML sets the shared ones (method, seed, num_trackers,
num_targets) under /**."""


def tables() -> dict[str, tuple[Param, ...]]:
    """Every node's table by docs key (imported from the nodes), plus the shared parameters."""
    from coordinator.node import PARAMS as COORDINATOR
    from map_publisher.node import PARAMS as MAP_NODE
    from target_sim.node import PARAMS as WORLD
    from tracker_mpc.params import PARAMS as TRACKER

    from ..record.recorder_node import PARAMS as RECORDER
    from ..record.replay_node import PARAMS as REPLAY

    return {"shared": SHARED, "map_node": MAP_NODE, "coordinator": COORDINATOR, "world": WORLD,
            "tracker_mpc": TRACKER, "recorder": RECORDER, "replay": REPLAY}


def yaml_files() -> dict[Path, str]:
    """The packaged params files and their rendered text."""
    t = tables()
    src = ROOT / "ros2_ws" / "src"
    world = tuple(p for p in t["world"] if p.name not in RUN_PARAMS)
    return {
        src / "tracker_mpc/tracker_mpc/config/default.yaml": params_yaml("/**/tracker_mpc", t["tracker_mpc"],
                                                                          _TRACKER_HEADER),
        src / "coordinator/coordinator/params/coordinator_defaults.yaml": params_yaml(
            "coordinator", t["coordinator"], _COORDINATOR_HEADER),
        src / "target_sim/target_sim/params/world.yaml": params_yaml("world", world, _WORLD_HEADER),
    }


DOCS = ("docs/architecture.md", "docs/tracker_mpc.md", "docs/coordinator.md", "docs/target_sim.md",
        "docs/run_tools.md")
_BLOCK = re.compile(r"(<!-- params:(\w+) -->\n)(.*?)(<!-- /params -->)", re.DOTALL)


def doc_files() -> dict[Path, str]:
    """The docs with every parameter block re-rendered from its table."""
    t = tables()
    out: dict[Path, str] = {}

    def render(m: re.Match[str]) -> str:
        return m[1] + markdown_table(t[m[2]]) + m[4]

    for name in DOCS:
        path = ROOT / name
        out[path] = _BLOCK.sub(render, path.read_text())
    return out


def stale() -> list[Path]:
    """The rendered files that differ from what the tables give."""
    return [path for path, text in {**yaml_files(), **doc_files()}.items()
            if not path.exists() or path.read_text() != text]


def write() -> list[Path]:
    """Rewrite the stale files; returns them."""
    changed = stale()
    rendered = {**yaml_files(), **doc_files()}
    for path in changed:
        path.write_text(rendered[path])
    return changed
