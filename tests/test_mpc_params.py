"""tracker_mpc parameters: the table, the default YAML and the config built from them."""

from __future__ import annotations

import math

import pytest
import yaml

from ellipsoid_map.errors import ConfigError
from tracker_mpc import DEFAULT_PARAMS_FILE
from tracker_mpc.params import PARAM_DEFAULTS, controller_config, load_params_file, resolved


def test_default_yaml_lists_exactly_the_table_defaults() -> None:
    doc = yaml.safe_load(DEFAULT_PARAMS_FILE.read_text())
    values = doc["/**/tracker_mpc"]["ros__parameters"]
    assert values == PARAM_DEFAULTS
    assert load_params_file(DEFAULT_PARAMS_FILE) == values


def test_defaults_give_the_paper_problem() -> None:
    cfg = controller_config({}, 0.125)
    lim = cfg.mpc.limits
    assert (lim.v_min, lim.v_max, lim.a_max, lim.omega_max, lim.alpha_max) == (0.0, 3.0, 1.0, 3.0, 2.0)
    assert cfg.mpc.horizon_steps * cfg.mpc.dt_s == pytest.approx(5.0)
    assert cfg.mpc.solver == "fatrop" and cfg.mpc.view_distance_m == 1.0
    assert cfg.visit_radius_m == 2.0 and cfg.visit_half_angle_rad == pytest.approx(math.pi / 6)  # r_max_m, 30 deg


def test_overrides_and_int_for_float() -> None:
    cfg = controller_config({"solver": "ipopt", "tol": 1, "horizon_steps": 20}, 0.125)
    assert cfg.mpc.solver == "ipopt" and cfg.mpc.tol == 1.0 and cfg.mpc.horizon_steps == 20


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ({"solver": "snopt"}, "'solver' = 'snopt': expected one of fatrop, ipopt"),
        ({"collocation": "euler"}, "'collocation' = 'euler': expected one of"),
        ({"level_max": 1.5}, r"'level_max' = 1.5: must be \(0, 1\]"),
        ({"horizon_steps": 1}, "'horizon_steps' = 1: must be >= 2"),
        ({"v_max_mps": -1.0}, "'v_max_mps' = -1.0: must be > 0"),
        ({"weight_brake": -2.0}, "'weight_brake' = -2.0: must be >= 0"),
        ({"horizon_steps": 2.5}, "'horizon_steps' = 2.5: expected an integer"),
        ({"codegen": "yes"}, "'codegen' = 'yes': expected true or false"),
        ({"tol": "small"}, "'tol' = 'small': expected a finite number"),
        ({"tol": float("nan")}, "'tol' = nan: expected a finite number"),
        ({"no_such_thing": 1}, "unknown tracker_mpc parameter"),
    ],
)
def test_bad_values_name_the_parameter(values: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        controller_config(values, 0.125)


def test_resolved_keeps_unmentioned_defaults() -> None:
    out = resolved({"max_iter": 7})
    assert out["max_iter"] == 7 and out["solver"] == PARAM_DEFAULTS["solver"]


def test_params_file_errors(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**/tracker_mpc: [1, 2]\n")
    with pytest.raises(ConfigError, match="bad.yaml: '/\\*\\*/tracker_mpc' must contain a ros__parameters"):
        load_params_file(bad)
    with pytest.raises(ConfigError, match="cannot read params file"):
        load_params_file(tmp_path / "missing.yaml")
    other = tmp_path / "other.yaml"
    other.write_text("/coordinator:\n  ros__parameters:\n    seed: 3\n/**:\n  ros__parameters:\n    max_iter: 9\n")
    assert load_params_file(other) == {"max_iter": 9}
