"""What every command shares: the error convention and the ``--debug`` option.

Bad input (:data:`USER_ERRORS`: the library's errors name the file, the field and the value) prints
``PROG: error: MESSAGE`` and exits 2, like a bad option; ``--debug`` shows the traceback instead."""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Callable

USER_ERRORS = (ValueError, OSError)
"""Exceptions a command reports in one line with exit status 2: malformed or missing files (WorldFileError,
RosMapError, DatasetError, WeightsFileError are ValueErrors), bad values, unreadable or unwritable paths."""


def reports_user_errors(prog: str) -> Callable[[Callable[[list[str] | None], int]], Callable[..., int]]:
    """Wrap an entry point so that :data:`USER_ERRORS` print ``PROG: error: MESSAGE`` and return 2 (unless
    ``--debug`` is among the arguments: then the exception propagates with its traceback)."""

    def wrap(main: Callable[[list[str] | None], int]) -> Callable[..., int]:
        @functools.wraps(main)
        def run(argv: list[str] | None = None) -> int:
            args = sys.argv[1:] if argv is None else list(argv)
            try:
                return main(args)
            except USER_ERRORS as exc:
                if "--debug" in args:
                    raise
                print(f"{prog}: error: {exc}", file=sys.stderr)
                return 2

        return run

    return wrap


def add_debug(p: argparse.ArgumentParser) -> None:
    """The ``--debug`` option: show the traceback of an error instead of the one-line message."""
    p.add_argument("--debug", action="store_true", help="show the traceback of an error")
