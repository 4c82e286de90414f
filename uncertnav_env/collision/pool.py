"""Worker processes for the benchmark's independent work (the map of each method, the plans on each map, the
scoring of the plans, the figures).

A task is a module-level function and picklable arguments; its result comes back with the key it was submitted
under, and the caller merges results by key in a fixed order, so a run writes the same numbers with any number
of workers. ``jobs=1`` runs each task in this process when it is submitted: the serial path, no processes.

Workers are spawned (a fresh interpreter each: no forked torch or numba thread pools), with one thread each for
torch and numba (:data:`WORKER_ENVIRONMENT`), malloc keeping freed memory (:func:`keep_freed_memory`) and
SIGINT ignored, so a
Ctrl-C (which a terminal sends to every process of the group) stops only the main process, which then stops
the workers. A task's exception is raised again in the main process with its type and message (the worker's
traceback added as a note); a worker that dies raises :class:`WorkerError` naming the task it was running.
"""

from __future__ import annotations

import ctypes
import importlib
import multiprocessing as mp
import os
import pickle
import signal
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Hashable
from contextlib import contextmanager
from multiprocessing.connection import Connection, wait
from typing import Any

from uncertnav_env.threads import AUTO, check_threads, usable_cores

WORKER_ENVIRONMENT = {
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
"""The environment of every worker: one thread each, as many workers as cores (a variable the user set is
kept)."""
_MALLOC_MMAP_THRESHOLD, _MALLOC_TRIM_THRESHOLD = -3, -1
"""glibc's ``mallopt`` parameters ``M_MMAP_THRESHOLD`` and ``M_TRIM_THRESHOLD``."""
_STOP_S = 5.0
"""Seconds a worker gets to exit after its pipe closes before it is terminated."""


class WorkerError(RuntimeError):
    """A worker process died (or sent a result that cannot be read) while running a task."""


def keep_freed_memory() -> None:
    """Make glibc's malloc serve blocks up to 32 MiB from its heap and keep up to 256 MiB of freed memory for
    reuse, instead of mapping fresh pages for every big block and returning them when it is freed: MC Dropout's
    chunks of passes allocate 16 MiB arrays by the hundred, and without this a third of their time went to page
    faults. Process-wide, numbers unchanged; nothing where the C library has no ``mallopt``."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return
    mallopt(_MALLOC_MMAP_THRESHOLD, 32 * 2**20)  # glibc's largest on 64-bit machines
    mallopt(_MALLOC_TRIM_THRESHOLD, 256 * 2**20)


def parse_jobs(value: object) -> int:
    """The worker count of a ``jobs`` setting: an integer >= 1 (or its digits, as typed), or ``"auto"``: one per
    usable core (:func:`~uncertnav_env.threads.usable_cores`); a ``ValueError`` naming the value otherwise."""
    if isinstance(value, str) and value.isascii() and value.isdigit():
        value = int(value)
    jobs = check_threads(value, "jobs")
    return usable_cores() if jobs == AUTO else jobs


class TaskPool:
    """``jobs`` worker processes running submitted tasks in submission order as workers come free.

    Use as a context manager (leaving it stops the workers, at once after an error or Ctrl-C). :meth:`submit`
    queues ``fn(*args)`` under ``key``; :meth:`next_result` blocks for the next finished task and returns
    ``(key, result)`` (in finishing order: merge by key). ``seconds[key]`` and ``cpu_seconds[key]`` are the wall
    and CPU time [s] the task took where it ran. With ``jobs=1`` :meth:`submit` runs the task at once in this
    process. ``preload``: modules every worker imports when it starts (before its first task). ``on_start``:
    called with a task's key as the task starts here or is handed to a worker (a progress display).
    """

    def __init__(self, jobs: int | str, preload: tuple[str, ...] = ()):
        self.jobs = parse_jobs(jobs)
        self.preload = tuple(preload)
        self.seconds: dict[Hashable, float] = {}
        self.cpu_seconds: dict[Hashable, float] = {}
        self._queue: deque[tuple[Hashable, Callable, tuple]] = deque()
        self._finished: deque[tuple[Hashable, Any]] = deque()
        self._workers: list[tuple[mp.process.BaseProcess, Connection]] = []
        self._running: dict[int, Hashable] = {}  # worker index -> key of its task
        self.on_start: Callable[[Hashable], None] = lambda _: None

    def __enter__(self) -> TaskPool:
        if self.jobs > 1:
            ctx = mp.get_context("spawn")
            try:
                with _worker_environment(), _sigint_ignored():  # both inherited by the workers
                    for k in range(self.jobs):
                        here, there = ctx.Pipe()
                        process = ctx.Process(target=_work, args=(there, self.preload), daemon=True,
                                              name=f"uncertnav-benchmark-{k}")  # fmt: skip
                        process.start()
                        there.close()
                        self._workers.append((process, here))
            except BaseException:
                self._stop(wait_s=0.0)
                raise
        return self

    def __exit__(self, exc_type, *_) -> None:
        self._stop(wait_s=0.0 if exc_type is not None else _STOP_S)

    @property
    def pending(self) -> int:
        """Tasks submitted whose result :meth:`next_result` has not returned yet."""
        return len(self._queue) + len(self._running) + len(self._finished)

    def submit(self, key: Hashable, fn: Callable, *args) -> None:
        """Queue ``fn(*args)`` under ``key`` (run it now with ``jobs=1``; its exception propagates)."""
        if not self._workers:
            self.on_start(key)
            t0, c0 = time.perf_counter(), time.process_time()
            result = fn(*args)
            self.seconds[key], self.cpu_seconds[key] = time.perf_counter() - t0, time.process_time() - c0
            self._finished.append((key, result))
            return
        self._queue.append((key, fn, args))
        self._dispatch()

    def next_result(self, timeout: float | None = None) -> tuple[Hashable, Any] | None:
        """The key and result of the next task to finish, waiting at most ``timeout`` seconds for one (None:
        as long as it takes; returns None when none finished in time); a task's exception is raised here."""
        if self._finished:
            return self._finished.popleft()
        if not self._running:
            raise RuntimeError("TaskPool.next_result: no task pending")
        by_conn = {self._workers[k][1]: k for k in self._running}
        by_sentinel = {self._workers[k][0].sentinel: k for k in self._running}
        ready = wait([*by_conn, *by_sentinel], timeout)
        if not ready:
            return None
        for obj in ready:  # a reply first: a worker may send its last reply and then die
            if obj in by_conn:
                return self._receive(by_conn[obj])
        raise self._died(by_sentinel[ready[0]])

    def _died(self, k: int, why: str = "") -> WorkerError:
        process = self._workers[k][0]
        process.join(1.0)
        state = "is still running" if process.is_alive() else f"died with exit code {process.exitcode}"
        return WorkerError(f"benchmark worker {k} (pid {process.pid}) {state} while running "
                           f"{_describe(self._running[k])}{why}")  # fmt: skip

    def _receive(self, k: int) -> tuple[Hashable, Any]:
        try:
            ok, payload, seconds, cpu_seconds = self._workers[k][1].recv()
        except (EOFError, OSError):
            raise self._died(k) from None
        except Exception as exc:  # noqa: BLE001 -- a reply that cannot be unpickled here
            raise self._died(k, f": its reply cannot be read ({type(exc).__name__}: {exc})") from None
        key = self._running.pop(k)
        self.seconds[key], self.cpu_seconds[key] = seconds, cpu_seconds
        self._dispatch()
        if not ok:
            exc, trace = payload
            exc.add_note(f"(in benchmark worker {k}, running {_describe(key)})\n{trace}")
            raise exc
        return key, payload

    def _dispatch(self) -> None:
        for k in range(len(self._workers)):
            if not self._queue:
                return
            if k not in self._running:
                key, fn, args = self._queue.popleft()
                self._running[k] = key
                self.on_start(key)
                try:
                    self._workers[k][1].send((fn, args))
                except OSError:  # the worker is gone: next_result reports it
                    pass

    def _stop(self, wait_s: float) -> None:
        for _, conn in self._workers:
            conn.close()  # the worker's recv() ends: it exits
        deadline = time.monotonic() + wait_s
        for process, _ in self._workers:
            process.join(max(0.0, deadline - time.monotonic()))
            if process.is_alive():
                process.terminate()
                process.join(_STOP_S)
            if process.is_alive():
                process.kill()
                process.join()
        self._workers, self._running = [], {}
        self._queue.clear()


def _describe(key: Hashable) -> str:
    return " ".join(map(str, key)) if isinstance(key, tuple) else str(key)


def _work(conn: Connection, preload: tuple[str, ...]) -> None:
    """A worker: import ``preload``, then run each ``(fn, args)`` received and send back ``(ok, result or
    (exception, traceback), wall seconds, CPU seconds)``; return when the pipe closes."""
    keep_freed_memory()
    for name in preload:
        importlib.import_module(name)
    while True:
        try:
            fn, args = conn.recv()
        except (EOFError, OSError):
            return
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            reply = (True, fn(*args))
        except Exception as exc:  # noqa: BLE001 -- every failure goes back to the main process
            reply = (False, (_portable(exc), traceback.format_exc()))
        seconds = (time.perf_counter() - t0, time.process_time() - c0)
        try:
            conn.send((*reply, *seconds))
        except Exception as exc:  # noqa: BLE001 -- the result itself cannot be pickled
            failed = WorkerError(f"cannot send the result back: {exc}")
            conn.send((False, (failed, traceback.format_exc()), *seconds))


def _portable(exc: Exception) -> Exception:
    """``exc`` if it survives pickling, else the nearest of ValueError / OSError / WorkerError with its message
    (a ValueError stays one: the command reports it as bad input, as the serial run does)."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:  # noqa: BLE001 -- custom constructors, unpicklable attributes
        base = next((t for t in (ValueError, OSError) if isinstance(exc, t)), WorkerError)
        return base(f"{exc}")


@contextmanager
def _worker_environment():
    """:data:`WORKER_ENVIRONMENT` meanwhile, for the processes started meanwhile (the user's own values kept)."""
    old = {name: os.environ.get(name) for name in WORKER_ENVIRONMENT}
    os.environ.update({k: v for k, v in WORKER_ENVIRONMENT.items() if old[k] is None})
    try:
        yield
    finally:
        for name, value in old.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@contextmanager
def _sigint_ignored():
    """Ignore SIGINT meanwhile (in the main thread, the one that may set handlers): processes started meanwhile
    keep ignoring it, since Python leaves an inherited ignored SIGINT ignored. A Ctrl-C in these milliseconds is
    lost."""
    old = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or old is None:  # None: set outside Python
        yield
        return
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
