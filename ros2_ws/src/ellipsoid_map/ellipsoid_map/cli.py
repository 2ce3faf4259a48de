"""Command-line error handling shared by every script: one line, non-zero exit, no traceback."""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import TypeVar

from .errors import EllipsoidGraphsError

F = TypeVar("F", bound=Callable[..., int | None])


def cli_main(fn: F) -> F:
    """Wrap a `main(argv) -> int` so user errors (and OS errors on the user's files) print
    `error: <message>` and exit 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):  # type: ignore[no-untyped-def]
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
