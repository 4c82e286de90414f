"""The envs of a training run: the SB3 vector env the robots train in (the native batched vector env under
``VecMonitor``) and the single env a run is evaluated on (its id, world and options, without curriculum, with
its uncertainty-map wrapper)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from uncertnav_env.evaluation import check_env_options, make_env, registered_id, to_jsonable
from uncertnav_env.rl.config import TrainConfig


def training_env_kwargs(config: TrainConfig) -> dict[str, Any]:
    """The env options of ``config``, with its ``world`` when given."""
    kwargs = dict(config.env_kwargs)
    if config.world is not None:
        kwargs["world"] = config.world
    return kwargs


def make_training_env(config: TrainConfig):
    """SB3 ``VecEnv`` of ``config.n_envs`` robots of ``config.env_id`` with its env options: the native batched
    vector env (:func:`uncertnav_env.envs.sb3.sb3_vec_env`, one lidar call and one network forward for all
    robots of a process, on ``numba_threads`` threads, split over ``processes`` worker processes), with the
    uncertainty-map vector wrapper when ``map_wrapper`` is given, under SB3's ``VecMonitor``; robot i is seeded
    with ``seed + i`` at the first reset. ValueError naming the option for an unknown id or env option."""
    from stable_baselines3.common.vec_env import VecMonitor

    from uncertnav_env.envs.sb3 import sb3_vec_env

    env_kwargs = training_env_kwargs(config)
    check_env_options(config.env_id, env_kwargs)
    venv = sb3_vec_env(config.env_id, config.n_envs, config.map_wrapper, config.processes,
                       threads=config.numba_threads, **env_kwargs)  # fmt: skip
    venv = VecMonitor(venv)
    venv.seed(config.seed)
    return venv


def make_evaluation_env(
    config: TrainConfig, env_id: str | None = None, world: str | None = None, env_kwargs=None
):
    """The single env a run is evaluated on: its id, world and options (without curriculum) unless given,
    with its map wrapper."""
    from uncertnav_env.envs.map_wrapper import UncertaintyMapWrapper

    env_id = env_id or config.env_id
    kwargs = dict(config.env_kwargs) if env_kwargs is None else dict(env_kwargs)
    world = world if world is not None else config.world
    if world is not None:
        kwargs["world"] = world
    kwargs = evaluation_env_kwargs(env_id, kwargs)
    env = make_env(env_id, **kwargs)
    if config.map_wrapper is not None:
        env = UncertaintyMapWrapper(env, **config.map_wrapper)
    return env, {"env_id": env_id, "env_kwargs": to_jsonable(kwargs)}


def evaluation_env_kwargs(env_id: str, env_kwargs: dict[str, Any]) -> dict[str, Any]:
    """The training env options for evaluation: without a curriculum (the full goal-distance band)."""
    kwargs = dict(env_kwargs)
    spec_kwargs = gym.spec(registered_id(env_id)).kwargs
    if kwargs.get("curriculum", spec_kwargs.get("curriculum", False)):
        kwargs["curriculum"] = False
    return kwargs
