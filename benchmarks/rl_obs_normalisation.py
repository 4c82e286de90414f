"""Does running observation normalisation help PPO on the [0, 1]-scaled task presets? Two otherwise identical
seeded PPO runs on ``UncertNavRoomTask-v0`` (16 robots, collisions not ending the episode and not penalised, so
that only the goal-seeking is learned), with and without ``VecNormalize(norm_obs=...)`` (rewards normalised in
both); success rate of the last 100 training episodes every 50k env steps.

    python benchmarks/rl_obs_normalisation.py [--steps 200000] [--out benchmarks/results/rl/obs_normalisation.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from _out import locked_out
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.envs.sb3 import sb3_vec_env

ENV_ID = "UncertNavRoomTask-v0"
ENV_KWARGS = {"collision": "continue", "collision_penalty": 0.0}


def run(norm_obs: bool, steps: int, seed: int) -> dict:
    venv = VecNormalize(VecMonitor(sb3_vec_env(ENV_ID, 16, **ENV_KWARGS)), norm_obs=norm_obs)
    venv.seed(seed)
    model = PPO("MultiInputPolicy", venv, n_steps=128, batch_size=512, n_epochs=5, seed=seed, device="cpu")
    curve, t0 = [], time.perf_counter()
    while model.num_timesteps < steps:
        model.learn(50_000, reset_num_timesteps=False)
        success = float(np.mean(model.ep_success_buffer)) if model.ep_success_buffer else 0.0
        curve.append({"steps": model.num_timesteps, "success_last_100_episodes": success})
        print(f"norm_obs={norm_obs} {model.num_timesteps:>8} steps: success {success:.2f}", flush=True)
    venv.close()
    return {"norm_obs": norm_obs, "curve": curve, "wall_s": time.perf_counter() - t0}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/rl/obs_normalisation.json"))
    args = p.parse_args()
    with locked_out(p, args.out):
        torch.set_num_threads(1)
        runs = [run(norm, args.steps, args.seed) for norm in (True, False)]
        out = {"benchmark": "rl_obs_normalisation", "env_id": ENV_ID, "env_kwargs": ENV_KWARGS, "seed": args.seed,
               "runs": runs}  # fmt: skip
        atomic_write_text(args.out, json.dumps(out, indent=1) + "\n")
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
