"""The result folder of one benchmark run: written whole into a staging folder beside it, then swapped in at
once, and locked against a second run writing the same folder.

A run that dies at any moment (an exception, Ctrl-C, SIGKILL, a power cut) leaves the folder as the previous run
left it, never a mix of two runs: every file of the new run (results.json/.csv, table.md, the figures, maps/)
goes into ``.<name>.staging-*`` and the two folders are exchanged by one ``renameat2(RENAME_EXCHANGE)`` system
call (Linux; elsewhere two renames, between which the folder is briefly absent, never mixed). Leftover staging
folders of a killed run are removed by the next run.

The lock is an advisory ``flock`` on ``.<name>.lock`` beside the folder, held from the start of the run (before
the mapping run) to the swap; the kernel releases it when its process dies, so a killed run never leaves a stale
lock. A second run on the same folder fails at once with :class:`ResultFolderLocked`.

Only a folder that holds nothing but benchmark results is replaced, so ``--out`` pointed at a folder of other
files fails with :class:`ResultFolderError` instead of deleting them.
"""

from __future__ import annotations

import ctypes
import errno
import os
import shutil
import tempfile
from pathlib import Path

RESULT_ENTRIES = frozenset(
    {"results.json", "results.csv", "obstacles.csv", "table.md", "fig6_maps.png", "fig7_paths.png", "maps"}
)
"""What a result folder holds; a folder with anything else is not replaced."""
_AT_FDCWD, _RENAME_EXCHANGE = -100, 2


class ResultFolderError(OSError):
    """The result folder cannot be used (a file, foreign files inside, or locked)."""


class ResultFolderLocked(ResultFolderError):
    """Another run holds the result folder's lock."""


class ResultFolder:
    """Context manager: lock ``out``, give a fresh :attr:`staging` folder to write into, and on
    :meth:`commit` swap it in as ``out``. Leaving without a commit discards the staging folder and keeps
    ``out`` as it was; the lock is released either way.

    Example::

        with ResultFolder(out) as folder:
            write_everything(folder.staging)
            folder.commit()
    """

    def __init__(self, out: str | os.PathLike[str]):
        self.out = Path(out)
        self.lock_path = self.out.with_name(f".{self.out.name}.lock")
        self.staging: Path | None = None
        self._lock_fd: int | None = None

    def __enter__(self) -> ResultFolder:
        _check_replaceable(self.out)
        self.out.parent.mkdir(parents=True, exist_ok=True)
        self._lock_fd = _acquire(self.lock_path, self.out)
        try:
            for kind in ("staging", "old"):  # left by a killed run: we hold the lock
                for stale in self.out.parent.glob(f".{self.out.name}.{kind}-*"):
                    shutil.rmtree(stale, ignore_errors=True)
            self.staging = Path(tempfile.mkdtemp(prefix=f".{self.out.name}.staging-", dir=self.out.parent))
            os.chmod(self.staging, 0o777 & ~_umask())
        except BaseException:
            self._release()
            raise
        return self

    def commit(self) -> None:
        """Swap the staging folder in as ``out`` (atomically where the OS can exchange two folders)."""
        if self.staging is None:
            raise ResultFolderError(f"{self.out}: nothing staged to commit")
        _check_replaceable(self.out)
        if not self.out.exists():
            os.rename(self.staging, self.out)
        elif _exchange(self.staging, self.out):
            shutil.rmtree(self.staging)  # now the previous run's folder
        else:
            old = self.staging.with_name(self.staging.name.replace(".staging-", ".old-"))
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
        if self._lock_fd is not None:
            try:
                self.lock_path.unlink(missing_ok=True)  # while still held: see _acquire
            finally:
                os.close(self._lock_fd)  # releases the flock
                self._lock_fd = None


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


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _check_replaceable(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise ResultFolderError(f"{out}: exists and is not a folder; give --out a folder")
    if out.is_dir():
        foreign = sorted(p.name for p in out.iterdir() if p.name not in RESULT_ENTRIES and p.name[0] != ".")
        if foreign:
            raise ResultFolderError(
                f"{out}: holds files that are not benchmark results ({', '.join(foreign[:5])}"
                f"{', ...' if len(foreign) > 5 else ''}); a run replaces the whole folder, so choose an empty "
                "or new folder"
            )


def _acquire(lock_path: Path, out: Path) -> int:
    """An open descriptor holding the exclusive flock of ``lock_path`` (created if needed).

    The holder deletes the lock file before releasing it, so after locking we check that the path still names
    the file we locked (else a releaser deleted it in between, and we retry on the new file)."""
    import fcntl

    while True:
        fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ResultFolderLocked(
                f"{out}: another uncertnav-benchmark run is writing this folder (lock {lock_path}); wait for "
                "it to finish or choose another --out"
            ) from None
        try:
            same = os.stat(lock_path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            return fd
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
