"""UncertNavEnv: checkers for every registered id, determinism, copies, actions, episode ends, info."""

import copy
import importlib.util
import math
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.envs import ENV_IDS, register_envs
from uncertnav_env.envs.uncertnav import UncertNavEnv
from uncertnav_env.robot import RobotConfig

INFO_KEYS = {
    "true_distance",
    "pose",
    "goal_xy",
    "goal_distance",
    "collision",
    "collision_material",
    "collision_part",
    "collision_obstacle",
    "cost",
    "is_success",
    "reward_terms",
}
HAS_PYGAME = importlib.util.find_spec("pygame") is not None


def teaching(**kwargs):
    return UncertNavEnv("teaching_room", **kwargs)


def rollout(env, seed, steps=60, reset_every=25):
    """Observations, rewards, flags and infos of a seeded random-action rollout."""
    rng = np.random.default_rng(seed)
    trace = [env.reset(seed=seed)]
    for t in range(1, steps):
        if t % reset_every == 0:
            trace.append(env.reset())
            continue
        trace.append(env.step(rng.uniform(-1, 1, 2).astype(np.float32)))
    return trace


def assert_same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            assert_same(a[k], b[k])
    elif isinstance(a, tuple | list):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            assert_same(x, y)
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b)
        assert a.dtype == b.dtype
    else:
        assert a == b


@pytest.mark.parametrize("env_id", sorted(ENV_IDS))
def test_checkers_pass_without_warnings(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(env_id, render_mode="rgb_array")
        # the human mode needs the optional pygame extra; rgb_array is checked below either way
        check_env(env.unwrapped, skip_render_check=not HAS_PYGAME)
        sb3_check_env(env)
        env.reset(seed=0)
        env_render_passive_checker(env.unwrapped)
        env.close()
    assert env.spec.max_episode_steps == ENV_IDS[env_id]["max_episode_steps"]


@pytest.mark.parametrize("env_id", ["UncertNav-v0", "UncertNavProcedural-v0"])
def test_same_seed_gives_identical_rollouts(env_id):
    a, b = gym.make(env_id), gym.make(env_id)
    assert_same(rollout(a, 3), rollout(b, 3))
    other = rollout(gym.make(env_id), 4)
    assert not np.array_equal(other[0][0]["laser"], rollout(a, 3)[0][0]["laser"])


def test_lidar_noise_comes_from_the_env_generator():
    env = teaching()
    o1, _ = env.reset(seed=5)
    o2, _ = env.reset(seed=5)
    o3, i3 = env.reset(seed=6)
    np.testing.assert_array_equal(o1["laser"], o2["laser"])
    assert not np.array_equal(o1["laser"], o3["laser"])
    quiet = teaching(lidar=type(env.lidar_config)(noise_std=0.0))
    o4, i4 = quiet.reset(seed=6)
    returned = o4["laser"] < env.lidar_config.max_range
    assert 0 < np.abs(o3["laser"] - o4["laser"])[returned].std() < 0.05
    np.testing.assert_array_equal(i3["true_distance"], i4["true_distance"])  # y is never noisy


@pytest.mark.parametrize("clone", [copy.deepcopy, lambda e: pickle.loads(pickle.dumps(e))])
def test_copies_continue_identically(clone):
    env = gym.make("UncertNavTeaching-v0", collision="continue")
    env.reset(seed=1, options={"start": (4.0, 2.5, 0.0), "goal": "window"})
    for _ in range(12):  # into the glass: the copy is taken in contact
        env.step(np.array([1.0, 0.1], np.float32))
    twin = clone(env)
    rng = np.random.default_rng(0)
    for _ in range(40):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        assert_same(env.step(action), twin.step(action))
    assert_same(env.reset(), twin.reset())


def test_non_finite_and_misshaped_actions_raise():
    env = teaching()
    env.reset(seed=0)
    for bad in ([np.nan, 0.0], [0.0, np.inf], np.array([-np.inf, 0.0], np.float32)):
        with pytest.raises(ValueError, match="finite"):
            env.step(bad)
    with pytest.raises(ValueError, match="shape"):
        env.step([0.1, 0.2, 0.3])


@pytest.mark.parametrize("mode", ["normalized", "velocity"])
def test_out_of_range_actions_are_clipped(mode):
    env = teaching(action=mode)
    env.reset(seed=0, options={"start": (2.0, 6.0, 0.3)})
    twin = copy.deepcopy(env)
    high = env.action_space.high
    cases = [((5.0, -7.0), (high[0], -high[1])), ((-3.0, 0.5 * high[1]), (-high[0], 0.5 * high[1]))]
    for big, clipped in cases:
        assert_same(env.step(np.array(big)), twin.step(np.array(clipped, np.float32)))
    if mode == "velocity":
        assert env.action_space.high.tolist() == [1.0, 2.0]


def test_actions_drive_at_the_documented_speeds():
    robot = RobotConfig(max_linear_speed=0.5, max_angular_speed=1.0)
    for mode, action in [("normalized", (1.0, 0.0)), ("velocity", (0.5, 0.0))]:
        env = teaching(action=mode, robot=robot)
        env.reset(seed=0, options={"start": (2.0, 6.0, 0.0)})
        _, _, _, _, info = env.step(np.array(action, np.float32))
        np.testing.assert_allclose(info["pose"], [2.0 + 0.5 * env.dt, 6.0, 0.0], atol=1e-12)


def test_info_and_observation_contents():
    env = teaching()
    obs, info = env.reset(seed=0, options={"start": (2.0, 6.0, 0.0), "goal": (8.5, 6.5)})
    assert set(info) == INFO_KEYS
    assert obs.keys() == {"laser", "goal"}
    assert obs["laser"].dtype == np.float32 and obs["laser"].shape == (128,)
    assert info["true_distance"].dtype == np.float32 and info["true_distance"].shape == (128,)
    assert np.all(info["true_distance"] <= obs["laser"] + 0.05)  # y <= x up to the noise
    np.testing.assert_allclose(obs["goal"], [math.hypot(6.5, 0.5), math.atan2(0.5, 6.5)], rtol=1e-6)
    np.testing.assert_array_equal(info["goal_xy"], [8.5, 6.5])
    assert info["collision"] is False and info["cost"] == 0.0 and info["collision_material"] == ""
    assert info["collision_part"] == "" and info["collision_obstacle"] == -1
    env.reset(options={"start": (2.0, 6.0, math.pi / 2), "goal": (2.0, 5.0)})
    obs, _, _, _, _ = env.step(np.zeros(2, np.float32))
    assert obs["goal"][1] == pytest.approx(-math.pi, abs=1e-6) or obs["goal"][1] == pytest.approx(math.pi)


def test_reward_is_progress_minus_time_penalty():
    env = teaching()
    _, info = env.reset(seed=0, options={"start": (2.0, 6.0, 0.0), "goal": (8.5, 6.5)})
    before = info["goal_distance"]
    _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0], np.float32))
    assert reward == pytest.approx((before - info["goal_distance"]) - 0.01)
    assert before - info["goal_distance"] > 0.09 and not (terminated or truncated)


@pytest.mark.parametrize("mode", ["terminate", "continue"])
def test_collision_with_glass_terminates_or_continues(mode):
    env = teaching(collision=mode)
    env.reset(seed=0, options={"start": (4.0, 2.5, 0.0), "goal": "window"})
    seen = []
    for _ in range(30):
        _, reward, terminated, _, info = env.step(np.array([1.0, 0.0], np.float32))
        seen.append(info["collision"])
        if info["collision"]:
            assert (info["collision_material"], info["collision_part"]) == ("glass", "pane")
            assert info["cost"] == 1.0
            assert info["collision_obstacle"] == 1 and reward < -9.0
            assert terminated == (mode == "terminate")
            if terminated:
                break
        else:
            assert info["cost"] == 0.0 and not terminated
        assert info["pose"][0] < 5.0 - 0.01 - 0.18 + 0.03  # never through the pane
    assert any(seen)
    if mode == "continue":
        assert sum(seen) > 10  # pressed against the glass, every step is a contact


def test_reaching_the_goal_is_a_success():
    env = teaching()
    env.reset(seed=0, options={"start": (7.5, 1.5, 0.0), "goal": "corner"})
    steps = 0
    while steps < 20:
        _, reward, terminated, _, info = env.step(np.array([1.0, 0.0], np.float32))
        steps += 1
        if terminated:
            break
    assert info["is_success"] and not info["collision"] and steps == 8  # 1 m at 0.1 m/step, 0.3 m tolerance
    assert info["goal_distance"] <= env.goal_tolerance and reward > 10.0


def test_reset_options_and_their_errors():
    env = teaching()
    names = {g.name for g in env.world.goals}
    goals = {tuple(env.reset(seed=s)[1]["goal_xy"]) for s in range(20)}
    assert goals == {tuple(map(float, g.xy)) for g in env.world.goals}  # random goals cover the world's
    _, info = env.reset(options={"goal": "door", "start": (2.0, 2.0, 1.0)})
    assert tuple(info["goal_xy"]) == (1.5, 6.5) and tuple(info["pose"]) == (2.0, 2.0, 1.0)
    with pytest.raises(ValueError, match="unknown option"):
        env.reset(options={"begin": (1, 1, 0)})
    with pytest.raises(ValueError, match=r"overlaps obstacles\[1\] \(pane\)"):
        env.reset(options={"start": (5.0, 2.5, 0.0)})
    with pytest.raises(ValueError, match="unknown goal 'moon'"):
        env.reset(options={"goal": "moon"})
    with pytest.raises(ValueError, match="finite"):
        env.reset(options={"start": (np.nan, 1.0, 0.0)})
    with pytest.raises(ValueError, match="unreachable"):
        env.reset(options={"goal": (2.5, 4.0)})  # the table
    assert names == {"door", "window", "corner"}


def test_constructor_rejects_bad_arguments():
    with pytest.raises(TypeError):
        gym.make("UncertNavTeaching-v0", colision="continue")
    with pytest.raises(ValueError, match="collision"):
        teaching(collision="bounce")
    with pytest.raises(ValueError, match="uncertainty"):
        teaching(uncertainty="bayes")
    with pytest.raises(ValueError, match="goal_tolerance"):
        teaching(goal_tolerance=-1.0)
    with pytest.raises(TypeError, match="LidarConfig"):
        teaching(lidar={"n_beams": 64})


def test_time_limit_truncates():
    env = gym.make("UncertNavTeaching-v0", max_episode_steps=5)
    env.reset(seed=0, options={"start": (2.0, 6.0, 0.0)})
    flags = [env.step(np.array([0.0, 1.0], np.float32))[3] for _ in range(5)]
    assert flags == [False] * 4 + [True]


def test_procedural_worlds_change_per_reset_and_follow_the_seed():
    env = gym.make("UncertNavProcedural-v0")
    env.reset(seed=11)
    first = env.unwrapped.world.name
    env.reset()
    assert env.unwrapped.world.name != first
    env.reset(seed=11)
    assert env.unwrapped.world.name == first


def test_registration_is_idempotent():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        register_envs()
        register_envs()
    for env_id in ENV_IDS:
        assert env_id in gym.registry


def test_demo_prints_statistics_and_writes_a_picture(tmp_path, capsys):
    from PIL import Image

    from uncertnav_env.envs import demo

    out = tmp_path / "demo.png"
    stats = demo("teaching_room", episodes=2, seed=0, out_png=out, max_steps=40)
    assert [s["episode"] for s in stats] == [0, 1] and all(0 < s["steps"] <= 40 for s in stats)
    printed = capsys.readouterr().out
    assert "episode 0:" in printed and "episode 1:" in printed and str(out) in printed
    assert Image.open(out).size[0] > 500
    assert stats == demo("teaching_room", episodes=2, seed=0, out_png=None, max_steps=40)


def test_demo_expert_reaches_its_goals_and_the_reactive_controller_is_selectable():
    from uncertnav_env.envs import demo

    expert = demo("teaching_room", episodes=3, seed=0, out_png=None, max_steps=300)
    assert all(s["success"] and s["collision_steps"] == 0 for s in expert)
    # the lidar-only controller drives into the glass it cannot see and stays there until the time limit
    (reactive,) = demo(
        "teaching_room", episodes=1, seed=0, out_png=None, max_steps=100, controller="reactive"
    )
    assert not reactive["success"] and reactive["steps"] == 100
    assert reactive["hit"] == ["glass pane"] and reactive["collision_steps"] >= 20
    with pytest.raises(ValueError, match="controller"):
        demo("teaching_room", episodes=1, out_png=None, controller="magic")
