"""``--out`` of the benchmark scripts, by the output-path convention of every command (``docs/output-paths.md``,
:mod:`uncertnav_env.outpaths`): checked before the measurement starts and locked while it runs. A path that
breaks the convention, or that another run holds, prints ``PROG: error: --out PATH: ...`` and exits 2.

The scripts import it as their sibling (``python benchmarks/NAME.py`` puts this folder on ``sys.path``; the
test suite does the same through pytest's ``pythonpath``)."""

from __future__ import annotations

import argparse
import contextlib
import os
from collections.abc import Collection, Iterator
from pathlib import Path
from typing import NoReturn

from uncertnav_env.outpaths import OutputLock, OutputPathError, check_file, check_folder


def check_out(
    parser: argparse.ArgumentParser,
    path: str | os.PathLike[str] | None,
    entries: Collection[str] | None = None,
    what: str = "",
) -> Path | None:
    """``path`` (the ``--out`` value; None: not given, nothing to check) as a file to write, or, with
    ``entries``, as a result folder that holds nothing but those names (``what`` names them in the message).
    The script's default path may have missing parent folders (created when written)."""
    if path is None:
        return None
    default = path == parser.get_default("out")
    try:
        if entries is None:
            return check_file(path, default=default)
        return check_folder(path, entries, what, default=default)
    except OutputPathError as exc:
        _exit(parser, exc)


@contextlib.contextmanager
def locked_out(
    parser: argparse.ArgumentParser,
    path: str | os.PathLike[str] | None,
    entries: Collection[str] | None = None,
    what: str = "",
) -> Iterator[Path | None]:
    """:func:`check_out`, then hold the lock of ``path`` (``.<name>.lock`` beside it) while the body runs."""
    checked = check_out(parser, path, entries, what)
    with contextlib.ExitStack() as stack:
        if checked is not None:
            try:
                stack.enter_context(OutputLock(checked, parser.prog))
            except OutputPathError as exc:  # OutputLocked: another run writes it
                _exit(parser, exc)
        yield checked


def _exit(parser: argparse.ArgumentParser, exc: OutputPathError) -> NoReturn:
    parser.exit(2, f"{parser.prog}: error: {exc}\n")
