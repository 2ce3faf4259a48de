"""Declaring node parameters with descriptors and a one-line error for a wrong type."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.node import Node

from .errors import ConfigError


def declare_checked(node: Node, name: str, default: object, description: str, is_float: bool) -> Any:
    """Declare ``name`` (with a description) and return its value.

    Float parameters accept integers in the YAML (``2`` for ``2.0``) and come back
    as float; a value of the wrong type raises ConfigError naming the parameter.
    """
    descriptor = ParameterDescriptor(
        description=description,
        type=ParameterType.PARAMETER_DOUBLE if is_float else ParameterType.PARAMETER_NOT_SET,
        dynamic_typing=is_float,
    )
    try:
        value = node.declare_parameter(name, default, descriptor).value
    except InvalidParameterTypeException as exc:
        raise ConfigError(f"parameter {name}: expected {type(default).__name__} ({exc})") from None
    if is_float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"parameter {name}: {value!r} is not a number")
        return float(value)
    return value
