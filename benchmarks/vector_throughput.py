"""Env-steps per second against the number of robots N, side by side in one run: a single env, gymnasium's
SyncVectorEnv and AsyncVectorEnv over single envs, and the native vector env (one lidar call and one network
forward per step for all robots; ``native`` on one thread, ``native_mt`` with ``threads="auto"``), for laser-only,
laplace, laplace+, gaussian and mc_dropout channels and with the map wrapper; plus the start-up time of
AsyncVectorEnv(2) with channels under fork. The headline cells (:data:`TARGETS`) are measured at threads 1, 2 and
``"auto"``, idle and beside one other CPU-bound process (``--load``), so that the thread rule can be checked: no
thread setting may be more than 10% slower than one thread under load.

Seeded; writes JSON (``--out``) and a PNG plot beside it. Robots drive random forward-biased actions with
``collision="continue"`` on the default floor, so every step costs a full physics step and scan.

    python benchmarks/vector_throughput.py [--quick] [--load both] [--out benchmarks/results/vector_throughput.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from _load import cpu_load, load_conditions
from _out import locked_out

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.envs.map_wrapper import UncertaintyMapVectorWrapper, UncertaintyMapWrapper

ENV_ID = "UncertNav-v0"
CHANNELS = {
    "laser": None,
    "laplace": "laplace",
    "laplace+": "laplace+",
    "gaussian": "gaussian",
    "mc_dropout": "mc_dropout",
}
HEADLINE = {
    "single_laser": ("single", 1, "laser", False),
    "native_laser_n256": ("native", 256, "laser", False),
    "native_laplace+_n64": ("native", 64, "laplace+", False),
    "native_mc_dropout_n64": ("native", 64, "mc_dropout", False),
    "native_map_laplace+_n64": ("native", 64, "laplace+", True),
}
"""The cells the targets are about: name -> (mode, N, channels, map wrapper)."""
THREADS = (1, 2, "auto")
TARGETS = {
    "single_laser_steps_per_s": 20_000,
    "native_laser_n256_1thread_steps_per_s": 45_000,
    "native_laser_n256_2threads_steps_per_s": 80_000,
    "native_laplace+_n64_best_steps_per_s": 15_000,
    "native_mc_dropout_n64_best_steps_per_s": 1_000,
    "native_map_laplace+_n64_best_steps_per_s": 5_000,
    "async2_fork_laplace_start_s": 10.0,
}
THREAD_RULE = 0.9
"""Under load, every thread setting must reach at least this fraction of the one-thread rate."""


def measure(venv, n: int, seconds: float, seed: int) -> float:
    """Env-steps per second of ``venv`` (``n`` robots; ``n = 0``: a single env) over about ``seconds``."""
    rng = np.random.default_rng(seed)
    shape = (max(n, 1), 2)
    actions = rng.uniform(-1, 1, (64, *shape)).astype(np.float32)
    actions[..., 0] = np.abs(actions[..., 0])
    if n == 0:
        actions = actions[:, 0]
    venv.reset(seed=seed)
    for k in range(3):  # warm-up (numba dispatch, torch first call)
        venv.step(actions[k])
    steps, t0 = 0, time.perf_counter()
    while True:
        venv.step(actions[steps % 64])
        steps += 1
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds and steps >= 3:
            break
    venv.close()
    return max(n, 1) * steps / elapsed


def make(mode: str, n: int, channels: str | None, wrap: bool, threads: int | str | None = None):
    kwargs = {"collision": "continue"} | ({"uncertainty": channels} if channels else {})
    if mode == "single":
        env = gym.make(ENV_ID, **kwargs)
        return UncertaintyMapWrapper(env) if wrap else env
    if mode in ("native", "native_mt"):
        if threads is None:
            threads = "auto" if mode == "native_mt" else 1
        venv = gym.make_vec(ENV_ID, n, vectorization_mode="vector_entry_point", threads=threads, **kwargs)
        return UncertaintyMapVectorWrapper(venv) if wrap else venv
    wrappers = [UncertaintyMapWrapper] if wrap else []
    vector_kwargs = {"context": "fork"} if mode == "async" else {}
    return gym.make_vec(
        ENV_ID, n, vectorization_mode=mode, wrappers=wrappers, vector_kwargs=vector_kwargs, **kwargs
    )


def async_fork_start(channels: str) -> float:
    t0 = time.perf_counter()
    venv = gym.make_vec(f"uncertnav_env:{ENV_ID}", 2, vectorization_mode="async",
                        vector_kwargs={"context": "fork"}, uncertainty=channels)  # fmt: skip
    venv.reset(seed=0)
    started = time.perf_counter() - t0
    venv.close()
    return started


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/vector_throughput.json"))
    p.add_argument("--seconds", type=float, default=1.5, help="measuring time per cell [s]")
    p.add_argument("--quick", action="store_true", help="fewer cells (a smoke run)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--load", default="both", help="headline cells idle (0), beside one busy process (1) or both"
    )
    args = p.parse_args()
    try:
        conditions = load_conditions(args.load)
    except ValueError as exc:
        p.error(str(exc))
    with locked_out(p, args.out):
        native_ns = [1, 4, 16, 64] if args.quick else [1, 4, 16, 64, 128, 256]
        sync_ns = [4, 16] if args.quick else [4, 16, 64]
        async_ns = [2] if args.quick else [2, 4]
        results: list[dict] = []

        def cell(mode, n, name, wrap=False):
            steps = measure(
                make(mode, n, CHANNELS[name], wrap), 0 if mode == "single" else n, args.seconds, args.seed
            )
            row = {"mode": mode, "num_envs": 1 if mode == "single" else n, "channels": name, "map_wrapper": wrap,
                   "env_steps_per_s": round(steps, 1)}  # fmt: skip
            results.append(row)
            print(
                f"{mode:>7} N={row['num_envs']:>4} {name:>10}{' +map' if wrap else '     '} {steps:10.0f} steps/s",
                flush=True,
            )

        for name in CHANNELS:
            cell("single", 1, name)
            for n in native_ns:
                cell("native", n, name)
                if n >= 16:
                    cell("native_mt", n, name)
            for n in sync_ns:
                cell("sync", n, name)
            if name in ("laser", "laplace"):
                for n in async_ns:
                    cell("async", n, name)
        cell("single", 1, "laplace", wrap=True)
        for n in native_ns:
            cell("native", n, "laplace", wrap=True)
            if n >= 16:
                cell("native_mt", n, "laplace", wrap=True)
        for n in sync_ns:
            cell("sync", n, "laplace", wrap=True)
        start = async_fork_start("laplace")
        print(f"AsyncVectorEnv(2, fork) with laplace channels: first observation after {start:.2f} s")
        headline = {}
        for load in conditions:
            with cpu_load(load):
                headline["idle" if load == 0 else "load"] = headline_cells(args.seconds, args.seed, load)

        figures = headline_figures(headline.get("idle", {}), start)
        met = {k: (v <= TARGETS[k] if k.endswith("_s") and not k.endswith("per_s") else v >= TARGETS[k])
               for k, v in figures.items()}  # fmt: skip
        if "load" in headline:
            met["thread_rule_under_load"] = thread_rule(headline["load"])
        out = {
            "benchmark": "vector_throughput",
            "env_id": ENV_ID,
            "seed": args.seed,
            "seconds_per_cell": args.seconds,
            "machine": {
                "python": platform.python_version(),
                "processor": platform.machine(),
                "cpus": os.cpu_count(),
            },
            "results": results,
            "headline": headline,
            "thread_rule": f"under load every thread setting >= {THREAD_RULE:g} x the one-thread rate",
            "figures": figures,
            "targets": TARGETS,
            "meets_targets": met,
        }
        atomic_write_text(args.out, json.dumps(out, indent=2) + "\n")
        plot(results, args.out.with_suffix(".png"))
        print(json.dumps({"figures": figures, "meets_targets": met}, indent=2))
        print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


def headline_cells(seconds: float, seed: int, load: int) -> dict[str, dict[str, float]]:
    """Env-steps/s of each :data:`HEADLINE` cell at each of :data:`THREADS` (the single env: one row)."""
    cells: dict[str, dict[str, float]] = {}
    for name, (mode, n, channels, wrap) in HEADLINE.items():
        cells[name] = {}
        for threads in (1,) if mode == "single" else THREADS:
            venv = make(mode, n, CHANNELS[channels], wrap, threads)
            rate = measure(venv, 0 if mode == "single" else n, seconds, seed)
            cells[name][str(threads)] = round(rate, 1)
            print(
                f"{'load' if load else 'idle'} {name:>24} threads={threads!s:>4} {rate:10.0f} steps/s",
                flush=True,
            )
    return cells


def headline_figures(idle: dict[str, dict[str, float]], fork_start_s: float) -> dict[str, float]:
    """The figures of :data:`TARGETS` from the idle headline cells ("best": the fastest thread setting)."""
    if not idle:
        return {"async2_fork_laplace_start_s": round(fork_start_s, 2)}
    return {
        "single_laser_steps_per_s": idle["single_laser"]["1"],
        "native_laser_n256_1thread_steps_per_s": idle["native_laser_n256"]["1"],
        "native_laser_n256_2threads_steps_per_s": idle["native_laser_n256"]["2"],
        "native_laplace+_n64_best_steps_per_s": max(idle["native_laplace+_n64"].values()),
        "native_mc_dropout_n64_best_steps_per_s": max(idle["native_mc_dropout_n64"].values()),
        "native_map_laplace+_n64_best_steps_per_s": max(idle["native_map_laplace+_n64"].values()),
        "async2_fork_laplace_start_s": round(fork_start_s, 2),
    }


def thread_rule(loaded: dict[str, dict[str, float]]) -> bool:
    """Whether, under load, every thread setting of every cell reaches :data:`THREAD_RULE` x its one-thread rate."""
    return all(rate >= THREAD_RULE * rates["1"] for rates in loaded.values() for rate in rates.values())


def plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    colours = {"laser": "C0", "laplace": "C1", "laplace+": "C4", "gaussian": "C2", "mc_dropout": "C3"}
    styles = {"native": "-o", "native_mt": "-.D", "sync": "--s", "async": ":^"}
    for ax, wrap in zip(axes, (False, True), strict=True):
        for name, colour in colours.items():
            for mode, style in styles.items():
                rows = sorted((r for r in results if r["mode"] == mode and r["channels"] == name
                               and r["map_wrapper"] == wrap), key=lambda r: r["num_envs"])  # fmt: skip
                if rows:
                    ax.plot([r["num_envs"] for r in rows], [r["env_steps_per_s"] for r in rows], style,
                            color=colour, label=f"{mode} {name}")  # fmt: skip
            single = [
                r
                for r in results
                if r["mode"] == "single" and r["channels"] == name and r["map_wrapper"] == wrap
            ]
            if single:
                ax.axhline(single[0]["env_steps_per_s"], color=colour, lw=0.8, alpha=0.6)
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("number of robots N")
        ax.set_title("with the map wrapper (laplace)" if wrap else "observation channels")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=7, ncol=2)
    axes[0].set_ylabel("env-steps / s (thin lines: single env)")
    fig.suptitle(f"{ENV_ID}: env-steps per second against N (2-core machine)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    main()
