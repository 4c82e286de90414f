"""Stable-Baselines3 adapter of the native vector env (needs ``stable-baselines3``: the ``rl`` extra).

```python
import gymnasium as gym
from stable_baselines3 import PPO
import uncertnav_env
from uncertnav_env.envs.sb3 import SB3VecEnv

venv = SB3VecEnv(gym.make_vec("UncertNavRoomTask-v0", num_envs=16, vectorization_mode="vector_entry_point",
                              autoreset_mode="SameStep"))
PPO("MultiInputPolicy", venv).learn(100_000)
```

SB3 resets a finished env inside the step that ends it and passes the last observation of the episode as
``infos[i]["terminal_observation"]`` (and ``"TimeLimit.truncated"`` for time-outs): the adapter needs the vector
env in ``SameStep`` autoreset mode (:func:`sb3_vec_env` builds one). Infos are the per-robot dicts of the env.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from uncertnav_env.envs.vector import UncertNavVectorEnv


class SB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over an :class:`~uncertnav_env.envs.vector.UncertNavVectorEnv` in ``SameStep``
    autoreset mode (seeds given with :meth:`seed` apply at the next :meth:`reset`, robot ``i`` gets
    ``seed + i``)."""

    def __init__(self, venv: gym.vector.VectorEnv):
        base = venv.unwrapped
        if not isinstance(base, UncertNavVectorEnv):
            raise ValueError(f"SB3VecEnv: expected an UncertNavVectorEnv, got {type(base).__name__}")
        if base.autoreset_mode != AutoresetMode.SAME_STEP:
            raise ValueError(
                "SB3VecEnv: the vector env must be made with autoreset_mode='SameStep' (SB3 resets finished "
                "envs in the same step)"
            )
        self.venv = venv
        self.render_mode = base.render_mode
        super().__init__(base.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None

    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else self._seeds
        options = self._options if any(self._options) else None
        obs, _ = self.venv.reset(seed=seeds, options=options)
        self.reset_infos = [dict(info) for info in self.venv.unwrapped.last_infos]
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        rows = [dict(info) for info in self.venv.unwrapped.last_infos]
        dones = terminated | truncated
        for i in np.flatnonzero(dones):
            rows[i] = dict(self.venv.unwrapped.final_infos[i])
            rows[i]["terminal_observation"] = infos["final_obs"][i]
            rows[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            self.reset_infos[i] = dict(self.venv.unwrapped.last_infos[i])
        return obs, rewards.astype(np.float32), dones, rows

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [env.render_frame() for env in self.venv.unwrapped.envs]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(env, attr_name) for env in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for env in self._targets(indices):
            setattr(env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs):
        return [getattr(env, method_name)(*method_args, **method_kwargs) for env in self._targets(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._targets(indices)]  # the robots are bare envs

    def _targets(self, indices: VecEnvIndices):
        envs = self.venv.unwrapped.envs
        return [envs[i] for i in self._get_indices(indices)]


def sb3_vec_env(env_id: str, num_envs: int, **kwargs: Any) -> SB3VecEnv:
    """``SB3VecEnv(gymnasium.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point",
    autoreset_mode="SameStep", **kwargs))``."""
    venv = gym.make_vec(
        env_id,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode="SameStep",
        **kwargs,
    )
    return SB3VecEnv(venv)
