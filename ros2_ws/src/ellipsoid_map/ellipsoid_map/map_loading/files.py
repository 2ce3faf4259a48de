"""Reading a map file: YAML/JSON parsing and typed access to its fields, each failure one `MapFileError`."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MapFileError
from ..obstacle_map import FloatArray


def _yaml_loader() -> type:
    """SafeLoader that also reads exponent floats without a dot (``5e-2``) as numbers, as YAML 1.2 does."""
    import re

    import yaml

    class Loader(yaml.SafeLoader):
        pass

    exponent_float = re.compile(r"^[-+]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)[eE][-+]?[0-9]+$")
    Loader.add_implicit_resolver("tag:yaml.org,2002:float", exponent_float, list("-+0123456789."))
    return Loader


def _parse_yaml(path: Path) -> Any:
    import yaml

    text = _read_text(path)
    try:
        return yaml.load(text, Loader=_yaml_loader())  # noqa: S506 - a SafeLoader subclass
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = " ".join(str(exc.problem or exc.context or "invalid YAML").split())
        raise MapFileError(f"{path}: YAML syntax error{where}: {problem}") from None
    except yaml.YAMLError as exc:
        raise MapFileError(f"{path}: YAML syntax error: {' '.join(str(exc).split())}") from None


def _parse_json(path: Path) -> Any:
    text = _read_text(path)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        where = f"line {exc.lineno}, column {exc.colno}"
        raise MapFileError(f"{path}: JSON syntax error at {where}: {exc.msg}") from None


def _read_text(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise MapFileError(f"{path}: not a UTF-8 text file") from None
    except OSError as exc:
        raise MapFileError(f"{path}: cannot read ({exc.strerror})") from None


def _type_name(value: Any) -> str:
    return "nothing" if value is None else type(value).__name__


class _Fields:
    """Typed access to a parsed document; every failure names the file and the field."""

    def __init__(self, path: Path, doc: dict) -> None:
        self.path = path
        self.doc = doc

    def error(self, field: str, problem: str) -> MapFileError:
        return MapFileError(f"{self.path}: {field}: {problem}")

    def require(self, key: str) -> Any:
        if key not in self.doc:
            raise MapFileError(f"{self.path}: missing key '{key}'")
        return self.doc[key]

    def reject_unknown(self, allowed: set[str]) -> None:
        unknown = sorted(str(k) for k in self.doc if k not in allowed)
        if unknown:
            allowed_text = ", ".join(sorted(allowed))
            raise MapFileError(f"{self.path}: unknown key '{unknown[0]}' (allowed: {allowed_text})")

    def number(self, field: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(field, f"expected a number, got {value!r} ({_type_name(value)})")
        if not math.isfinite(value):
            raise self.error(field, f"expected a finite number, got {value!r}")
        return float(value)

    def string(self, field: str, value: Any) -> str:
        if not isinstance(value, str) or not value:
            raise self.error(field, f"expected a non-empty string, got {value!r} ({_type_name(value)})")
        return value

    def sequence(self, field: str, value: Any, length: int | None = None) -> list:
        if not isinstance(value, (list, tuple)):
            raise self.error(field, f"expected a list, got {value!r} ({_type_name(value)})")
        if length is not None and len(value) != length:
            raise self.error(field, f"expected {length} entries, got {len(value)}")
        return list(value)

    def vector(self, field: str, value: Any, length: int) -> FloatArray:
        items = self.sequence(field, value, length)
        return np.array([self.number(f"{field}[{k}]", v) for k, v in enumerate(items)], dtype=np.float64)
