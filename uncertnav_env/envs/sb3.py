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
env in ``SameStep`` autoreset mode (:func:`sb3_vec_env` builds one). Infos are the per-robot dicts of the env (made from the vector env's batched infos).

:class:`SB3ProcessVecEnv` (``sb3_vec_env(..., processes=K)``) splits the robots over K worker processes, each
stepping a native vector env of its share, so that the physics and lidar of the robots use K cores while
the learner waits for their step; its results equal one native vector env's of all the robots (robot i is
seeded with ``seed + i`` either way). It pays only with cores to spare: on 2 cores PPO trained 64 robots at
7,006 env-steps/s over two workers against 9,130 in one process (``benchmarks/rl_throughput.py``), since the
learner's forward and update leave the workers idle and the pipes carry every robot's info dict.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from uncertnav_env.envs.vector import UncertNavVectorEnv, info_rows
from uncertnav_env.validate import is_int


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
        obs, infos = self.venv.reset(seed=seeds, options=options)
        self.reset_infos = info_rows(infos, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        rows = info_rows(infos, self.num_envs)
        dones = terminated | truncated
        for i in np.flatnonzero(dones).tolist():
            self.reset_infos[i] = rows[i]
            rows[i] = dict(self.venv.unwrapped.final_infos[i])
            rows[i]["terminal_observation"] = infos["final_obs"][i]
            rows[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, rewards.astype(np.float32), dones, rows

    def close(self) -> None:
        self.venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        base = self.venv.unwrapped
        return [base.sync(i).render_frame() for i in range(self.num_envs)]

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
        base = self.venv.unwrapped
        return [base.sync(i) for i in self._get_indices(indices)]


def sb3_vec_env(
    env_id: str,
    num_envs: int,
    map_wrapper: dict[str, Any] | None = None,
    processes: int = 1,
    start_method: str | None = None,
    **kwargs: Any,
) -> VecEnv:
    """An SB3 ``VecEnv`` of ``num_envs`` robots of ``env_id`` (env options ``kwargs``): with ``processes=1``
    ``SB3VecEnv(gymnasium.make_vec(env_id, num_envs, vectorization_mode="vector_entry_point",
    autoreset_mode="SameStep", **kwargs))``, under the uncertainty-map vector wrapper when ``map_wrapper`` (its
    arguments, :class:`~uncertnav_env.envs.map_wrapper.UncertaintyMapVectorWrapper`) is given; with more, an
    :class:`SB3ProcessVecEnv` of as many worker processes, started with ``start_method``."""
    if processes != 1:
        return SB3ProcessVecEnv(env_id, num_envs, processes, map_wrapper, start_method, **kwargs)
    venv = gym.make_vec(
        env_id,
        num_envs=num_envs,
        vectorization_mode="vector_entry_point",
        autoreset_mode="SameStep",
        **kwargs,
    )
    if map_wrapper is not None:
        from uncertnav_env.envs.map_wrapper import UncertaintyMapVectorWrapper

        venv = UncertaintyMapVectorWrapper(venv, **map_wrapper)
    return SB3VecEnv(venv)


WORKER_TIMEOUT_S = 600.0
"""Longest wait [s] for one reply of a worker process before :class:`SB3ProcessVecEnv` gives up."""


def _worker(remote, parent_remote, env_id: str, num_envs: int, map_wrapper, kwargs: dict[str, Any]) -> None:
    """One worker process of :class:`SB3ProcessVecEnv`: a native SB3 vector env of its robots, driven by
    ``(command, data)`` messages; every reply is ``(ok, payload)``, a failure's payload its traceback."""
    parent_remote.close()
    venv = None
    try:
        venv = sb3_vec_env(env_id, num_envs, map_wrapper, **kwargs)
        remote.send((True, (venv.observation_space, venv.action_space, venv.render_mode)))
        while True:
            command, data = remote.recv()
            if command == "close":
                break
            try:
                if command == "step":
                    venv.step_async(data)
                    reply = venv.step_wait()
                elif command == "reset":
                    venv._seeds, venv._options = data
                    reply = (venv.reset(), venv.reset_infos)
                else:  # "call": a VecEnv method on this worker's robots
                    name, args, method_kwargs = data
                    reply = getattr(venv, name)(*args, **method_kwargs)
            except Exception:
                remote.send((False, traceback.format_exc()))
            else:
                remote.send((True, reply))
    except Exception:
        remote.send((False, traceback.format_exc()))
    except KeyboardInterrupt:
        pass
    finally:
        if venv is not None:
            venv.close()
        remote.close()


class SB3ProcessVecEnv(VecEnv):
    """An SB3 ``VecEnv`` of ``num_envs`` robots of ``env_id`` split over ``processes`` worker processes, each
    an :class:`SB3VecEnv` of its (contiguous) share: worker k steps robots ``shares[k]``. Steps, resets, seeds
    and infos equal those of one :class:`SB3VecEnv` of all the robots. ``start_method``: a
    :mod:`multiprocessing` start method (default ``"forkserver"`` where available, else ``"spawn"``; the
    workers import the package afresh and load any network themselves). A worker that fails raises
    ``RuntimeError`` with its traceback; one that dies or stays silent for :data:`WORKER_TIMEOUT_S` raises
    ``RuntimeError`` naming it."""

    def __init__(
        self,
        env_id: str,
        num_envs: int,
        processes: int = 2,
        map_wrapper: dict[str, Any] | None = None,
        start_method: str | None = None,
        **kwargs: Any,
    ):
        if not is_int(processes) or not 1 <= processes <= num_envs:
            raise ValueError(
                f"SB3ProcessVecEnv: processes must be an integer in [1, num_envs={num_envs}], got {processes!r}"
            )
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        if start_method == "forkserver":  # the server imports the env once; each worker forks from it
            ctx.set_forkserver_preload(["uncertnav_env.envs.vector"])
        self.shares = [share.tolist() for share in np.array_split(np.arange(num_envs), processes)]
        self._remotes, self._processes = [], []
        for share in self.shares:
            remote, work_remote = ctx.Pipe()
            args = (work_remote, remote, env_id, len(share), map_wrapper, kwargs)
            process = ctx.Process(
                target=_worker, args=args, daemon=True, name=f"uncertnav-sb3-worker-{len(self._processes)}"
            )
            process.start()
            work_remote.close()
            self._remotes.append(remote)
            self._processes.append(process)
        try:
            observation_space, action_space, self.render_mode = self._gather()[0]
        except Exception:
            self.close()
            raise
        super().__init__(num_envs, observation_space, action_space)
        self._closed = False

    def _gather(self, workers: Sequence[int] | None = None) -> list[Any]:
        replies = []
        for k in range(len(self._remotes)) if workers is None else workers:
            remote, process = self._remotes[k], self._processes[k]
            waited = 0.0
            while not remote.poll(1.0):
                waited += 1.0
                if not process.is_alive() or waited >= WORKER_TIMEOUT_S:
                    state = "died" if not process.is_alive() else f"sent nothing for {WORKER_TIMEOUT_S:.0f} s"
                    raise RuntimeError(f"SB3ProcessVecEnv: worker {k} (robots {self.shares[k]}) {state}")
            ok, payload = remote.recv()
            if not ok:
                raise RuntimeError(
                    f"SB3ProcessVecEnv: worker {k} (robots {self.shares[k]}) failed:\n{payload}"
                )
            replies.append(payload)
        return replies

    def reset(self):
        for remote, share in zip(self._remotes, self.shares, strict=True):
            remote.send(("reset", ([self._seeds[i] for i in share], [self._options[i] for i in share])))
        replies = self._gather()
        self.reset_infos = [info for _, infos in replies for info in infos]
        self._reset_seeds()
        self._reset_options()
        return _concatenate([obs for obs, _ in replies])

    def step_async(self, actions: np.ndarray) -> None:
        for remote, share in zip(self._remotes, self.shares, strict=True):
            remote.send(("step", actions[share[0] : share[-1] + 1]))

    def step_wait(self):
        replies = self._gather()
        obs = _concatenate([r[0] for r in replies])
        rewards, dones = (np.concatenate([r[k] for r in replies]) for k in (1, 2))
        return obs, rewards, dones, [info for r in replies for info in r[3]]

    def close(self) -> None:
        if getattr(self, "_closed", False):
            return
        self._closed = True
        for remote, process in zip(self._remotes, self._processes, strict=True):
            if process.is_alive():
                try:
                    remote.send(("close", None))
                except (BrokenPipeError, OSError):
                    pass
            process.join(10.0)
            if process.is_alive():
                process.terminate()
            remote.close()

    def _call(self, name: str, indices: VecEnvIndices, *args: Any, **kwargs: Any) -> list[Any]:
        """``name(*args, indices=local, **kwargs)`` on the workers holding ``indices``, results in their order."""
        wanted = self._get_indices(indices)
        calls = []
        for k, share in enumerate(self.shares):
            local = [share.index(i) for i in wanted if i in share]
            if local:
                self._remotes[k].send(("call", (name, args, {**kwargs, "indices": local})))
                calls.append(k)
        results = self._gather(calls)
        return [value for result in results for value in (result or [])]

    def get_images(self) -> Sequence[np.ndarray | None]:
        for remote in self._remotes:
            remote.send(("call", ("get_images", (), {})))
        return [image for images in self._gather() for image in images]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", indices, attr_name)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._call("set_attr", indices, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs):
        return self._call("env_method", indices, method_name, *method_args, **method_kwargs)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]  # the robots are bare envs


def _concatenate(parts: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    return {key: np.concatenate([p[key] for p in parts]) for key in parts[0]}
