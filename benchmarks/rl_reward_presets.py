"""Which reward settings does PPO learn the room-level preset with? One seeded PPO run (``uncertnav_env.rl.config``
defaults: 16 robots, rewards normalised, observations not) on ``UncertNavRoomTask-v0`` per reward variant, then
a deterministic and a stochastic evaluation on 100 seeded tasks of the preset (collisions end the episode there
whatever the training reward; the same tasks for every variant).

Variants (training env options; the rest as the preset):

* ``paper_penalty``: collision -10 ends the episode, straight-line progress (the paper-style ids' reward);
* ``euclidean``: collision -1 ends the episode, straight-line progress;
* ``geodesic_paper_penalty``: collision -10, progress along the shortest free path;
* ``geodesic``: collision -1, progress along the shortest free path (the preset's defaults);
* ``continue``: collisions do not end the episode and cost nothing (the robot slides along);
* ``continue_penalty``: collisions do not end the episode and cost 0.1 per contact step.

Each call runs one variant and merges its record into ``--out`` (keyed by variant, channels and steps; ``--out`` is
locked while a call runs, so a second call on the same file fails at once instead of losing a record):

    python benchmarks/rl_reward_presets.py --variant geodesic [--uncertainty oracle] [--steps 400000] [--seed 0]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from _out import locked_out

ENV_ID = "UncertNavRoomTask-v0"
VARIANTS = {
    "paper_penalty": {"collision_penalty": 10.0, "progress": "euclidean"},
    "euclidean": {"collision_penalty": 1.0, "progress": "euclidean"},
    "geodesic_paper_penalty": {"collision_penalty": 10.0, "progress": "geodesic"},
    "geodesic": {"collision_penalty": 1.0, "progress": "geodesic"},
    "continue": {"collision": "continue", "collision_penalty": 0.0, "progress": "euclidean"},
    "continue_penalty": {"collision": "continue", "collision_penalty": 0.1, "progress": "euclidean"},
}
EVAL_SEED = 20_000
EVAL_EPISODES = 100


def run(variant: str, uncertainty: str | None, steps: int, seed: int) -> dict:
    from uncertnav_env.rl.config import TrainConfig
    from uncertnav_env.rl.run_evaluation import evaluate_run
    from uncertnav_env.rl.training import train

    kwargs = dict(VARIANTS[variant]) | ({"uncertainty": uncertainty} if uncertainty else {})
    config = TrainConfig(env_id=ENV_ID, env_kwargs=kwargs, total_steps=steps, seed=seed, eval_every=0,
                         eval_episodes=20, checkpoint_every=0, tensorboard=False)  # fmt: skip
    with tempfile.TemporaryDirectory() as folder:
        t0 = time.perf_counter()
        trained = train(config, Path(folder) / "run", progress=False)
        evaluations = {}
        for deterministic in (True, False):
            summary = evaluate_run(
                Path(folder) / "run",
                env_kwargs={"uncertainty": uncertainty} if uncertainty else {},  # the preset's own rewards
                episodes=EVAL_EPISODES,
                seed=EVAL_SEED,
                deterministic=deterministic,
            ).summary()
            evaluations["deterministic" if deterministic else "stochastic"] = {
                "success": summary["success"]["rate"],
                "collision": summary["collision"]["rate"],
                "timeout": summary["timeout"]["rate"],
                "collision_by_obstacle": {k: v["count"] for k, v in summary["collision_by_obstacle"].items()},
            }
    return {"variant": variant, "env_kwargs": kwargs, "seed": seed, "steps": trained["steps"],
            "env_steps_per_s": trained["env_steps_per_s"], "wall_s": time.perf_counter() - t0,
            "load_average": os.getloadavg()[0], "evaluation": evaluations}  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--variant", required=True, choices=list(VARIANTS))
    p.add_argument("--uncertainty", choices=["laplace", "gaussian", "oracle"], default=None)
    p.add_argument("--steps", type=int, default=400_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/rl/reward_presets.json"))
    args = p.parse_args()
    with locked_out(p, args.out):
        import torch

        from uncertnav_env.atomic import atomic_write_text

        torch.set_num_threads(1)
        record = run(args.variant, args.uncertainty, args.steps, args.seed)
        print(json.dumps(record), flush=True)
        data = json.loads(args.out.read_text()) if args.out.exists() else {
            "benchmark": "rl_reward_presets", "env_id": ENV_ID, "eval_seed": EVAL_SEED,
            "eval_episodes": EVAL_EPISODES, "runs": {}}  # fmt: skip
        key = f"{args.variant}/{args.uncertainty or 'laser'}/{args.steps}/seed{args.seed}"
        data["runs"][key] = record
        atomic_write_text(args.out, json.dumps(data, indent=1) + "\n")
        print(f"wrote {args.out} [{key}]")


if __name__ == "__main__":
    main()
