"""Where a sweep's cells run: :class:`SerialExecutor` (one after the other in this process) and
:class:`RayExecutor` (one Ray task with one CPU per cell); both report a cell attempt that did not return as a
:class:`Failure`. :func:`check_ray_address` checks a ``--ray`` address before Ray is started."""

from __future__ import annotations

import socket
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from uncertnav_env.sweep.spec import Cell
from uncertnav_env.sweep.worker import CellTask, Fault, run_cell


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


def ray_available() -> bool:
    """Whether Ray is installed (``pip install -e ".[ray]"``)."""
    import importlib.util

    return importlib.util.find_spec("ray") is not None


def check_ray_address(address: str, timeout: float = 5.0) -> None:
    """``--ray`` must be ``auto``, ``local`` or ``[ray://]HOST:PORT``; a HOST:PORT must accept a TCP connection
    within ``timeout`` [s]. Raises ValueError naming ``--ray`` otherwise (so an unreachable cluster fails at
    once instead of after Ray's minute of reconnecting)."""
    if address in ("auto", "local"):
        return
    hostport = address.removeprefix("ray://")
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"--ray {address}: expected auto, local, HOST:PORT or ray://HOST:PORT")
    try:
        with socket.create_connection((host.strip("[]"), int(port)), timeout=timeout):
            pass
    except OSError as exc:
        raise ValueError(
            f"--ray {address}: cannot reach a Ray cluster there ({exc.strerror or exc})"
        ) from None


class RayExecutor:
    """Runs each cell as one Ray task (one CPU, no Ray-side retries: the sweep retries a failed cell once
    itself and names it). ``address``: ``local`` starts a new local Ray (``num_cpus`` CPUs, default all),
    ``auto`` joins the running cluster (``ray start``; RAY_ADDRESS), otherwise ``HOST:PORT`` of a cluster's
    head or ``ray://HOST:PORT`` (Ray Client). An already initialised Ray (``ray.is_initialized()``) is used
    as it is and left running."""

    name = "ray"

    def __init__(self, address: str = "local", num_cpus: int | None = None, results_only: bool = False):
        if not ray_available():
            raise ValueError(f'--ray {address}: Ray is not installed (pip install -e ".[ray]")')
        import ray

        self._ray = ray
        self.startup_s = 0.0
        self._owns = not ray.is_initialized()
        if self._owns:
            check_ray_address(address)
            t0 = time.perf_counter()
            kwargs: dict[str, Any] = {
                "runtime_env": {"env_vars": {"TQDM_DISABLE": "1"}},
                "log_to_driver": True,
            }
            if address == "local":
                kwargs |= {"num_cpus": num_cpus, "include_dashboard": False}
            elif num_cpus is not None:
                raise ValueError(f"--num-cpus applies to --ray local only, not to --ray {address}")
            try:
                ray.init(address=address, **kwargs)
            except ConnectionError as exc:
                raise ValueError(f"--ray {address}: {exc}") from None
            self.startup_s = time.perf_counter() - t0
        self._task = ray.remote(num_cpus=1, max_retries=0)(_ray_cell)
        self._refs: dict[Any, tuple[Cell, int]] = {}
        self._submitted: dict[Any, float] = {}
        self._weights: dict[str, Any] = {}
        self.results_only = results_only

    @property
    def cpus(self) -> float:
        return float(self._ray.cluster_resources().get("CPU", 0))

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
        if self._owns:
            self._ray.shutdown()


def _ray_cell(
    task: CellTask, weights_files: Mapping[str, bytes], attempt: int, fault: Fault, results_only: bool = False
) -> dict:
    return run_cell(task, weights_files, attempt, fault, results_only)
