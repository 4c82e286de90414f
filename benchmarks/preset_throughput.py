"""Native vector env speed per task preset: env steps per second of 64 robots (laplace channels, two threads, as
the RL baselines train) driving noisy forward actions, how often their episodes end, and what one reset costs
(start, goal, the geodesic fields of the reward and of the waypoint plan). Explains why a preset trains slower
than another: on a floor, every reset computes navfn fields over the floor.

    python benchmarks/preset_throughput.py [--seconds 15] [--out benchmarks/results/rl/preset_throughput.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from _out import locked_out

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.atomic import atomic_write_text

PRESETS = ("UncertNavRoomTask-v0", "UncertNavFloorTask-v0", "UncertNavFloorGuidedTask-v0")
ROBOTS = 64
RESETS = 100


def vector_rate(env_id: str, seconds: float, seed: int) -> dict:
    """Env steps/s and episode ends per 1,000 robot steps of the native vector env of ``env_id``."""
    venv = gym.make_vec(
        env_id, num_envs=ROBOTS, vectorization_mode="vector_entry_point", uncertainty="laplace", threads=2
    )
    venv.reset(seed=seed)
    rng = np.random.default_rng(seed)
    forward = np.tile(np.float32([0.6, 0.0]), (ROBOTS, 1))
    for _ in range(20):  # warm-up: numba and torch
        venv.step(forward + rng.normal(0, 0.3, (ROBOTS, 2)).astype(np.float32))
    steps = ends = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, terminated, truncated, _ = venv.step(
            forward + rng.normal(0, 0.3, (ROBOTS, 2)).astype(np.float32)
        )
        steps += ROBOTS
        ends += int((terminated | truncated).sum())
    elapsed = time.perf_counter() - start
    venv.close()
    return {"env_steps_per_s": steps / elapsed, "episode_ends_per_1k_steps": 1000.0 * ends / steps}


def reset_ms(env_id: str, seed: int) -> float:
    """Mean wall time [ms] of one ``reset`` of a single env of ``env_id`` (laser only)."""
    env = gym.make(env_id)
    env.reset(seed=seed)
    start = time.perf_counter()
    for i in range(RESETS):
        env.reset(seed=seed + 1 + i)
    return 1e3 * (time.perf_counter() - start) / RESETS


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seconds", type=float, default=15.0, help="measuring time per preset [s]")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/rl/preset_throughput.json"))
    args = parser.parse_args()
    with locked_out(parser, args.out):
        rows = {}
        for env_id in PRESETS:
            rows[env_id] = {
                **vector_rate(env_id, args.seconds, args.seed),
                "reset_ms": reset_ms(env_id, args.seed),
            }
            row = rows[env_id]
            print(
                f"{env_id}: {row['env_steps_per_s']:,.0f} env-steps/s, {row['episode_ends_per_1k_steps']:.1f} "
                f"episode ends per 1k steps, reset {row['reset_ms']:.1f} ms"
            )
        record = {
            "robots": ROBOTS,
            "uncertainty": "laplace",
            "threads": 2,
            "seconds": args.seconds,
            "presets": rows,
        }
        atomic_write_text(args.out, json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    main()
