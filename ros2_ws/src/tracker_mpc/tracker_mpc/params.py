"""The tracker_mpc parameters: one table (name, default, description) -> ControllerConfig.

The node declares every entry as a ROS parameter with its description; the
package's default params YAML (config/default.yaml) lists the same defaults
(a test keeps the two equal); scripts build configs from the same table.
Bad values raise ConfigError naming the parameter and the value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ellipsoid_map.errors import ConfigError
from ellipsoid_map.mpc_levels import MPC_LEVEL_MAX

from . import DEFAULT_PARAMS_FILE  # noqa: F401  (re-exported: the package's default params YAML)
from .collocation import SCHEMES
from .controller import ControllerConfig
from .dynamics import UnicycleLimits
from .nlp import SOLVERS, CostWeights, MpcConfig


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: Any
    description: str


PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("tracker_index", 0, "Index i of this tracker: topics live under /tracker_<i>/."),
    ParamSpec("solver", "fatrop", f"NLP solver: {' | '.join(SOLVERS)} (ipopt = the paper's configuration)."),
    ParamSpec("collocation", "hermite_simpson_explicit",
              f"Third-order collocation transcription: {' | '.join(SCHEMES)}."),
    ParamSpec("codegen", True, "Compile the NLP functions to C once (cached on disk) for fast solves."),
    ParamSpec("horizon_steps", 40, "MPC horizon N in ticks (0.125 s each): 40 = 5 s as in the paper."),
    ParamSpec("tol", 1e-4, "FATROP convergence tolerance (IPOPT keeps its defaults)."),
    ParamSpec("max_iter", 100, "Solver iteration cap; reaching it is a 'max_iter' fallback."),
    ParamSpec("mu_init", 0.1, "FATROP initial barrier parameter."),
    ParamSpec("max_solve_time_s", 0.0,
              "Wall-clock cap per solve, 0 = off (keeps lockstep runs deterministic); exceeding it is a fallback."),
    ParamSpec("level_max", MPC_LEVEL_MAX, "Ellipsoid constraint bound on the level (x-m)^T M (x-m) (1 = boundary)."),
    ParamSpec("recovery_knots", 16, "Knots over which a tracker starting above level_max is funnelled back inside."),
    ParamSpec("view_distance_m", 1.0, "Desired viewing distance r of the viewpoint cost (m)."),
    ParamSpec("waypoint_radius_m", 0.5, "h_t: first predicted knot this close to waypoint 1 starts cost 2 (m)."),
    ParamSpec("waypoint_reached_m", 1.0, "The tracker this close to waypoint 1 uses cost 2 over the whole horizon (m)."),
    ParamSpec("viewpoint_range_m", 4.0,
              "The viewpoint cost is used only when the route to the viewing cone is this short (m)."),
    ParamSpec("r_max_m", 2.0,
              "Viewing cone radius r_max (m), as the coordinator's visit test (shared under /** in run params)."),
    ParamSpec("view_half_angle_deg", 30.0, "Viewing cone half opening angle theta/2 (degrees), as r_max_m."),
    ParamSpec("route_switch_margin_m", 1.0,
              "A fresh ellipsoid route replaces the current ellipsoid pair only if shorter by this (m)."),
    ParamSpec("plan_match_tol_m", 0.3, "A shifted previous plan is reused as fallback only within this of the state (m)."),
    ParamSpec("second_target", True,
              "After h_t (the predicted visit) steer for the second target of the visit order (paper's l^2)."),
    ParamSpec("weight_control_a", 0.1, "q(u): weight of a^2."),
    ParamSpec("weight_control_alpha", 0.1, "q(u): weight of alpha^2."),
    ParamSpec("weight_waypoint", 1.0, "Weight of the distance to the waypoint."),
    ParamSpec("weight_view_direction", 1.0, "Weight of -x~^T eta / ||x~|| in the viewpoint cost."),
    ParamSpec("weight_view_distance", 1.0, "Weight of (||x~||^2 - r^2)^2 in the viewpoint cost."),
    ParamSpec("weight_brake", 10.0, "Weight of v^2 + omega^2 when holding or braking."),
    ParamSpec("weight_omega", 0.05, "Small weight of omega^2 (removes the free spin-in-place direction)."),
    ParamSpec("v_max_mps", 3.0, "Speed bound (v in [0, v_max])."),
    ParamSpec("omega_max_radps", 3.0, "Turn-rate bound |omega|."),
    ParamSpec("a_max_mps2", 1.0, "Acceleration bound |a|."),
    ParamSpec("alpha_max_radps2", 2.0, "Angular acceleration bound |alpha|."),
    ParamSpec("assignment_grace_s", 1.0,
              "Wall seconds to wait for the assignment of tick k once its state is in; then use the newest one."),
    ParamSpec("target_speed_mps", 0.3,
              "Target speed assumed until two poses of a target give an estimate (m/s)."),
)
PARAM_DEFAULTS: dict[str, Any] = {p.name: p.default for p in PARAMS}


def _typed(name: str, value: Any) -> Any:
    default = PARAM_DEFAULTS[name]
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(f"tracker_mpc parameter '{name}': expected true/false, got {value!r}")
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"tracker_mpc parameter '{name}': expected an integer, got {value!r}")
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
            raise ConfigError(f"tracker_mpc parameter '{name}': expected a finite number, got {value!r}")
        return float(value)
    if not isinstance(value, str):
        raise ConfigError(f"tracker_mpc parameter '{name}': expected a string, got {value!r}")
    return value


def resolved(values: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults overridden by ``values``, type-checked; unknown names are an error."""
    unknown = sorted(set(values) - set(PARAM_DEFAULTS))
    if unknown:
        raise ConfigError(f"unknown tracker_mpc parameter(s): {', '.join(unknown)}")
    out = dict(PARAM_DEFAULTS)
    for name, value in values.items():
        out[name] = _typed(name, value)
    return out


def controller_config(values: Mapping[str, Any], dt_s: float) -> ControllerConfig:
    """ControllerConfig from parameter values (defaults for the missing ones); ConfigError on bad values."""
    p = resolved(values)
    positive = ["horizon_steps", "max_iter", "tol", "view_distance_m", "waypoint_radius_m", "r_max_m",
                "waypoint_reached_m", "viewpoint_range_m",
                "v_max_mps", "omega_max_radps", "a_max_mps2", "alpha_max_radps2", "view_half_angle_deg"]
    for name in positive:
        if p[name] <= 0:
            raise ConfigError(f"tracker_mpc parameter '{name}': must be > 0, got {p[name]!r}")
    nonneg = ["max_solve_time_s", "recovery_knots", "route_switch_margin_m", "plan_match_tol_m", "assignment_grace_s",
              "target_speed_mps"] + [n for n in PARAM_DEFAULTS if n.startswith("weight_")]
    for name in nonneg:
        if p[name] < 0:
            raise ConfigError(f"tracker_mpc parameter '{name}': must be >= 0, got {p[name]!r}")
    if p["solver"] not in SOLVERS:
        raise ConfigError(f"tracker_mpc parameter 'solver': '{p['solver']}' is not one of {', '.join(SOLVERS)}")
    if p["collocation"] not in SCHEMES:
        raise ConfigError(
            f"tracker_mpc parameter 'collocation': '{p['collocation']}' is not one of {', '.join(SCHEMES)}"
        )
    if not 0.0 < p["level_max"] <= 1.0:
        raise ConfigError(f"tracker_mpc parameter 'level_max': must be in (0, 1], got {p['level_max']!r}")
    if p["horizon_steps"] < 2:
        raise ConfigError(f"tracker_mpc parameter 'horizon_steps': must be >= 2, got {p['horizon_steps']!r}")
    limits = UnicycleLimits(v_min=0.0, v_max=p["v_max_mps"], omega_max=p["omega_max_radps"],
                            a_max=p["a_max_mps2"], alpha_max=p["alpha_max_radps2"])
    weights = CostWeights(
        control_a=p["weight_control_a"],
        control_alpha=p["weight_control_alpha"],
        waypoint=p["weight_waypoint"],
        view_direction=p["weight_view_direction"],
        view_distance=p["weight_view_distance"],
        brake=p["weight_brake"],
        omega=p["weight_omega"],
    )
    mpc = MpcConfig(
        horizon_steps=p["horizon_steps"],
        dt_s=float(dt_s),
        limits=limits,
        weights=weights,
        collocation=p["collocation"],
        level_max=p["level_max"],
        recovery_knots=p["recovery_knots"],
        view_distance_m=p["view_distance_m"],
        solver=p["solver"],
        tol=p["tol"],
        max_iter=p["max_iter"],
        mu_init=p["mu_init"],
        max_solve_time_s=p["max_solve_time_s"],
        codegen=p["codegen"],
    )
    return ControllerConfig(
        mpc=mpc,
        waypoint_radius_m=p["waypoint_radius_m"],
        waypoint_reached_m=p["waypoint_reached_m"],
        viewpoint_range_m=p["viewpoint_range_m"],
        visit_radius_m=p["r_max_m"],
        visit_half_angle_rad=math.radians(p["view_half_angle_deg"]),
        route_switch_margin_m=p["route_switch_margin_m"],
        plan_match_tol_m=p["plan_match_tol_m"],
        second_target=bool(p["second_target"]),
    )


def load_params_file(path: str | Path) -> dict[str, Any]:
    """The tracker_mpc entries of a ROS params YAML (any node key whose name ends in tracker_mpc, or /**)."""
    import yaml

    p = Path(path)
    try:
        doc = yaml.safe_load(p.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{p}: cannot read params file ({exc})") from exc
    if not isinstance(doc, dict):
        raise ConfigError(f"{p}: expected a mapping of node names to ros__parameters")
    out: dict[str, Any] = {}
    for key, section in doc.items():
        if not (key == "/**" or str(key).split("/")[-1] == "tracker_mpc"):
            continue
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise ConfigError(f"{p}: '{key}' must contain a ros__parameters mapping")
        out.update({k: v for k, v in section["ros__parameters"].items() if k in PARAM_DEFAULTS})
    return out
