"""The uncertainty-map wrappers: an uncertainty map (paper section III-C, Algorithm 1) built online from each
robot's own scans, and an egocentric crop of it added to the observation as key ``"map"``.

:class:`UncertaintyMapWrapper` wraps a single env, :class:`UncertaintyMapVectorWrapper` the native vector env
(:mod:`uncertnav_env.envs.vector`); both keep one map per robot in a :class:`~uncertnav_env.mapping.batch.MapBatch`,
whose single kernel call per step updates every robot's map with its scan and writes every crop (over the vector
env's ``threads``).

``"map"`` is ``Box(0, 255, (1, S, S), uint8)``, a channel-first image as CNN policies expect
(Stable-Baselines3's ``is_image_space``): ``round(255 * P(occupied))``, 128 where unknown, of the egocentric
crop of :mod:`uncertnav_env.mapping.crop` (column index along the heading, row index to the robot's left,
each crop cell the maximum over the map cells it covers). The default crop, 64 cells of ``2 * max_range / 64``
(0.3125 m for the 10 m lidar), covers the whole lidar range around the robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from uncertnav_env.mapping.batch import MapBatch
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.spline import SplineModel
from uncertnav_env.mapping.uncertainty_map import UncertaintyMap
from uncertnav_env.models.registry import ESTIMATORS
from uncertnav_env.validate import is_int
from uncertnav_env.world.model import World

SPLINE_OF = {name: kind.spline for name, kind in ESTIMATORS.items() if kind.spline} | {"oracle": "laplace"}
"""The measurement-model spline of each env ``uncertainty`` channel (MC Dropout's std is a Gaussian scale)."""
MIN_UNCERTAINTY = 1e-6
"""Floor [m] on u-hat: an estimator output rounded to 0 must not divide by zero."""
_ONE = np.zeros(1, dtype=np.int64)
"""The robot index of the single-env wrapper's one-robot :class:`RobotMaps`."""


@dataclass(frozen=True)
class MapConfig:
    """What the map wrappers build (see :class:`UncertaintyMapWrapper` for the fields)."""

    resolution: float
    crop_size: int
    crop_resolution: float
    source: str
    model: str
    alpha: float
    oracle_uncertainty: float
    margin: float

    @classmethod
    def for_env(cls, base: Any, observation_space: spaces.Space, **kwargs: Any) -> MapConfig:
        """Check the arguments against the env ``base`` (an UncertNavEnv) and fill in the defaults."""
        source, model = kwargs["source"], kwargs["model"]
        if source not in ("estimate", "oracle"):
            raise ValueError(f"UncertaintyMapWrapper: source must be 'estimate' or 'oracle', got {source!r}")
        if not isinstance(observation_space, spaces.Dict):
            raise ValueError("UncertaintyMapWrapper: the env's observation space must be a Dict")
        if source == "estimate" and getattr(base, "uncertainty", None) is None:
            raise ValueError(
                "UncertaintyMapWrapper: the env has no ['hallucinated', 'uncertainty'] observations; create it "
                "with uncertainty='laplace' (or 'gaussian', 'mc_dropout'), or use source='oracle'"
            )
        if "map" in observation_space.spaces:
            raise ValueError("UncertaintyMapWrapper: the env already has a 'map' observation")
        size = kwargs["crop_size"]
        if not is_int(size, numpy=True) or size < 1:
            raise ValueError(f"UncertaintyMapWrapper: crop_size must be an integer >= 1, got {size!r}")
        max_range = base.lidar_config.max_range
        resolution = float(kwargs["resolution"])
        crop_resolution = kwargs["crop_resolution"]
        crop_resolution = 2.0 * max_range / int(size) if crop_resolution is None else float(crop_resolution)
        if not (resolution > 0 and crop_resolution > 0):
            raise ValueError("UncertaintyMapWrapper: resolution and crop_resolution must be > 0 [m]")
        if model is None:
            model = "laplace" if source == "oracle" else SPLINE_OF[base.uncertainty]
        oracle_u = kwargs["oracle_uncertainty"]
        config = cls(
            resolution=resolution,
            crop_size=int(size),
            crop_resolution=crop_resolution,
            source=source,
            model=model,
            alpha=float(kwargs["alpha"]),
            oracle_uncertainty=float(resolution if oracle_u is None else oracle_u),
            margin=float(kwargs["margin"]),
        )
        UncertaintyMap(GridSpec(), alpha=config.alpha, model=config.model)  # validate alpha and model now
        return config

    @property
    def space(self) -> spaces.Box:
        return spaces.Box(0, 255, (1, self.crop_size, self.crop_size), np.uint8)


class RobotMaps:
    """The online uncertainty maps of ``n`` robots of one env family and their crops (one kernel call a step)."""

    def __init__(self, config: MapConfig, base: Any, n: int, threads: int = 1):
        """``base``: an UncertNavEnv (the lidar, the same for every robot)."""
        self.config = config
        c = config
        self.batch = MapBatch(n, c.resolution, c.alpha, c.model, c.crop_size, c.crop_resolution, threads)
        self.beam_angles = np.asarray(base.lidar_config.beam_angles, dtype=np.float64)
        self.max_range = float(base.lidar_config.max_range)
        self._worlds: list[World | None] = [None] * n

    def clear(self, i: int, world: World) -> None:
        """Robot ``i`` forgets every scan (a new grid around ``world`` when it changed: procedural floors)."""
        if world is not self._worlds[i]:
            c = self.config
            self.batch.reset(i, GridSpec.around(world.bounds, resolution=c.resolution, margin=c.margin))
            self._worlds[i] = world
        else:
            self.batch.reset(i, self.batch.maps[i].grid)

    def update(self, robots: np.ndarray, poses: np.ndarray, scans: tuple) -> np.ndarray:
        """Integrate scan ``r`` (``scans = (x, y, y_hat, u_hat)``, rows (B,) float32 [m]) taken at ``poses[r]``
        into the map of robot ``robots[r]``; returns the crops ``(R, 1, S, S)`` uint8."""
        _, y, y_hat, u_hat = scans
        if self.config.source == "estimate":
            u = np.maximum(u_hat, MIN_UNCERTAINTY)
        else:
            y_hat, u = y, self.config.oracle_uncertainty
        return self.batch.update(robots, poses, self.beam_angles, y_hat, u, self.max_range)


class UncertaintyMapWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Adds ``"map"`` (module docstring): the robot's online uncertainty map, cleared at every reset and
    updated with the scan of every reset and step.

    Args:
        env: an UncertNav env. With ``source="estimate"`` it must have been made with ``uncertainty=...``
            (the map uses its y-hat and u-hat in metres, whatever the ``observation`` scaling); with
            ``source="oracle"`` the map uses the true distance y with a fixed ``oracle_uncertainty``.
        resolution: map cell size [m].
        crop_size: crop edge S [cells].
        crop_resolution: crop cell size [m]; default ``2 * max_range / crop_size`` (the whole lidar range).
        source: ``"estimate"`` or ``"oracle"``.
        model: spline model ``"laplace"`` or ``"gaussian"``; default the env's estimator's (MC Dropout:
            gaussian; oracle: laplace).
        alpha: Algorithm 1's correlation factor.
        oracle_uncertainty: u [m] for the oracle map; default one map cell.
        margin: map margin [m] around the world's bounds.
    """

    def __init__(
        self,
        env: gym.Env,
        resolution: float = 0.1,
        crop_size: int = 64,
        crop_resolution: float | None = None,
        source: Literal["estimate", "oracle"] = "estimate",
        model: SplineModel | None = None,
        alpha: float = 0.01,
        oracle_uncertainty: float | None = None,
        margin: float = 1.0,
    ):
        gym.utils.RecordConstructorArgs.__init__(
            self, resolution=resolution, crop_size=crop_size, crop_resolution=crop_resolution, source=source,
            model=model, alpha=alpha, oracle_uncertainty=oracle_uncertainty, margin=margin,
        )  # fmt: skip
        gym.Wrapper.__init__(self, env)
        self.config = MapConfig.for_env(
            env.unwrapped, env.observation_space, resolution=resolution, crop_size=crop_size,
            crop_resolution=crop_resolution, source=source, model=model, alpha=alpha,
            oracle_uncertainty=oracle_uncertainty, margin=margin,
        )  # fmt: skip
        self.observation_space = spaces.Dict({**env.observation_space.spaces, "map": self.config.space})
        self.robot_maps = RobotMaps(self.config, env.unwrapped, 1)

    @property
    def uncertainty_map(self) -> UncertaintyMap:
        """The map being built (valid after the first reset)."""
        m = self.robot_maps.batch.maps[0]
        if m is None:
            raise RuntimeError("UncertaintyMapWrapper: call reset() first")
        return m

    @property
    def grid(self) -> GridSpec:
        """The full map's grid."""
        return self.uncertainty_map.grid

    @property
    def full_map(self) -> np.ndarray:
        """P(occupied) of the whole map, ``(rows, cols)`` float64, row 0 = lowest y (for rendering)."""
        return self.uncertainty_map.occupancy()

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self.robot_maps.clear(0, self.env.unwrapped.world)
        return self._observe(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._observe(obs), reward, terminated, truncated, info

    def _observe(self, obs: dict) -> dict:
        base = self.env.unwrapped
        scans = tuple(None if s is None else s[None] for s in base.last_scan)
        return {**obs, "map": self.robot_maps.update(_ONE, base.physics.pose[None], scans)[0]}


class UncertaintyMapVectorWrapper(gym.vector.VectorWrapper):
    """:class:`UncertaintyMapWrapper` for the native vector env: one map per robot, cleared when the robot's
    episode starts again (either autoreset mode); in ``SameStep`` mode the final observations get their
    ``"map"`` too. Same arguments."""

    def __init__(self, env: gym.vector.VectorEnv, **kwargs: Any):
        super().__init__(env)
        from uncertnav_env.envs.vector import UncertNavVectorEnv

        base = env.unwrapped
        if not isinstance(base, UncertNavVectorEnv):
            raise ValueError(
                f"UncertaintyMapVectorWrapper: expected an UncertNavVectorEnv, got {type(base).__name__}"
            )
        defaults = dict(resolution=0.1, crop_size=64, crop_resolution=None, source="estimate", model=None,
                        alpha=0.01, oracle_uncertainty=None, margin=1.0)  # fmt: skip
        unknown = set(kwargs) - set(defaults)
        if unknown:
            raise ValueError(f"UncertaintyMapVectorWrapper: unknown argument(s) {sorted(unknown)}")
        self.config = MapConfig.for_env(base.envs[0], env.single_observation_space, **{**defaults, **kwargs})
        self.single_observation_space = spaces.Dict(
            {**env.single_observation_space.spaces, "map": self.config.space}
        )
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        threads = base.threads  # the env's numba threads now (its LidarBatch's budget)
        self.robot_maps = RobotMaps(self.config, base.envs[0], self.num_envs, threads)
        self._all = np.arange(self.num_envs)
        self._starts = np.zeros(self.num_envs, dtype=bool)

    @property
    def uncertainty_maps(self) -> list[UncertaintyMap]:
        """The map of every robot (valid after the first reset)."""
        return self.robot_maps.batch.maps

    def reset(self, *, seed=None, options=None):
        obs, infos = self.env.reset(seed=seed, options=options)
        obs = self._observe(obs, np.ones(self.num_envs, dtype=bool))
        self._starts[:] = False
        return obs, infos

    def step(self, actions):
        obs, rewards, terminated, truncated, infos = self.env.step(actions)
        done = terminated | truncated
        base = self.env.unwrapped
        if base.autoreset_mode == AutoresetMode.SAME_STEP:
            ended = np.flatnonzero(done)
            if ended.size:  # the map of the episode that just ended, then the new episode's
                finals = [base.final_scans[int(i)] for i in ended]
                rows = zip(*(scan for _, scan in finals), strict=True)
                scans = tuple(None if s[0] is None else np.stack(s) for s in rows)
                crops = self.robot_maps.update(ended, np.stack([pose for pose, _ in finals]), scans)
                for j, i in enumerate(ended):
                    infos["final_obs"][i]["map"] = crops[j]
            starts = done
        else:
            starts = self._starts  # the robots that ended last step were reset in this one
            self._starts = done.copy()
        return self._observe(obs, starts), rewards, terminated, truncated, infos

    def _observe(self, obs: dict, starts: np.ndarray) -> dict:
        base = self.env.unwrapped
        for i in np.flatnonzero(starts).tolist():
            self.robot_maps.clear(i, base.envs[i].world)
        self.robot_maps.batch.threads = base.threads  # the env's thread budget, lowered under load
        return {**obs, "map": self.robot_maps.update(self._all, base.poses, base.last_scans)}
