"""Thread counts that stay fast when other processes load the machine: the one home of the thread policy.

Why: OpenMP thread teams (numba's default layer, torch's intra-op pool) wait for their slowest thread at every
parallel region; beside a CPU-bound process one of them is descheduled for a whole time slice, so two threads
run several times slower than one (on a 2-core machine beside one busy process: RL training fell from 2,450
to 600 env-steps/s, a batched network forward was 3-7x slower than on one thread).

The policy: a thread setting is ``"auto"`` (all usable cores) or an integer ``n >= 1``, and means *at most*
that many. :class:`ThreadBudget` picks ``floor(cores - busy + MARGIN)`` threads, between 1 and the setting,
where ``cores`` are the usable cores (affinity and cgroup quota) and ``busy`` the cores other processes kept
busy lately (:func:`busy_elsewhere`, from ``/proc/stat`` minus this process's own CPU time); it decides when
built and re-decides at most every :data:`RECHECK_S` seconds, so a scan or forward pays a clock read. No
setting is slower than one thread under load (one thread is what a busy machine gets), and an idle machine
gets its cores. The lidar kernels give the same bits on any number of threads, and so did the estimators'
forwards (``tests/test_threads.py``); torch's reductions over more than about 32k elements (large training
batches) can round differently on another thread count, so with more than one torch thread a training run's
numbers may depend on how busy the machine was.

numba's parallel kernels run on its ``workqueue`` layer (:func:`use_quiet_numba_layer`): its threads sleep
between kernels instead of spinning, and it survives ``fork`` (GNU OpenMP aborts a forked child that uses it).
A layer the user chose (``NUMBA_THREADING_LAYER``) is kept.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from pathlib import Path

from uncertnav_env.validate import is_int

AUTO = "auto"
"""The thread setting "as many as there are usable cores, fewer while other processes keep them busy"."""
RECHECK_S = 2.0
"""Seconds between two load measurements of a :class:`ThreadBudget` (between them it reuses its decision)."""
MARGIN = 0.25
"""Cores [-]: a thread more is taken only when at least ``1 - MARGIN`` of a core is free for it."""
MIN_SAMPLE_S = 0.5
"""Shortest window [s] :func:`busy_elsewhere` measures over (shorter calls reuse the last measurement): CPU
time is counted in 10 ms ticks, so this keeps the error of a measurement within about 2% of a core."""
_PROC_STAT = Path("/proc/stat")
_PROC_LOADAVG = Path("/proc/loadavg")
_CGROUP_CPU_MAX = Path("/sys/fs/cgroup/cpu.max")


def check_threads(value: object, what: str) -> int | str:
    """``value`` if it is a thread setting (``"auto"`` or an integer >= 1), else a ``ValueError`` naming
    ``what`` (e.g. ``"LidarBatch: threads"``) and the value."""
    if value == AUTO and isinstance(value, str):
        return AUTO
    if not is_int(value, numpy=True) or value < 1:
        raise ValueError(f"{what}: expected an integer >= 1 or 'auto', got {value!r}")
    return int(value)


def usable_cores() -> int:
    """Cores this process may run on: its CPU affinity, capped by a cgroup v2 CPU quota (containers)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    try:
        quota, period = _CGROUP_CPU_MAX.read_text().split()[:2]
        if quota != "max":
            cores = min(cores, max(1, math.floor(int(quota) / int(period))))
    except (OSError, ValueError):
        pass
    return max(1, cores)


class _CpuProbe:
    """Cores kept busy by other processes, from two samples of ``/proc/stat`` (the CPUs of this process's
    affinity) and this process's CPU time (all its threads): busy time not spent by this process, per second."""

    def __init__(
        self,
        stat: Path = _PROC_STAT,
        loadavg: Path = _PROC_LOADAVG,
        clock: Callable[[], float] = time.monotonic,
        own_cpu: Callable[[], float] = time.process_time,
    ):
        self._stat, self._loadavg, self._clock, self._own_cpu = stat, loadavg, clock, own_cpu
        self._last: tuple[float, float, float] | None = None  # (wall [s], busy CPU [s], own CPU [s])
        self._busy = 0.0

    def _cpu_busy_s(self) -> float:
        """Busy CPU seconds since boot over this process's CPUs (user, nice, system, irq, softirq, steal)."""
        cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
        ticks = 0
        for line in self._stat.read_text().splitlines():
            name, *fields = line.split()
            if not name.startswith("cpu") or name == "cpu":
                continue
            if cpus is None or int(name[3:]) in cpus:
                v = [int(f) for f in fields[:8]]
                ticks += v[0] + v[1] + v[2] + v[5] + v[6] + v[7]
        return ticks / os.sysconf("SC_CLK_TCK")

    def _sample(self) -> tuple[float, float, float] | None:
        try:
            return self._clock(), self._cpu_busy_s(), self._own_cpu()
        except (OSError, ValueError, IndexError):
            return None

    def busy(self) -> float:
        """Cores busy elsewhere over the time since the last call (at least :data:`MIN_SAMPLE_S`; a shorter
        call returns the last value); before any window, the other runnable tasks of ``/proc/loadavg`` (or
        the 1-minute load average where there is no ``/proc``)."""
        now = self._sample()
        if now is None:  # no /proc/stat: not Linux
            return os.getloadavg()[0] if hasattr(os, "getloadavg") else math.inf
        if self._last is None or now[0] - self._last[0] < MIN_SAMPLE_S:
            if self._last is None:
                self._last = now
                try:
                    self._busy = max(0.0, int(self._loadavg.read_text().split()[3].split("/")[0]) - 1.0)
                except (OSError, ValueError, IndexError):
                    self._busy = 0.0
            return self._busy
        wall, busy, own = (b - a for a, b in zip(self._last, now, strict=True))
        self._last = now
        self._busy = max(0.0, busy - own) / wall
        return self._busy


_probe: _CpuProbe | None = None


def busy_elsewhere() -> float:
    """Cores [-] other processes kept busy since the previous call (one probe per process; see
    :class:`_CpuProbe`); ``inf`` where it cannot be measured (then budgets run one thread)."""
    global _probe
    if _probe is None:
        _probe = _CpuProbe()
    return _probe.busy()


class ThreadBudget:
    """How many threads a parallel section may use now: the thread setting ``threads`` (``"auto"`` or an
    integer >= 1) read as "at most", lowered while other processes keep the cores busy (module docstring).

    ``limit`` is the most it gives; :meth:`now` the count to use, re-measured at most every ``recheck_s``
    seconds. ``busy`` (cores busy elsewhere; default :func:`busy_elsewhere`) and ``clock`` [s] are the
    measurements (tests pass fakes)."""

    def __init__(
        self,
        threads: int | str = AUTO,
        what: str = "threads",
        recheck_s: float = RECHECK_S,
        busy: Callable[[], float] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        setting = check_threads(threads, what)
        self.cores = usable_cores()
        self.limit = self.cores if setting == AUTO else setting
        self._recheck_s, self._busy, self._clock = recheck_s, busy, clock
        self._next = -math.inf
        self._now = 1
        self.now()

    def now(self) -> int:
        """Threads to use now: 1 to :attr:`limit`."""
        if self.limit > 1 and self._clock() >= self._next:
            free = self.cores + MARGIN - (self._busy or busy_elsewhere)()
            self._now = max(1, min(self.limit, math.floor(free))) if math.isfinite(free) else 1
            self._next = self._clock() + self._recheck_s
        return self._now


def use_quiet_numba_layer() -> None:
    """Run numba's parallel kernels on its ``workqueue`` layer (module docstring) unless the user chose a
    layer or numba's threads already run; call before the first parallel kernel."""
    import numba
    from numba.np.ufunc import parallel

    if numba.config.THREADING_LAYER == "default" and not parallel._is_initialized:
        numba.config.THREADING_LAYER = "workqueue"


def set_numba_threads(n: int) -> None:
    """``numba.set_num_threads(n)`` (capped at numba's thread count) on the quiet layer."""
    import numba

    use_quiet_numba_layer()
    numba.set_num_threads(max(1, min(int(n), numba.config.NUMBA_NUM_THREADS)))
