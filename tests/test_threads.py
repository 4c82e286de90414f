"""The thread policy (uncertnav_env.threads): settings read as "at most", lowered while other processes keep the
cores busy; the lidar batch on numba's sleeping, fork-safe layer; results that do not depend on the count."""

from __future__ import annotations

import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from uncertnav_env import threads
from uncertnav_env.sensing import lidar as lidar_module
from uncertnav_env.sensing.lidar import Lidar, LidarBatch
from uncertnav_env.threads import AUTO, MIN_SAMPLE_S, ThreadBudget, _CpuProbe, check_threads
from uncertnav_env.world.loader import load_world


@pytest.mark.parametrize("value", [0, -1, 1.5, "2", "Auto", True, None])
def test_bad_thread_settings_name_the_option_and_value(value):
    with pytest.raises(ValueError, match=r"LidarBatch: threads: expected an integer >= 1 or 'auto', got"):
        LidarBatch(value)
    with pytest.raises(ValueError, match=f"torch_threads: expected .*got {value!r}"):
        check_threads(value, "torch_threads")


def test_good_thread_settings():
    assert check_threads(AUTO, "t") == AUTO
    assert check_threads(np.int64(3), "t") == 3 and type(check_threads(np.int64(3), "t")) is int


@pytest.fixture
def two_cores(monkeypatch):
    monkeypatch.setattr(threads, "usable_cores", lambda: 2)


@pytest.mark.parametrize(
    ("setting", "busy", "expected"),
    [
        (AUTO, 0.0, 2),  # idle: every core
        (AUTO, 0.2, 2),  # a little background noise
        (AUTO, 0.8, 1),  # one CPU-bound process (it gets less than a core while we use two)
        (AUTO, 1.0, 1),
        (AUTO, 5.0, 1),  # overloaded: never fewer than one
        (AUTO, float("inf"), 1),  # not measurable: one
        (2, 0.0, 2),
        (2, 1.0, 1),
        (8, 0.0, 2),  # never more than the free cores
        (1, 0.0, 1),
    ],
)
def test_budget_gives_the_free_cores_up_to_the_setting(two_cores, setting, busy, expected):
    assert ThreadBudget(setting, busy=lambda: busy).now() == expected


def test_one_thread_never_measures(two_cores):
    def fail() -> float:
        raise AssertionError("measured")

    budget = ThreadBudget(1, busy=fail)
    assert budget.limit == 1 and budget.now() == 1


def test_budget_re_measures_only_every_recheck_seconds(two_cores):
    clock, load, calls = [0.0], [0.0], []

    def busy() -> float:
        calls.append(clock[0])
        return load[0]

    budget = ThreadBudget(AUTO, recheck_s=2.0, busy=busy, clock=lambda: clock[0])
    assert budget.now() == 2 and calls == [0.0]
    load[0] = 1.0  # another process starts
    clock[0] = 1.9
    assert budget.now() == 2 and calls == [0.0]  # the last decision, no measurement
    clock[0] = 2.0
    assert budget.now() == 1 and calls == [0.0, 2.0]
    load[0] = 0.0  # ... and ends
    clock[0] = 4.5
    assert budget.now() == 2


def _stat(ticks: list[int]) -> str:
    """A /proc/stat with one line per CPU: ``ticks`` busy user ticks each, the rest idle."""
    lines = [f"cpu  {sum(ticks)} 0 0 0 0 0 0 0 0 0"]
    lines += [f"cpu{i} {t} 0 0 9999 0 0 0 0 0 0" for i, t in enumerate(ticks)]
    return "\n".join(lines + ["intr 1 2 3", "ctxt 5"]) + "\n"


def test_probe_counts_busy_time_of_our_cpus_minus_our_own(tmp_path, monkeypatch):
    import os

    hz = os.sysconf("SC_CLK_TCK")
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)
    stat, loadavg = tmp_path / "stat", tmp_path / "loadavg"
    stat.write_text(_stat([0, 0, 0]))
    loadavg.write_text("0.50 0.40 0.30 3/120 999\n")
    clock, own = [100.0], [10.0]
    probe = _CpuProbe(stat, loadavg, lambda: clock[0], lambda: own[0])
    assert probe.busy() == 2.0  # no window yet: the other runnable tasks (3 running, one of them us)
    # 2 s later: CPUs 0 and 1 were busy 3 s together, 1 s of it ours; CPU 2 is not ours
    stat.write_text(_stat([2 * hz, 1 * hz, 50 * hz]))
    clock[0], own[0] = 102.0, 11.0
    assert probe.busy() == pytest.approx(1.0)
    clock[0] += MIN_SAMPLE_S / 2  # too short a window: the last value
    stat.write_text(_stat([4 * hz, 1 * hz, 50 * hz]))
    assert probe.busy() == pytest.approx(1.0)


def test_probe_without_proc_falls_back(tmp_path):
    probe = _CpuProbe(tmp_path / "missing", tmp_path / "missing")
    assert probe.busy() >= 0.0  # the load average (or inf where there is none)


def _hog() -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


@pytest.mark.timeout(60)
def test_beside_a_cpu_bound_process_auto_leaves_it_its_core():
    hog = _hog()
    try:
        time.sleep(0.3)
        threads.busy_elsewhere()  # start a window
        time.sleep(1.0)
        assert threads.busy_elsewhere() > 0.5  # the hog's core, measured
        budget = ThreadBudget(AUTO)
        assert budget.now() <= max(1, budget.cores - 1)
    finally:
        hog.kill()
        hog.wait()


def _robots():
    lidar = Lidar(load_world("teaching_room"))
    rng = np.random.default_rng(0)
    poses = np.column_stack(
        [*(lidar.grid.geometry[:2, None] + rng.uniform(1, 4, (2, 32))), rng.uniform(-3, 3, 32)]
    )
    return (
        [lidar] * len(poses),
        poses,
        rng.standard_normal((len(poses), lidar.config.n_beams), dtype=np.float32),
    )


@pytest.mark.parametrize(("busy", "parallel"), [(0.0, True), (1.0, False)])
def test_lidar_batch_follows_the_load_with_the_same_scans(monkeypatch, two_cores, busy, parallel):
    robots, poses, noise = _robots()
    expected = LidarBatch(1).scan(robots, poses, noise)
    calls = []
    kernel = lidar_module.cast_scan_parallel
    monkeypatch.setattr(lidar_module, "cast_scan_parallel", lambda *a: calls.append(1) or kernel(*a))
    monkeypatch.setattr(threads, "busy_elsewhere", lambda: busy)
    batch = LidarBatch(2)
    x, y = batch.scan(robots, poses, noise)
    assert batch.threads == (2 if parallel else 1) and bool(calls) == parallel
    np.testing.assert_array_equal(x, expected[0])
    np.testing.assert_array_equal(y, expected[1])


def _python(code: str, **env: str) -> subprocess.CompletedProcess:
    import os

    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=120, env={**os.environ, **env})  # fmt: skip


_PARALLEL_SCAN = """
    import os, numba, numpy as np
    from uncertnav_env import threads
    threads.busy_elsewhere = lambda: 0.0  # as if idle: the parallel kernel
    threads.usable_cores = lambda: 2
    from uncertnav_env.sensing.lidar import Lidar, LidarBatch
    from uncertnav_env.world.loader import load_world
    lidar = Lidar(load_world("teaching_room"))
    poses = np.tile(np.r_[lidar.grid.geometry[:2] + 2.0, 0.0], (16, 1))
    batch = LidarBatch(2)
    x = batch.scan([lidar] * 16, poses, np.zeros((0, 0), np.float32))[0]
    print(numba.threading_layer(), flush=True)
"""


@pytest.mark.timeout(180)
def test_parallel_lidar_runs_on_the_sleeping_fork_safe_layer():
    done = _python(
        _PARALLEL_SCAN
        + """
    pid = os.fork()
    if pid == 0:  # GNU OpenMP would abort here ("fork() called from a process already using GNU OpenMP")
        same = np.array_equal(batch.scan([lidar] * 16, poses, np.zeros((0, 0), np.float32))[0], x)
        os._exit(0 if same else 3)
    print("child exit", os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]))
    """
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:2] == ["workqueue", "child exit 0"], done.stdout + done.stderr


@pytest.mark.timeout(120)
def test_a_layer_the_user_chose_is_kept():
    done = _python(_PARALLEL_SCAN, NUMBA_THREADING_LAYER="workqueue" if sys.platform == "darwin" else "omp")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() in ("omp", "workqueue")
    if sys.platform != "darwin":
        assert done.stdout.strip() == "omp"


def test_estimator_forwards_do_not_depend_on_torch_threads():
    from uncertnav_env.models.estimators import load_estimator

    scans = np.random.default_rng(0).uniform(0.2, 10.0, (16, 128)).astype(np.float32)
    est = load_estimator("laplace", threads=1, backend="torch")
    one = est.predict(scans)
    est.threads = 2
    two = est.predict(scans)
    for a, b in zip(one, two, strict=True):
        np.testing.assert_array_equal(a, b)


@pytest.mark.timeout(240)
def test_thread_load_benchmark_judges_the_rule(tmp_path):
    """``benchmarks/thread_load.py`` in its smallest form, beside its busy process: every setting measured,
    the rule judged against the one-thread rate, the JSON written to --out."""
    import importlib
    import json

    bench = importlib.import_module("thread_load")  # benchmarks/ is on pytest's pythonpath
    out = tmp_path / "thread_load.json"
    result = bench.main(["--robots", "8", "--seconds", "0.05", "--repeats", "1", "--load", "1", "--skip-env",
                         "--world", "teaching_room", "--out", str(out)])  # fmt: skip
    assert json.loads(out.read_text()) == json.loads(json.dumps(result))
    rows = result["lidar"]["load"]
    assert set(rows) == {"1", "2", "auto"} and all(r["scans_per_s"]["median"] > 0 for r in rows.values())
    judged = result["thread_rule_under_load"]["lidar"]
    for setting, row in rows.items():
        ratio = row["scans_per_s"]["median"] / rows["1"]["scans_per_s"]["median"]
        assert judged[setting] == {"ratio_to_1_thread": ratio, "met": ratio >= bench.THREAD_RULE}
