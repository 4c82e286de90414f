"""The native vector env: N robots stepped in one process, with one lidar call and one network forward for
all of them per step.

``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)`` builds
:class:`UncertNavVectorEnv` for every registered id. Each robot is a full :class:`~.uncertnav.UncertNavEnv`
(its own Pymunk space, generator, goal and episode) whose step is split in three phases: the physics and
reward of every robot, then ONE :class:`~uncertnav_env.sensing.lidar.LidarBatch` kernel call (numba; over the cores
with ``threads``) for all scans and ONE batched estimator forward (H + U, or the 50 MC Dropout passes of all scans),
then each robot's observation and info.

Equivalence: with the same seeds (``seed + i`` for robot ``i``, as gymnasium's vector envs) the observations,
rewards, flags and infos equal those of ``gymnasium.vector.SyncVectorEnv`` over N single envs: bit for bit on
the laser (each robot draws its lidar noise from its own generator) and to float tolerance on the network
channels (batched convolutions round differently). MC Dropout draws one mask set for the whole batch from a
generator seeded by every robot's draw, so its channels follow the same distribution as the single envs' but
are not equal to them.

Autoreset: gymnasium 1.x ``NEXT_STEP`` by default (the step after an episode ends resets that robot, ignores
its action and returns reward 0), or ``autoreset_mode="SameStep"`` (the robot is reset in the step that ends its
episode; ``infos["final_obs"]`` and ``infos["final_info"]`` hold what the episode ended with: what
Stable-Baselines3 expects, see :mod:`.sb3`). Time limit: ``max_episode_steps`` (the registered id's) sets
``truncated``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from uncertnav_env.envs.uncertnav import ORACLE, PROCEDURAL, UncertNavEnv, check_actions, oracle_channels
from uncertnav_env.sensing.lidar import LidarBatch
from uncertnav_env.validate import is_int
from uncertnav_env.world.loader import load_world
from uncertnav_env.world.model import World


class UncertNavVectorEnv(VectorEnv):
    """``num_envs`` :class:`~.uncertnav.UncertNavEnv` robots stepped together (module docstring).

    Args:
        num_envs: number of robots, an integer >= 1.
        max_episode_steps: time limit per episode (``None``: none); ``gymnasium.make_vec`` passes the id's.
        render_mode: ``None`` or ``"rgb_array"`` (a frame of robot 0).
        autoreset_mode: ``"NextStep"`` (default) or ``"SameStep"`` (module docstring).
        threads: threads of the batched lidar call (numba) and network forward (torch): 1 (default: the
            serial kernel, one torch thread) or more / ``"auto"`` (the cores; :class:`~uncertnav_env.sensing.lidar.LidarBatch`):
            faster on an idle machine, slower beside other busy threads (e.g. torch's during RL training).
        **env_kwargs: the :class:`~.uncertnav.UncertNavEnv` arguments, the same for every robot.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        num_envs: int,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        threads: int | str = 1,
        **env_kwargs: Any,
    ):
        if not is_int(num_envs, numpy=True) or num_envs < 1:
            raise ValueError(f"UncertNavVectorEnv: num_envs must be an integer >= 1, got {num_envs!r}")
        if max_episode_steps is not None and (
            not is_int(max_episode_steps, numpy=True) or max_episode_steps < 1
        ):
            raise ValueError(
                f"UncertNavVectorEnv: max_episode_steps must be None or an integer >= 1, got {max_episode_steps!r}"
            )
        if render_mode not in (None, "rgb_array"):
            raise ValueError(
                f"UncertNavVectorEnv: render_mode must be None or 'rgb_array', got {render_mode!r}"
            )
        try:
            self.autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise ValueError(
                f"UncertNavVectorEnv: autoreset_mode must be 'NextStep' or 'SameStep', got {autoreset_mode!r}"
            ) from None
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"UncertNavVectorEnv: autoreset_mode {self.autoreset_mode} is not supported")
        self.metadata = {**self.metadata, "autoreset_mode": self.autoreset_mode}
        world = env_kwargs.pop("world", "university_floor")
        if not (isinstance(world, World) or (isinstance(world, str) and world == PROCEDURAL)):
            world = load_world(world)  # once for all robots
        first = UncertNavEnv(world, render_mode=render_mode, **env_kwargs)
        self.envs = [first] + [UncertNavEnv(world, **env_kwargs) for _ in range(int(num_envs) - 1)]
        if not first.procedural:
            for env in self.envs[1:]:
                env.lidar = first.lidar  # read-only: one grid for all robots, the kernel's fast path
        self.num_envs = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._batch = LidarBatch(threads)
        beams = first.lidar_config.n_beams
        channels = first.uncertainty is not None
        self.poses = np.zeros((self.num_envs, 3))
        """Pose of every robot at the last observation: (N, 3) float64 (x [m], y [m], yaw [rad])."""
        self.last_scans = tuple(
            np.zeros((self.num_envs, beams), np.float32) if k < 2 or channels else None for k in range(4)
        )
        """``(x, y, y_hat, u_hat)`` of the last observation: (N, B) float32 [m] each, clipped to [0, max_range]
        (``y_hat``, ``u_hat`` None without ``uncertainty``)."""
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._all = np.arange(self.num_envs)
        self._reset_failed = False
        """Whether the last reset raised after it began resetting robots (then :meth:`step` raises)."""
        self.last_infos: list[dict[str, Any]] = []
        """The per-robot info dicts of the last reset or step (what :func:`batch_infos` batched)."""
        self.final_infos: dict[int, dict[str, Any]] = {}
        """``SameStep`` mode: robot index -> the info its episode ended with in the last step."""
        self.final_scans: dict[int, tuple] = {}
        """``SameStep`` mode: robot index -> ``(pose, (x, y, y_hat, u_hat))`` its episode ended with."""
        self.batch_info_rows = True
        """False: ``reset`` and ``step`` leave the per-robot info rows out of the returned infos (only
        ``final_obs``/``final_info`` remain); a consumer that reads :attr:`last_infos` and :attr:`final_infos`
        itself (:class:`~.sb3.SB3VecEnv`) saves batching them every step."""

    @property
    def estimator(self):
        """The estimator shared by all robots (loaded on first use, like the single env's)."""
        est = self.envs[0].estimator
        if est is not None and est is not self.envs[-1]._estimator:
            est.threads = self._batch.threads
            for env in self.envs[1:]:
                env._estimator = est
        return est

    def reset(
        self, *, seed: int | Sequence[int | None] | None = None, options: dict | Sequence | None = None
    ):
        """Reset every robot: robot ``i`` with ``seed + i`` (or ``seed[i]``) and ``options`` (or
        ``options[i]``).

        Seeds are integers >= 0 of any size (Python integers: ``2**64 - 1 + i`` neither overflows nor wraps, as
        in gymnasium's ``SyncVectorEnv``); anything else is a ``ValueError``. All or nothing: the seeds and
        every robot's options (:meth:`~.uncertnav.UncertNavEnv.check_options`: on a fixed world their places
        too) are checked before any robot changes, so a bad call raises and leaves every robot as it was. A
        failure after that (a procedural floor's places) raises too, and :meth:`step` then raises
        ``RuntimeError("step: reset failed; call reset")`` until a reset succeeds."""
        seeds = self._per_env("seed", seed, lambda s: [s + i for i in range(self.num_envs)])
        for i, s in enumerate(seeds):
            if s is not None and (not is_int(s, numpy=True) or s < 0):
                raise ValueError(
                    f"reset: seed must be None, an int >= 0 or a sequence of num_envs={self.num_envs} of those, "
                    f"got {s!r} for robot {i}"
                )
        per_options = self._per_env("options", options, lambda o: [o] * self.num_envs)
        for env, o in zip(self.envs, per_options, strict=True):
            env.check_options(o)
        self._reset_failed = True
        for env, s, o in zip(self.envs, seeds, per_options, strict=True):
            env.begin_reset(seed=None if s is None else int(s), options=o)
        self._elapsed[:] = 0
        self._autoreset[:] = False
        obs, rows = self._observe(self._all)
        self.last_infos = rows
        self._reset_failed = False
        return obs, self._batched(rows)

    def step(self, actions):
        if self._reset_failed:
            raise RuntimeError("step: reset failed; call reset")
        actions = check_actions(actions, (self.num_envs, 2))
        rewards = np.zeros(self.num_envs, dtype=np.float64)
        terminated = np.zeros(self.num_envs, dtype=bool)
        for i, env in enumerate(self.envs):
            if self._autoreset[i]:
                env.begin_reset()
                self._elapsed[i] = 0
                continue
            env.begin_step(actions[i])
            rewards[i], terminated[i] = env._step_result[:2]
            self._elapsed[i] += 1
        truncated = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is not None:
            truncated[:] = (self._elapsed >= self.max_episode_steps) & ~self._autoreset
        obs, rows = self._observe(self._all)
        done = np.flatnonzero(terminated | truncated)
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done.size:
            final_obs = [{k: v[i].copy() for k, v in obs.items()} for i in done]
            final_rows = [rows[i] for i in done]
            self.final_scans = {int(i): (self.envs[i].physics.pose, self.envs[i].last_scan) for i in done}
            for i in done:
                self.envs[i].begin_reset()
                self._elapsed[i] = 0
            new_obs, new_rows = self._observe(done)
            for key, value in new_obs.items():
                obs[key][done] = value
            for j, i in enumerate(done):
                rows[i] = new_rows[j]
            self.last_infos = rows
            self.final_infos = {int(i): final_rows[j] for j, i in enumerate(done)}
            infos = self._batched(rows)
            for j, i in enumerate(done):
                infos = self._add_info(
                    infos, {"final_obs": final_obs[j], "final_info": final_rows[j]}, int(i)
                )
        else:
            self._autoreset = terminated | truncated
            self.last_infos, self.final_infos = rows, {}
            infos = self._batched(rows)
        return obs, rewards, terminated, truncated, infos

    def _batched(self, rows: list[dict[str, Any]]) -> dict[str, Any]:
        return batch_infos(rows) if self.batch_info_rows else {}

    def _observe(self, indices: np.ndarray) -> tuple[dict[str, np.ndarray], list[dict[str, Any]]]:
        """One lidar call and one estimator forward for the robots ``indices``, then each one's observation
        (batched) and info (one dict per robot)."""
        envs = [self.envs[i] for i in indices]
        noise = [env.lidar.draw_noise(env.np_random) for env in envs]
        noise = np.vstack(noise) if noise[0].size else noise[0]
        poses = np.array([env.physics.pose for env in envs])
        x, y = self._batch.scan([env.lidar for env in envs], poses, noise)
        y_hat = u_hat = None
        est = self.estimator
        if envs[0].uncertainty == ORACLE:
            y_hat, u_hat = oracle_channels(y)
        elif est is not None:
            rng = None
            if est.stochastic:  # each robot draws its seed, as a single env does per call
                rng = np.random.default_rng([int(env.np_random.integers(0, 2**63 - 1)) for env in envs])
            y_hat, u_hat = est.predict(x, rng)
        rows = [
            env.observe(x[j], y[j], None if y_hat is None else y_hat[j], None if u_hat is None else u_hat[j])
            for j, env in enumerate(envs)
        ]
        self.poses[indices] = poses
        for full, part in zip(self.last_scans, (x, y, y_hat, u_hat), strict=True):
            if full is not None:
                full[indices] = part
        obs = {key: np.stack([o[key] for o, _ in rows]) for key in self.single_observation_space.spaces}
        return obs, [info for _, info in rows]

    def _per_env(self, name: str, value: Any, broadcast) -> list:
        """``value`` for every robot: a sequence of ``num_envs`` entries, or one value ``broadcast``."""
        if value is None:
            return [None] * self.num_envs
        if isinstance(value, dict) or np.isscalar(value):
            if name == "seed" and not is_int(value, numpy=True):
                raise ValueError(
                    f"reset: seed must be an int, a sequence of {self.num_envs} ints or None, got {value!r}"
                )
            return list(broadcast(int(value) if name == "seed" else value))
        values = list(value)
        if len(values) != self.num_envs:
            raise ValueError(
                f"reset: {name} must be one value or a sequence of num_envs={self.num_envs} values, "
                f"got {len(values)}"
            )
        return values

    def render(self):
        if self.render_mode is None:
            gym.logger.warn('render() called without a render_mode (use render_mode="rgb_array")')
            return None
        return self.envs[0].render_frame()

    def close_extras(self, **kwargs):
        for env in self.envs:
            env.close()


def batch_infos(infos: list[dict[str, Any]]) -> dict[str, Any]:
    """The per-robot ``infos`` (same keys, types and shapes: the env's contract) batched as gymnasium's
    vector envs do (``VectorEnv._add_info``): an array per key (object arrays for strings), nested dicts
    recursively, and a ``"_key"`` mask per key (all True)."""
    out: dict[str, Any] = {}
    n = len(infos)
    for key, first in infos[0].items():
        values = [info[key] for info in infos]
        if isinstance(first, dict):
            out[key] = batch_infos(values)
        elif isinstance(first, np.ndarray):
            out[key] = np.stack(values)
        elif type(first) in (int, float, bool) or isinstance(first, np.number):
            out[key] = np.array(values, dtype=type(first))
        else:
            array = np.empty(n, dtype=object)
            array[:] = values
            out[key] = array
        out["_" + key] = np.ones(n, dtype=bool)
    return out


def make_vector_env(num_envs: int, **kwargs: Any) -> UncertNavVectorEnv:
    """The ``vector_entry_point`` of every registered id (``gymnasium.make_vec`` passes the id's kwargs)."""
    return UncertNavVectorEnv(num_envs, **kwargs)


__all__ = ["UncertNavVectorEnv", "make_vector_env"]
