"""Running one cell of a sweep in any process (this one or a Ray worker): :class:`CellTask`, what the worker is
sent; :func:`run_cell`, the benchmark run in a temporary folder, its result files returned in memory; and
:func:`outcome`, the rows less their timings, what serial and Ray runs agree on bit for bit (the estimators
run on one torch thread)."""

from __future__ import annotations

import dataclasses
import os
import signal
import socket
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from uncertnav_env.collision.config import BenchmarkConfig
from uncertnav_env.safe_io import parse_json
from uncertnav_env.sweep.spec import Cell

TIMING_KEYS = frozenset({"plan_ms_per_trip"})
"""Row fields that are measured times: the only fields that differ between two runs of the same cell."""
RESULT_FILES = ("results.json", "results.csv", "table.md")
"""What a cell returns with ``--results-only`` (about 10 kB instead of the figures and maps' megabytes)."""
Fault = str | None
"""A test hook: what cell attempt k does before running (``"raise"``: an exception, ``"kill"``: SIGKILL its own
process, as a crashed worker; None: nothing)."""


@dataclass(frozen=True)
class CellTask:
    """What a worker gets: the cell's name and hash, its configuration and its world's content (the weights
    files go separately: on Ray, put in the object store once per weights folder and shared by its cells)."""

    name: str
    hash: str
    config: BenchmarkConfig
    world_builtin: str | None
    world_text: str

    @classmethod
    def of(cls, cell: Cell) -> CellTask:
        return cls(
            cell.name,
            cell.hash,
            cell.config(world="", weights_dir=None),
            cell.world.builtin,
            cell.world.text,
        )


def run_cell(
    task: CellTask,
    weights_files: Mapping[str, bytes] | None = None,
    attempt: int = 1,
    fault: Fault = None,
    results_only: bool = False,
) -> dict:
    """Run one cell (in any process): its world and weights written to a temporary folder, the benchmark run
    there, every file of its result folder returned (``results_only``: just :data:`RESULT_FILES`, no figures
    and maps). Returns ``{"rows", "meta", "files", "timing"}``."""
    t0, started = time.perf_counter(), time.time()
    if fault == "raise":
        raise RuntimeError(f"injected fault in cell {task.name}, attempt {attempt}")
    if fault == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    from uncertnav_env.collision import run_benchmark  # the worker imports the pipeline once

    with tempfile.TemporaryDirectory(prefix="uncertnav-cell-") as tmp:
        root = Path(tmp)
        world = task.world_builtin
        if world is None:
            world = str(root / "world.yaml")
            Path(world).write_text(task.world_text, encoding="utf-8")
        weights_dir = None
        if weights_files:
            weights_dir = str(root / "weights")
            os.mkdir(weights_dir)
            for name, data in weights_files.items():
                (root / "weights" / name).write_bytes(data)
        config = dataclasses.replace(task.config, world=world, weights_dir=weights_dir)
        rows, _ = run_benchmark(config, root / "out")
        out = root / "out"
        files = {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    if results_only:
        files = {k: v for k, v in files.items() if k in RESULT_FILES}
    meta = parse_json(files["results.json"].decode("utf-8"), f"cell {task.name}: results.json")["meta"]
    ended = time.time()
    timing = {
        "cell_s": time.perf_counter() - t0,
        "started": started,
        "ended": ended,
        "pid": os.getpid(),
        "host": socket.gethostname(),
        "attempt": attempt,
    }
    return {"rows": rows, "meta": meta, "files": files, "timing": timing}


def outcome(rows: Sequence[dict]) -> list[dict]:
    """The rows without their timing fields (:data:`TIMING_KEYS`): what serial and Ray runs must agree on."""
    return [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in rows]
