"""Atomic file writes: a crash or an interrupt never leaves a partial or corrupt file behind.

A file is written under a temporary name beside its final one (``.NAME.RANDOM.tmp``, :func:`temp_path`) and
renamed to the final name once whole (:func:`publish`), so a reader sees the old file or the new one, never
a part; a killed writer leaves at most that hidden temporary file."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

TEMP_SUFFIX = ".tmp"


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file in the same folder and an atomic rename."""
    atomic_write_bytes(path, text.encode())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def temp_path(path: str | os.PathLike[str], suffix: str = "") -> Path:
    """A new empty file beside ``path``, named ``.NAME.RANDOM.tmp`` + ``suffix`` (a writer that picks the
    format by the suffix needs it: ``.gif``), with the permissions a plain ``open(path, "w")`` would give
    (0666 less the umask), not the owner-only mode of a temporary file. Write into it, then :func:`publish`."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX + suffix)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
    finally:
        os.close(fd)
    return Path(tmp)


def is_temp_of(name: str, final: str) -> bool:
    """Whether the file name ``name`` is a :func:`temp_path` of the file named ``final``."""
    return name.startswith(f".{final}.") and TEMP_SUFFIX in name[len(final) + 2 :]


def publish(tmp: Path, path: Path) -> None:
    """Sync the written file ``tmp`` to disk and rename it to ``path`` (atomically replacing any old file)."""
    fd = os.open(tmp, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(tmp, path)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder (:func:`temp_path`) and an
    atomic rename (:func:`publish`); the folder is created if needed."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(path)
    try:
        tmp.write_bytes(data)
        publish(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
