"""Vector envs: the native batched env against gymnasium's vectorisers, vector-safe infos under every
vectoriser (gymnasium sync/async with fork and spawn, SB3 Dummy/Subproc), fork safety, bad input."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.envs import ENV_IDS
from uncertnav_env.envs.vector import UncertNavVectorEnv
from uncertnav_env.sensing.lidar import Lidar, LidarBatch
from uncertnav_env.world.generate.office import generate_office
from uncertnav_env.world.loader import load_world

CHANNELS = ("hallucinated", "uncertainty")


def random_actions(n: int, steps: int, seed: int) -> np.ndarray:
    """Actions biased forward, so that robots hit things and episodes end (terminations, autoresets)."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    a[..., 0] = np.abs(a[..., 0])
    return a


def run(venv, actions, seed):
    trace = [venv.reset(seed=seed)]
    for a in actions:
        trace.append(venv.step(a))
    venv.close()
    return trace


def assert_info_equal(a, b, path=""):
    assert a.keys() == b.keys(), path
    for key in a:
        if isinstance(a[key], dict):
            assert_info_equal(a[key], b[key], f"{path}{key}.")
        elif a[key].dtype == object:
            assert list(a[key]) == list(b[key]), f"{path}{key}"
        else:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{path}{key}")


def assert_same_trace(native, sync, channel_tol=None):
    done_somewhere = False
    for t, (n, s) in enumerate(zip(native, sync, strict=True)):
        obs_n, obs_s = n[0], s[0]
        assert obs_n.keys() == obs_s.keys()
        for key in obs_n:
            if key in CHANNELS and channel_tol is not None:
                np.testing.assert_allclose(obs_n[key], obs_s[key], atol=channel_tol, err_msg=f"t={t} {key}")
            elif key not in CHANNELS or channel_tol is not None:
                np.testing.assert_array_equal(obs_n[key], obs_s[key], err_msg=f"t={t} {key}")
        if len(n) == 5:
            for k in (1, 2, 3):
                np.testing.assert_array_equal(n[k], s[k], err_msg=f"t={t} item {k}")
            done_somewhere |= bool(np.any(n[2] | n[3]))
        assert_info_equal(n[-1], s[-1])
    assert done_somewhere, "the rollout never ended an episode: it tests no autoreset"


@pytest.mark.parametrize(
    ("env_id", "kwargs", "tol"),
    [
        ("UncertNavTeaching-v0", {}, None),
        ("UncertNavTeaching-v0", {"uncertainty": "oracle"}, 0.0),
        ("UncertNavRoomTask-v0", {"uncertainty": "laplace"}, 1e-4),
        ("UncertNavProceduralRoomTask-v0", {}, None),
        ("UncertNavFloorGuidedTask-v0", {}, None),
        ("UncertNavRoomTask-v0", {"uncertainty": "mc_dropout"}, None),  # channels: same distribution only
    ],
)
def test_native_vector_env_equals_sync_vector_env(env_id, kwargs, tol):
    n, steps = 3, 70
    actions = random_actions(n, steps, seed=1)
    make = dict(num_envs=n, max_episode_steps=40, **kwargs)
    native = run(gym.make_vec(env_id, vectorization_mode="vector_entry_point", **make), actions, seed=7)
    sync = run(gym.make_vec(env_id, vectorization_mode="sync", **make), actions, seed=7)
    assert_same_trace(native, sync, channel_tol=tol)


def test_every_registered_id_has_a_native_vector_env():
    for env_id in ENV_IDS:
        venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
        assert isinstance(venv.unwrapped, UncertNavVectorEnv)
        obs, info = venv.reset(seed=0)
        assert venv.observation_space.contains(obs), env_id
        obs, *_ = venv.step(venv.action_space.sample())
        assert venv.observation_space.contains(obs), env_id
        venv.close()


def test_same_step_autoreset_reports_the_final_observation():
    venv = gym.make_vec(
        "UncertNavTeaching-v0", num_envs=2, vectorization_mode="vector_entry_point", autoreset_mode="SameStep"
    )
    assert venv.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    venv.reset(seed=0)
    forward = np.array([[1.0, 0.0], [0.0, 0.0]], np.float32)  # robot 0 drives into the wall, robot 1 stands
    for _ in range(200):
        obs, reward, terminated, truncated, info = venv.step(forward)
        if terminated[0]:
            break
    assert terminated[0] and not terminated[1]
    assert info["_final_obs"].tolist() == [True, False]
    final = info["final_obs"][0]
    assert final["laser"].min() < 0.3  # the episode ended at the wall ...
    assert obs["laser"][0].min() > 0.2 and not np.array_equal(final["laser"], obs["laser"][0])  # ... reset
    assert info["final_info"]["collision"][0] and info["final_info"]["collision_material"][0] != ""
    venv.close()


def test_lidar_batch_over_several_worlds_equals_one_scan_per_robot(monkeypatch):
    monkeypatch.setattr(
        "uncertnav_env.threads.busy_elsewhere", lambda: 0.0
    )  # two threads even on a busy machine
    worlds = [load_world("teaching_room"), generate_office(np.random.default_rng(3))]
    lidars = [Lidar(w) for w in worlds]
    rng = np.random.default_rng(0)
    robots = [lidars[i % 2] for i in range(10)]
    poses = np.array(
        [[*r.grid.geometry[:2] + 2.0 + rng.uniform(0, 3, 2), rng.uniform(-3, 3)] for r in robots]
    )
    noise_rngs = [np.random.default_rng(i) for i in range(10)]
    noise = np.vstack([r.draw_noise(g) for r, g in zip(robots, noise_rngs, strict=True)])
    x, y = LidarBatch(threads=2).scan(robots, poses, noise)  # 10 poses: the parallel kernel
    for i, robot in enumerate(robots):
        xi, yi = robot.scan(poses[i], np.random.default_rng(i))
        np.testing.assert_array_equal(x[i], xi)
        np.testing.assert_array_equal(y[i], yi)


@pytest.mark.parametrize("num_envs", [0, -1, 1.5, "2", True])
def test_bad_num_envs(num_envs):
    with pytest.raises(ValueError, match="num_envs"):
        UncertNavVectorEnv(num_envs, world="teaching_room")


def test_bad_actions_and_options():
    venv = UncertNavVectorEnv(2, world="teaching_room")
    venv.reset(seed=0)
    for bad in (np.zeros((3, 2)), np.zeros(2), [["a", "b"], ["c", "d"]], np.full((2, 2), np.nan)):
        with pytest.raises(ValueError, match="actions"):
            venv.step(bad)
    with pytest.raises(ValueError, match="options must be one value or a sequence of num_envs=2"):
        venv.reset(options=[{}, {}, {}])
    with pytest.raises(ValueError, match="seed must be one value or a sequence of num_envs=2"):
        venv.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="unknown option"):
        venv.reset(options=[{}, {"magic": 1}])
    obs, _ = venv.reset(seed=[3, 4])
    assert obs["laser"].shape == (2, venv.single_observation_space["laser"].shape[0])
    venv.close()


# ---------------------------------------------------------------------------------------------------------
# Vector-safe infos: one robot collides while the other does not, under every vectoriser


def collide_scenario(
    kind: str, context: str = "-", uncertainty: str | None = None, wrap: bool = False
) -> float:
    """Robot 0 drives into a wall while robot 1 stands, under vectoriser ``kind``; returns the seconds from
    construction to the first observation."""
    import time

    kwargs = {} if uncertainty is None else {"uncertainty": uncertainty}
    wrappers = []
    if wrap:
        from uncertnav_env.envs.map_wrapper import UncertaintyMapWrapper

        wrappers = [lambda e: UncertaintyMapWrapper(e, source="oracle")]
    forward = np.array([[1.0, 0.0], [0.0, 0.0]], np.float32)
    t0 = time.perf_counter()
    if kind in ("sync", "async"):
        vector_kwargs = {"context": context} if kind == "async" else {}
        venv = gym.make_vec("uncertnav_env:UncertNavTeaching-v0", num_envs=2, vectorization_mode=kind,
                            vector_kwargs=vector_kwargs, wrappers=wrappers, **kwargs)  # fmt: skip
        venv.reset(seed=0)
        started = time.perf_counter() - t0
        for _ in range(200):
            obs, reward, term, trunc, info = venv.step(forward)
            if term[0]:
                break
        assert term[0] and not term[1], (term, info)
        assert info["collision_material"].tolist()[1] == "" and info["collision_obstacle"][1] == -1
        assert info["collision_obstacle"].dtype.kind == "i" and info["collision_material"][0] != ""
        venv.step(forward)  # the autoreset step
    else:
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

        def make():
            env = gym.make("uncertnav_env:UncertNavTeaching-v0", **kwargs)
            return wrappers[0](env) if wrappers else env

        cls = DummyVecEnv if kind == "dummy" else SubprocVecEnv
        venv = cls([make, make], **({} if kind == "dummy" else {"start_method": context}))
        venv.seed(0)
        venv.reset()
        started = time.perf_counter() - t0
        for _ in range(200):
            obs, reward, dones, infos = venv.step(forward)
            if dones[0]:
                break
        assert dones[0] and not dones[1]
        assert infos[0]["collision_material"] != "" and infos[1]["collision_obstacle"] == -1
        assert "terminal_observation" in infos[0]
    venv.close()
    return started


@pytest.mark.parametrize(
    "args",
    [("sync", "-", None, False), ("sync", "-", "laplace", True), ("dummy", "-", "laplace", True)],
    ids=lambda a: "-".join(map(str, a)),
)
def test_one_robot_collides_and_the_other_does_not(args):
    collide_scenario(*args)


@pytest.mark.timeout(300)
def test_multi_process_vectorisers_with_one_robot_colliding():
    """Async (fork with channels first, in a fresh interpreter whose parent never ran torch; then spawn with
    the map wrapper) and SB3 SubprocVecEnv, all in one fresh interpreter with a hard timeout: a hang fails
    instead of stalling CI."""
    scenarios = [
        ("async", "fork", "laplace", False),
        ("async", "spawn", None, True),
        ("subproc", "fork", None, False),
    ]
    script = (
        f"import sys; sys.path.insert(0, {str(__import__('pathlib').Path(__file__).parent)!r})\n"
        "import test_vector as t\n"
        f"for args in {scenarios!r}:\n"
        "    print('started_s', args[0], args[1], round(t.collide_scenario(*args), 2))\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = [line.split() for line in done.stdout.splitlines() if line.startswith("started_s")]
    assert len(lines) == len(scenarios)
    fork_start = float(lines[0][3])
    # The docs promise the first observation about 0.3 s after construction (an idle 2-core machine); 10 s
    # leaves room for a loaded CI machine and the subprocess's first numba and torch calls.
    assert fork_start < 10.0


def test_sb3_adapter_trains_ppo_with_the_map_wrapper():
    from stable_baselines3 import PPO

    from uncertnav_env.envs.map_wrapper import UncertaintyMapVectorWrapper
    from uncertnav_env.envs.sb3 import SB3VecEnv, sb3_vec_env

    base = gym.make_vec(
        "UncertNavRoomTask-v0", 4, vectorization_mode="vector_entry_point", autoreset_mode="SameStep"
    )
    venv = SB3VecEnv(UncertaintyMapVectorWrapper(base, source="oracle", crop_size=36))
    assert venv.observation_space["map"].shape == (1, 36, 36)
    venv.seed(5)
    first = venv.reset()
    venv.seed(5)
    np.testing.assert_array_equal(venv.reset()["laser"], first["laser"])  # seeds apply at the next reset
    model = PPO("MultiInputPolicy", venv, n_steps=16, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(64)
    forward = np.tile([[1.0, 0.0]], (4, 1)).astype(np.float32)
    for _ in range(200):
        obs, rewards, dones, infos = venv.step(forward)
        if dones.any():
            break
    i = int(np.flatnonzero(dones)[0])
    assert "terminal_observation" in infos[i] and infos[i]["terminal_observation"]["map"].shape == (1, 36, 36)
    assert isinstance(infos[i]["collision_material"], str) and "TimeLimit.truncated" in infos[i]
    venv.close()
    with pytest.raises(ValueError, match="SameStep"):
        SB3VecEnv(gym.make_vec("UncertNavTeaching-v0", 2, vectorization_mode="vector_entry_point"))
    assert sb3_vec_env("UncertNavTeaching-v0", 2).num_envs == 2
