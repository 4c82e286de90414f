"""The thread rule, measured: the batched lidar (``LidarBatch.scan`` of N robots on one floor) and the native
vector env laser-only at N robots, at threads 1, 2 and ``"auto"``, idle and beside one other CPU-bound process
(``--load``). Rule: under load no thread setting may be more than 10% slower than one thread (recorded met or
missed per setting); the default should be the fastest setting that keeps it. Also recorded: the threads the
budget gave (``uncertnav_env.threads``), numba's threading layer, the vector env's targets (45,000 env-steps/s
at N=256 on one thread, 80,000 on two, idle) and the load averages (timings on a shared machine are only as
good as these).

Each cell is built after the load has run for a while (so ``"auto"`` has measured it), warmed up for longer
than the budget's re-check interval, then timed over ``--repeats`` windows of ``--seconds`` (wall clock; the
median is reported). Seeded poses, noise and actions.

    python benchmarks/thread_load.py [--load both] [--robots 256] [--seconds 3] [--repeats 3]
        [--out benchmarks/results/thread_load.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from _load import cpu_load, load_conditions
from _out import locked_out

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.threads import RECHECK_S, usable_cores

SETTINGS = (1, 2, "auto")
THREAD_RULE = 0.9
"""Under load, every thread setting must reach at least this fraction of the one-thread rate."""
TARGETS = {"env_laser_1thread_steps_per_s": 45_000.0, "env_laser_2threads_steps_per_s": 80_000.0}
"""The vector env's laser-only targets at N=256, idle (``env`` rows, threads 1 and 2)."""


def interleaved(
    runs: dict[str, Callable[[], int]], seconds: float, repeats: int
) -> dict[str, dict[str, float]]:
    """Items per second of each ``runs[setting]`` (returns how many it did): median and best of ``repeats``
    windows, the settings taking turns window by window (so a burst of other work on a shared machine hits
    them alike), after a warm-up of each longer than the thread budget's re-check interval."""
    for run in runs.values():
        start = time.perf_counter()
        while time.perf_counter() - start < RECHECK_S + 0.5:
            run()
    rates: dict[str, list[float]] = {setting: [] for setting in runs}
    for _ in range(repeats):
        for setting, run in runs.items():
            items, start = 0, time.perf_counter()
            while (elapsed := time.perf_counter() - start) < seconds or items == 0:
                items += run()
            rates[setting].append(items / elapsed)
    return {s: {"median": statistics.median(r), "best": max(r)} for s, r in rates.items()}


def lidar_runs(args: argparse.Namespace, used: dict[str, list[int]]) -> tuple[dict, Callable[[], None]]:
    """Per setting, one ``LidarBatch.scan`` call for ``args.robots`` noisy robots on ``args.world`` (returns
    the scans done); the threads each call was given go to ``used``."""
    sys.path.insert(0, str(Path(__file__).parent))
    from throughput import free_poses

    from uncertnav_env.sensing.lidar import Lidar, LidarBatch
    from uncertnav_env.world.loader import load_world

    world = load_world(args.world)
    lidar = Lidar(world)
    rng = np.random.default_rng(args.seed)
    poses = free_poses(world, args.robots, rng, 0.25)
    noise = rng.standard_normal((args.robots, lidar.config.n_beams), dtype=np.float32)

    def runner(setting: str) -> Callable[[], int]:
        batch = LidarBatch(int(setting) if setting.isdigit() else setting)

        def run() -> int:
            batch.scan([lidar] * args.robots, poses, noise)
            used[setting].append(batch.threads)
            return args.robots

        return run

    return {setting: runner(setting) for setting in used}, lambda: None


def env_runs(args: argparse.Namespace, used: dict[str, list[int]]) -> tuple[dict, Callable[[], None]]:
    """Per setting, one step of the native vector env, laser only, ``args.robots`` robots, random actions
    (returns the env-steps done); and the function that closes the envs."""
    import gymnasium as gym

    import uncertnav_env  # noqa: F401  (registers the ids)

    venvs = {}

    def runner(setting: str) -> Callable[[], int]:
        threads = int(setting) if setting.isdigit() else setting
        venv = venvs[setting] = gym.make_vec("UncertNav-v0", args.robots, vectorization_mode="vector_entry_point",
                                             threads=threads, world=args.world)  # fmt: skip
        venv.reset(seed=args.seed)
        venv.action_space.seed(args.seed)
        actions = [venv.action_space.sample() for _ in range(64)]
        batch, step = venv.unwrapped._batch, [0]

        def run() -> int:
            venv.step(actions[step[0] % len(actions)])
            step[0] += 1
            used[setting].append(batch.threads)
            return args.robots

        return run

    def close() -> None:
        for venv in venvs.values():
            venv.close()

    return {setting: runner(setting) for setting in used}, close


def _counts(used: list[int]) -> dict[str, int]:
    """How often each thread count was given (the budget re-decides every few seconds)."""
    values, counts = np.unique(np.asarray(used), return_counts=True)
    return {str(int(v)): int(c) for v, c in zip(values, counts, strict=True)}


def rule(rows: dict[str, dict], key: str) -> dict[str, dict]:
    """Per thread setting under load: its median rate over one thread's, and whether the rule is met."""
    one = rows["1"][key]["median"]
    return {
        setting: {
            "ratio_to_1_thread": row[key]["median"] / one,
            "met": bool(row[key]["median"] >= THREAD_RULE * one),
        }
        for setting, row in rows.items()
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/thread_load.json"))
    parser.add_argument("--load", default="both", help="idle (0), beside one busy process (1) or both")
    parser.add_argument("--world", default="university_floor")
    parser.add_argument("--robots", type=int, default=256)
    parser.add_argument("--seconds", type=float, default=3.0, help="timed window per repeat [s]")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--skip-env", action="store_true", help="the batched lidar only")
    args = parser.parse_args(argv)
    try:
        conditions = load_conditions(args.load)
    except ValueError as exc:
        parser.error(str(exc))
    with locked_out(parser, args.out):
        result: dict = {
            "benchmark": "thread_load",
            "seed": args.seed,
            "world": args.world,
            "robots": args.robots,
            "seconds": args.seconds,
            "repeats": args.repeats,
            "machine": {"python": platform.python_version(), "usable_cores": usable_cores()},
            "load_average_start": [round(v, 2) for v in os.getloadavg()],
            "thread_rule": f"under load every setting >= {THREAD_RULE} x the one-thread rate",
        }
        for load in conditions:
            name = "load" if load else "idle"
            with cpu_load(load):
                for part, make, key in (
                    ("lidar", lidar_runs, "scans_per_s"),
                    ("env", env_runs, "env_steps_per_s"),
                ):
                    if part == "env" and args.skip_env:
                        continue
                    used: dict[str, list[int]] = {str(t): [] for t in SETTINGS}
                    runs, close = make(args, used)
                    try:
                        rates = interleaved(runs, args.seconds, args.repeats)
                    finally:
                        close()
                    result.setdefault(part, {})[name] = rows = {
                        setting: {key: rates[setting], "threads_used": _counts(used[setting])}
                        for setting in runs
                    }
                    print(f"{name} {part}: {json.dumps(rows)}", file=sys.stderr)
        import numba

        result["numba_threading_layer"] = numba.threading_layer() if _numba_started() else "not started"
        for part, key in (("lidar", "scans_per_s"), ("env", "env_steps_per_s")):
            if "load" in result.get(part, {}):
                result.setdefault("thread_rule_under_load", {})[part] = rule(result[part]["load"], key)
        if "idle" in result.get("env", {}) and args.robots == 256:
            idle = result["env"]["idle"]
            result["targets"] = {
                name: {
                    "measured": idle[t]["env_steps_per_s"]["median"],
                    "target": target,
                    "met": bool(idle[t]["env_steps_per_s"]["median"] >= target),
                }  # fmt: skip
                for (name, target), t in zip(TARGETS.items(), ("1", "2"), strict=True)
            }
        result["load_average_end"] = [round(v, 2) for v in os.getloadavg()]
        text = json.dumps(result, indent=2)
        print(text)
        atomic_write_text(args.out, text + "\n")
        return result


def _numba_started() -> bool:
    from numba.np.ufunc import parallel

    return bool(parallel._is_initialized)


if __name__ == "__main__":
    main()
