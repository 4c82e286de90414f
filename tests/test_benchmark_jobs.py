"""The main job's speed-ups keep its numbers: ``uncertnav-benchmark --jobs`` (the maps, plans and scores on
worker processes) gives the serial run's results bit for bit, bad values are refused by name, a failing or dying
worker is a clear error (never a hang) and Ctrl-C stops the workers and exits 130 with one line; the follower's
numba tracking gives the numpy version's commands bit for bit."""

from __future__ import annotations

import bisect
import json
import math
import multiprocessing as mp
import os
import resource
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from uncertnav_env.cli.benchmark import main as benchmark_main
from uncertnav_env.collision import stages
from uncertnav_env.collision.pool import TaskPool, WorkerError, keep_freed_memory, parse_jobs
from uncertnav_env.planning.follower import SHORTCUT_HALVINGS, FollowerConfig, PathFollower
from uncertnav_env.threads import usable_cores

SMALL = "--world teaching_room --trips 12 --methods oracle laplace --viewpoint-rounds 0".split()
"""A small benchmark: every stage (maps of a network and of the oracle, plans, driven scores, figures)."""
TIMED = {"plan_ms_per_trip"}
"""Row fields that are timings (they differ from run to run)."""


def _outputs(folder: Path) -> dict:
    """Everything a run writes, timings left out: the rows, per-obstacle rows, coverage and the bytes of every
    other file (figures, maps)."""
    doc = json.loads((folder / "results.json").read_text())
    rows = [{k: v for k, v in r.items() if k not in TIMED} for r in doc["rows"]]
    files = {
        p.relative_to(folder).as_posix(): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name not in ("results.json", "results.csv", "table.md")
    }
    return {"rows": rows, "obstacles": doc["obstacles"], "coverage": doc["meta"]["coverage"], "files": files}


@pytest.mark.timeout(300)
def test_parallel_run_writes_the_serial_runs_results_bit_for_bit(tmp_path, monkeypatch):
    monkeypatch.setattr(stages, "SCORE_CHUNK", 3)  # several scoring tasks per map, finishing in any order
    assert benchmark_main([*SMALL, "--jobs", "1", "--out", str(tmp_path / "serial")]) == 0
    assert benchmark_main([*SMALL, "--jobs", "2", "--out", str(tmp_path / "parallel")]) == 0
    serial, parallel = _outputs(tmp_path / "serial"), _outputs(tmp_path / "parallel")
    assert {"fig6_maps.png", "fig7_paths.png", "maps/laplace.pgm"} <= set(serial["files"])
    assert serial == parallel
    metas = [json.loads((tmp_path / f / "results.json").read_text())["meta"] for f in ("serial", "parallel")]
    assert [m["jobs"] for m in metas] == [1, 2]
    stages_run = [set(m["stage_seconds"]) for m in metas]
    assert stages_run[0] == stages_run[1] >= {"mapping run", "laplace map", "trips", "figures"}


@pytest.mark.parametrize("value", ["0", "-2", "two", "1.5", ""])
def test_bad_jobs_values_are_refused_by_name(value, tmp_path, capsys):
    out = tmp_path / "out"
    assert benchmark_main(["--world", "teaching_room", "--jobs", value, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"uncertnav-benchmark: error: --jobs {value}: must be an integer >= 1 or 'auto'"]
    assert not out.exists()


def test_jobs_is_a_simulator_option_and_auto_is_the_available_cores(tmp_path, capsys):
    argv = ["--slam-map", "s.yaml", "--ground-truth", "g.yaml", "--goals", "goals.yaml", "--jobs", "2"]
    assert benchmark_main([*argv, "--out", str(tmp_path / "o")]) == 2
    assert "--jobs: simulator-mode option" in capsys.readouterr().err
    assert parse_jobs("auto") == usable_cores() <= len(os.sched_getaffinity(0))
    assert parse_jobs(3) == parse_jobs("3") == 3
    for bad in (0, True, 2.0, None, "auto ", " 3", "-1"):
        with pytest.raises(ValueError, match="jobs: expected an integer >= 1 or 'auto'"):
            parse_jobs(bad)


@pytest.mark.timeout(120)
def test_a_task_that_fails_in_a_worker_raises_its_error_here():
    with TaskPool(2) as pool:
        pool.submit("fine", abs, -3)
        pool.submit(("bad", "input"), int, "not a number")
        got = {}
        with pytest.raises(ValueError, match="invalid literal") as info:
            while pool.pending:
                key, value = pool.next_result()
                got[key] = value
    note = info.value.__notes__[0]
    assert "(in benchmark worker" in note and "running bad input" in note and "Traceback" in note
    assert got in ({}, {"fine": 3})


@pytest.mark.timeout(120)
def test_a_worker_that_dies_is_an_error_naming_its_task():
    t0 = time.monotonic()
    with pytest.raises(WorkerError, match=r"died with exit code 7 while running map mc_dropout"):
        with TaskPool(2) as pool:
            pool.submit(("map", "mc_dropout"), os._exit, 7)
            pool.next_result()
    assert time.monotonic() - t0 < 60


@pytest.mark.timeout(120)
def test_each_worker_runs_torch_and_numba_on_one_thread():
    import numba
    import torch

    with TaskPool(2, preload=("torch", "numba")) as pool:
        for name, fn in [("torch", torch.get_num_threads), ("numba", numba.get_num_threads)]:
            pool.submit(name, fn)
        got = dict(pool.next_result() for _ in range(2))
    assert got["torch"] == got["numba"] == 1


def _page_faults_of_big_blocks() -> int:
    """Minor page faults of allocating and freeing three arrays of 8-24 MiB 30 times (after a first time); each
    fresh page of them would fault: 12,288 per round."""

    def once():
        a, b, c = np.ones(2**21), np.ones(3 * 2**20), np.ones(2**20)
        del b, a, c

    once()
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(30):
        once()
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before


@pytest.mark.timeout(120)
def test_the_processes_that_build_the_maps_keep_freed_memory_for_reuse():
    with TaskPool(2) as pool:  # a worker
        pool.submit("faults", _page_faults_of_big_blocks)
        assert pool.next_result()[1] < 2000
    keep_freed_memory()  # the main process (it builds the maps with --jobs 1)
    assert _page_faults_of_big_blocks() < 2000


@pytest.mark.timeout(120)
def test_workers_ignore_ctrl_c_which_is_the_main_processs():
    with TaskPool(2) as pool:
        workers = mp.active_children()
        assert len(workers) >= 2
        for worker in workers:
            os.kill(worker.pid, signal.SIGINT)
        time.sleep(1.0)
        pool.submit("a", abs, -1)
        pool.submit("b", abs, -2)
        assert sorted(pool.next_result() for _ in range(2)) == [("a", 1), ("b", 2)]


@pytest.mark.timeout(240)
def test_a_failing_map_is_the_serial_runs_one_line_error(tmp_path, capsys):
    weights = tmp_path / "weights"
    weights.mkdir()
    (weights / "laplace.pt").write_bytes(b"not a weights file")
    argv = [*"--world teaching_room --methods laplace --viewpoint-rounds 0 --weights".split(), str(weights)]
    errors = []
    for jobs in ("1", "2"):
        out = tmp_path / f"out{jobs}"
        assert benchmark_main([*argv, "--jobs", jobs, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        errors.append(err[err.index("uncertnav-benchmark: error: ") :])  # after the progress bar
        assert not out.exists()
    assert errors[0] == errors[1] and "Traceback" not in errors[0]
    assert errors[0].startswith(f"uncertnav-benchmark: error: {weights / 'laplace.pt'}: not a readable")


@pytest.mark.timeout(180)
def test_ctrl_c_stops_the_workers_and_exits_130_with_one_line(tmp_path):
    out = tmp_path / "out"
    argv = "--world teaching_room --methods mc_dropout --viewpoint-rounds 0 --jobs 2".split()
    cmd = [sys.executable, "-m", "uncertnav_env.cli.benchmark", *argv, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    err = b""
    try:
        while b"mc_dropout map;" not in err:  # the mapping run is over: a worker builds the map
            assert proc.poll() is None, err.decode()
            if select.select([proc.stderr], [], [], 1.0)[0]:
                err += os.read(proc.stderr.fileno(), 65536)
        os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C does: every process of the group
        err += proc.communicate(timeout=60)[1]
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    lines = [part.strip() for line in err.decode().splitlines() for part in line.split("\r")]
    messages = [line for line in lines if line and not line.startswith("runs:")]
    assert proc.returncode == 130, err.decode()
    assert messages == [f"uncertnav-benchmark: interrupted (a run that did not finish leaves {out} as it was)"]  # fmt: skip
    assert not out.exists()
    with pytest.raises(ProcessLookupError):  # no worker is left behind (multiprocessing's tracker exits last)
        for _ in range(100):
            os.killpg(proc.pid, 0)
            time.sleep(0.1)


class _NumpyFollower(PathFollower):
    """The pure-pursuit follower as it was before its tracking moved into numba (numpy and plain Python): the
    reference its commands must equal bit for bit."""

    def __init__(self, path, config):
        super().__init__(path, config)
        self._arc_list, self._vertices = self._arc.tolist(), self.path.tolist()

    def _point_at(self, s):
        s = min(max(s, 0.0), self.length)
        i = min(bisect.bisect_right(self._arc_list, s) - 1, len(self._seg_len) - 1)
        if i < 0:
            return self.path[0]
        t = (s - self._arc[i]) / self._seg_len[i]
        return self.path[i] + t * (self.path[i + 1] - self.path[i])

    def _update_progress(self, xy):
        if len(self.path) < 2:
            return
        window = self._progress + 2.0 * self.config.lookahead + self.config.max_linear_speed
        lo = max(int(np.searchsorted(self._arc, self._progress, side="right")) - 1, 0)
        hi = max(int(np.searchsorted(self._arc, window, side="right")), lo + 1)
        a, b = self.path[lo:hi], self.path[lo + 1 : hi + 1]
        n = min(len(a), len(b))
        a, b = a[:n], b[:n]
        ab = b - a
        seg_len2 = np.maximum(self._seg_len[lo : lo + n] ** 2, 1e-300)
        t = np.clip(np.einsum("ij,ij->i", xy - a, ab) / seg_len2, 0.0, 1.0)
        d = np.hypot(*(a + t[:, None] * ab - xy).T)
        j = int(np.argmin(d))
        self._progress = max(self._progress, float(self._arc[lo + j] + t[j] * self._seg_len[lo + j]))

    def _shortcut(self, xy, yaw, target, s_end):
        dx, dy = float(target[0] - xy[0]), float(target[1] - xy[1])
        chord2 = dx * dx + dy * dy
        alpha = abs(math.remainder(math.atan2(dy, dx) - yaw, math.tau))
        bulge = 0.5 * math.sqrt(chord2) * math.tan(min(alpha, math.radians(89.0)) / 2.0)
        if bulge > self.config.max_shortcut:
            return bulge
        lo = bisect.bisect_right(self._arc_list, self._progress)
        hi = bisect.bisect_left(self._arc_list, s_end)
        x0, y0, worst, denom = float(xy[0]), float(xy[1]), 0.0, max(chord2, 1e-300)
        for vx, vy in self._vertices[lo:hi]:
            rx, ry = vx - x0, vy - y0
            t = min(max((rx * dx + ry * dy) / denom, 0.0), 1.0)
            worst = max(worst, (rx - t * dx) ** 2 + (ry - t * dy) ** 2)
        return bulge + math.sqrt(worst)

    def command(self, pose):
        x, y, yaw = (float(v) for v in pose)
        if self.done(pose):
            return 0.0, 0.0
        cfg = self.config
        xy = np.array([x, y])
        self._update_progress(xy)
        share = 1.0
        for _ in range(SHORTCUT_HALVINGS if cfg.max_shortcut is not None else 0):
            target = self._point_at(self._progress + share * cfg.lookahead)
            if self._shortcut(xy, yaw, target, self._progress + share * cfg.lookahead) <= cfg.max_shortcut:
                break
            share *= 0.5
        else:
            target = self._point_at(self._progress + share * cfg.lookahead)
        dx, dy = target[0] - x, target[1] - y
        c, s = math.cos(yaw), math.sin(yaw)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        alpha = math.atan2(ly, lx)
        if abs(alpha) > cfg.turn_in_place_angle:
            return 0.0, max(-cfg.max_angular_speed, min(cfg.max_angular_speed, cfg.heading_gain * alpha))
        v = cfg.max_linear_speed * min(1.0, math.dist((x, y), self.path[-1]) / cfg.slow_down_distance) * share
        w = v * (2.0 * ly / max(lx * lx + ly * ly, 1e-12))
        if abs(w) > cfg.max_angular_speed:
            v *= cfg.max_angular_speed / abs(w)
            w = math.copysign(cfg.max_angular_speed, w)
        return v, w


def _outcome(follower, pose):
    try:
        return follower.command(pose), follower.progress
    except ValueError as exc:  # a progress at the very end of the path off the goal: both fail alike
        return str(exc)


def test_the_follower_commands_equal_the_numpy_followers_bit_for_bit():
    """The driven score (c) and the mapping run drive with the follower: its numba tracking gives the commands
    of the numpy version to the last bit, on kinked, doubled-back and repeated-point paths, off-path poses and
    every shortcut setting."""
    rng = np.random.default_rng(7)
    commands = 0
    for trial in range(150):
        steps = rng.normal(size=(int(rng.integers(1, 50)), 2)) * rng.choice([0.01, 0.05, 0.3])
        steps[rng.random(len(steps)) < 0.15] = 0.0  # repeated points
        path = np.cumsum(steps, axis=0)
        config = FollowerConfig(lookahead=float(rng.choice([0.1, 0.4])), max_linear_speed=float(rng.choice([0.4, 1.0])),
                                goal_tolerance=float(rng.choice([0.02, 0.15])), max_shortcut=[None, 0.02, 0.1][trial % 3])  # fmt: skip
        ours, reference = PathFollower(path, config), _NumpyFollower(path, config)
        pose = np.array([*(path[0] + rng.normal(size=2) * 0.1), rng.uniform(-4.0, 4.0)])
        for _ in range(150):
            got = _outcome(ours, pose)
            assert got == _outcome(reference, pose), (trial, pose)
            if isinstance(got, str):
                break
            (v, w), _ = got
            pose = pose + 0.1 * np.array([v * math.cos(pose[2]), v * math.sin(pose[2]), w])
            pose = pose + (rng.normal(size=3) * 0.05 if rng.random() < 0.05 else 0.0)
            commands += 1
    assert commands > 10_000
