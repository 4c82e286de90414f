"""Index of the committed results that record no provenance of their own: ``benchmarks/results/provenance.json``.

Newer results name the commit and the weights that made them (:mod:`uncertnav_env.provenance`: ``meta.provenance``
in the benchmark's ``results.json``, ``provenance`` in a training run's ``train.json``, ``setup.provenance`` in an
evaluation; a file in a folder whose ``results.json`` or ``train.json`` carries it is covered by it), and archived
ones have ``archive/<commit>/weights.json``. Every other file under ``benchmarks/results/`` that git tracks (or
would track: untracked files that are not ignored, hidden ones left out) belongs to one entry of the index:

* ``path``: the result. A folder holding a ``results.json`` or ``train.json`` is one result with everything in it
  (the topmost such folder); a loose JSON file is one, with the figures and tables beside it that it names or
  that share its stem and its last commit; any other file is one of its own. A result that is the whole of its
  folder is named by the folder. ``files``: every file of it (paths from the repository root).
* ``commit``: the last commit that changed any of its files (``git log -1``; the code that made the result may be
  older, as its notes say), or ``"uncommitted"`` where one of them has changes git has not committed; ``date``:
  that commit's date (ISO 8601; null when uncommitted).
* ``weights_shipped_at_commit``: the sha256 of every weights file in ``uncertnav_env/models/weights/`` at that
  commit (the working tree's when uncommitted). Which of them the result read, if any, it does not record.
* ``estimators_used``, where the result's own files name the estimators it used (an ``env_kwargs``' ``uncertainty``,
  none when absent; the benchmark's ``methods[].estimator``; an ``estimators`` list; an ``uncertainty`` or
  ``channels`` field; Table I's ``models``): those names, ``estimators_from`` the fields that named them, and
  ``weights_used`` the weights file of each learned one: ``{"sha256", "folder"}`` as in a provenance record, the
  sha256 of the file shipped at that commit when the files say the shipped weights were read (``env_kwargs``
  without ``weights``, ``weights_dir`` null), else ``sha256`` null and ``folder`` the folder they name, or
  ``"not recorded"``.

The output is sorted and carries no time stamp: rerunning it on the same checkout writes the same bytes.

    python benchmarks/result_provenance.py [--out benchmarks/results/provenance.json]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
from collections.abc import Callable, Collection, Iterable
from pathlib import Path, PurePosixPath
from typing import Any

from _out import locked_out

import uncertnav_env
from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.models.registry import ESTIMATORS, SHIPPED_WEIGHTS_DIR
from uncertnav_env.provenance import file_sha256
from uncertnav_env.safe_io import read_json_file, read_text

ROOT = Path(__file__).resolve().parent.parent
RESULTS = "benchmarks/results"
INDEX = f"{RESULTS}/provenance.json"
ARCHIVE = f"{RESULTS}/archive"
ARCHIVE_WEIGHTS = "weights.json"
"""``archive/<commit>/weights.json``: the weights an archived result used."""
RUN_RECORDS = ("results.json", "train.json")
"""A folder holding one of these is one result."""
PROVENANCE_AT = (("meta", "provenance"), ("provenance",), ("setup", "provenance"))
"""Where a result file carries its own provenance record."""
WEIGHTS = SHIPPED_WEIGHTS_DIR.relative_to(Path(uncertnav_env.__file__).resolve().parent.parent).as_posix()
"""The shipped weights folder, from the repository root."""
UNCOMMITTED = "uncommitted"
SHIPPED, NOT_RECORDED = "shipped", "not recorded"
NAMED = (*ESTIMATORS, "oracle")
"""The names an estimator field may hold: every estimator, and the env's oracle (the true distance, no weights)."""
ABOUT = (
    "Provenance of the results under benchmarks/results/ that record none of their own (the older ones, made "
    "before results recorded it). path: the result; files: its files; commit: the last commit that changed any "
    "of them ('uncommitted': one has changes git has not committed; the code that made the result may be older, "
    "as its notes say), date: that commit's date; weights_shipped_at_commit: the sha256 of every weights file "
    "shipped at that commit, not necessarily the ones the result used, which it does not record; "
    "estimators_used: the estimators its own files name (estimators_from: the fields; [] where they say none), "
    "weights_used: the weights file of each, with its sha256 as shipped at that commit where the files say the "
    "shipped weights were read, else null and the folder they name or 'not recorded'. Newer results carry their "
    "provenance inside (meta.provenance, provenance, setup.provenance); archived ones have "
    "archive/<commit>/weights.json. Refresh: python benchmarks/result_provenance.py"
)


def _git(root: Path, *args: str) -> bytes:
    """The stdout of ``git args`` in ``root``; an :class:`OSError` naming the command where git fails."""
    try:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, timeout=120, check=False)
    except (OSError, subprocess.SubprocessError) as exc:
        raise OSError(f"git {args[0]} in {root}: {exc}") from None
    if done.returncode:
        raise OSError(f"git {' '.join(args[:2])} in {root}: {done.stderr.decode(errors='replace').strip()}")
    return done.stdout


def is_checkout(root: Path = ROOT) -> bool:
    """Whether ``root`` is the top of a git checkout."""
    try:
        top = _git(root, "rev-parse", "--show-toplevel").decode().strip()
    except OSError:
        return False
    return Path(top).resolve() == root.resolve()


def result_files(root: Path = ROOT) -> list[str]:
    """The files under ``benchmarks/results/`` that git tracks or would track (untracked and not ignored) and
    that exist, hidden ones (locks, temporary files) left out: sorted paths from ``root``."""
    listed = _git(root, "ls-files", "-z", "--cached", "--others", "--exclude-standard", "--", RESULTS)
    names = {n for n in listed.decode().split("\0") if n}
    return sorted(
        n for n in names if not any(p.startswith(".") for p in n.split("/")) and (root / n).is_file()
    )


def _parents(path: str) -> list[str]:
    """The folders of ``path`` below ``benchmarks/results``, topmost first."""
    parents = [p.as_posix() for p in PurePosixPath(path).parents]
    return [p for p in reversed(parents) if p.startswith(f"{RESULTS}/")]


def carries_provenance(root: Path, path: str) -> bool:
    """Whether ``path`` is a JSON file with a provenance record of its own (:data:`PROVENANCE_AT`)."""
    if not path.endswith(".json") or not (root / path).is_file():
        return False
    doc = read_json_file(root / path)
    for keys in PROVENANCE_AT:
        node = doc
        for key in keys:
            node = node.get(key) if isinstance(node, dict) else None
        if node is not None:
            return True
    return False


def own_provenance(root: Path, files: Iterable[str]) -> set[str]:
    """The ``files`` that carry their own provenance, or lie (at any depth) in a folder whose ``results.json``
    or ``train.json`` carries it."""
    folders: dict[str, bool] = {}

    def folder_carries(folder: str) -> bool:
        if folder not in folders:
            folders[folder] = any(carries_provenance(root, f"{folder}/{r}") for r in RUN_RECORDS)
        return folders[folder]

    return {f for f in files if carries_provenance(root, f) or any(map(folder_carries, _parents(f)))}


def archive_problem(path: str, files: set[str]) -> str | None:
    """Why the archived file ``path`` is not covered by its ``archive/<commit>/weights.json`` (None: it is; the
    archive's own ``README.md`` needs none)."""
    parts = PurePosixPath(path).relative_to(ARCHIVE).parts
    if len(parts) == 1:
        return None if parts[0] == "README.md" else f"{path}: lies in {ARCHIVE}/ outside a commit folder"
    weights = f"{ARCHIVE}/{parts[0]}/{ARCHIVE_WEIGHTS}"
    return None if weights in files else f"{path}: archived, but {weights} does not exist"


def result_units(
    root: Path, files: list[str], listed: Collection[str], commit_of: Callable[[list[str]], str]
) -> dict[str, list[str]]:
    """The results ``files`` (without provenance) make up: ``{path: its files}`` (see the module docstring);
    ``listed``: every result file, ``commit_of(paths)``: the last commit of some files."""
    run_folders = {f.rsplit("/", 1)[0] for f in files if PurePosixPath(f).name in RUN_RECORDS}
    units: dict[str, list[str]] = {}
    loose: dict[str, list[str]] = {}
    for f in files:
        top = next((p for p in _parents(f) if p in run_folders), None)
        if top is not None:
            units.setdefault(top, []).append(f)
        else:
            loose.setdefault(f.rsplit("/", 1)[0], []).append(f)
    for folder, names in loose.items():
        commit = {f: commit_of([f]) for f in names}
        jsons = [f for f in names if f.endswith(".json")]
        texts = {j: read_text(root / j) for j in jsons}
        groups: dict[str, list[str]] = {j: [j] for j in jsons}
        for f in names:
            if f in groups:
                continue
            name, stem = PurePosixPath(f).name, PurePosixPath(f).stem
            owner = next(
                (
                    j
                    for j in jsons
                    if commit[j] == commit[f] and (name in texts[j] or PurePosixPath(j).stem == stem)
                ),
                None,
            )
            groups.setdefault(owner or f, []).append(f)
        for main, members in groups.items():
            whole = folder != RESULTS and len(members) == sum(f.startswith(f"{folder}/") for f in listed)
            units[folder if whole else main] = sorted(members)
    return dict(sorted(units.items()))


def named_estimators(doc: Any) -> tuple[dict[str, set[str]], set[str]]:
    """The estimators the JSON document ``doc`` names, each with the weights folders named for it
    (:data:`SHIPPED`, a folder, or :data:`NOT_RECORDED`), and the kinds of field that named them
    (``env_kwargs.uncertainty``, ``methods[].estimator``, ...; see the module docstring). An ``env_kwargs``
    without ``uncertainty`` counts as a field naming no estimator: the env then has none."""
    found: dict[str, set[str]] = {}
    fields: set[str] = set()

    def add(name: Any, folder: Any, field: str) -> None:
        if name in NAMED:
            found.setdefault(name, set()).add(folder if folder is not None else SHIPPED)
            fields.add(field)

    def walk(node: Any) -> None:
        if isinstance(node, list):
            for item in node:
                walk(item)
            return
        if not isinstance(node, dict):
            return
        benchmark = isinstance(node.get("methods"), list) and "weights_dir" in node  # the benchmark's config
        for key, value in node.items():
            if key == "methods" and benchmark:
                for method in value:
                    if isinstance(method, dict):
                        add(method.get("estimator"), node["weights_dir"], "methods[].estimator")
            elif key == "env_kwargs" and isinstance(value, dict):
                fields.add("env_kwargs.uncertainty")
                add(value.get("uncertainty"), value.get("weights"), "env_kwargs.uncertainty")
            elif key == "estimators" and isinstance(value, list):
                for name in value:
                    add(name, NOT_RECORDED, key)
            elif key in ("uncertainty", "channels") and isinstance(value, str):
                add(value, NOT_RECORDED, key)
            elif key == "models" and isinstance(value, dict) and value and set(value) <= set(NAMED):
                for name in value:
                    add(name, NOT_RECORDED, key)
            else:
                walk(value)

    walk(doc)
    return found, fields


class _History:
    """The git facts of one checkout: the last commit of some files, and the weights shipped at a commit."""

    def __init__(self, root: Path):
        self.root = root
        status = _git(root, "status", "--porcelain", "-z", "--untracked-files=all", "--", RESULTS)
        records = status.decode().split("\0")
        self.changed: set[str] = set()
        i = 0
        while i < len(records):
            record = records[i]
            if record:
                self.changed.add(record[3:])
                if record[0] in "RC":  # a rename or copy: its source follows
                    i += 1
                    self.changed.add(records[i])
            i += 1
        self._weights: dict[str, dict[str, str]] = {}
        self._blobs: dict[str, str] = {}

    def commit_of(self, paths: list[str]) -> str:
        """The last commit that changed any of ``paths``, or :data:`UNCOMMITTED`."""
        return self.dated(paths)[0]

    def dated(self, paths: list[str]) -> tuple[str, str | None]:
        """``(commit, date)`` of :meth:`commit_of` (date None when uncommitted)."""
        if self.changed.intersection(paths):
            return UNCOMMITTED, None
        commit, _, date = (
            _git(self.root, "log", "-1", "--format=%H %cI", "--", *paths).decode().strip().partition(" ")
        )
        return (commit, date) if commit else (UNCOMMITTED, None)

    def shipped_weights(self, commit: str) -> dict[str, str]:
        """``{file name: sha256}`` of the ``.pt`` files in the shipped weights folder at ``commit`` (the working
        tree's for :data:`UNCOMMITTED`)."""
        if commit not in self._weights:
            if commit == UNCOMMITTED:
                folder = self.root / WEIGHTS
                found = {p.name: file_sha256(p) for p in sorted(folder.iterdir()) if p.suffix == ".pt"}
            else:
                found = {}
                for record in (
                    _git(self.root, "ls-tree", "-z", commit, "--", f"{WEIGHTS}/").decode().split("\0")
                ):
                    meta, _, path = record.partition("\t")
                    if path.endswith(".pt") and meta.split()[1] == "blob":
                        found[PurePosixPath(path).name] = self._blob_sha256(meta.split()[2])
            self._weights[commit] = dict(sorted(found.items()))
        return self._weights[commit]

    def _blob_sha256(self, blob: str) -> str:
        if blob not in self._blobs:
            self._blobs[blob] = hashlib.sha256(_git(self.root, "cat-file", "blob", blob)).hexdigest()
        return self._blobs[blob]


def _entry(root: Path, path: str, files: list[str], history: _History) -> dict[str, Any]:
    commit, date = history.dated(files)
    shipped = history.shipped_weights(commit)
    entry: dict[str, Any] = {"path": path, "files": files, "commit": commit, "date": date}
    entry["weights_shipped_at_commit"] = shipped
    found: dict[str, set[str]] = {}
    fields: set[str] = set()
    for f in files:
        if f.endswith(".json"):
            names, named_by = named_estimators(read_json_file(root / f))
            for name, folders in names.items():
                found.setdefault(name, set()).update(folders)
            fields |= named_by
    if fields:
        entry["estimators_used"] = sorted(found)
        entry["estimators_from"] = sorted(fields)
        entry["weights_used"] = {
            f"{name}.pt": _weights_used(f"{name}.pt", found[name], shipped)
            for name in sorted(found)
            if name in ESTIMATORS
        }
    return entry


def _weights_used(file: str, folders: set[str], shipped: dict[str, str]) -> dict[str, str | None]:
    known = folders - {NOT_RECORDED} or folders
    if known == {SHIPPED}:
        return {"sha256": shipped.get(file), "folder": SHIPPED}
    return {"sha256": None, "folder": "; ".join(sorted(known))}


def build_index(root: Path = ROOT) -> dict[str, Any]:
    """The index of the results in ``root``'s ``benchmarks/results/`` without provenance of their own."""
    files = result_files(root)
    own = own_provenance(root, (f for f in files if not f.startswith(f"{ARCHIVE}/")))
    rest = [f for f in files if f != INDEX and not f.startswith(f"{ARCHIVE}/") and f not in own]
    history = _History(root)
    units = result_units(root, rest, files, history.commit_of)
    return {
        "about": ABOUT,
        "results": [_entry(root, path, members, history) for path, members in units.items()],
    }


def coverage_problems(root: Path = ROOT) -> list[str]:
    """What breaks the rule that every result file says what made it: a file under ``benchmarks/results/`` that
    carries no provenance, is not archived with a ``weights.json`` and is not in the index; an index entry whose
    path or files do not exist, or that lists a file carrying its own provenance (the index is stale)."""
    files = result_files(root)
    listed = set(files)
    own = own_provenance(root, (f for f in files if not f.startswith(f"{ARCHIVE}/")))
    index = read_json_file(root / INDEX) if INDEX in listed else {"results": []}
    if not isinstance(index, dict) or not isinstance(index.get("results"), list):
        return [
            f"{INDEX}: not an index (no results list): rewrite it with python benchmarks/result_provenance.py"
        ]
    indexed: set[str] = set()
    problems = []
    for entry in index["results"]:
        for path in (entry["path"], *entry["files"]):
            if not (root / path).exists():
                problems.append(f"{path}: named by {INDEX}, does not exist")
        problems += [
            f"{f}: has provenance of its own or its folder's, yet {INDEX} indexes it"
            for f in entry["files"]
            if f in own
        ]
        indexed.update(entry["files"])
    for f in files:
        if f.startswith(f"{ARCHIVE}/"):
            problems += [p for p in [archive_problem(f, listed)] if p]
        elif f not in own and f not in indexed and f != INDEX:
            problems.append(f"{f}: records no provenance and {INDEX} does not index it")
    return problems


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="result_provenance.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=ROOT / INDEX, help="the index to write (default: %(default)s)")
    args = p.parse_args(argv)
    with locked_out(p, args.out):
        try:
            if not is_checkout(ROOT):
                raise OSError(f"{ROOT} is not the top of a git checkout: the index names commits")
            index = build_index(ROOT)
        except (OSError, ValueError) as exc:
            p.exit(2, f"{p.prog}: error: {exc}\n")
        atomic_write_text(args.out, json.dumps(index, indent=1) + "\n")
    with_estimators = sum("estimators_used" in e for e in index["results"])
    print(f"{args.out}: {len(index['results'])} results, {with_estimators} naming their estimators")


if __name__ == "__main__":
    main()
