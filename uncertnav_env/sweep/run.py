"""Running a sweep (:func:`run_sweep`): the driver reads every input once and sends each cell its world text
and weights bytes, so a worker needs the package but no shared files. Each cell runs in a temporary folder and
returns its result folder's files in its return value; the driver writes them under ``OUT/cells/`` with the
cell's JSON, its record. A failed cell (an exception, or its worker killed) is reported by name and run once
more; if it fails again it is listed as failed and the other cells' results are kept.

A rerun skips every cell whose record ``OUT/cells/<name>-<hash>.json`` exists with its hash
(:func:`~uncertnav_env.sweep.spec.cell_hash`). Results are bit for bit the same serially and on Ray; only the
timings differ (:data:`~uncertnav_env.sweep.worker.TIMING_KEYS`). The pooled table is written as
``OUT/table.md``, the summary as ``OUT/sweep.json``."""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from uncertnav_env.atomic import atomic_write_bytes, atomic_write_text
from uncertnav_env.outpaths import OutputLock, check_entries, check_folder
from uncertnav_env.safe_io import read_json_file
from uncertnav_env.sweep.executors import Failure, RayExecutor, SerialExecutor
from uncertnav_env.sweep.pool import format_pooled, pool_cells
from uncertnav_env.sweep.spec import Cell, Sweep, check_unique
from uncertnav_env.sweep.worker import Fault

SWEEP_ENTRIES = frozenset({"cells", "worlds", "sweep.json", "table.md"})
"""What a sweep's result folder holds; a folder with anything else is refused."""
SWEEP_FILES = "sweep results"
"""How a sweep's result folder is named in the error that refuses one holding anything else."""


@dataclass
class SweepResult:
    """What :func:`run_sweep` did: every cell's result (from this run or a previous one), the cells that
    failed twice with their reasons, the names of the skipped cells, the pooled rows and the files written."""

    cells: dict[str, dict]
    failed: dict[str, str]
    skipped: list[str]
    retried: dict[str, str]
    pooled: list[dict]
    wall_s: float
    paths: dict[str, Path]
    executor: str
    startup_s: float = 0.0


def _print(line: str) -> None:
    print(line, flush=True)


def run_sweep(
    sweep: Sweep,
    out: Path,
    executor: SerialExecutor | RayExecutor | None = None,
    *,
    faults: Mapping[str, Sequence[Fault]] | None = None,
    log: Callable[[str], None] = _print,
) -> SweepResult:
    """Run every cell of ``sweep`` not finished in ``out`` before, on ``executor`` (default serial), retrying
    a failed cell once; write each cell's files and JSON under ``out/cells/`` as it finishes, then
    ``out/sweep.json`` and ``out/table.md``. ``faults`` (a test hook) maps a cell name to what its attempts
    do (:data:`~uncertnav_env.sweep.worker.Fault`). ``out`` is locked against a second sweep for the whole run (``.<name>.lock`` beside it,
    :class:`~uncertnav_env.outpaths.OutputLock`), and a folder holding anything but a sweep's results
    (:data:`SWEEP_ENTRIES`) is refused."""
    check_folder(out, SWEEP_ENTRIES, SWEEP_FILES, default=True)
    with OutputLock(out, "uncertnav-sweep"):
        return run_locked(sweep, out, executor, faults, log)


def run_locked(
    sweep: Sweep,
    out: Path,
    executor: SerialExecutor | RayExecutor | None = None,
    faults: Mapping[str, Sequence[Fault]] | None = None,
    log: Callable[[str], None] = _print,
) -> SweepResult:
    """:func:`run_sweep` with ``out`` locked by the caller (``uncertnav-sweep`` locks it before
    :func:`~uncertnav_env.sweep.spec.load_sweep` writes the generated worlds into it)."""
    t0 = time.perf_counter()
    executor = executor or SerialExecutor()
    faults = faults or {}
    cells = sweep.cells()
    names = [c.name for c in cells]
    check_unique(sweep.source, "<cells>", names, "cell names")
    out.mkdir(exist_ok=True)
    check_entries(out, SWEEP_ENTRIES, SWEEP_FILES)  # again, now that no other sweep writes it
    results: dict[str, dict] = {}
    skipped = []
    for cell in cells:
        done = _finished(out, cell)
        if done is not None:
            results[cell.name] = done
            skipped.append(cell.name)
    todo = [c for c in cells if c.name not in results]
    log(
        f"sweep: {len(cells)} cells, {len(skipped)} finished before (skipped), {len(todo)} to run ({executor.name})"
    )
    failed, retried = _run_cells(executor, todo, out, results, faults, log, len(skipped))
    ordered = {c.name: results[c.name] for c in cells if c.name in results}
    pooled = pool_cells(sweep, [(c, ordered[c.name]) for c in cells if c.name in ordered])
    wall = time.perf_counter() - t0
    summary = {
        "format": "uncertnav-sweep-results",
        "sweep": sweep.source,
        "executor": executor.name,
        "wall_time_s": wall,
        "ray_startup_s": getattr(executor, "startup_s", 0.0),
        "cells": [
            {
                "name": c.name,
                "hash": c.hash,
                **c.describe(),
                "status": "done" if c.name in ordered else "failed",
                "file": f"cells/{c.stem}.json",
            }
            for c in cells
        ],  # fmt: skip
        "skipped": skipped,
        "retried": retried,
        "failed": failed,
        "pooled": pooled,
    }
    paths = {"json": out / "sweep.json", "table": out / "table.md"}
    atomic_write_text(paths["json"], json.dumps(summary, indent=2) + "\n")
    atomic_write_text(paths["table"], format_pooled(pooled, failed))
    return SweepResult(
        ordered,
        failed,
        skipped,
        retried,
        pooled,
        wall,
        paths,
        executor.name,
        getattr(executor, "startup_s", 0.0),
    )


def _run_cells(executor, todo: list, out: Path, results: dict, faults, log, skipped: int):
    """Submit ``todo`` to ``executor`` and save each result into ``results`` as it finishes, retrying a failed
    cell once; returns ``(failed, retried)``: cell name -> reason."""
    failed, retried = {}, {}
    try:
        for cell in todo:
            executor.submit(cell, 1, _fault(faults, cell.name, 1))
        while executor.pending():
            cell, attempt, res = executor.next_done()
            if isinstance(res, Failure):
                if attempt == 1:
                    log(f"sweep: cell {cell.name} failed: {res.reason}; retrying once")
                    retried[cell.name] = res.reason
                    executor.submit(cell, 2, _fault(faults, cell.name, 2))
                else:
                    log(f"sweep: cell {cell.name} failed again: {res.reason}; giving up on it")
                    failed[cell.name] = res.reason
                continue
            results[cell.name] = _save_cell(out, cell, res)
            log(
                f"sweep: [{len(results) - skipped}/{len(todo)}] {cell.name} done in {res['timing']['cell_s']:.1f} s"
            )
    finally:
        executor.close()
    return failed, retried


def _fault(faults: Mapping[str, Sequence[Fault]], name: str, attempt: int) -> Fault:
    plan = faults.get(name, ())
    return plan[attempt - 1] if attempt <= len(plan) else None


def _finished(out: Path, cell: Cell) -> dict | None:
    """The saved result of ``cell`` if a previous run finished it (its JSON exists with its hash)."""
    path = out / "cells" / f"{cell.stem}.json"
    try:
        data = read_json_file(path)
    except ValueError:  # missing, unreadable or corrupt: run the cell again
        return None
    return data if isinstance(data, dict) and data.get("hash") == cell.hash else None


def _save_cell(out: Path, cell: Cell, res: dict) -> dict:
    """Write the cell's result folder (``cells/<stem>/``, replaced whole) and then its JSON, the mark that it
    is finished."""
    cells = out / "cells"
    folder, staging = cells / cell.stem, cells / f".{cell.stem}.staging"
    shutil.rmtree(staging, ignore_errors=True)
    for rel, data in res["files"].items():
        (staging / rel).parent.mkdir(parents=True, exist_ok=True)
        (staging / rel).write_bytes(data)
    shutil.rmtree(folder, ignore_errors=True)
    os.replace(staging, folder)
    record = {
        "format": "uncertnav-sweep-cell",
        "name": cell.name,
        "hash": cell.hash,
        **cell.describe(),
        "folder": str(folder.relative_to(out)),
        "rows": res["rows"],
        "timing": res["timing"],
        "meta": res["meta"],
    }
    atomic_write_bytes(cells / f"{cell.stem}.json", (json.dumps(record, indent=2) + "\n").encode())
    return record
