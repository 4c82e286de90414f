"""What made a result: the package version, the git commit of the code and the sha256 of every weights file.

Every result file the package writes (the benchmark's ``results.json``, ``uncertnav-rl``'s ``train.json`` and
evaluation JSON, each sweep cell) carries :func:`provenance` under the key ``"provenance"``::

    {"package": "uncertnav_env", "version": "0.1.0",
     "commit": "bbd7afc...", "dirty": false,           # or "commit": "not a checkout", "dirty": null
     "weights": {"laplace+.pt": {"sha256": "...", "folder": "shipped"}}}

It is taken when the run starts (the code a run executes is the code it started with). ``commit`` is the ``HEAD``
of the git checkout the package is imported from, and ``dirty`` says whether that
checkout had uncommitted changes to tracked code (anything but ``benchmarks/results/``, ``docs/`` and Markdown)
when the result was written; an installed wheel is "not a
checkout". A weights file is named by its file name, its folder ("shipped" for the weights inside the package,
else the folder as given) and the sha256 of its bytes, so a result names its weights even after the file moved.
"""

from __future__ import annotations

import functools
import hashlib
import os
import subprocess
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path
from typing import Any

from uncertnav_env.models.registry import SHIPPED_WEIGHTS_DIR

PACKAGE = "uncertnav_env"
NOT_A_CHECKOUT = "not a checkout"
_ROOT = Path(__file__).resolve().parent.parent


def package_version() -> str:
    """The installed distribution's version (``pyproject.toml``'s ``version``)."""
    try:
        return metadata.version(PACKAGE)
    except metadata.PackageNotFoundError:
        return "unknown"


def _git(*args: str) -> str | None:
    """``git args`` run in the package's parent folder, its stripped stdout, or None where that fails."""
    try:
        done = subprocess.run(
            ["git", "-C", os.fspath(_ROOT), *args], capture_output=True, text=True, timeout=20, check=False
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


_NOT_CODE = (":(exclude)benchmarks/results", ":(exclude)docs", ":(exclude)*.md")
"""What does not make a result (results and documentation): edits there leave a checkout clean."""


def git_state() -> tuple[str, bool | None]:
    """``(commit, dirty)`` of the checkout the package is imported from; ``("not a checkout", None)`` for an
    installed package. ``dirty``: tracked files other than results and documentation differ from ``HEAD``
    (untracked files do not count), so a run that rewrites committed results does not mark the next one dirty."""
    top = _git("rev-parse", "--show-toplevel")
    if top is None or Path(top).resolve() != _ROOT or not (_ROOT / "pyproject.toml").is_file():
        return NOT_A_CHECKOUT, None
    commit = _git("rev-parse", "HEAD")
    if commit is None:
        return NOT_A_CHECKOUT, None
    status = _git("status", "--porcelain", "--untracked-files=no", "--", ".", *_NOT_CODE)
    return commit, None if status is None else bool(status)


@functools.cache
def _sha256(path: str, size: int, mtime_ns: int) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def file_sha256(path: os.PathLike[str] | str) -> str:
    """The sha256 of a file's bytes (hex), cached per path, size and modification time."""
    st = os.stat(path)
    return _sha256(os.fspath(Path(path).resolve()), st.st_size, st.st_mtime_ns)


def weights_entry(path: os.PathLike[str] | str) -> tuple[str, dict[str, str]]:
    """``(file name, {"sha256", "folder"})`` of one weights file; ``folder`` is "shipped" for the package's own."""
    path = Path(path)
    folder = "shipped" if path.resolve().parent == SHIPPED_WEIGHTS_DIR else os.fspath(path.parent)
    return path.name, {"sha256": file_sha256(path), "folder": folder}


def provenance(weights: Iterable[os.PathLike[str] | str] = ()) -> dict[str, Any]:
    """The provenance record of a result made with the weights files ``weights`` (see the module docstring)."""
    commit, dirty = git_state()
    return {
        "package": PACKAGE,
        "version": package_version(),
        "commit": commit,
        "dirty": dirty,
        "weights": dict(sorted(weights_entry(p) for p in weights)),
    }
