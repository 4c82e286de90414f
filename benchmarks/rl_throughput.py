"""PPO training throughput (env steps per second of ``PPO.learn``, rollouts and updates together) on the native
vector env, side by side: laser only and laplace channels; 16 robots in one process (the ``PPOParams``
defaults), 64 robots in one process, 64 robots split over two worker processes
(:class:`uncertnav_env.envs.sb3.SB3ProcessVecEnv`), and 64 robots in one process on two threads. Every configuration collects 2,048 env steps per update
(``n_steps = 2048 / N``) with the default epochs and minibatches, so only the stepping differs. Against SB3 PPO
over 8 ``DummyVecEnv`` envs (``n_steps`` 256, batch 512), the usual way to train a gymnasium env.

Seeded; writes JSON (``--out``) with the machine's load average before each measurement.

    python benchmarks/rl_throughput.py [--steps 61440] [--out benchmarks/results/rl/throughput.json]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

from _out import locked_out

from uncertnav_env.atomic import atomic_write_text

ENV_ID = "UncertNavRoomTask-v0"
TARGETS = {"laser": 10_000, "laplace": 4_000}
"""Env steps per second of PPO training the native vector env should reach."""
LAYOUTS = {"n16": (16, 1, 1), "n64": (64, 1, 1), "n64_p2": (64, 2, 1), "n64_t2": (64, 1, 2)}
"""Name -> (robots, worker processes, threads): with 2 threads the vector env's lidar kernel and network forward
run on two numba/torch threads during the rollouts, and the PPO update on two torch threads
(``TrainConfig.numba_threads`` and ``torch_threads``); the rollouts' policy forwards always run on one."""


def ppo_steps_per_s(venv, n_envs: int, steps: int, seed: int, threads: int = 1) -> float:
    """Env steps per second of ``PPO.learn(steps)`` on ``venv`` after one warm-up update, the updates on
    ``threads`` torch threads."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from uncertnav_env.rl.config import PPOParams
    from uncertnav_env.rl.training import phase_threads_callback

    venv = VecNormalize(venv, norm_obs=False)
    params = PPOParams().sb3_kwargs() | {"n_steps": 2048 // n_envs}
    model = PPO("MultiInputPolicy", venv, seed=seed, device="cpu", **params)
    model.learn(2048, callback=phase_threads_callback(threads))  # warm-up: numba, first forwards, workers
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False, callback=phase_threads_callback(threads))
    elapsed = time.perf_counter() - t0
    venv.close()
    return steps / elapsed


def dummy_vec_env_steps_per_s(env_kwargs: dict, steps: int, seed: int) -> float:
    """SB3 PPO over ``make_vec_env(ENV_ID, 8)`` (a ``DummyVecEnv`` of single envs), n_steps 256, batch 512."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(ENV_ID, 8, seed=seed, env_kwargs=env_kwargs)
    model = PPO("MultiInputPolicy", venv, n_steps=256, batch_size=512, seed=seed, device="cpu")
    model.learn(2048)
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    elapsed = time.perf_counter() - t0
    venv.close()
    return steps / elapsed


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=61_440, help="measured env steps per configuration")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/rl/throughput.json"))
    args = p.parse_args()
    with locked_out(p, args.out):
        import torch

        from uncertnav_env.envs.sb3 import sb3_vec_env

        torch.set_num_threads(1)
        rows = []
        for channels, kwargs in (("laser", {}), ("laplace", {"uncertainty": "laplace"})):
            for layout, (n, processes, threads) in LAYOUTS.items():
                load = os.getloadavg()[0]
                venv = sb3_vec_env(ENV_ID, n, processes=processes, threads=threads, **kwargs)
                rate = ppo_steps_per_s(venv, n, args.steps, args.seed, threads)
                rows.append({"channels": channels, "layout": layout, "robots": n, "processes": processes,
                             "threads": threads, "steps_per_s": rate, "load_before": load})  # fmt: skip
                print(f"{channels:8s} {layout:7s} {rate:8.0f} env-steps/s (load {load:.2f})", flush=True)
            load = os.getloadavg()[0]
            rate = dummy_vec_env_steps_per_s(kwargs, args.steps, args.seed)
            rows.append({"channels": channels, "layout": "sb3_dummyvecenv_8", "robots": 8, "processes": 1,
                         "steps_per_s": rate, "load_before": load})  # fmt: skip
            print(f"{channels:8s} dummy8  {rate:8.0f} env-steps/s (load {load:.2f})", flush=True)
        best = {
            c: max(r["steps_per_s"] for r in rows if r["channels"] == c and r["layout"] in LAYOUTS)
            for c in TARGETS
        }
        out = {
            "benchmark": "rl_throughput",
            "env_id": ENV_ID,
            "steps": args.steps,
            "seed": args.seed,
            "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
            "rows": rows,
            "targets": {
                c: {"target": t, "best": best[c], "met": bool(best[c] >= t)} for c, t in TARGETS.items()
            },
        }
        atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
