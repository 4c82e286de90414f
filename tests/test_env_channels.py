"""The env's ``hallucinated`` / ``uncertainty`` observation channels with the shipped estimators."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.models import load_estimator

CHOICES = [None, "laplace", "gaussian", "mc_dropout"]
ENV_ID = "UncertNavTeaching-v0"


def _rollout(env: gym.Env, seed: int, steps: int = 25) -> list[dict]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [obs]
    for _ in range(steps):
        obs, *_ = env.step(env.action_space.sample())
        out.append(obs)
    return out


@pytest.mark.parametrize("choice", CHOICES)
def test_check_env(choice):
    env = gym.make(ENV_ID, uncertainty=choice)
    try:
        check_env(env.unwrapped, skip_render_check=True)
        obs, _ = env.reset(seed=0)
        keys = set(env.observation_space.spaces)
        assert set(obs) == keys
        assert (
            {"hallucinated", "uncertainty"} <= keys if choice else not keys & {"hallucinated", "uncertainty"}
        )
        if choice:
            space = env.observation_space["uncertainty"]
            assert obs["uncertainty"].dtype == np.float32 and space.contains(obs["uncertainty"])
            assert np.all(obs["uncertainty"] > 0)
    finally:
        env.close()


@pytest.mark.parametrize("choice", CHOICES)
def test_same_seed_determinism(choice):
    a, b = gym.make(ENV_ID, uncertainty=choice), gym.make(ENV_ID, uncertainty=choice)
    try:
        ra, rb = _rollout(a, seed=3), _rollout(b, seed=3)
        for oa, ob in zip(ra, rb, strict=True):
            assert oa.keys() == ob.keys()
            for k in oa:
                np.testing.assert_array_equal(oa[k], ob[k], err_msg=f"{choice}: {k}")
        if choice == "mc_dropout":
            # Seeded from the env's np_random: another seed draws other dropout masks for the same scan.
            est = load_estimator("mc_dropout")
            laser = ra[0]["laser"]
            u1 = est.predict(laser, np.random.default_rng(1))[1]
            u2 = est.predict(laser, np.random.default_rng(2))[1]
            assert not np.array_equal(u1, u2)
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("choice", ["laplace", "gaussian", "mc_dropout"])
def test_channels_are_the_estimator_output(choice):
    """The env publishes what the shipped estimator computes from the published laser scan."""
    env = gym.make(ENV_ID, uncertainty=choice)
    try:
        obs, _ = env.reset(seed=5)
        est = load_estimator(choice)
        if est.stochastic:
            assert est.predict(obs["laser"])[0].shape == obs["hallucinated"].shape
        else:
            y_hat, u_hat = est.predict(obs["laser"])
            np.testing.assert_allclose(obs["hallucinated"], np.clip(y_hat, 0, est.max_range), atol=1e-6)
            np.testing.assert_allclose(obs["uncertainty"], np.clip(u_hat, 0, est.max_range), atol=1e-6)
    finally:
        env.close()


def test_weights_folder_replaces_the_shipped_estimator_in_single_and_vector_envs(tmp_path):
    """``weights=`` loads ``<uncertainty>.pt`` from the folder (e.g. retrained weights), in every robot of a
    native vector env too; a folder without the file, or weights without a learned uncertainty, fail at once."""
    import torch

    from uncertnav_env.models import WeightsFileError

    est = load_estimator("laplace")
    with torch.no_grad():
        for p in est.networks["u"].parameters():
            p.mul_(0.5)  # another U: other u-hat, the same H
    est.save(tmp_path / "laplace.pt")
    mine = load_estimator("laplace", tmp_path)
    env = gym.make(ENV_ID, uncertainty="laplace", weights=tmp_path)
    venv = gym.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", uncertainty="laplace",
                        weights=str(tmp_path))  # fmt: skip
    try:
        obs, _ = env.reset(seed=5)
        y_hat, u_hat = mine.predict(obs["laser"])
        np.testing.assert_allclose(obs["uncertainty"], np.clip(u_hat, 0, mine.max_range), atol=1e-6)
        assert not np.allclose(obs["uncertainty"], np.clip(est.predict(obs["laser"])[1], 0, est.max_range))
        vobs, _ = venv.reset(seed=5)
        np.testing.assert_allclose(
            vobs["uncertainty"], np.clip(mine.predict(vobs["laser"])[1], 0, mine.max_range), atol=1e-6
        )
    finally:
        env.close()
        venv.close()
    with pytest.raises(WeightsFileError, match="gaussian.pt"):
        gym.make(ENV_ID, uncertainty="gaussian", weights=tmp_path)
    with pytest.raises(ValueError, match="weights"):
        gym.make(ENV_ID, uncertainty=None, weights=tmp_path)
