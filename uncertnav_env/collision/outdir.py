"""The result folder of one benchmark run: written whole into a staging folder beside it, then swapped in at
once, and locked against a second run writing the same folder (the output convention of
:mod:`uncertnav_env.outpaths`).

A run that dies at any moment (an exception, Ctrl-C, SIGKILL, a power cut) leaves the folder as the previous run
left it, never a mix of two runs: every file of the new run (results.json/.csv, table.md, the figures, maps/)
goes into ``.<name>.staging-*`` and the two folders are exchanged by one ``renameat2(RENAME_EXCHANGE)`` system
call (Linux; elsewhere two renames, between which the folder is briefly absent, never mixed).

The lock is :class:`~uncertnav_env.outpaths.OutputLock` on ``.<name>.lock`` beside the folder, held from the
start of the run (before the mapping run) to the swap; the kernel releases it when its process dies, so a
killed run never leaves a stale lock. A second run on the same folder fails at once with
:class:`ResultFolderLocked`. The lock file names the run's staging folder, so the next run removes exactly the
staging (and half-swapped ``.old-``) folder of a killed one, nothing found by a name pattern.

Only a folder that holds nothing but benchmark results (:data:`RESULT_ENTRIES`; hidden names count too) is
replaced, so ``--out`` pointed at a folder of other files fails with :class:`ResultFolderError` instead of
deleting them.
"""

from __future__ import annotations

import ctypes
import errno
import os
import secrets
import shutil
from pathlib import Path

from uncertnav_env.outpaths import OutputLock, OutputLocked, OutputPathError, check_entries, check_folder

RESULT_ENTRIES = frozenset(
    {"results.json", "results.csv", "obstacles.csv", "table.md", "fig6_maps.png", "fig7_paths.png", "maps"}
)
"""What a result folder holds; a folder with anything else is not replaced."""
RESULTS = "benchmark results"
_AT_FDCWD, _RENAME_EXCHANGE = -100, 2

ResultFolderError = OutputPathError
"""The result folder cannot be used (a file, foreign files inside, or locked)."""
ResultFolderLocked = OutputLocked
"""Another run holds the result folder's lock."""


class ResultFolder:
    """Context manager: lock ``out``, give a fresh :attr:`staging` folder to write into, and on
    :meth:`commit` swap it in as ``out``. Leaving without a commit discards the staging folder and keeps
    ``out`` as it was; the lock is released either way. The parent folders of ``out`` are created.

    Example::

        with ResultFolder(out) as folder:
            write_everything(folder.staging)
            folder.commit()
    """

    def __init__(self, out: str | os.PathLike[str]):
        self.out = Path(out)
        self.staging: Path | None = None
        self._lock: OutputLock | None = None

    def __enter__(self) -> ResultFolder:
        check_folder(self.out, RESULT_ENTRIES, RESULTS, default=True)
        lock = OutputLock(self.out, "uncertnav-benchmark run").__enter__()
        self._lock = lock
        try:
            check_entries(self.out, RESULT_ENTRIES, RESULTS)  # again, now that no other run writes it
            for name in lock.stale:  # the staging folder of a run killed while holding this lock
                if name.startswith(f".{self.out.name}.staging-") and Path(name).name == name:
                    for stale in (name, name.replace(".staging-", ".old-", 1)):
                        if (self.out.parent / stale).is_dir() and not (self.out.parent / stale).is_symlink():
                            shutil.rmtree(self.out.parent / stale, ignore_errors=True)
            staging = self.out.with_name(f".{self.out.name}.staging-{secrets.token_hex(4)}")
            lock.record(staging.name)  # before it exists: a kill from here on leaves it named in the lock
            os.mkdir(staging)
            self.staging = staging
        except BaseException:
            self._release()
            raise
        return self

    def commit(self) -> None:
        """Swap the staging folder in as ``out`` (atomically where the OS can exchange two folders)."""
        if self.staging is None:
            raise ResultFolderError(f"{self.out}: nothing staged to commit")
        check_folder(self.out, RESULT_ENTRIES, RESULTS, default=True)
        if not self.out.exists():
            os.rename(self.staging, self.out)
        elif _exchange(self.staging, self.out):
            shutil.rmtree(self.staging)  # now the previous run's folder
        else:
            old = self.staging.with_name(self.staging.name.replace(".staging-", ".old-", 1))
            os.rename(self.out, old)
            os.rename(self.staging, self.out)
            shutil.rmtree(old)
        self.staging = None
        _fsync_folder(self.out.parent)

    def publish(self, staged: dict[str, Path]) -> dict[str, Path]:
        """:meth:`commit`, and return where the ``staged`` files (paths in :attr:`staging`) lie now."""
        final = {k: self.out / Path(p).relative_to(self.staging) for k, p in staged.items()}
        self.commit()
        return final

    def __exit__(self, *exc) -> None:
        if self.staging is not None:
            shutil.rmtree(self.staging, ignore_errors=True)
            self.staging = None
        self._release()

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.__exit__(None, None, None)
            self._lock = None


def _fsync_folder(folder: Path) -> None:
    """Make a rename in ``folder`` durable (where the OS can sync a folder)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange folders ``a`` and ``b`` (Linux ``renameat2``); False where unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, f"cannot exchange {a} and {b}: {os.strerror(err)}")
