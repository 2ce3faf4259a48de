"""The run matrix: which maps, methods and seeds, and the settings every run shares.

Pure: no processes, no ROS. A run is identified by `map/method/seedNNN`; the
same seed across methods gives the paired comparison the paper makes.
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from ellipsoid_map.errors import ConfigError, EllipsoidGraphsError
from ellipsoid_map.map_loading import SHIPPED_MAPS, load_map

from ..launch.run_params import METHODS

_RANGE = re.compile(r"^(\d+)(?:-(\d+))?$")


def parse_seeds(text: str | list[str]) -> list[int]:
    """'0-50' (inclusive), '3', '0-4,9' or a list of such words -> sorted unique seeds."""
    words = [text] if isinstance(text, str) else list(text)
    seeds: set[int] = set()
    for word in words:
        for part in str(word).split(","):
            m = _RANGE.match(part.strip())
            if not m:
                raise ConfigError(f"--seeds {part!r}: expected N or A-B (inclusive), e.g. 0-50")
            lo, hi = int(m.group(1)), int(m.group(2) if m.group(2) is not None else m.group(1))
            if hi < lo:
                raise ConfigError(f"--seeds {part!r}: the range is empty ({hi} < {lo})")
            seeds.update(range(lo, hi + 1))
    if not seeds:
        raise ConfigError("--seeds: no seeds given")
    return sorted(seeds)


def resolve_methods(names: list[str]) -> list[str]:
    """'all' -> the four methods in the paper's order; otherwise each must be a known method."""
    if list(names) == ["all"]:
        return list(METHODS)
    for name in names:
        if name not in METHODS:
            raise ConfigError(f"--methods {name!r}: expected 'all' or some of {', '.join(METHODS)}")
    return list(dict.fromkeys(names))


def map_label(name_or_path: str) -> str:
    """The name a map has in run ids and the report: a shipped name, else the file's stem."""
    return name_or_path if name_or_path in SHIPPED_MAPS else Path(name_or_path).stem


def resolve_maps(names: list[str]) -> dict[str, str]:
    """label -> what run_mission gets (a shipped name or an absolute file path); each map is loaded
    once here so a bad file is reported before any run starts."""
    out: dict[str, str] = {}
    for name in names:
        arg = name if name in SHIPPED_MAPS else str(Path(name).resolve())
        try:
            load_map(arg)
        except EllipsoidGraphsError as exc:
            raise ConfigError(f"--maps {name}: {exc}") from None
        label = map_label(name)
        if label in out and out[label] != arg:
            raise ConfigError(f"--maps: two maps named {label!r} ({out[label]}, {arg}); rename one file")
        out[label] = arg
    return out


@dataclass(frozen=True)
class RunSpec:
    """One run of the matrix: everything run_mission needs."""

    map_label: str
    map_arg: str
    method: str
    seed: int
    duration_s: float
    num_trackers: int = 4
    num_targets: int = 15
    visit_rule: str | None = None
    fixed_tracker_starts: bool = False
    params_file: str | None = None

    @property
    def run_id(self) -> str:
        return f"{self.map_label}/{self.method}/seed{self.seed:03d}"

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RunSpec:
        return cls(**d)

    def mission_args(self) -> list[str]:
        """Command-line arguments of scripts/run_mission.py for this run (without --out)."""
        args = ["--map", self.map_arg, "--method", self.method, "--seed", str(self.seed),
                "--duration", f"{self.duration_s:g}", "--trackers", str(self.num_trackers),
                "--targets", str(self.num_targets)]
        if self.visit_rule is not None:
            args += ["--visit-rule", self.visit_rule]
        if self.fixed_tracker_starts:
            args.append("--fixed-tracker-starts")
        if self.params_file is not None:
            args += ["--params", self.params_file]
        return args


def build_matrix(maps: dict[str, str], methods: list[str], seeds: list[int], duration_s: float,
                 **shared: Any) -> list[RunSpec]:
    """Every (map, method, seed), seed-major within a map so early results already pair up."""
    if not duration_s > 0:
        raise ConfigError(f"--duration {duration_s}: must be > 0 s")
    return [RunSpec(label, arg, method, seed, float(duration_s), **shared)
            for label, arg in maps.items() for seed in seeds for method in methods]
