"""MCAP `ros2msg` schemas and RIHS01 type hashes from the installed interface files.

rosbag2 stores, per message type, the text of its `.msg` file followed by the
text of every type it uses, each introduced by a line of 80 `=` and
`MSG: pkg/Type`.  The dependency list and the type hash come from the
`.json` type description that rosidl installs next to each `.msg`.
"""

from __future__ import annotations

import functools
import importlib.util
import json
import os
import sys
from pathlib import Path
from typing import Any

from ellipsoid_map.errors import BagError

SEPARATOR = "=" * 80


def _share_roots() -> list[Path]:
    roots: list[Path] = []
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            roots.append(Path(prefix) / "share")
    roots.append(Path(sys.prefix) / "share")
    spec = importlib.util.find_spec("std_msgs")
    if spec is not None and spec.origin:
        # <prefix>/lib/pythonX.Y/site-packages/std_msgs/__init__.py -> <prefix>/share
        roots.append(Path(spec.origin).resolve().parents[4] / "share")
    return list(dict.fromkeys(roots))


def _split(type_name: str) -> tuple[str, str, str]:
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3 or not all(parts):
        raise BagError(f"message type {type_name!r}: expected pkg/msg/Type")
    return parts[0], parts[1], parts[2]


@functools.cache
def interface_file(type_name: str, suffix: str) -> Path:
    """The installed `<share>/<pkg>/<msg>/<Type><suffix>` of a type."""
    pkg, kind, name = _split(type_name)
    roots = _share_roots()
    for root in roots:
        path = root / pkg / kind / f"{name}{suffix}"
        if path.is_file():
            return path
    searched = ", ".join(str(r) for r in roots)
    raise BagError(f"message type {type_name}: no installed {name}{suffix} under {searched}")


@functools.cache
def _type_description(type_name: str) -> dict[str, Any]:
    path = interface_file(type_name, ".json")
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise BagError(f"{path}: unreadable type description ({exc.__class__.__name__})") from None


def type_hash(type_name: str) -> str:
    """The RIHS01 type description hash of `pkg/msg/Type`."""
    pkg, kind, name = _split(type_name)
    full = f"{pkg}/{kind}/{name}"
    for entry in _type_description(full)["type_hashes"]:
        if entry["type_name"] == full:
            return str(entry["hash_string"])
    raise BagError(f"{interface_file(full, '.json')}: no hash for {full}")


def _dependencies(type_name: str) -> list[str]:
    """Types used by `type_name`, depth-first in field order, each once."""
    description = _type_description(type_name)["type_description_msg"]
    by_name = {d["type_name"]: d for d in description["referenced_type_descriptions"]}
    by_name[type_name] = description["type_description"]
    order: list[str] = []

    def visit(name: str) -> None:
        for field in by_name[name]["fields"]:
            nested = field["type"]["nested_type_name"]
            if nested and nested not in order:
                order.append(nested)
                visit(nested)

    visit(type_name)
    return order


@functools.cache
def ros2msg_schema(type_name: str) -> str:
    """The `ros2msg` schema text of `pkg/msg/Type` (as rosbag2 writes it)."""
    pkg, kind, name = _split(type_name)
    full = f"{pkg}/{kind}/{name}"
    parts = [interface_file(full, ".msg").read_text().rstrip("\n")]
    for dep in _dependencies(full):
        dep_pkg, _, dep_name = _split(dep)
        text = interface_file(dep, ".msg").read_text().rstrip("\n")
        parts.append(f"{SEPARATOR}\nMSG: {dep_pkg}/{dep_name}\n{text}")
    return "\n".join(parts) + "\n"


def message_class(type_name: str) -> Any:
    """The generated Python class of `pkg/msg/Type` (imports `pkg.msg`)."""
    pkg, kind, name = _split(type_name)
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise BagError(f"message type {type_name}: Python module {pkg}.{kind} has no {name}") from None


def first_field_is_stamp(type_name: str) -> bool:
    """True if the serialized message starts with a builtin_interfaces/Time (header stamp or Clock)."""
    fields = list(message_class(type_name).get_fields_and_field_types().values())
    return bool(fields) and fields[0] in ("std_msgs/Header", "builtin_interfaces/Time")
