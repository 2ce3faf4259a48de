"""The tracker_mpc parameters: one table (monitoring_common.ros_params.Param rows) -> ControllerConfig.

The node declares the table (declare_all); config/default.yaml is rendered from it
(scripts/gen_params.py; a test keeps it current); scripts build configs from the same
table.  Bad values raise ConfigError naming the parameter and the value.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ellipsoid_map.errors import ConfigError
from ellipsoid_map.mpc_levels import MPC_LEVEL_MAX
from ellipsoid_map.unicycle import UnicycleLimits
from monitoring_common.ros_params import (
    R_MAX_M,
    VIEW_DISTANCE_M,
    VIEW_HALF_ANGLE_DEG,
    Param,
    checked,
    defaults,
    shared,
)

from . import DEFAULT_PARAMS_FILE  # noqa: F401  (re-exported: the package's default params YAML)
from .collocation import SCHEMES
from .controller import ControllerConfig
from .nlp import SOLVERS, CostWeights, MpcConfig

NODE_LABEL = "tracker_mpc"

PARAMS: tuple[Param, ...] = (
    Param("tracker_index", 0, "Index i of this tracker: topics live under /tracker_<i>/.", min=0),
    Param("solver", "fatrop", "NLP solver (ipopt = the paper's configuration).", choices=SOLVERS),
    Param("collocation", "hermite_simpson_explicit", "Third-order collocation transcription.",
          choices=SCHEMES),
    Param("codegen", True, "Compile the NLP functions (with FATROP the whole solver) to C once (cached on disk)."),
    Param("horizon_steps", 40, "MPC horizon N in ticks (0.125 s each): 40 = 5 s as in the paper.", min=2),
    Param("tol", 3e-4, "FATROP convergence tolerance (IPOPT keeps its defaults).", min=0.0, min_open=True),
    Param("max_iter", 100, "Solver iteration cap; reaching it is a 'max_iter' fallback.", min=1),
    Param("mu_init", 0.1, "FATROP initial barrier parameter."),
    Param("max_solve_time_s", 0.0,
          "Wall-clock cap per solve, 0 = off (keeps lockstep runs deterministic); exceeding it: a fallback.",
          min=0.0),
    Param("level_max", MPC_LEVEL_MAX,
          "Ellipsoid constraint bound on the level (x-m)^T M (x-m) (1 = boundary).",
          max=1.0, min=0.0, min_open=True),
    Param("recovery_knots", 16,
          "Knots over which a tracker starting above level_max is funnelled back inside.",
          min=0),
    shared(VIEW_DISTANCE_M, min=0.0, min_open=True),
    Param("waypoint_radius_m", 0.5, "h_t: first predicted knot this close to waypoint 1 starts cost 2 (m).",
          min=0.0, min_open=True),
    Param("waypoint_reached_m", 1.0,
          "The tracker this close to waypoint 1 uses cost 2 over the whole horizon (m).",
          min=0.0, min_open=True),
    Param("viewpoint_range_m", 4.0,
          "The viewpoint cost is used only when the route to the viewing cone is this short (m).",
          min=0.0, min_open=True),
    R_MAX_M,
    VIEW_HALF_ANGLE_DEG,
    Param("route_switch_margin_m", 1.0,
          "A fresh ellipsoid route replaces the current ellipsoid pair only if shorter by this (m).",
          min=0.0),
    Param("plan_match_tol_m", 0.3,
          "A shifted previous plan is reused as fallback only within this of the state (m).",
          min=0.0),
    Param("second_target", True,
          "After h_t (the predicted visit) steer for the second target of the visit order (paper's l^2)."),
    Param("weight_control_a", 0.1, "q(u): weight of a^2.", min=0.0),
    Param("weight_control_alpha", 0.1, "q(u): weight of alpha^2.", min=0.0),
    Param("weight_waypoint", 1.0, "Weight of the distance to the waypoint.", min=0.0),
    Param("weight_view_direction", 1.0, "Weight of -x~^T eta / ||x~|| in the viewpoint cost.", min=0.0),
    Param("weight_view_distance", 1.0, "Weight of (||x~||^2 - r^2)^2 in the viewpoint cost.", min=0.0),
    Param("weight_brake", 10.0, "Weight of v^2 + omega^2 when holding or braking.", min=0.0),
    Param("weight_omega", 0.05, "Small weight of omega^2 (removes the free spin-in-place direction).",
          min=0.0),
    Param("v_max_mps", 3.0, "Speed bound (v in [0, v_max]).", min=0.0, min_open=True),
    Param("omega_max_radps", 3.0, "Turn-rate bound |omega|.", min=0.0, min_open=True),
    Param("a_max_mps2", 1.0, "Acceleration bound |a|.", min=0.0, min_open=True),
    Param("alpha_max_radps2", 2.0, "Angular acceleration bound |alpha|.", min=0.0, min_open=True),
    Param("assignment_grace_s", 1.0,
          "Wall seconds to wait for the assignment of tick k once its state is in; then use the newest one.",
          min=0.0),
    Param("target_speed_mps", 0.3,
          "Target speed assumed until two poses of a target give an estimate (m/s).", min=0.0),
)
PARAM_DEFAULTS: dict[str, Any] = defaults(PARAMS)


def resolved(values: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults overridden by ``values``, type- and range-checked; unknown names are an error."""
    return checked(NODE_LABEL, PARAMS, values)


def controller_config(values: Mapping[str, Any], dt_s: float) -> ControllerConfig:
    """ControllerConfig from parameter values (defaults for the missing ones); ConfigError on bad values."""
    p = resolved(values)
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
