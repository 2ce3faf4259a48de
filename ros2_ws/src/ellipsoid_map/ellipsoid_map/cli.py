"""Command-line error handling shared by every script: one line, non-zero exit, no traceback."""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, TypeVar

from .errors import EllipsoidGraphsError

if TYPE_CHECKING:
    from .obstacle_map import ObstacleMap

F = TypeVar("F", bound=Callable[..., int | None])


def cli_main(fn: F) -> F:
    """Wrap a `main(argv) -> int` so user errors (and OS errors on the user's files) print
    `error: <message>` and exit 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs) or 0
        except EllipsoidGraphsError as exc:
            print(f"error: {exc}", file=sys.stderr, flush=True)
            return 2
        except OSError as exc:  # a file the user named cannot be read or written: not a bug to trace
            where = f"{exc.filename}: " if exc.filename else ""
            print(f"error: {where}{exc.strerror or exc}", file=sys.stderr, flush=True)
            return 2
        except KeyboardInterrupt:
            print("interrupted", file=sys.stderr, flush=True)
            return 130

    return wrapper  # type: ignore[return-value]


def add_map_arguments(parser: argparse.ArgumentParser) -> None:
    """The map scripts' shared arguments: MAP, --spacing (default adapted), --strict."""
    parser.add_argument("map", help="shipped map name (jagged, spiral, box3d, depot) or a map file")
    parser.add_argument("--spacing", type=float, default=None,
                        help="lattice spacing of the seeds in m (default: adapted to the map)")
    parser.add_argument("--strict", action="store_true", help="reject messy polygons instead of repairing them")


def load_map_arguments(args: argparse.Namespace) -> ObstacleMap:
    """Check --spacing and load MAP (with --strict) as `add_map_arguments` declared them."""
    from .errors import ConfigError
    from .map_loading import load_map

    if args.spacing is not None and not args.spacing > 0:
        raise ConfigError(f"--spacing: must be > 0, got {args.spacing:g}")
    return load_map(args.map, strict=args.strict)
