"""Where a sweep's cells run: :class:`SerialExecutor` (one after the other in this process) and
:class:`RayExecutor` (one Ray task with one CPU per cell); both report a cell attempt that did not return as a
:class:`Failure`. ``ray_available`` and ``check_ray_address`` (a ``--ray`` address checked before Ray is started)
are those of :mod:`uncertnav_env.cluster`."""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from uncertnav_env.cluster import RaySession, check_ray_address, ray_available
from uncertnav_env.sweep.spec import Cell
from uncertnav_env.sweep.worker import CellTask, Fault, run_cell

__all__ = ["Failure", "RayExecutor", "SerialExecutor", "check_ray_address", "ray_available"]


@dataclass
class Failure:
    """A cell attempt that did not return: why (an exception's type and message, or a dead worker)."""

    reason: str


class SerialExecutor:
    """Runs cells one after the other in this process (``submit`` queues, ``next_done`` runs the next)."""

    name = "serial"

    def __init__(self, results_only: bool = False) -> None:
        self._queue: deque[tuple[Cell, int, Fault]] = deque()
        self.results_only = results_only

    def submit(self, cell: Cell, attempt: int, fault: Fault = None) -> None:
        if fault == "kill":
            raise ValueError("a 'kill' fault needs a worker process (Ray): it would kill this process")
        self._queue.append((cell, attempt, fault))

    def pending(self) -> int:
        return len(self._queue)

    def next_done(self) -> tuple[Cell, int, dict | Failure]:
        cell, attempt, fault = self._queue.popleft()
        try:
            return (
                cell,
                attempt,
                run_cell(CellTask.of(cell), cell.weights.files, attempt, fault, self.results_only),
            )
        except Exception as exc:  # a failed cell is reported and retried, the sweep goes on
            return cell, attempt, Failure(f"{type(exc).__name__}: {exc}")

    def close(self) -> None:
        pass


class RayExecutor:
    """Runs each cell as one Ray task (one CPU, no Ray-side retries: the sweep retries a failed cell once
    itself and names it). ``address``: ``local`` starts a new local Ray (``num_cpus`` CPUs, default all),
    ``auto`` joins the running cluster (``ray start``; RAY_ADDRESS), otherwise ``HOST:PORT`` of a cluster's
    head or ``ray://HOST:PORT`` (Ray Client). An already initialised Ray (``ray.is_initialized()``) is used
    as it is and left running."""

    name = "ray"

    def __init__(self, address: str = "local", num_cpus: int | None = None, results_only: bool = False):
        self._session = RaySession(address, num_cpus, env_vars={"TQDM_DISABLE": "1"})
        self._ray = self._session.ray
        self.startup_s = self._session.startup_s
        self._task = self._ray.remote(num_cpus=1, max_retries=0)(_ray_cell)
        self._refs: dict[Any, tuple[Cell, int]] = {}
        self._submitted: dict[Any, float] = {}
        self._weights: dict[str, Any] = {}
        self.results_only = results_only

    @property
    def cpus(self) -> float:
        return float(self._session.cpus)

    def submit(self, cell: Cell, attempt: int, fault: Fault = None) -> None:
        label = cell.weights.label
        if label not in self._weights:  # once per weights folder, not once per cell
            self._weights[label] = self._ray.put(dict(cell.weights.files))
        ref = self._task.remote(CellTask.of(cell), self._weights[label], attempt, fault, self.results_only)
        self._refs[ref], self._submitted[ref] = (cell, attempt), time.time()

    def pending(self) -> int:
        return len(self._refs)

    def next_done(self) -> tuple[Cell, int, dict | Failure]:
        ray = self._ray
        (ref,), _ = ray.wait(list(self._refs), num_returns=1)
        cell, attempt = self._refs.pop(ref)
        submitted = self._submitted.pop(ref)
        try:
            result = ray.get(ref)
        except ray.exceptions.RayTaskError as exc:
            cause = exc.cause if getattr(exc, "cause", None) is not None else exc
            return (
                cell,
                attempt,
                Failure(f"{type(cause).__name__}: {str(cause).splitlines()[0] if str(cause) else ''}"),
            )
        except ray.exceptions.RayError as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            return cell, attempt, Failure(f"its worker died ({type(exc).__name__}: {first})")
        result["timing"] |= {"submitted": submitted, "received": time.time()}
        return cell, attempt, result

    def close(self) -> None:
        for ref in list(self._refs):
            self._ray.cancel(ref, force=True)
        self._refs.clear()
        self._session.close()


def _ray_cell(
    task: CellTask, weights_files: Mapping[str, bytes], attempt: int, fault: Fault, results_only: bool = False
) -> dict:
    return run_cell(task, weights_files, attempt, fault, results_only)
