"""The uncertainty-map wrappers: an uncertainty map (paper section III-C, Algorithm 1) built online from each
robot's own scans, and an egocentric crop of it added to the observation as key ``"map"``.

:class:`UncertaintyMapWrapper` wraps a single env, :class:`UncertaintyMapVectorWrapper` the native vector env
(:mod:`uncertnav_env.envs.vector`); both keep one :class:`RobotMap` per robot.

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

from uncertnav_env.mapping.crop import egocentric_crop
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


class RobotMap:
    """One robot's online uncertainty map and its crop."""

    def __init__(self, config: MapConfig):
        self.config = config
        self.map: UncertaintyMap | None = None
        self.world: World | None = None

    def clear(self, world: World) -> None:
        """Forget every scan (a new grid around ``world`` when it changed: procedural floors)."""
        if self.map is None or world is not self.world:
            grid = GridSpec.around(world.bounds, resolution=self.config.resolution, margin=self.config.margin)
            self.map = UncertaintyMap(grid, alpha=self.config.alpha, model=self.config.model)
            self.world = world
        else:
            self.map.reset()

    def update(self, env: Any, out: np.ndarray, final: tuple | None = None) -> np.ndarray:
        """Integrate the last scan of ``env`` (an UncertNavEnv; or the ``final`` ``(pose, scan)`` of its
        episode) and write the crop ``(1, S, S)`` into ``out``."""
        pose, (x, y, y_hat, u_hat) = (env.physics.pose, env.last_scan) if final is None else final
        if self.config.source == "estimate":
            u = np.maximum(u_hat, MIN_UNCERTAINTY)
        else:
            y_hat, u = y, self.config.oracle_uncertainty
        self.map.integrate(pose, env.lidar.beam_angles, y_hat, u, env.lidar_config.max_range)
        c = self.config
        egocentric_crop(self.map.log_odds, self.map.grid, pose, c.crop_size, c.crop_resolution, out[0])
        return out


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
        self.robot_map = RobotMap(self.config)

    @property
    def uncertainty_map(self) -> UncertaintyMap:
        """The map being built (valid after the first reset)."""
        if self.robot_map.map is None:
            raise RuntimeError("UncertaintyMapWrapper: call reset() first")
        return self.robot_map.map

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
        self.robot_map.clear(self.env.unwrapped.world)
        return self._observe(obs), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._observe(obs), reward, terminated, truncated, info

    def _observe(self, obs: dict) -> dict:
        crop = np.empty(self.config.space.shape, np.uint8)
        return {**obs, "map": self.robot_map.update(self.env.unwrapped, crop)}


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
        self.robot_maps = [RobotMap(self.config) for _ in range(self.num_envs)]
        self._starts = np.zeros(self.num_envs, dtype=bool)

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
            for i in np.flatnonzero(done):  # the map of the episode that just ended, then the new episode's
                crop = np.empty(self.config.space.shape, np.uint8)
                final = base.final_scans[int(i)]
                infos["final_obs"][i]["map"] = self.robot_maps[i].update(base.envs[i], crop, final)
            starts = done
        else:
            starts = self._starts  # the robots that ended last step were reset in this one
        obs = self._observe(obs, starts)
        if base.autoreset_mode != AutoresetMode.SAME_STEP:
            self._starts = done.copy()
        return obs, rewards, terminated, truncated, infos

    def _observe(self, obs: dict, starts: np.ndarray) -> dict:
        envs = self.env.unwrapped.envs
        maps = np.empty((self.num_envs, *self.config.space.shape), np.uint8)
        for i, (robot_map, env) in enumerate(zip(self.robot_maps, envs, strict=True)):
            if starts[i]:
                robot_map.clear(env.world)
            robot_map.update(env, maps[i])
        return {**obs, "map": maps}
