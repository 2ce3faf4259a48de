"""What the modules of the ROS packages import, read with `ast` (tests only; nothing is imported)."""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

SRC = Path(__file__).resolve().parents[2] / "ros2_ws" / "src"


@dataclass(frozen=True)
class Import:
    """One absolute import in a package: the importing file and the dotted module it names."""

    package: str
    file: Path
    module: str

    @property
    def top(self) -> str:
        return self.module.split(".")[0]


def package_names(src: Path = SRC) -> list[str]:
    """The ROS packages of the workspace (directories with a package.xml)."""
    return sorted(p.parent.name for p in src.glob("*/package.xml"))


def imports_of_package(package: str, src: Path = SRC) -> list[Import]:
    """Every absolute import (top level, in functions, under TYPE_CHECKING) of the package's modules."""
    out = []
    for path in sorted((src / package / package).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.Import):
                out.extend(Import(package, path, alias.name) for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                out.append(Import(package, path, node.module))
                # `from pkg import module` names a module too
                out.extend(Import(package, path, f"{node.module}.{alias.name}") for alias in node.names)
    return out


def third_party(imports: list[Import], own: set[str]) -> set[str]:
    """Top-level names imported that are neither the standard library nor one of `own`."""
    return {i.top for i in imports if i.top not in sys.stdlib_module_names and i.top not in own}
