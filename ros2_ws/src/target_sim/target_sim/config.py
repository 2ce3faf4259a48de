"""The world's configuration record and its validation (no ROS)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ellipsoid_map.errors import ConfigError
from monitoring_common.codec.sim_time import DT_S
from monitoring_common.ros_params import VIEW_DISTANCE_M

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TargetMotionConfig:
    """Targets (paper Sec. V-A): first-order unicycles at constant speed, PD heading control.

    omega = clip(heading_kp * e + heading_kd * de/dt, +-max_turn_rate_rps), e = wrapped heading error
    towards the current waypoint.  A waypoint is reached within ``waypoint_tolerance_m`` or once the
    target has passed the line through it perpendicular to its path segment (no orbiting).
    """

    speed_mps: float = 0.3
    heading_kp: float = 2.0  # 1/s
    heading_kd: float = 0.1  # dimensionless (rad/s per rad/s of error change)
    max_turn_rate_rps: float = 2.0  # orbit radius speed/max_turn_rate = 0.15 m < waypoint tolerance
    waypoint_tolerance_m: float = 0.25
    destination_margin_m: float = 0.5  # clearance of random destinations from obstacles
    max_destination_draws: int = 200  # rejection-sampling budget for a reachable destination


@dataclass(frozen=True)
class WorldConfig:
    """Everything that fixes a world run besides the map (the seed fixes every random draw).

    eta_offsets_rad: desired viewing direction eta_m = heading_m + offset_m; empty -> 0 for all,
        one value -> the same offset for every target, else one per target.
    tracker_start_seed: -1 -> random tracker starts drawn from `seed` (the default: they vary per run);
        >= 0 -> from a generator of their own with this seed (the same starts for every run seed).
    tracker_initial_poses / target_initial_poses: empty -> random free positions from the seed,
        else one row per agent: trackers [x, y, theta] (v = omega = 0), targets [x, y, heading].
    """

    num_trackers: int
    num_targets: int
    seed: int
    dt_s: float = DT_S
    plant_substeps: int = 4  # RK4 substeps per tick for the tracker plants
    initial_margin_m: float = 0.5  # clearance of random initial positions from obstacles
    view_distance_m: float = VIEW_DISTANCE_M.default  # desired viewing distance r (viewpoint = target + r eta)
    eta_offsets_rad: tuple[float, ...] = ()
    tracker_initial_poses: tuple[tuple[float, ...], ...] = ()
    target_initial_poses: tuple[tuple[float, ...], ...] = ()
    tracker_start_seed: int = -1  # >= 0: random tracker starts from this seed (fixed across runs), own generator
    targets: TargetMotionConfig = field(default_factory=TargetMotionConfig)

    def __post_init__(self) -> None:
        _require(self.num_trackers >= 0, "num_trackers", self.num_trackers, "must be >= 0")
        _require(self.num_targets >= 0, "num_targets", self.num_targets, "must be >= 0")
        _require(self.dt_s > 0, "dt_s", self.dt_s, "must be > 0")
        _require(self.plant_substeps >= 1, "plant_substeps", self.plant_substeps, "must be >= 1")
        _require(self.initial_margin_m >= 0, "initial_margin_m", self.initial_margin_m, "must be >= 0")
        _require(self.view_distance_m >= 0, "view_distance_m", self.view_distance_m, "must be >= 0")
        t = self.targets
        _require(t.speed_mps >= 0, "target_speed_mps", t.speed_mps, "must be >= 0")
        _require(t.max_turn_rate_rps > 0, "target_max_turn_rate_rps", t.max_turn_rate_rps, "must be > 0")
        _require(t.waypoint_tolerance_m > 0, "waypoint_tolerance_m", t.waypoint_tolerance_m, "must be > 0")
        _require(t.destination_margin_m >= 0, "destination_margin_m", t.destination_margin_m, "must be >= 0")
        n_eta = len(self.eta_offsets_rad)
        _require(
            n_eta in (0, 1, self.num_targets),
            "eta_offsets_rad",
            list(self.eta_offsets_rad),
            f"needs 0, 1 or num_targets={self.num_targets} values",
        )
        for name, rows, count in (
            ("tracker_initial_poses", self.tracker_initial_poses, self.num_trackers),
            ("target_initial_poses", self.target_initial_poses, self.num_targets),
        ):
            if rows:
                _require(len(rows) == count, name, len(rows), f"rows given, need {count}")
                for row in rows:
                    _require(len(row) == 3, name, list(row), "each row must be [x, y, heading]")
                    _require(bool(np.all(np.isfinite(row))), name, list(row), "must be finite")

    def eta_offsets(self) -> FloatArray:
        """(M,) per-target offset of eta from the heading."""
        off = np.asarray(self.eta_offsets_rad, dtype=np.float64)
        if off.size == 0:
            return np.zeros(self.num_targets)
        if off.size == 1:
            return np.full(self.num_targets, float(off[0]))
        return off.copy()


def poses_from_flat(name: str, flat: Sequence[float], count: int) -> tuple[tuple[float, ...], ...]:
    """A flat ROS double array [x0, y0, h0, x1, ...] -> rows of 3; empty stays empty."""
    values = [float(v) for v in flat]
    if not values:
        return ()
    problem = f"values given, need 3 * {count} ([x, y, heading] each)"
    _require(len(values) == 3 * count, name, len(values), problem)
    return tuple(tuple(values[3 * k : 3 * k + 3]) for k in range(count))


def _require(ok: bool, field_name: str, value: object, problem: str) -> None:
    if not ok:
        raise ConfigError(f"world parameter '{field_name}' = {value!r}: {problem}")
