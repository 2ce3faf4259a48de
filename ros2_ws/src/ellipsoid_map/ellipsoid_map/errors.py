"""The project's one errors module: every user-facing failure is one of these.

Command-line entry points catch `EllipsoidGraphsError` and print its message as
one line (no traceback) with a non-zero exit; see `ellipsoid_map.cli`.
"""

from __future__ import annotations


class EllipsoidGraphsError(Exception):
    """Base class; the message is a complete one-line explanation."""


class MapFileError(EllipsoidGraphsError):
    """A map file (polygon YAML/JSON or map_server YAML + image) is invalid.

    The message starts with the file path and names the field or value.
    """


class DecompositionError(EllipsoidGraphsError):
    """The free space could not be decomposed (e.g. no free lattice point)."""


class PlanningError(EllipsoidGraphsError):
    """A query point lies outside every ellipsoid, or a goal is unreachable."""


class ConfigError(EllipsoidGraphsError):
    """A parameter or run-configuration file/value is invalid."""


class BagError(EllipsoidGraphsError):
    """A recorded bag is missing, truncated, corrupt or lacks a required topic."""


class MessageError(EllipsoidGraphsError):
    """A ROS message does not decode: wrong layout, size or values (every codec raises this)."""
