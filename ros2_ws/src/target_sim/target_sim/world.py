"""The simulated world: N tracker plants and M targets on one map, stepped one tick at a time.

Deterministic: every random draw (initial positions and headings, destinations) comes from one
numpy Generator seeded by `WorldConfig.seed`, in a fixed order (tracker positions, tracker
headings, target positions, target headings, then destinations as they are needed).
State accessors return read-only arrays; stepping replaces them, so a returned array stays a
valid snapshot of the tick it was read at.  No ROS imports.

Targets do not depend on the trackers, so `next_targets` can move them to the next tick before the
trackers' commands are in (the lockstep world publishes them early, see docs/architecture.md §3);
`step` then uses that step instead of taking another, so both orders give the same run.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ellipsoid_map.errors import ConfigError, DecompositionError, PlanningError
from ellipsoid_map.obstacle_map import ObstacleMap
from ellipsoid_map.unicycle import wrap_angle

from .config import WorldConfig
from .plants import braking_command, step_plant
from .targets import PlannerLike, TargetFleet, bounds_clearance

FloatArray = NDArray[np.float64]

log = logging.getLogger(__name__)

STATE_DIM = 5  # [x, y, theta, v, omega]
_MAX_INITIAL_DRAWS = 1000


def _frozen(a: FloatArray) -> FloatArray:
    v = a.view()
    v.flags.writeable = False
    return v


@dataclass(frozen=True)
class TargetSnapshot:
    """The targets at one tick (read-only arrays)."""

    positions: FloatArray  # (M, 2)
    headings: FloatArray  # (M,)
    turn_rates: FloatArray  # (M,) applied by the step into this tick
    eta_angles: FloatArray  # (M,) desired viewing directions, in [-pi, pi)


def _checked_command(tracker: int, command: ArrayLike) -> FloatArray:
    cmd = np.asarray(command, dtype=np.float64).reshape(-1)
    if cmd.shape != (2,) or not all(map(math.isfinite, cmd.tolist())):
        raise ValueError(f"tracker {tracker}: command must be 2 finite numbers [a, alpha], got {cmd.tolist()}")
    return cmd


class World:
    """Targets + tracker plants.  `step(commands)` advances tick k -> k+1."""

    def __init__(self, config: WorldConfig, obstacle_map: ObstacleMap, planner: PlannerLike) -> None:
        if obstacle_map.dim != 2:
            raise ConfigError(
                f"map '{obstacle_map.name}': the world simulates 2D maps only (dim {obstacle_map.dim})"
            )
        self._cfg = config
        self._map = obstacle_map
        self._planner = planner
        self._rng = np.random.default_rng(config.seed)
        self._tick = 0
        n, m = config.num_trackers, config.num_targets
        tracker_poses, target_poses = self._place_agents(n, m)
        self._initial_tracker_poses = _frozen(tracker_poses)
        self._initial_target_poses = _frozen(target_poses)

        states = np.zeros((n, STATE_DIM))
        states[:, :3] = tracker_poses
        states[:, 2] = wrap_angle(states[:, 2])
        self._states = _frozen(states)
        self._last_commands = _frozen(np.zeros((n, 2)))
        self._eta_offsets = config.eta_offsets()
        self._targets = TargetFleet(
            config.targets,
            obstacle_map,
            planner,
            self._rng,
            target_poses[:, :2],
            target_poses[:, 2],
            config.dt_s,
        )
        self._shown = self._fleet_snapshot()  # the targets at self._tick
        self._fleet_ahead = False  # next_targets() already stepped the fleet to self._tick + 1
        self._next_states: dict[int, tuple[FloatArray, FloatArray]] = {}  # next_tracker_state: (command, state)

    @classmethod
    def from_free_space(cls, config: WorldConfig, free_space: object) -> World:
        """From an `ellipsoid_map.free_space.FreeSpace` (its obstacle_map and planner)."""
        return cls(config, free_space.obstacle_map, free_space.planner)  # type: ignore[attr-defined]

    # -- initial state -------------------------------------------------------------------------
    def _place_agents(self, n: int, m: int) -> tuple[FloatArray, FloatArray]:
        """Initial tracker and target poses, all random ones in one free region (graph component):
        agents in different regions could never reach each other.  The largest region with room
        for every agent is used (one warning if the map has others); PlanningError only when no
        region has room."""
        cfg = self._cfg
        regions = sorted(self._planner.graph.components(), key=len, reverse=True)
        self.warning: str | None = None
        for rank, region in enumerate(regions):
            self._main_component = region
            # fixed tracker starts (tracker_start_seed >= 0) come from their own generator, fresh per region
            tracker_rng = self._rng if cfg.tracker_start_seed < 0 else np.random.default_rng(cfg.tracker_start_seed)
            try:
                trackers = self._initial_poses("tracker_initial_poses", cfg.tracker_initial_poses, n, tracker_rng)
                targets = self._initial_poses("target_initial_poses", cfg.target_initial_poses, m, self._rng)
            except (PlanningError, DecompositionError):  # no room in this region
                continue
            if len(regions) > 1:
                self.warning = (
                    f"map '{self._map.name}' has {len(regions)} separate free regions; targets and trackers "
                    f"share the {'largest' if rank == 0 else f'{rank + 1}th largest'} one with room "
                    f"({len(region)} of {sum(len(r) for r in regions)} ellipsoids)"
                )
                log.warning(self.warning)
            return trackers, targets
        raise PlanningError(
            f"map '{self._map.name}': no free region has room for {n} tracker(s) and {m} target(s) "
            f"with clearance {cfg.initial_margin_m} m ({len(regions)} region(s) tried)"
        )

    def _initial_poses(self, name: str, given: tuple[tuple[float, ...], ...], count: int,
                       rng: np.random.Generator) -> FloatArray:
        """(count, 3) [x, y, heading]: the given rows (checked free), else random free ones."""
        if given:
            poses = np.asarray(given, dtype=np.float64).reshape(count, 3)
            for k, row in enumerate(poses):
                if not self._map.is_free(row[:2])[0]:
                    raise ConfigError(
                        f"world parameter '{name}' row {k} = {row.tolist()}: "
                        f"out of bounds or inside an obstacle of map '{self._map.name}'"
                    )
            return poses
        positions = np.array([self._random_start(rng) for _ in range(count)]).reshape(count, 2)
        headings = rng.uniform(-math.pi, math.pi, size=count)
        return np.column_stack([positions, headings])

    def _random_start(self, rng: np.random.Generator) -> FloatArray:
        """A free point with the initial clearance margin (from obstacles and bounds), inside an
        ellipsoid of the region being filled (`_place_agents`)."""
        for _ in range(_MAX_INITIAL_DRAWS):
            p = self._map.sample_free(rng, 1, margin=self._cfg.initial_margin_m)[0]
            if bounds_clearance(self._map, p) <= self._cfg.initial_margin_m:
                continue
            if np.intersect1d(self._planner.containing(p), self._main_component).size:
                return p
        raise PlanningError(
            f"map '{self._map.name}': no free start point with clearance {self._cfg.initial_margin_m} m "
            f"inside the free region being filled in {_MAX_INITIAL_DRAWS} draws"
        )

    # -- read-only state -----------------------------------------------------------------------
    @property
    def config(self) -> WorldConfig:
        return self._cfg

    @property
    def obstacle_map(self) -> ObstacleMap:
        return self._map

    @property
    def tick(self) -> int:
        return self._tick

    @property
    def time_s(self) -> float:
        return self._tick * self._cfg.dt_s

    @property
    def num_trackers(self) -> int:
        return self._cfg.num_trackers

    @property
    def num_targets(self) -> int:
        return self._cfg.num_targets

    @property
    def tracker_states(self) -> FloatArray:
        """(N, 5) [x, y, theta, v, omega], theta in [-pi, pi)."""
        return self._states

    def tracker_state(self, index: int) -> FloatArray:
        return self._states[self._check_tracker(index)]

    @property
    def last_commands(self) -> FloatArray:
        """(N, 2) [a, alpha] given to the plants by the last step (braking for trackers without one;
        the plant clips them to the input bounds)."""
        return self._last_commands

    @property
    def target_positions(self) -> FloatArray:
        return self._shown.positions

    @property
    def target_headings(self) -> FloatArray:
        return self._shown.headings

    @property
    def target_turn_rates(self) -> FloatArray:
        """(M,) turn rates applied by the last step."""
        return self._shown.turn_rates

    @property
    def eta_angles(self) -> FloatArray:
        """(M,) desired viewing directions eta = heading + per-target offset, in [-pi, pi)."""
        return self._shown.eta_angles

    @property
    def viewpoints(self) -> FloatArray:
        """(M, 2) desired viewpoints target + view_distance_m * [cos eta, sin eta]."""
        eta = self.eta_angles
        r = self._cfg.view_distance_m
        return _frozen(self._shown.positions + r * np.column_stack([np.cos(eta), np.sin(eta)]))

    def next_targets(self) -> TargetSnapshot:
        """The targets at the next tick, computed now (they do not depend on the trackers' commands).

        The current-tick accessors above keep showing this tick until `step`; the route accessors
        below (destinations, waypoints, draws) show the next tick's routes once this was called.
        """
        if not self._fleet_ahead:
            self._targets.step()
            self._fleet_ahead = True
        return self._fleet_snapshot()

    def _fleet_snapshot(self) -> TargetSnapshot:
        f = self._targets
        return TargetSnapshot(_frozen(f.positions), _frozen(f.headings), _frozen(f.turn_rates),
                              _frozen(wrap_angle(f.headings + self._eta_offsets)))

    @property
    def target_destinations(self) -> FloatArray:
        return _frozen(np.array([r.destination for r in self._targets.routes]).reshape(-1, 2))

    def target_waypoints(self, index: int) -> FloatArray:
        """Remaining waypoints of target ``index`` (current one first, destination last)."""
        route = self._targets.routes[index]
        return _frozen(route.waypoints[route.index :].copy())

    @property
    def destinations_drawn(self) -> int:
        """How many destinations were drawn so far (M at tick 0)."""
        return self._targets.destinations_drawn

    @property
    def initial_tracker_poses(self) -> FloatArray:
        """(N, 3) [x, y, theta] at tick 0 (given or drawn from the seed)."""
        return self._initial_tracker_poses

    @property
    def initial_target_poses(self) -> FloatArray:
        """(M, 3) [x, y, heading] at tick 0."""
        return self._initial_target_poses

    def braking_command(self, index: int) -> FloatArray:
        """The command a tracker without an answer gets this tick."""
        return braking_command(self._states[self._check_tracker(index)], self._cfg.dt_s)

    # -- stepping ------------------------------------------------------------------------------
    def next_tracker_state(self, index: int, command: ArrayLike) -> FloatArray:
        """Tracker ``index``'s state at the next tick under ``command`` (what `step` will give it: `step`
        reuses this integration when it applies the same command)."""
        i = self._check_tracker(index)
        cmd = _checked_command(i, command)
        state = _frozen(step_plant(self._states[i], cmd, self._cfg.dt_s, self._cfg.plant_substeps))
        self._next_states[i] = (cmd, state)
        return state

    def step(self, commands: Mapping[int, ArrayLike]) -> None:
        """Apply ``commands`` {tracker index: [a, alpha]} over one tick; absent trackers brake.

        Commands are clipped to the input bounds by the plant integration.
        """
        n = self._cfg.num_trackers
        given: dict[int, FloatArray] = {}
        for i, u in commands.items():
            given[self._check_tracker(i)] = _checked_command(i, u)
        applied = np.zeros((n, 2))
        for i in range(n):
            applied[i] = given[i] if i in given else braking_command(self._states[i], self._cfg.dt_s)
        new_states = np.empty_like(self._states)
        for i in range(n):
            early = self._next_states.get(i)
            if early is not None and early[0].tolist() == applied[i].tolist():  # np.array_equal of two finite pairs
                new_states[i] = early[1]
            else:
                new_states[i] = step_plant(self._states[i], applied[i], self._cfg.dt_s, self._cfg.plant_substeps)
        self._next_states = {}
        if not self._fleet_ahead:
            self._targets.step()
        self._fleet_ahead = False
        self._shown = self._fleet_snapshot()
        self._states = _frozen(new_states)
        self._last_commands = _frozen(applied)
        self._tick += 1

    def _check_tracker(self, index: int) -> int:
        i = int(index)
        if not 0 <= i < self._cfg.num_trackers:
            raise IndexError(f"tracker index {index} out of range 0..{self._cfg.num_trackers - 1}")
        return i
