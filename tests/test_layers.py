"""The dependency rule of the packages (docs/architecture.md, Layout): imports point only downward.

core (ellipsoid_map) <- interfaces (monitoring_common) <- nodes <- bringup; a package imports only
packages of lower layers, so no node package imports another (a sibling's node module included),
and the core imports no ROS.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from helpers.imports import SRC, Import, imports_of_package, package_names

LAYER_OF = {
    "ellipsoid_map": 0,  # geometry, map loading, viewing cone, unicycle model: no ROS
    "monitoring_common": 1,  # topic contract, codecs, QoS, sim time, executor, node plumbing
    "map_publisher": 2,
    "tracker_mpc": 2,
    "coordinator": 2,
    "target_sim": 2,
    "monitoring_bringup": 3,  # bag library, record/replay, launch, analysis, experiments
}
ROS_NAMES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "geometry_msgs", "nav_msgs",
             "visualization_msgs", "rosgraph_msgs"}


def violations(imports: list[Import], layer_of: dict[str, int] = LAYER_OF) -> list[str]:
    """One line per import that breaks the rule (an upward or sideways arrow, or ROS in the core)."""
    out = []
    for imp in imports:
        mine = layer_of[imp.package]
        if imp.top in layer_of and imp.top != imp.package and layer_of[imp.top] >= mine:
            kind = "sibling" if layer_of[imp.top] == mine else "upward"
            out.append(f"{imp.file.name}: {imp.package} (layer {mine}) imports {imp.module} ({kind})")
        if mine == 0 and imp.top in ROS_NAMES:
            out.append(f"{imp.file.name}: the core package {imp.package} imports ROS ({imp.module})")
    return sorted(set(out))


def all_imports(src: Path = SRC) -> list[Import]:
    return [imp for pkg in package_names(src) for imp in imports_of_package(pkg, src)]


def test_every_package_has_a_layer() -> None:
    assert set(package_names()) == set(LAYER_OF)


def test_imports_point_only_downward() -> None:
    assert violations(all_imports()) == []


def test_the_rule_names_sideways_upward_and_ros_imports() -> None:
    f = Path("x.py")
    bad = [
        Import("tracker_mpc", f, "coordinator.visits"),
        Import("target_sim", f, "tracker_mpc.node"),
        Import("ellipsoid_map", f, "monitoring_common.codec.qos"),
        Import("monitoring_common", f, "monitoring_bringup.bag.writer"),
        Import("ellipsoid_map", f, "rclpy.node"),
    ]
    good = [
        Import("tracker_mpc", f, "ellipsoid_map.viewing_cone"),
        Import("tracker_mpc", f, "tracker_mpc.controller"),
        Import("monitoring_bringup", f, "coordinator.node"),
        Import("monitoring_common", f, "rclpy.qos"),
    ]
    found = violations(bad + good)
    assert len(found) == len(bad)
    assert any("tracker_mpc (layer 2) imports coordinator.visits (sibling)" in v for v in found)
    assert any("ellipsoid_map (layer 0) imports monitoring_common.codec.qos (upward)" in v for v in found)
    assert any("core package ellipsoid_map imports ROS" in v for v in found)


def test_a_violation_in_a_copy_of_the_tree_is_found(tmp_path: Path) -> None:
    """The scanner reads real files: a tracker module importing the coordinator fails the rule."""
    for pkg in ("ellipsoid_map", "tracker_mpc", "coordinator"):
        shutil.copytree(SRC / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("maps", "*.egg-info"))
    assert violations(all_imports(tmp_path), LAYER_OF) == []
    (tmp_path / "tracker_mpc" / "tracker_mpc" / "leak.py").write_text(
        "def f():\n    from coordinator.visits import counts_as_visit\n    return counts_as_visit\n"
    )
    assert violations(all_imports(tmp_path)) == [
        "leak.py: tracker_mpc (layer 2) imports coordinator.visits (sibling)",
        "leak.py: tracker_mpc (layer 2) imports coordinator.visits.counts_as_visit (sibling)",
    ]


@pytest.mark.parametrize("package", sorted(p for p, layer in LAYER_OF.items() if layer == 2))
def test_node_packages_do_not_import_each_other(package: str) -> None:
    siblings = {p for p, layer in LAYER_OF.items() if layer == 2} - {package}
    assert not [i.module for i in imports_of_package(package) if i.top in siblings]
