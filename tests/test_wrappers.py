"""The uncertainty-map wrappers: online Algorithm-1 map from the robot's scans, egocentric uint8 crop,
checkers, spec round trip, CNN-ready space, the native vector env version."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.preprocessing import is_image_space

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.envs.map_wrapper import UncertaintyMapVectorWrapper, UncertaintyMapWrapper
from uncertnav_env.envs.uncertnav import UncertNavEnv
from uncertnav_env.mapping import UncertaintyMap
from uncertnav_env.mapping.crop import egocentric_crop
from uncertnav_env.mapping.grid import GridSpec


def _env(**kwargs):
    return UncertNavEnv("teaching_room", **kwargs)


def test_checkers_spec_round_trip_and_cnn_space():
    env = UncertaintyMapWrapper(gym.make("UncertNavTeaching-v0", uncertainty="laplace"), crop_size=48)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "wrapped env" notices of the checker
        check_env(env, skip_render_check=True)
    space = env.observation_space["map"]
    assert space.shape == (1, 48, 48) and space.dtype == np.uint8 and is_image_space(space)
    assert env.config.crop_resolution == pytest.approx(2 * 10.0 / 48)  # the whole lidar range by default
    again = gym.make(env.spec)  # RecordConstructorArgs: the wrapper is part of the spec
    assert isinstance(again, UncertaintyMapWrapper) and again.config == env.config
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
    with pytest.raises(ValueError, match="resolution"):
        UncertaintyMapWrapper(_env(), source="oracle", resolution=-1)


@pytest.mark.parametrize("observation", ["metres", "unit"])
def test_map_is_algorithm_1_on_the_scans_in_metres_and_reset_clears_it(observation):
    env = UncertaintyMapWrapper(_env(uncertainty="laplace", observation=observation))
    obs, info = env.reset(seed=0)
    base = env.unwrapped
    ref = UncertaintyMap(env.grid, model="laplace")
    for t in range(6):
        _, _, y_hat, u_hat = base.last_scan
        ref.integrate(info["pose"], base.lidar.beam_angles, y_hat, u_hat, base.lidar.config.max_range)
        if t < 5:
            obs, _, _, _, info = env.step(np.array([0.5, 0.3], np.float32))
    np.testing.assert_array_equal(env.uncertainty_map.log_odds, ref.log_odds)
    np.testing.assert_allclose(env.full_map, ref.occupancy())
    crop = np.empty((1, 64, 64), np.uint8)
    egocentric_crop(ref.log_odds, ref.grid, info["pose"], 64, env.config.crop_resolution, crop[0])
    np.testing.assert_array_equal(obs["map"], crop)
    assert (
        obs["map"].min() < 100 and obs["map"].max() > 135
    )  # free space and obstacles (alpha = 0.01: slowly)
    env.reset(seed=0)
    first = UncertaintyMap(env.grid, model="laplace")
    _, _, y_hat, u_hat = base.last_scan
    first.integrate(base.physics.pose, base.lidar.beam_angles, y_hat, u_hat, base.lidar.config.max_range)
    np.testing.assert_array_equal(env.uncertainty_map.log_odds, first.log_odds)  # cleared, then one scan


def test_crop_is_egocentric_and_keeps_thin_obstacles():
    grid = GridSpec(origin=(0.0, 0.0), resolution=0.05, shape=(200, 200))
    log_odds = np.zeros(grid.shape)
    pose = np.array([5.0, 5.0, math.radians(30)])
    # one marked cell 1 m ahead of the robot (along its heading) and one 0.6 m to its left
    ahead = pose[:2] + 1.0 * np.array([math.cos(pose[2]), math.sin(pose[2])])
    left = pose[:2] + 0.6 * np.array([-math.sin(pose[2]), math.cos(pose[2])])
    centres = grid.cell_center(np.stack(np.indices(grid.shape), axis=-1))
    log_odds[np.hypot(*(centres - left).transpose(2, 0, 1)) < 0.3] = -5.0  # a free patch (max-pool: all free)
    r, c = grid.world_to_cell(ahead)
    log_odds[r, c] = 5.0  # one occupied 5 cm cell
    crop = egocentric_crop(log_odds, grid, pose, 21, 0.2, np.empty((21, 21), np.uint8))
    centre = 10
    assert crop[centre, centre + 5] > 250  # forward = +column; a single 5 cm cell fills its 20 cm crop cell
    assert crop[centre + 3, centre] < 5  # left = +row
    assert np.count_nonzero(crop > 128) == 1 and np.count_nonzero(crop < 128) >= 1
    far = egocentric_crop(log_odds, grid, np.array([1e4, 1e4, 0.0]), 21, 0.2, np.empty((21, 21), np.uint8))
    np.testing.assert_array_equal(far, 128)  # outside the map: unknown


@pytest.mark.parametrize(("kwargs", "wrap"), [({"uncertainty": "laplace"}, {}), ({}, {"source": "oracle"})])
def test_vector_wrapper_equals_single_wrappers(kwargs, wrap):
    n, steps = 3, 50
    rng = np.random.default_rng(0)
    actions = np.abs(rng.uniform(-1, 1, (steps, n, 2))).astype(np.float32)  # forward: episodes end
    native = UncertaintyMapVectorWrapper(
        gym.make_vec("UncertNavTeaching-v0", n, vectorization_mode="vector_entry_point", max_episode_steps=30, **kwargs),
        crop_size=32, **wrap,
    )  # fmt: skip
    sync = gym.make_vec(
        "UncertNavTeaching-v0", n, vectorization_mode="sync", max_episode_steps=30,
        wrappers=[lambda e: UncertaintyMapWrapper(e, crop_size=32, **wrap)], **kwargs,
    )  # fmt: skip
    assert native.single_observation_space == sync.single_observation_space
    a, b = native.reset(seed=3)[0], sync.reset(seed=3)[0]
    ended = False
    for t in range(steps):
        diff = np.abs(a["map"].astype(int) - b["map"].astype(int))
        assert diff.max() <= 1 and np.mean(diff > 0) < 0.01, f"t={t}"  # channels to float tolerance
        if not kwargs:
            np.testing.assert_array_equal(a["map"], b["map"])  # oracle: bit for bit
        a, _, term, trunc, _ = native.step(actions[t])
        b, *_ = sync.step(actions[t])
        ended |= bool(np.any(term | trunc))
    assert ended
    native.close()
    sync.close()


def test_vector_wrapper_same_step_gives_final_observations_a_map():
    venv = UncertaintyMapVectorWrapper(
        gym.make_vec("UncertNavTeaching-v0", 2, vectorization_mode="vector_entry_point", autoreset_mode="SameStep"),
        source="oracle",
    )  # fmt: skip
    venv.reset(seed=0)
    forward = np.array([[1.0, 0.0], [0.0, 0.0]], np.float32)
    for _ in range(200):
        obs, _, term, _, info = venv.step(forward)
        if term[0]:
            break
    assert term[0]
    final = info["final_obs"][0]["map"]
    assert final.shape == (1, 64, 64) and final.max() > obs["map"][0].max() - 1
    assert not np.array_equal(final, obs["map"][0])  # the new episode starts a fresh map
    venv.close()
