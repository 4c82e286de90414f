"""Env-steps per second against the number of robots N, side by side in one run: a single env, gymnasium's
SyncVectorEnv and AsyncVectorEnv over single envs, and the native vector env (one lidar call and one network
forward per step for all robots; ``native`` on one thread, ``native_mt`` with ``threads="auto"``), for laser-only, laplace, gaussian and mc_dropout channels and with the map
wrapper; plus the start-up time of AsyncVectorEnv(2) with channels under fork.

Seeded; writes JSON (``--out``) and a PNG plot beside it. Robots drive random forward-biased actions with
``collision="continue"`` on the default floor, so every step costs a full physics step and scan.

    python benchmarks/vector_throughput.py [--quick] [--out benchmarks/results/vector_throughput.json]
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
from _out import locked_out

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.envs.map_wrapper import UncertaintyMapVectorWrapper, UncertaintyMapWrapper

ENV_ID = "UncertNav-v0"
CHANNELS = {"laser": None, "laplace": "laplace", "gaussian": "gaussian", "mc_dropout": "mc_dropout"}
TARGETS = {
    "native_laser_best_steps_per_s": 40_000,
    "native_laplace_n64_steps_per_s": 10_000,
    "native_mc_dropout_n64_steps_per_s": 1_000,
    "native_map_laplace_n64_steps_per_s": 2_000,
    "async2_fork_laplace_start_s": 10.0,
}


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


def make(mode: str, n: int, channels: str | None, wrap: bool):
    kwargs = {"collision": "continue"} | ({"uncertainty": channels} if channels else {})
    if mode == "single":
        env = gym.make(ENV_ID, **kwargs)
        return UncertaintyMapWrapper(env) if wrap else env
    if mode in ("native", "native_mt"):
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
    args = p.parse_args()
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

        figures = headline_figures(results, start)
        met = {k: (v <= TARGETS[k] if k.endswith("_s") and not k.endswith("per_s") else v >= TARGETS[k])
               for k, v in figures.items()}  # fmt: skip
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
            "figures": figures,
            "targets": TARGETS,
            "meets_targets": met,
        }
        atomic_write_text(args.out, json.dumps(out, indent=2) + "\n")
        plot(results, args.out.with_suffix(".png"))
        print(json.dumps({"figures": figures, "meets_targets": met}, indent=2))
        print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


def headline_figures(results: list[dict], fork_start_s: float) -> dict[str, float]:
    """The figures of :data:`TARGETS`: best native rates (over N, or at N = 64) and the fork start-up time."""

    def best(channels, wrap=False, n=None):
        rows = [
            r
            for r in results
            if r["mode"].startswith("native") and r["channels"] == channels and r["map_wrapper"] == wrap
        ]
        rows = [r for r in rows if n is None or r["num_envs"] == n]
        return max(r["env_steps_per_s"] for r in rows)

    return {
        "native_laser_best_steps_per_s": best("laser"),
        "native_laplace_n64_steps_per_s": best("laplace", n=64),
        "native_mc_dropout_n64_steps_per_s": best("mc_dropout", n=64),
        "native_map_laplace_n64_steps_per_s": best("laplace", True, 64),
        "async2_fork_laplace_start_s": round(fork_start_s, 2),
    }


def plot(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5), sharey=True)
    colours = {"laser": "C0", "laplace": "C1", "gaussian": "C2", "mc_dropout": "C3"}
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
