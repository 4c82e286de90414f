"""The evaluation of a trained run: its policy on the env it was trained on (or another id, world or options),
over seeded episodes (:func:`uncertnav_env.evaluation.evaluate_env`), for SB3 and RLlib runs alike;
``uncertnav-rl eval`` and ``uncertnav-rl report`` run it."""

from __future__ import annotations

import os
from typing import Any

from uncertnav_env.evaluation import Evaluation, evaluate_env
from uncertnav_env.rl.checkpoints import checkpoint_dir, checkpoint_state, load_policy
from uncertnav_env.rl.config import TrainConfig
from uncertnav_env.rl.envs import make_evaluation_env
from uncertnav_env.rl.rllib import evaluate_rllib_run, is_rllib_run
from uncertnav_env.threads import ThreadBudget


def evaluate_run(
    path: str | os.PathLike[str],
    *,
    env_id: str | None = None,
    world: str | None = None,
    env_kwargs: dict[str, Any] | None = None,
    episodes: int = 50,
    seed: int | None = None,
    deterministic: bool = True,
    progress: bool = False,
) -> Evaluation:
    """Evaluate the trained policy of a run or checkpoint folder, an SB3 or an RLlib one
    (:func:`uncertnav_env.rl.rllib.evaluate_rllib_run`); the env id, world and env options default to the run's
    (without curriculum), ``seed`` to its ``eval_seed``. Sets torch's thread count to at most the run's
    ``torch_threads`` (1 by default: one-observation forwards are 10x slower with two threads on a busy 2-core
    machine; more only while other processes leave the cores free, :mod:`uncertnav_env.threads`)."""
    if is_rllib_run(path):
        return evaluate_rllib_run(path, env_id=env_id, world=world, env_kwargs=env_kwargs, episodes=episodes,
                                  seed=seed, deterministic=deterministic, progress=progress)  # fmt: skip
    import torch

    policy = load_policy(path)
    state = checkpoint_state(checkpoint_dir(path))
    config = TrainConfig.from_dict(state["config"])
    torch.set_num_threads(ThreadBudget(config.torch_threads, "torch_threads").now())
    env, setup = make_evaluation_env(config, env_id, world, env_kwargs)
    try:
        return evaluate_env(
            policy,
            env,
            episodes=episodes,
            seed=config.eval_seed if seed is None else seed,
            deterministic=deterministic,
            progress=progress,
            setup=setup,
        )
    finally:
        env.close()
