"""Each package's package.xml declares exactly what its modules import; requirements.in lists
exactly the PyPI packages the repository imports (plus the ROS wheels and tools it runs)."""

from __future__ import annotations

import ast
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from helpers.imports import SRC, imports_of_package, package_names, third_party

ROOT = SRC.parents[1]
# import name -> rosdep key. ROS packages are their own key; pip-only packages use rosdep's -pip keys.
ROSDEP_KEY = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "shapely": "python3-shapely",
    "PIL": "python3-pil",
    "matplotlib": "python3-matplotlib",
    "mpl_toolkits": "python3-matplotlib",
    "numba": "python3-numba",
    "casadi": "python3-casadi-pip",
    "mcap": "python3-mcap-pip",
    "distributed": "python3-distributed",
}
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "std_msgs", "geometry_msgs", "nav_msgs",
                "visualization_msgs", "rosgraph_msgs"}
# import name -> requirements.in entry (the PyPI distribution)
PYPI_NAME = {"yaml": "pyyaml", "PIL": "pillow", "mpl_toolkits": "matplotlib", "distributed": "dask[distributed]"}
# requirements.in entries that are not imported by name: the ROS 2 wheels and the RMW the nodes load
# Installed but never imported: the ROS wheels (imported as rclpy, std_msgs, ...) and the gate tools scripts/test.sh runs.
NOT_IMPORTED = {"ros-jazzy-rclpy", "ros-jazzy-common-interfaces", "ros-jazzy-rmw-fastrtps-cpp",
                "ruff", "mypy", "pytest-timeout", "types-pyyaml"}


def rosdep_key(name: str) -> str:
    if name in ROS_PACKAGES or name in package_names():
        return name
    return ROSDEP_KEY[name]


def exec_depends(package: str) -> set[str]:
    root = ET.parse(SRC / package / "package.xml").getroot()
    return {e.text.strip() for e in root.iter("exec_depend") if e.text}


def install_requires(package: str) -> set[str]:
    tree = ast.parse((SRC / package / "setup.py").read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "install_requires":
            return set(ast.literal_eval(node.value))
    return set()


def declared_keys(package: str) -> set[str]:
    """What the package's modules import, as rosdep keys."""
    return {rosdep_key(n) for n in third_party(imports_of_package(package), own={package})}


@pytest.mark.parametrize("package", package_names())
def test_package_xml_declares_exactly_the_imports(package: str) -> None:
    declared = exec_depends(package)
    imported = declared_keys(package)
    assert sorted(imported - declared) == [], f"{package}/package.xml: imported but not declared"
    assert sorted(declared - imported) == [], f"{package}/package.xml: declared but never imported"


@pytest.mark.parametrize("package", package_names())
def test_setup_py_requires_only_setuptools(package: str) -> None:
    """ament_python convention: dependencies live in package.xml; install_requires has setuptools only."""
    assert install_requires(package) == {"setuptools"}


def _requirements_in() -> set[str]:
    lines = (ROOT / "requirements.in").read_text().splitlines()
    return {line.split("#")[0].strip().lower() for line in lines if line.split("#")[0].strip()}


def _repo_third_party() -> set[str]:
    own = set(package_names()) | {"helpers"}
    names: set[str] = set()
    for pkg in package_names():
        names |= third_party(imports_of_package(pkg), own)
    for folder in ("scripts", "tests", "tools"):
        for path in (ROOT / folder).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    names |= {a.name.split(".")[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names.add(node.module.split(".")[0])
    local_modules = {p.stem for folder in ("tests", "scripts") for p in (ROOT / folder).glob("*.py")}
    return {n for n in names if n not in own and n not in local_modules
            and n not in __import__("sys").stdlib_module_names and n not in ROS_PACKAGES}


def test_requirements_in_lists_exactly_the_imported_pypi_packages() -> None:
    wanted = {PYPI_NAME.get(n, n).lower() for n in _repo_third_party()}
    listed = _requirements_in() - NOT_IMPORTED
    assert sorted(wanted - listed) == [], "imported but not in requirements.in"
    assert sorted(listed - wanted) == [], "in requirements.in but never imported"


def test_requirements_lock_pins_every_requirement() -> None:
    pinned = {re.split(r"==", line)[0].strip().lower().replace("_", "-")
              for line in (ROOT / "requirements.lock").read_text().splitlines() if "==" in line}
    for req in _requirements_in():
        assert re.sub(r"\[.*\]", "", req).replace("_", "-") in pinned, f"requirements.lock does not pin {req}"


def test_the_comparison_finds_an_undeclared_import(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A module importing shapely in a package that does not declare it fails the check."""
    import helpers.imports as hi

    pkg = tmp_path / "target_sim"
    (pkg / "target_sim").mkdir(parents=True)
    (pkg / "target_sim" / "m.py").write_text("import numpy\nimport shapely.geometry\nimport os\n")
    found = {rosdep_key(n) for n in hi.third_party(hi.imports_of_package("target_sim", tmp_path), {"target_sim"})}
    assert found == {"python3-numpy", "python3-shapely"}
    assert found - exec_depends("target_sim") == {"python3-shapely"}
