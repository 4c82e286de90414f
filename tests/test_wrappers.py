"""UncertaintyMapWrapper: online uncertainty map from the agent's scans, egocentric crop, checkers."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

from uncertnav_env.envs.uncertnav import UncertNavEnv
from uncertnav_env.mapping import UncertaintyMap
from uncertnav_env.wrappers import UncertaintyMapWrapper


class _FixedEstimate(gym.ObservationWrapper):
    """Stand-in for the env's estimator channels: y-hat = the laser, u-hat = 0.1 m."""

    def __init__(self, env):
        super().__init__(env)
        box = env.observation_space["laser"]
        self.observation_space = spaces.Dict(
            {**env.observation_space.spaces, "hallucinated": box, "uncertainty": box}
        )

    def observation(self, obs):
        return {**obs, "hallucinated": obs["laser"].copy(), "uncertainty": np.full_like(obs["laser"], 0.1)}


def _env(**kwargs):
    return UncertNavEnv("teaching_room", **kwargs)


def test_check_env_passes_through_the_wrapper():
    env = UncertaintyMapWrapper(_FixedEstimate(_env()), crop_size=32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "wrapped env" notices of the checker
        check_env(env, skip_render_check=True)
    oracle = UncertaintyMapWrapper(_env(), source="oracle", crop_size=16)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        check_env(oracle, skip_render_check=True)


def test_needs_estimator_channels_or_oracle():
    with pytest.raises(ValueError, match="uncertainty='laplace'"):
        UncertaintyMapWrapper(_env())
    with pytest.raises(ValueError, match="source"):
        UncertaintyMapWrapper(_env(), source="magic")
    with pytest.raises(ValueError, match="crop_size"):
        UncertaintyMapWrapper(_env(), source="oracle", crop_size=0)


def test_map_is_built_from_the_scans_and_reset_clears_it():
    env = UncertaintyMapWrapper(_FixedEstimate(_env()), crop_size=48)
    obs, info = env.reset(seed=0)
    assert obs["map"].shape == (48, 48) and obs["map"].dtype == np.float32
    assert np.all((obs["map"] >= 0) & (obs["map"] <= 1))
    assert set(obs) == {"laser", "goal", "hallucinated", "uncertainty", "map"}
    # the map equals Algorithm 1 applied to the same scan at the same pose
    base = env.unwrapped
    ref = UncertaintyMap(env.grid)
    ref.integrate(
        info["pose"], base.lidar.beam_angles, obs["laser"], obs["uncertainty"], base.lidar.config.max_range
    )
    np.testing.assert_array_equal(env.uncertainty_map.log_odds, ref.log_odds)
    np.testing.assert_allclose(env.full_map, ref.occupancy())
    first = env.full_map.copy()
    for _ in range(5):
        obs, *_ = env.step(np.array([0.5, 0.3], np.float32))
    assert not np.array_equal(env.full_map, first)
    env.reset(seed=0)
    np.testing.assert_allclose(env.full_map, first)  # cleared, then the first scan again


def test_crop_is_egocentric():
    env = UncertaintyMapWrapper(_env(), source="oracle", crop_size=21, crop_resolution=0.1)
    _, info = env.reset(seed=0)
    m = env.uncertainty_map
    m.log_odds[:] = 0.0
    pose = np.array([*info["pose"][:2], math.radians(30)])
    # one marked cell 0.5 m ahead of the robot (along its heading) and one 0.3 m to its left
    ahead = pose[:2] + 0.5 * np.array([math.cos(pose[2]), math.sin(pose[2])])
    left = pose[:2] + 0.3 * np.array([-math.sin(pose[2]), math.cos(pose[2])])
    for xy, value in ((ahead, 5.0), (left, -5.0)):
        r, c = env.grid.world_to_cell(xy)
        m.log_odds[r, c] = value
    crop = env._crop(pose)
    centre = 10
    assert crop[centre, centre + 5] > 0.99  # forward = +column
    assert crop[centre + 3, centre] < 0.01  # left = +row
    assert np.count_nonzero(np.abs(crop - 0.5) > 0.4) >= 2
    # outside the map: unknown
    far = env._crop(np.array([1e4, 1e4, 0.0]))
    np.testing.assert_array_equal(far, 0.5)


def test_estimate_source_with_shipped_weights():
    from uncertnav_env.models.estimators import WEIGHTS_DIR

    if not (WEIGHTS_DIR / "laplace.pt").exists():
        pytest.skip("shipped laplace weights not present yet")
    env = UncertaintyMapWrapper(_env(uncertainty="laplace"), crop_size=32)
    obs, _ = env.reset(seed=1)
    assert obs["map"].shape == (32, 32) and env.model == "laplace"
    assert np.any(obs["map"] < 0.5)
