"""The native vector env: N robots whose state lives in arrays, each phase of a step one batched operation.

``gymnasium.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)`` builds
:class:`UncertNavVectorEnv` for every registered id. Per step:

1. the actions are checked, clipped and scaled as arrays;
2. the kinematics and clearance test of every robot clear of obstacles run in ONE compiled call
   (:func:`~uncertnav_env.physics.drive_free_batch`); only robots whose step may touch a solid (or that rest
   against one) go through their Pymunk :class:`~uncertnav_env.physics.Physics` (exact contacts and material
   attribution);
3. goal distances, the geodesic reward potentials (:mod:`.goal_potentials`), rewards, flags and time limits are
   array operations;
4. ONE noise call (:mod:`uncertnav_env.sensing.noise`), ONE lidar kernel call for all scans and ONE batched
   estimator forward (H + U, or the MC Dropout passes of all scans); observations and infos are built as batch
   arrays once, with no per-robot dicts.

Each robot keeps a :class:`~.uncertnav.UncertNavEnv` for what is rare and per episode: resets (start, goal,
procedural floors, curriculum), the geodesic reward field and the waypoint plan. Its attributes are brought up to
date from the arrays only when read through :meth:`UncertNavVectorEnv.sync` (rendering and SB3's ``get_attr``
do so); the arrays :attr:`~UncertNavVectorEnv.poses` and :attr:`~UncertNavVectorEnv.last_scans` hold the state of
the last observation.

Equivalence: with the same seeds (``seed + i`` for robot ``i``, as gymnasium's vector envs) the observations,
rewards, flags and infos equal those of ``gymnasium.vector.SyncVectorEnv`` over N single envs: bit for bit on
the laser (each robot's lidar noise is its own counter-based stream) and to float tolerance on the network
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

import math
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit

from uncertnav_env.envs.goal_potentials import GoalFieldBatch
from uncertnav_env.envs.uncertnav import (
    ORACLE,
    PROCEDURAL,
    WAYPOINT_REACH,
    UncertNavEnv,
    check_actions,
    oracle_channels,
)
from uncertnav_env.physics import drive_free_batch
from uncertnav_env.sensing.lidar import LidarBatch
from uncertnav_env.sensing.noise import scan_noise
from uncertnav_env.validate import is_int
from uncertnav_env.world.loader import load_world
from uncertnav_env.world.model import World

_TERMS = ("progress", "time", "success", "collision")
"""The keys of ``info["reward_terms"]``."""


class UncertNavVectorEnv(VectorEnv):
    """``num_envs`` robots of :class:`~.uncertnav.UncertNavEnv` stepped together as arrays (module docstring).

    Args:
        num_envs: number of robots, an integer >= 1.
        max_episode_steps: time limit per episode (``None``: none); ``gymnasium.make_vec`` passes the id's.
        render_mode: ``None`` or ``"rgb_array"`` (a frame of robot 0).
        autoreset_mode: ``"NextStep"`` (default) or ``"SameStep"`` (module docstring).
        threads: at most this many threads for the batched lidar call (numba) and network forward: ``"auto"``
            (default: the usable cores) or an integer >= 1; fewer while other processes keep the cores busy
            (:class:`~uncertnav_env.threads.ThreadBudget`, re-checked every 2 s), so no setting is slower than
            one thread on a loaded machine. The results are the same on any number of threads.
        **env_kwargs: the :class:`~.uncertnav.UncertNavEnv` arguments, the same for every robot.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        num_envs: int,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        threads: int | str = "auto",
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
        self.num_envs = n = int(num_envs)
        self.max_episode_steps = max_episode_steps
        self.render_mode = render_mode
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(self.single_observation_space, n)
        self.action_space = batch_space(self.single_action_space, n)
        self._batch = LidarBatch(threads)
        self._lidars = [env.lidar for env in self.envs]
        beams = first.lidar_config.n_beams
        channels = first.uncertainty is not None
        self.poses = np.zeros((n, 3))
        """Pose of every robot at the last observation: (N, 3) float64 (x [m], y [m], yaw [rad])."""
        self.last_scans = tuple(
            np.zeros((n, beams), np.float32) if k < 2 or channels else None for k in range(4)
        )
        """``(x, y, y_hat, u_hat)`` of the last observation: (N, B) float32 [m] each, clipped to [0, max_range]
        (``y_hat``, ``u_hat`` None without ``uncertainty``)."""
        self._state = np.zeros((n, 6))
        """Rows of :meth:`~uncertnav_env.physics.Physics.free_state` of the robots in :attr:`_free`."""
        self._free = np.zeros(n, dtype=bool)
        """Whether the robot's pose lives in :attr:`_state` (clear of surfaces) rather than in its Physics."""
        self._goals = np.zeros((n, 2))
        self._goal_fields = GoalFieldBatch(n)
        """Every robot's geodesic reward field (``progress="geodesic"``)."""
        self._goal_distance = np.zeros(n)
        self._potential = np.zeros(n)
        self._success = np.zeros(n, dtype=bool)
        self._stepped = np.zeros(n, dtype=bool)
        """Whether the robot has stepped since its reset (its curriculum records the episode's outcome)."""
        self._keys = np.zeros(n, dtype=np.int64)
        self._counters = np.zeros(n, dtype=np.int64)
        self._noise = np.zeros((n, beams) if first.lidar_config.noise_std > 0.0 else (0, 0), np.float32)
        self._terms = np.zeros((len(_TERMS), n))
        """The reward terms of the last step, one row per key of :data:`_TERMS`."""
        self._elapsed = np.zeros(n, dtype=np.int64)
        self._autoreset = np.zeros(n, dtype=bool)
        self._all = np.arange(n)
        self._last_obs: dict[str, np.ndarray] = {}
        self._last_info: dict[str, Any] = {}
        self._synced = np.zeros(n, dtype=bool)
        """Whether ``envs[i]`` holds robot i's current state (:meth:`sync`)."""
        self._reset_failed = False
        """Whether the last reset raised after it began resetting robots (then :meth:`step` raises)."""
        self.final_infos: dict[int, dict[str, Any]] = {}
        """``SameStep`` mode: robot index -> the info its episode ended with in the last step."""
        self.final_scans: dict[int, tuple] = {}
        """``SameStep`` mode: robot index -> ``(pose, (x, y, y_hat, u_hat))`` its episode ended with."""

    @property
    def threads(self) -> int:
        """Threads the batched kernels and the network forward use now (the ``threads`` setting, lowered under
        load)."""
        return self._batch.threads

    @property
    def estimator(self):
        """The estimator shared by all robots (loaded on first use, like the single env's)."""
        est = self.envs[0].estimator
        if est is not None and est is not self.envs[-1]._estimator:
            for env in self.envs[1:]:
                env._estimator = est
        return est

    # ---------------------------------------------------------------------------------------------------
    # reset and step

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
        for i, (s, o) in enumerate(zip(seeds, per_options, strict=True)):
            self._reset_robot(i, seed=None if s is None else int(s), options=o)
        self._elapsed[:] = 0
        self._autoreset[:] = False
        obs = self._observe(self._all)
        infos = self._infos({})
        self._reset_failed = False
        self._remember(obs, infos)
        return obs, infos

    def step(self, actions):
        if self._reset_failed:
            raise RuntimeError("step: reset failed; call reset")
        n, first = self.num_envs, self.envs[0]
        a = check_actions(actions, (n, 2)).astype(np.float64)  # float64: the single env's arithmetic
        (v_lo, w_lo), (v_hi, w_hi), (v_scale, w_scale) = first._action_limits
        v = np.minimum(np.maximum(a[:, 0], v_lo), v_hi) * v_scale
        w = np.minimum(np.maximum(a[:, 1], w_lo), w_hi) * w_scale
        resetting = np.flatnonzero(self._autoreset)
        active = ~self._autoreset
        for i in resetting:
            self._reset_robot(int(i))
        self._elapsed[resetting] = 0
        self._elapsed[active] += 1
        hits = self._drive(v, w, active)
        rewards, terminated = self._rewards(active, hits)
        truncated = np.zeros(n, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = (self._elapsed >= self.max_episode_steps) & active
        obs = self._observe(self._all)
        infos = self._infos(hits)
        done = np.flatnonzero(terminated | truncated)
        self.final_infos, self.final_scans = {}, {}
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            if done.size:
                infos = self._reset_finished(obs, infos, done, hits)
        else:
            self._autoreset = terminated | truncated
        self._remember(obs, infos)
        return obs, rewards, terminated, truncated, infos

    def _reset_robot(self, i: int, seed: int | None = None, options: dict | None = None) -> None:
        """Reset robot ``i`` through its env (seed, world, start, goal, curriculum) and take its state."""
        env = self.envs[i]
        if self._stepped[i]:  # the curriculum records the outcome of the finished episode
            env._success, env._step_result = bool(self._success[i]), ()
        env.begin_reset(seed=seed, options=options)
        if env.lidar is not self._lidars[i]:
            self._lidars[i] = env.lidar
        state = env.physics.free_state()
        self._free[i] = state is not None
        if state is not None:
            self._state[i] = state
        self._goals[i] = env._goal
        self._goal_distance[i], self._potential[i] = env._goal_distance, env._potential
        if env._goal_field is not None:
            self._goal_fields.set(i, env._goal_field)
        self._success[i] = self._stepped[i] = False
        self._keys[i], self._counters[i] = env._noise_key[0], env._noise_count[0]
        self.poses[i] = env.physics.pose
        self._terms[:, i] = 0.0
        self._synced[i] = False

    def _drive(self, v: np.ndarray, w: np.ndarray, active: np.ndarray) -> dict[int, Any]:
        """Drive every ``active`` robot for ``dt`` (module docstring, phase 2); its new pose goes into
        :attr:`poses`. Returns robot index -> :class:`~uncertnav_env.physics.Collision` of the robots that
        touched a solid."""
        physics = self.envs[0].physics
        moved = np.empty(self.num_envs, dtype=bool)
        drive_free_batch(self._state, v, w, active & self._free, physics.dt, physics.substeps, moved)
        hits = {}
        vs, ws = v.tolist(), w.tolist()
        for i in np.flatnonzero(active & ~moved).tolist():
            physics = self.envs[i].physics
            if self._free[i]:
                physics.set_free_state(*self._state[i].tolist())
            hit = physics.step(vs[i], ws[i])
            if hit is not None:
                hits[i] = hit
            state = physics.free_state()
            self._free[i] = state is not None
            if state is None:
                self.poses[i] = physics.pose
            else:
                self._state[i] = state
        _wrap_poses(self._state, active & self._free, self.poses)
        return hits

    def _rewards(self, active: np.ndarray, hits: dict[int, Any]) -> tuple[np.ndarray, np.ndarray]:
        """Rewards, their terms (:attr:`_terms`) and terminations of the ``active`` robots (the single env's
        arithmetic, element by element); the others get reward 0 and no termination."""
        first = self.envs[0]
        poses, goals = self.poses, self._goals
        dx, dy = goals[:, 0] - poses[:, 0], goals[:, 1] - poses[:, 1]
        distance = np.sqrt(dx * dx + dy * dy)
        if first.progress_mode == "geodesic":
            potential = self._potential.copy()
            self._goal_fields(poses, active, potential)
        else:
            potential = distance
        progress = self._potential - potential
        self._goal_distance = np.where(active, distance, self._goal_distance)
        self._potential = np.where(active, potential, self._potential)
        success = active & (distance <= first.goal_tolerance)
        self._success = success
        hit = np.zeros(self.num_envs, dtype=bool)
        hit[list(hits)] = True
        terms = self._terms
        terms[0] = first.progress_weight * progress if first.reward_mode == "dense" else 0.0
        terms[1] = -first.time_penalty
        terms[2] = np.where(success, first.success_reward, 0.0)
        terms[3] = np.where(hit, -first.collision_penalty, 0.0)
        terms[:, ~active] = 0.0
        rewards = np.where(active, terms[0] + terms[1] + terms[2] + terms[3], 0.0)
        terminated = success | (hit & (first.collision_mode == "terminate"))
        self._stepped |= active
        return rewards, terminated

    def _observe(self, indices: np.ndarray) -> dict[str, np.ndarray]:
        """The observation of the robots ``indices`` at :attr:`poses` (module docstring, phase 4); their scans go
        into :attr:`last_scans`."""
        first = self.envs[0]
        every = indices.size == self.num_envs
        poses = self.poses if every else self.poses[indices]
        noise = self._noise
        if noise.size:
            noise = noise if every else noise[indices]
            scan_noise(self._keys[indices], self._counters[indices], noise)
            self._counters[indices] += 1
        lidars = self._lidars if every else [self._lidars[i] for i in indices]
        x, y = self._batch.scan(lidars, poses, noise)
        y_hat = u_hat = None
        est = self.estimator
        if first.uncertainty == ORACLE:
            y_hat, u_hat = oracle_channels(y)
        elif est is not None:
            rng = None
            if est.stochastic:  # each robot draws its seed, as a single env does per call
                rng = np.random.default_rng(
                    [int(self.envs[i].np_random.integers(0, 2**63 - 1)) for i in indices.tolist()]
                )
            threads = self._batch.threads
            if est.threads != threads:  # the budget's current decision (a session rebuilds only on a change)
                est.threads = threads
            y_hat, u_hat = est.predict(x, rng)
        if y_hat is not None:  # a scale beyond the range says nothing more
            r = first.lidar_config.max_range
            np.clip(y_hat, 0.0, r, out=y_hat)
            np.clip(u_hat, 0.0, r, out=u_hat)
        for full, part in zip(self.last_scans, (x, y, y_hat, u_hat), strict=True):
            if full is not None:
                full[indices] = part
        goal = np.empty((indices.size, 2), np.float32)
        _distance_bearing(
            poses, self._goals if every else self._goals[indices], first.max_goal_distance, goal
        )
        obs = {"laser": x, "goal": goal}
        if y_hat is not None:
            obs["hallucinated"], obs["uncertainty"] = y_hat, u_hat
        if first.waypoint is not None:
            if first._online is not None:  # online waypoint maps: each robot's scan into its own map first
                for j, i in enumerate(indices.tolist()):
                    rows = [None if s is None else s[j] for s in (y_hat, u_hat)]
                    self.envs[i].update_plan(self.poses[i], x[j], *rows)
            targets = np.array([self.envs[i].plan_target(self.poses[i]) for i in indices.tolist()])
            waypoint = np.empty((indices.size, 2), np.float32)
            _distance_bearing(poses, targets, WAYPOINT_REACH * first.waypoint, waypoint)
            obs["waypoint"] = waypoint
        self._synced[indices] = False
        obs = first.scale_observation(obs)
        return {key: obs[key] for key in self.single_observation_space.spaces}

    def _infos(self, hits: dict[int, Any]) -> dict[str, Any]:
        """The batched infos of the last observation, built from the arrays: what ``gymnasium``'s vector envs
        make of the single envs' info dicts (an array per key, ``"_key"`` masks, nested ``reward_terms``);
        ``hits``: robot index -> its collision this step."""
        n = self.num_envs
        material = np.full(n, "", dtype=object)
        part = np.full(n, "", dtype=object)
        obstacle = np.full(n, -1, dtype=np.int64)
        hit = np.zeros(n, dtype=bool)
        for i, collision in hits.items():
            hit[i] = True
            material[i], part[i], obstacle[i] = collision.material, collision.part, collision.obstacle
        values = {
            "true_distance": self.last_scans[1].copy(),
            "pose": self.poses.copy(),
            "goal_xy": self._goals.copy(),
            "goal_distance": self._goal_distance.copy(),
            "collision": hit,
            "collision_material": material,
            "collision_part": part,
            "collision_obstacle": obstacle,
            "cost": hit.astype(np.float64),
            "is_success": self._success.copy(),
            "reward_terms": {key: self._terms[k].copy() for k, key in enumerate(_TERMS)},
        }
        return _with_masks(values, n)

    def _reset_finished(
        self, obs: dict, infos: dict, done: np.ndarray, hits: dict[int, Any]
    ) -> dict[str, Any]:
        """``SameStep`` mode: reset the robots ``done`` in the step that ended their episodes; their rows of
        ``obs`` (in place) and of the returned infos show the new episode, ``final_obs`` / ``final_info`` the
        old one."""
        final_obs = [{key: value[i].copy() for key, value in obs.items()} for i in done]
        final_rows = [info_row(infos, int(i)) for i in done]
        for i in done.tolist():
            self.final_scans[i] = (
                self.poses[i].copy(),
                tuple(None if s is None else s[i].copy() for s in self.last_scans),
            )
            self._reset_robot(i)
            self._elapsed[i] = 0
        new = self._observe(done)
        for key, value in new.items():
            obs[key][done] = value
        infos = self._infos({i: hit for i, hit in hits.items() if i not in self.final_scans})
        for j, i in enumerate(done.tolist()):
            self.final_infos[i] = final_rows[j]
            infos = self._add_info(infos, {"final_obs": final_obs[j], "final_info": final_rows[j]}, i)
        return infos

    def _remember(self, obs: dict[str, np.ndarray], infos: dict[str, Any]) -> None:
        self._last_obs, self._last_info = obs, infos

    def sync(self, i: int) -> UncertNavEnv:
        """``envs[i]`` with robot ``i``'s current state written back from the arrays (pose, goal distance,
        last observation and scan): for reading it as a single env (rendering, ``last_scan``, attributes)."""
        env = self.envs[i]
        if not self._synced[i]:
            if self._free[i]:
                env.physics.set_free_state(*self._state[i].tolist())
            env._goal_distance, env._potential = float(self._goal_distance[i]), float(self._potential[i])
            env._success = bool(self._success[i])
            env._noise_count[0] = self._counters[i]
            env._last = {key: value[i].copy() for key, value in self._last_obs.items()}
            env._last_pose = self.poses[i].copy()
            env._last_scan = tuple(None if s is None else s[i].copy() for s in self.last_scans)
            env._last_y = env._last_scan[1]
            self._synced[i] = True
        return env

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
        return self.sync(0).render_frame()

    def close_extras(self, **kwargs):
        for env in getattr(self, "envs", ()):  # () when the constructor raised
            env.close()


def _with_masks(values: dict[str, Any], n: int) -> dict[str, Any]:
    """``values`` (arrays of ``n`` rows, nested dicts) with gymnasium's ``"_key"`` mask (all True) after each key."""
    out: dict[str, Any] = {}
    for key, value in values.items():
        out[key] = _with_masks(value, n) if isinstance(value, dict) else value
        out["_" + key] = np.ones(n, dtype=bool)
    return out


def info_row(infos: dict[str, Any], i: int) -> dict[str, Any]:
    """Robot ``i``'s info dict (the single env's types: Python scalars, arrays for vectors) from batched
    ``infos``; the ``"_key"`` masks and gymnasium's ``final_obs`` / ``final_info`` are left out."""
    row: dict[str, Any] = {}
    for key, value in infos.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        if isinstance(value, dict):
            row[key] = info_row(value, i)
        elif value.ndim > 1:
            row[key] = value[i]
        else:
            row[key] = value[i].item() if value.dtype != object else value[i]
    return row


def info_rows(infos: dict[str, Any], n: int) -> list[dict[str, Any]]:
    """Every robot's info dict from batched ``infos`` (:func:`info_row` for ``i`` in ``range(n)``), converting
    each array once."""
    columns = {}
    for key, value in infos.items():
        if key.startswith("_") or key in ("final_obs", "final_info"):
            continue
        if isinstance(value, dict):
            columns[key] = info_rows(value, n)
        elif value.ndim > 1:
            columns[key] = list(value)
        else:
            columns[key] = value.tolist()
    return [{key: column[i] for key, column in columns.items()} for i in range(n)]


@njit(cache=True)
def _wrap_poses(state, rows, poses) -> None:
    """``poses[i]`` = the pose of ``state[i]`` with yaw wrapped to [-pi, pi) (as :attr:`Physics.pose`) where
    ``rows[i]``."""
    for i in range(state.shape[0]):
        if rows[i]:
            poses[i, 0], poses[i, 1] = state[i, 0], state[i, 1]
            poses[i, 2] = (state[i, 2] + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def _distance_bearing(poses, targets, reach, out) -> None:
    """Rows ``(distance [m], bearing [rad])`` float32 of ``targets[i]`` from ``poses[i]``, as the single env's
    ``_distance_bearing`` computes them (distance capped at ``reach``, bearing in [-pi, pi))."""
    for i in range(poses.shape[0]):
        dx, dy = targets[i, 0] - poses[i, 0], targets[i, 1] - poses[i, 1]
        bearing = math.atan2(dy, dx) - poses[i, 2]
        bearing = (bearing + math.pi) % (2.0 * math.pi) - math.pi
        out[i, 0] = min(math.sqrt(dx * dx + dy * dy), reach)
        out[i, 1] = bearing


def make_vector_env(num_envs: int, **kwargs: Any) -> UncertNavVectorEnv:
    """The ``vector_entry_point`` of every registered id (``gymnasium.make_vec`` passes the id's kwargs)."""
    return UncertNavVectorEnv(num_envs, **kwargs)


__all__ = ["UncertNavVectorEnv", "info_row", "info_rows", "make_vector_env"]
