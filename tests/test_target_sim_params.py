"""The world node's parameters: the packaged params YAML matches the declared defaults and loads."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

import target_sim
from monitoring_bringup.launch.param_files import RUN_PARAMS
from target_sim.node import PARAMS

PARAMS_YAML = Path(target_sim.__file__).parent / "params" / "world.yaml"


def test_packaged_yaml_lists_every_own_parameter_with_its_default() -> None:
    section = yaml.safe_load(PARAMS_YAML.read_text())["world"]["ros__parameters"]
    own = {p.name: p.default for p in PARAMS if p.name not in RUN_PARAMS and p.default is not None}
    assert section == own


def test_every_parameter_has_a_description() -> None:
    assert len({p.name for p in PARAMS}) == len(PARAMS)
    assert all(len(p.description) > 10 for p in PARAMS)


def test_node_loads_the_params_file_and_overrides(ros_env: dict[str, str], tmp_path: Path) -> None:
    import rclpy
    from rclpy.context import Context

    from target_sim.node import WorldNode

    shared = tmp_path / "run.yaml"
    shared.write_text(
        yaml.safe_dump(
            {"/**": {"ros__parameters": {"num_trackers": 3, "num_targets": 4, "seed": 9, "duration_s": 12.5}}}
        )
    )
    context = Context()
    rclpy.init(
        args=[
            "world", "--ros-args", "--params-file", str(PARAMS_YAML), "--params-file", str(shared),
            "-p", "cmd_timeout_s:=0.25", "-p", "eta_offsets_rad:=[0.5]",
            "-p", "tracker_initial_poses:=[0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0]",
        ],
        context=context,
    )
    try:
        node = WorldNode(context)
        get = lambda name: node.get_parameter(name).value  # noqa: E731
        assert (get("num_trackers"), get("num_targets"), get("seed"), get("duration_s")) == (3, 4, 9, 12.5)
        assert get("cmd_timeout_s") == 0.25 and get("lost_after") == 3 and get("target_speed_mps") == 0.3
        assert list(get("eta_offsets_rad")) == [0.5]
        descriptor = node.describe_parameter("cmd_timeout_s")
        assert "Wall seconds" in descriptor.description and descriptor.read_only
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_node_rejects_a_bad_pose_list(ros_env: dict[str, str]) -> None:
    import rclpy
    from rclpy.context import Context

    from ellipsoid_map.errors import ConfigError
    from target_sim.node import WorldNode

    context = Context()
    rclpy.init(args=["world", "--ros-args", "-p", "target_initial_poses:=[1.0, 2.0]"], context=context)
    try:
        with pytest.raises(ConfigError, match=r"'target_initial_poses' = 2: values given, need 3 \* 1"):
            WorldNode(context)
    finally:
        rclpy.shutdown(context=context)
