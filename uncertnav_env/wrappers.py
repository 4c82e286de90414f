"""Gymnasium wrappers.

:class:`UncertaintyMapWrapper` builds an uncertainty map (paper section III-C, Algorithm 1) online from the
agent's own scans and adds an egocentric crop of it to the observation.
"""

from __future__ import annotations

from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from scipy.special import expit

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.spline import SplineModel
from uncertnav_env.mapping.uncertainty_map import UncertaintyMap

_SPLINE_OF = {"laplace": "laplace", "gaussian": "gaussian", "mc_dropout": "gaussian"}
"""The measurement-model spline of each env uncertainty estimator (MC Dropout's std is a Gaussian scale)."""
_MIN_UNCERTAINTY = 1e-6
"""Floor [m] on u-hat: an estimator output rounded to 0 must not divide by zero."""


class UncertaintyMapWrapper(gym.Wrapper):
    """Adds ``"map"``: an egocentric crop of an uncertainty map built online from the agent's scans.

    At every reset the map is cleared (and its grid rebuilt around the current world, which changes per
    reset for procedural floors); every reset and step integrates the new scan at ``info["pose"]``.

    ``"map"`` is ``Box(0, 1, (crop_size, crop_size), float32)``: P(occupied) sampled (nearest cell) on a
    square of ``crop_size`` x ``crop_size`` cells of ``crop_resolution`` metres centred on the robot and
    rotated with it: column index grows along the heading (forward), row index to the robot's left. Cells
    outside the map read 0.5 (unknown).

    Args:
        env: an UncertNav env. With ``source="estimate"`` it must have been made with ``uncertainty=...``
            (its ``hallucinated`` and ``uncertainty`` observations are y-hat and u-hat); with
            ``source="oracle"`` the map uses the true distance ``info["true_distance"]`` with a fixed
            ``oracle_uncertainty``.
        resolution: map cell size [m].
        crop_size: crop edge [cells].
        crop_resolution: crop cell size [m]; default ``resolution``.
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
        resolution: float = 0.05,
        crop_size: int = 64,
        crop_resolution: float | None = None,
        source: Literal["estimate", "oracle"] = "estimate",
        model: SplineModel | None = None,
        alpha: float = 0.01,
        oracle_uncertainty: float | None = None,
        margin: float = 1.0,
    ):
        super().__init__(env)
        base = env.unwrapped
        if source not in ("estimate", "oracle"):
            raise ValueError(f"UncertaintyMapWrapper: source must be 'estimate' or 'oracle', got {source!r}")
        if not isinstance(env.observation_space, spaces.Dict):
            raise ValueError("UncertaintyMapWrapper: the env's observation space must be a Dict")
        if source == "estimate":
            missing = {"hallucinated", "uncertainty"} - set(env.observation_space.spaces)
            if missing:
                raise ValueError(
                    f"UncertaintyMapWrapper: the env has no {sorted(missing)} observations; create it with "
                    "uncertainty='laplace' (or 'gaussian', 'mc_dropout'), or use source='oracle'"
                )
        if "map" in env.observation_space.spaces:
            raise ValueError("UncertaintyMapWrapper: the env already has a 'map' observation")
        if not (isinstance(crop_size, int | np.integer) and crop_size >= 1):
            raise ValueError(f"UncertaintyMapWrapper: crop_size must be an integer >= 1, got {crop_size!r}")
        self.resolution = float(resolution)
        self.crop_resolution = float(crop_resolution if crop_resolution is not None else resolution)
        if not (self.resolution > 0 and self.crop_resolution > 0):
            raise ValueError("UncertaintyMapWrapper: resolution and crop_resolution must be > 0 [m]")
        self.crop_size = int(crop_size)
        self.source = source
        estimator = getattr(base, "uncertainty", None)
        self.model = model if model is not None else _SPLINE_OF.get(estimator or "laplace", "laplace")
        if source == "oracle" and model is None:
            self.model = "laplace"
        self.alpha = float(alpha)
        self.oracle_uncertainty = float(oracle_uncertainty if oracle_uncertainty is not None else resolution)
        self.margin = float(margin)
        self.observation_space = spaces.Dict(
            {
                **env.observation_space.spaces,
                "map": spaces.Box(0.0, 1.0, (self.crop_size, self.crop_size), np.float32),
            }
        )
        half = (self.crop_size - 1) / 2.0
        ij = (np.arange(self.crop_size) - half) * self.crop_resolution
        self._local = np.stack(np.meshgrid(ij, ij, indexing="xy"), axis=-1)  # [row, col] -> (forward, left)
        self._map: UncertaintyMap | None = None
        self._world: Any = None
        UncertaintyMap(GridSpec(), alpha=self.alpha, model=self.model)  # validate alpha/model now

    @property
    def uncertainty_map(self) -> UncertaintyMap:
        """The map being built (valid after the first reset)."""
        if self._map is None:
            raise RuntimeError("UncertaintyMapWrapper: call reset() first")
        return self._map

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
        world = self.env.unwrapped.world
        if self._map is None or world is not self._world:
            grid = GridSpec.around(world.bounds, resolution=self.resolution, margin=self.margin)
            self._map, self._world = UncertaintyMap(grid, alpha=self.alpha, model=self.model), world
        else:
            self._map.reset()
        return self._observe(obs, info), info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._observe(obs, info), reward, terminated, truncated, info

    def _observe(self, obs: dict, info: dict) -> dict:
        if "pose" not in info:
            raise KeyError("UncertaintyMapWrapper: the env's info has no 'pose' (x [m], y [m], yaw [rad])")
        pose = np.asarray(info["pose"], dtype=np.float64)
        base = self.env.unwrapped
        if self.source == "estimate":
            y_hat, u_hat = obs["hallucinated"], np.maximum(obs["uncertainty"], _MIN_UNCERTAINTY)
        else:
            y_hat, u_hat = info["true_distance"], self.oracle_uncertainty
        m = self.uncertainty_map
        m.integrate(pose, base.lidar.beam_angles, y_hat, u_hat, base.lidar.config.max_range)
        return {**obs, "map": self._crop(pose)}

    def _crop(self, pose: np.ndarray) -> np.ndarray:
        c, s = np.cos(pose[2]), np.sin(pose[2])
        fwd, left = self._local[..., 0], self._local[..., 1]
        xy = np.stack([pose[0] + c * fwd - s * left, pose[1] + s * fwd + c * left], axis=-1)
        g = self.grid
        rc = g.world_to_cell(xy)
        inside = g.contains(rc)
        m = np.zeros(rc.shape[:2])
        m[inside] = self.uncertainty_map.log_odds[rc[inside][:, 0], rc[inside][:, 1]]
        return expit(m).astype(np.float32)
