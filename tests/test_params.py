"""One parameter mechanism: the node tables, their checks, the dataclass defaults and the ROS declaration."""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from ellipsoid_map.errors import ConfigError
from monitoring_bringup.launch.param_files import stale, tables
from monitoring_common.codec.sim_time import DT_S
from monitoring_common.ros_params import SHARED, Param, checked, defaults

TABLES = tables()


@pytest.mark.parametrize("key", sorted(TABLES))
def test_tables_are_well_formed(key: str) -> None:
    table = TABLES[key]
    assert len({p.name for p in table}) == len(table)
    assert all(p.description.strip() for p in table)
    assert checked(key, table, {}) == {p.name: p.default for p in table}  # the defaults pass their own checks


def test_shared_parameters_are_the_same_objects_in_every_table() -> None:
    for param in SHARED:
        readers = [key for key, table in TABLES.items() if key != "shared" and param.name in defaults(table)]
        assert len(readers) >= 2, (param.name, readers)
        for key in readers:
            mine = next(p for p in TABLES[key] if p.name == param.name)
            assert (mine.default, mine.description) == (param.default, param.description)
            assert mine.kind == param.kind


def test_rendered_yaml_and_docs_are_current() -> None:
    assert stale() == [], "run: python scripts/gen_params.py"


def test_controller_config_defaults_agree_with_the_table() -> None:
    from tracker_mpc.controller import ControllerConfig
    from tracker_mpc.nlp import MpcConfig
    from tracker_mpc.params import controller_config

    assert MpcConfig().dt_s == DT_S
    assert controller_config({}, DT_S) == ControllerConfig(mpc=MpcConfig())


def test_coordinator_config_defaults_agree_with_the_table() -> None:
    from coordinator.assignment import Method
    from coordinator.core import CoordinatorConfig
    from coordinator.node import PARAMS, config_from_values

    d = defaults(PARAMS)
    config, grace_s = config_from_values({})
    plain = CoordinatorConfig(method=Method.parse(d["method"]), seed=d["seed"],
                              num_trackers=d["num_trackers"], num_targets=d["num_targets"], dt_s=DT_S)
    assert config == plain and grace_s == d["odom_grace_s"]


def test_world_config_defaults_agree_with_the_table() -> None:
    from target_sim.config import TargetMotionConfig, WorldConfig
    from target_sim.node import check_values, world_config

    d = check_values({})
    plain = WorldConfig(num_trackers=d["num_trackers"], num_targets=d["num_targets"], seed=d["seed"])
    assert world_config(d) == plain and plain.targets == TargetMotionConfig()


def test_the_launcher_writes_the_shared_defaults() -> None:
    from monitoring_bringup.launch.run_params import SHARED as SHARED_SECTION
    from monitoring_bringup.launch.run_params import RunSettings, base_params

    s = RunSettings(map_file="jagged", method="dynamic-ellipsoid", num_trackers=1, num_targets=1,
                    duration_s=1.0, seed=0)
    written = base_params(s)[SHARED_SECTION]["ros__parameters"]
    for param in SHARED:
        if param.name in written:
            assert written[param.name] == param.default and type(written[param.name]) is type(param.default)


_FLOATS = [(key, p) for key, table in TABLES.items() for p in table if p.kind == "float"]


@pytest.mark.parametrize(("key", "param"), _FLOATS, ids=[f"{k}.{p.name}" for k, p in _FLOATS])
def test_every_float_parameter_takes_an_integer(key: str, param: Param) -> None:
    value = math.ceil(param.default) if param.min is None else math.ceil(param.min) + 1
    if param.max is not None:
        value = math.floor(param.max)
    got = checked(key, TABLES[key], {param.name: value})[param.name]
    assert got == float(value) and type(got) is float


@given(st.floats(allow_nan=False, allow_infinity=False, min_value=-1e6, max_value=1e6))
def test_a_range_check_names_the_parameter_and_the_rule(value: float) -> None:
    p = Param("gap_m", 1.0, "A gap.", min=0.0, max=2.0, min_open=True)
    if 0.0 < value <= 2.0:
        assert checked("n", [p], {"gap_m": value}) == {"gap_m": value}
    else:
        with pytest.raises(ConfigError, match=r"^n parameter 'gap_m' = .*: must be \(0, 2\]$"):
            checked("n", [p], {"gap_m": value})


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ({"flag": 1}, "'flag' = 1: expected true or false"),
        ({"count": True}, "'count' = True: expected an integer"),
        ({"count": -1}, "'count' = -1: must be >= 0"),
        ({"rule": "x"}, "'rule' = 'x': expected one of a, b"),
        ({"xs": [1.0, "a"]}, r"'xs' = \[1.0, 'a'\]: expected a list of finite numbers"),
        ({"other": 1}, "unknown n parameter"),
    ],
)
def test_bad_values_are_one_line_errors(values: dict[str, Any], match: str) -> None:
    table = [Param("flag", False, "A flag."), Param("count", 0, "A count.", min=0),
             Param("rule", "a", "A rule.", choices=("a", "b")), Param("xs", None, "Numbers.", kind="float[]")]
    with pytest.raises(ConfigError, match=match):
        checked("n", table, values)


# -- declared on a node (in-process rclpy) ---------------------------------------------------------------


@pytest.fixture
def coordinator(ros_env: dict[str, str]) -> Iterator[Any]:
    import rclpy
    from rclpy.context import Context

    from coordinator.node import CoordinatorNode

    context = Context()
    args = ["coordinator", "--ros-args", "-p", "r_max_m:=3", "-p", "num_trackers:=2"]
    rclpy.init(args=args, context=context)
    node = CoordinatorNode(context)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def test_declared_parameters_carry_ranges_and_take_integers(coordinator: Any) -> None:
    assert coordinator._config.r_max_m == 3.0 and coordinator._config.num_trackers == 2
    desc = coordinator.describe_parameter("r_max_m")
    assert desc.read_only and "cone radius" in desc.description
    assert desc.floating_point_range[0].from_value == 0.0
    assert coordinator.describe_parameter("num_trackers").integer_range[0].from_value == 1


def test_set_at_run_time_is_refused_loudly(coordinator: Any) -> None:
    from rclpy.parameter import Parameter

    for param in (Parameter("r_max_m", value=2.5), Parameter("method", value="static-voronoi")):
        (result,) = coordinator.set_parameters([param])
        assert not result.successful and "read-only" in result.reason
    assert coordinator.get_parameter("method").value == "dynamic-ellipsoid"


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["-p", "r_max_m:=-1.0"], r"^coordinator parameter 'r_max_m' = -1.0: must be > 0$"),
        (["-p", "num_trackers:=1.5"], r"^coordinator parameter 'num_trackers': expected an integer$"),
        (["-p", "visit_rule:=first"], r"^coordinator parameter 'visit_rule' = 'first': expected one of"),
    ],
)
def test_a_bad_value_at_start_is_one_line(ros_env: dict[str, str], args: list[str], match: str) -> None:
    import rclpy
    from rclpy.context import Context

    from coordinator.node import CoordinatorNode

    context = Context()
    rclpy.init(args=["coordinator", "--ros-args", *args], context=context)
    try:
        with pytest.raises(ConfigError, match=match):
            CoordinatorNode(context)
    finally:
        rclpy.shutdown(context=context)


def test_world_takes_an_integer_for_a_float(ros_env: dict[str, str]) -> None:
    import rclpy
    from rclpy.context import Context

    from target_sim.node import WorldNode

    context = Context()
    rclpy.init(args=["world", "--ros-args", "-p", "r_max_m:=2", "-p", "eta_offsets_rad:=[1, 2]",
                     "-p", "num_targets:=2"], context=context)
    try:
        node = WorldNode(context)
        assert node._p["r_max_m"] == 2.0 and type(node._p["r_max_m"]) is float
        assert node._p["eta_offsets_rad"] == [1.0, 2.0]
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
