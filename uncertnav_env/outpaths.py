"""The output-path convention of every command that writes (``--out``, ``--record``): checked before any work,
locked while the command runs, written atomically.

- A user's path is taken literally: no globbing, nothing else is looked up or removed by a name pattern.
- It must name a file or folder of its own (not ``/``, ``.`` or ``..``) whose parent folder exists (a command's
  default path is the exception: the program creates its folders) and can be written.
- A file, or a file prefix (``uncertnav-rl eval --out PREFIX`` writes ``PREFIX.json``, ...), must not be a
  folder; a result folder must not be a file and may hold only what the command itself writes there, hidden
  names included: a folder holding anything else is refused, never emptied.
- While a command runs its output is locked: an advisory ``flock`` on ``.<name>.lock`` beside it
  (:class:`OutputLock`), which the kernel releases when the process dies; a second command on the same output
  fails at once with :class:`OutputLocked`.
- Every file appears whole under its final name (:mod:`uncertnav_env.atomic`).

``docs/output-paths.md`` lists, per command, what it writes, what it locks and what it refuses.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Collection
from pathlib import Path

from uncertnav_env.atomic import is_temp_of


class OutputPathError(OSError):
    """An output path that cannot be used (the message names the option and the path)."""


class OutputLocked(OutputPathError):
    """Another process holds the output's lock."""


def check_file(path: str | os.PathLike[str], option: str = "--out", *, default: bool = False) -> Path:
    """``path`` as a file (or file prefix) to write: it has a name, is not a folder, and its parent folder
    exists (with ``default``, a command's default path, the missing folders are created later) and can be
    written. Raises :class:`OutputPathError`."""
    path = _named(Path(path), option)
    if path.is_dir():
        raise OutputPathError(f"{option} {path}: is a folder; give a file name (such as {path / 'out'})")
    _check_parent(path, option, default)
    return path


def check_folder(
    path: str | os.PathLike[str],
    entries: Collection[str],
    what: str,
    option: str = "--out",
    *,
    default: bool = False,
) -> Path:
    """``path`` as a result folder: it has a name, is a folder or does not exist yet, its parent exists (see
    :func:`check_file` for ``default``) and can be written, and it holds nothing but ``entries`` (``what``
    names them in the message: "benchmark results"). Raises :class:`OutputPathError`."""
    path = _named(Path(path), option)
    if path.exists() and not path.is_dir():
        raise OutputPathError(f"{option} {path}: exists and is not a folder")
    _check_parent(path, option, default)
    check_entries(path, entries, what, option)
    return path


def check_entries(folder: Path, entries: Collection[str], what: str, option: str = "--out") -> None:
    """Raise :class:`OutputPathError` naming the entries of ``folder`` (hidden ones too) that are neither in
    ``entries`` nor a temporary file of one (left by a killed atomic write); none if it does not exist."""
    names = [p.name for p in folder.iterdir()] if folder.is_dir() else []
    foreign = sorted(n for n in names if n not in entries and not any(is_temp_of(n, e) for e in entries))
    if foreign:
        more = ", ..." if len(foreign) > 5 else ""
        raise OutputPathError(
            f"{option} {folder}: holds files that are not {what} ({', '.join(foreign[:5])}{more}); "
            "choose an empty or new folder"
        )


def _named(path: Path, option: str) -> Path:
    if path.name in ("", ".."):
        raise OutputPathError(
            f"{option} {path}: names no file or folder of its own; give a path such as {path / 'results'}"
        )
    return path


def _check_parent(path: Path, option: str, default: bool) -> None:
    if not path.parent.is_dir() and not default:
        raise OutputPathError(f"{option} {path}: its parent folder {path.parent} does not exist")
    existing = next(p for p in (path.parent, *path.parent.parents) if p.exists())
    try:
        with tempfile.TemporaryFile(dir=existing):
            pass
    except OSError as exc:
        raise OutputPathError(
            f"{option} {path}: cannot write in {existing} ({exc.strerror or exc})"
        ) from None


class OutputLock:
    """Context manager: hold the advisory ``flock`` of the output ``path`` (a file, prefix or folder) on
    ``.<name>.lock`` beside it; ``command`` names the holder in the error of a second one.

    On release the lock file is deleted. A holder that dies keeps nothing locked (the kernel drops the flock)
    but leaves the file: what it :meth:`record`-ed there is the next holder's :attr:`stale` (the names of
    the temporary folders it was writing, which the next holder may then remove: provably that run's)."""

    def __init__(self, path: str | os.PathLike[str], command: str, option: str = "--out"):
        self.path = _named(Path(path), option)
        self.lock_path = self.path.with_name(f".{self.path.name}.lock")
        self.command, self.option = command, option
        self.stale: list[str] = []
        """Lines recorded by a holder that died holding this lock (none after a clean release)."""
        self._fd: int | None = None

    def __enter__(self) -> OutputLock:
        import fcntl

        # the folders of a command's default path (a user's path has been checked: its parent exists)
        self.lock_path.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(self.lock_path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                raise OutputLocked(
                    f"{self.option} {self.path}: another {self.command} is writing it (lock {self.lock_path}); "
                    f"wait for it to finish or choose another {self.option}"
                ) from None
            try:  # the holder deletes the file before releasing: did we lock the file the path names now?
                same = os.stat(self.lock_path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self._fd = fd
        with os.fdopen(os.dup(fd), "rb") as fh:
            self.stale = fh.read().decode(errors="replace").splitlines()[1:]
        self.record()
        return self

    def record(self, *lines: str) -> None:
        """Replace the lock file's content with this process's id and ``lines`` (see :attr:`stale`)."""
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, "".join(f"{s}\n" for s in (str(os.getpid()), *lines)).encode(), 0)

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            try:
                self.lock_path.unlink(missing_ok=True)  # while still held: see __enter__
            finally:
                os.close(self._fd)  # releases the flock
                self._fd = None
