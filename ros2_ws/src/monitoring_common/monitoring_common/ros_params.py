"""Node parameters as data: one table per node, checked values, ROS declaration, YAML and docs.

Each node lists its parameters as ``Param`` rows.  ``checked`` type-checks and range-checks
values against a table (no ROS: the launcher's preflight and config builders use it);
``declare_all`` declares a table on a node with descriptors (type, range, read-only) and
returns the checked values; ``params_yaml`` and ``markdown_table`` render the table for
the packaged params files and the docs.  Float parameters accept integers (``2`` for ``2.0``)
on every node.  Parameters several nodes read are defined once below (SHARED).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from ellipsoid_map.errors import ConfigError
from ellipsoid_map.viewing_cone import DEFAULT_HALF_ANGLE_DEG, DEFAULT_R_MAX_M

if TYPE_CHECKING:
    from rclpy.node import Node

KINDS = ("bool", "int", "float", "str", "float[]", "str[]")
_INT64 = 2**63 - 1


@dataclass(frozen=True)
class Param:
    """One parameter: name, default, description; range/choices checked by ``checked``.

    ``kind`` is inferred from the default unless given (needed when the default is None:
    an array that stays unset unless given).  ``read_only``: the node reads it once at start,
    so ``ros2 param set`` is refused instead of silently ignored.
    """

    name: str
    default: Any
    description: str
    kind: str = ""
    min: float | None = None
    max: float | None = None
    min_open: bool = False  # min is exclusive (> min)
    choices: tuple[str, ...] = ()
    read_only: bool = True

    def __post_init__(self) -> None:
        if not self.kind:
            object.__setattr__(self, "kind", _kind_of(self.default))
        if self.kind not in KINDS:
            raise ValueError(f"parameter {self.name}: unknown kind {self.kind!r}")

    def range_text(self) -> str:
        """The allowed values in words ('' = any of the type)."""
        if self.choices:
            return " | ".join(self.choices)
        lo = "" if self.min is None else f"{'>' if self.min_open else '>='} {self.min:g}"
        hi = "" if self.max is None else f"<= {self.max:g}"
        if lo and hi:
            return f"({self.min:g}, {self.max:g}]" if self.min_open else f"[{self.min:g}, {self.max:g}]"
        return lo or hi


def _kind_of(default: Any) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, int):
        return "int"
    if isinstance(default, float):
        return "float"
    if isinstance(default, str):
        return "str"
    if isinstance(default, list) and default and all(isinstance(v, str) for v in default):
        return "str[]"
    if isinstance(default, list) and default and all(isinstance(v, float) for v in default):
        return "float[]"
    raise ValueError(f"cannot infer the parameter kind of default {default!r}; give kind=")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return (_is_int(value) or isinstance(value, float)) and math.isfinite(float(value))


def type_problem(param: Param, value: Any) -> str:
    """'' if ``value`` has the type ``param`` takes (a float takes an integer too), else what was expected."""
    kind = param.kind
    if kind == "bool":
        return "" if isinstance(value, bool) else "expected true or false"
    if kind == "int":
        return "" if _is_int(value) else "expected an integer"
    if kind == "float":
        return "" if _is_number(value) else "expected a finite number"
    if kind == "str":
        return "" if isinstance(value, str) else "expected a string"
    if value is None and param.default is None:
        return ""
    if not isinstance(value, list | tuple):
        return "expected a list"
    element = _is_number if kind == "float[]" else (lambda v: isinstance(v, str))
    what = "finite numbers" if kind == "float[]" else "strings"
    return "" if all(element(v) for v in value) else f"expected a list of {what}"


def _coerced(param: Param, value: Any) -> Any:
    if param.kind == "float":
        return float(value)
    if param.kind == "float[]":
        return None if value is None else [float(v) for v in value]
    if param.kind == "str[]":
        return None if value is None else list(value)
    return value


def range_problem(param: Param, value: Any) -> str:
    """'' if the (type-checked) value is in the parameter's range or choices, else the rule."""
    if param.choices:
        return "" if value in param.choices else f"expected one of {', '.join(param.choices)}"
    if param.min is not None and (value <= param.min if param.min_open else value < param.min):
        return f"must be {param.range_text()}"
    if param.max is not None and value > param.max:
        return f"must be {param.range_text()}"
    return ""


def checked(label: str, table: Sequence[Param], values: Mapping[str, Any]) -> dict[str, Any]:
    """Every parameter of ``table``: ``values`` over the defaults, type- and range-checked.

    Floats given as integers come back as float.  An unknown name or a bad value raises
    ConfigError "<label> parameter '<name>' = <value>: <problem>".
    """
    by_name = {p.name: p for p in table}
    unknown = sorted(set(values) - set(by_name))
    if unknown:
        raise ConfigError(f"unknown {label} parameter(s): {', '.join(unknown)}")
    out: dict[str, Any] = {}
    for p in table:
        value = values.get(p.name, p.default)
        problem = type_problem(p, value)
        if not problem:
            value = _coerced(p, value)
            problem = range_problem(p, value)
        if problem:
            raise ConfigError(f"{label} parameter '{p.name}' = {value!r}: {problem}")
        out[p.name] = value
    return out


def defaults(table: Iterable[Param]) -> dict[str, Any]:
    return {p.name: p.default for p in table}


def declare_all(node: Node, table: Sequence[Param], label: str) -> dict[str, Any]:
    """Declare every parameter of ``table`` on ``node``; return the checked values (ConfigError on a bad one).

    Descriptors carry the description, the type, the range and read_only.  A ranged parameter is
    declared first without its range so that a bad value gets the one-line message of ``checked``.
    """
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
    from rclpy.exceptions import ParameterException
    from rclpy.parameter import Parameter

    by_type = {"str[]": Parameter.Type.STRING_ARRAY}
    values: dict[str, Any] = {}
    for p in table:
        dynamic = p.kind in ("float", "float[]")  # takes an integer (list) too; checked() converts
        desc = ParameterDescriptor(description=_described(p), dynamic_typing=dynamic, read_only=p.read_only)
        ranged = p.kind in ("int", "float") and (p.min is not None or p.max is not None)
        first = ParameterDescriptor(description=desc.description, dynamic_typing=dynamic) if ranged else desc
        try:
            if p.default is None and p.kind in by_type:
                value = node.declare_parameter(p.name, by_type[p.kind], first).value
            else:
                value = node.declare_parameter(p.name, p.default, first).value
        except ParameterException as exc:
            raise ConfigError(f"{label} parameter '{p.name}': {type_problem(p, object()) or exc}") from None
        values[p.name] = list(value) if isinstance(value, list | tuple) or hasattr(value, "tolist") else value
        if ranged:
            checked(label, [p], {p.name: values[p.name]})
            if p.kind == "int":
                desc.integer_range = [IntegerRange(
                    from_value=int(p.min) if p.min is not None else -_INT64,
                    to_value=int(p.max) if p.max is not None else _INT64, step=0)]
            else:
                desc.floating_point_range = [FloatingPointRange(
                    from_value=float(p.min) if p.min is not None else -math.inf,
                    to_value=float(p.max) if p.max is not None else math.inf, step=0.0)]
            desc.type = node.describe_parameter(p.name).type
            node.set_descriptor(p.name, desc)
    return checked(label, table, values)


def _described(p: Param) -> str:
    rule = p.range_text()
    return f"{p.description} [{rule}]" if rule else p.description


# -- rendering ---------------------------------------------------------------------------------------------


def params_yaml(section: str, table: Iterable[Param], header: str = "") -> str:
    """A ROS params file for ``section`` with every parameter that has a default, each under a comment."""
    import yaml

    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    lines += [f"{section}:", "  ros__parameters:"]
    for p in table:
        if p.default is None:
            continue
        lines.append(f"    # {_described(p)}")
        value = yaml.safe_dump({p.name: p.default}, default_flow_style=True, width=1000).strip()
        lines.append(f"    {value[1:-1]}")
    return "\n".join(lines) + "\n"


def markdown_table(table: Iterable[Param]) -> str:
    """The docs' parameter table: name, type, default, allowed values, read-only, description."""
    rows = ["| name | type | default | allowed | read-only | description |", "|---|---|---|---|---|---|"]
    for p in table:
        default = "unset" if p.default is None else f"`{p.default!r}`".replace("|", "\\|")
        rule = p.range_text().replace("|", "\\|")
        text = p.description.replace("|", "\\|")
        read_only = "yes" if p.read_only else "no"
        rows.append(f"| `{p.name}` | {p.kind} | {default} | {rule} | {read_only} | {text} |")
    return "\n".join(rows) + "\n"


# -- parameters several nodes read (set them under /** so the nodes agree) ---------------------------------

VISIT_RULES = ("current", "assigned", "any")
R_MAX_M = Param("r_max_m", DEFAULT_R_MAX_M, "Viewing cone radius r_max (m): the coordinator's visit test, the tracker's "
                "h_t, recorded by the world in /run/config.", min=0.0, min_open=True)
VIEW_HALF_ANGLE_DEG = Param("view_half_angle_deg", DEFAULT_HALF_ANGLE_DEG, "Viewing cone half opening angle theta/2 (degrees), "
                            "read and recorded as r_max_m.", min=0.0, max=180.0, min_open=True)
VISIT_RULE = Param("visit_rule", "any", "Which viewing-cone entries count as visits (current = the paper's; "
                   "coordinator; recorded by the world).", choices=VISIT_RULES)
VIEW_DISTANCE_M = Param("view_distance_m", 1.0, "Desired viewing distance r (m): viewpoint = target + r eta "
                        "(world) and the viewpoint cost (tracker).", min=0.0)
SHARED: tuple[Param, ...] = (R_MAX_M, VIEW_HALF_ANGLE_DEG, VISIT_RULE, VIEW_DISTANCE_M)


def shared(param: Param, **changes: Any) -> Param:
    """A shared parameter as one node reads it (e.g. a tighter range); the default stays the shared one."""
    if "default" in changes:
        raise ValueError(f"parameter {param.name}: a shared default is defined once")
    return replace(param, **changes)
