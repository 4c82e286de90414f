"""The array vector env's kernels: batched free driving equals Physics.step to the bit, the counter-based lidar
noise is batch-invariant and standard normal, robots sliding along walls (Pymunk and back) equal single envs,
and ``sync`` / ``info_rows`` give each robot's single-env view."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy import stats

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.envs.vector import info_row, info_rows
from uncertnav_env.physics import Physics, drive_free_batch
from uncertnav_env.sensing.noise import scan_noise
from uncertnav_env.world.loader import load_world


def test_drive_free_batch_equals_physics_step_to_the_bit():
    world = load_world("university_floor")
    rng = np.random.default_rng(0)
    robots = [Physics(world) for _ in range(8)]
    for p in robots:
        p.reset(world.start)
    state = np.array([p.free_state() for p in robots])
    twins = [Physics(world) for _ in range(8)]
    for p in twins:
        p.reset(world.start)
    moved_any = 0
    for _ in range(60):
        v, w = rng.uniform(-1, 1, 8), rng.uniform(-2, 2, 8)
        moved = np.empty(8, dtype=bool)
        drive_free_batch(state, v, w, np.ones(8, dtype=bool), robots[0].dt, robots[0].substeps, moved)
        for i, (p, twin) in enumerate(zip(robots, twins, strict=True)):
            assert twin.step(float(v[i]), float(w[i])) is None
            if moved[i]:
                moved_any += 1
            else:  # the disc did not hold the step: Physics drives it (and finds a new disc)
                p.set_free_state(*state[i].tolist())
                assert p.step(float(v[i]), float(w[i])) is None
                state[i] = p.free_state()
            assert state[i, :3].tolist() == list(twin.free_state()[:3]), i
    assert moved_any > 300  # most steps ran in the kernel


def test_scan_noise_is_batch_invariant_and_standard_normal():
    keys = np.array([3, 99, 2**62], dtype=np.int64)
    counters = np.array([0, 5, 7], dtype=np.int64)
    batch = np.empty((3, 128), np.float32)
    scan_noise(keys, counters, batch)
    for r in range(3):
        one = np.empty((1, 128), np.float32)
        scan_noise(keys[r : r + 1], counters[r : r + 1], one)
        np.testing.assert_array_equal(one[0], batch[r])
    assert not np.array_equal(batch[0], batch[1])
    many = np.empty((4000, 128), np.float32)
    scan_noise(np.full(4000, 11, np.int64), np.arange(4000, dtype=np.int64), many)
    z = many.ravel().astype(np.float64)
    assert abs(z.mean()) < 0.01 and abs(z.std() - 1.0) < 0.01
    assert stats.kstest(z, "norm").pvalue > 1e-3
    assert abs(np.corrcoef(many[:-1, 0], many[1:, 0])[0, 1]) < 0.05  # scans of one robot are independent
    assert abs(np.corrcoef(many[:, 0], many[:, 1])[0, 1]) < 0.05  # so are neighbouring bins


@pytest.mark.parametrize("autoreset_mode", ["NextStep", "SameStep"])
def test_robots_sliding_along_walls_equal_single_envs(autoreset_mode):
    n, steps = 4, 120
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    actions[..., 0] = 1.0  # full speed ahead: into walls, sliding along them
    make = dict(num_envs=n, world="teaching_room", collision="continue", max_episode_steps=50)
    native = gym.make_vec(
        "UncertNav-v0", vectorization_mode="vector_entry_point", autoreset_mode=autoreset_mode, **make
    )
    sync = gym.make_vec(
        "UncertNav-v0", vectorization_mode="sync", vector_kwargs={"autoreset_mode": autoreset_mode}, **make
    )
    a, b = native.reset(seed=3), sync.reset(seed=3)
    np.testing.assert_array_equal(a[0]["laser"], b[0]["laser"])
    contacts = 0
    for t in range(steps):
        a, b = native.step(actions[t]), sync.step(actions[t])
        for key in a[0]:
            np.testing.assert_array_equal(a[0][key], b[0][key], err_msg=f"t={t} {key}")
        for k in (1, 2, 3):
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"t={t} item {k}")
        np.testing.assert_array_equal(a[4]["pose"], b[4]["pose"])
        assert list(a[4]["collision_material"]) == list(b[4]["collision_material"])
        contacts += int(a[4]["collision"].sum())
    assert contacts > 20  # the robots did slide along walls


def test_sync_and_info_rows_give_each_robots_single_env_view():
    venv = gym.make_vec("UncertNav-v0", 3, vectorization_mode="vector_entry_point", uncertainty="oracle")
    venv.reset(seed=0)
    obs, _, _, _, infos = venv.step(np.full((3, 2), 0.5, np.float32))
    base = venv.unwrapped
    rows = info_rows(infos, 3)
    for i in range(3):
        env = base.sync(i)
        np.testing.assert_array_equal(env.physics.pose, base.poses[i])
        np.testing.assert_array_equal(env.last_scan[0], obs["laser"][i])
        assert rows[i].keys() == info_row(infos, i).keys()
        assert type(rows[i]["goal_distance"]) is float and type(rows[i]["collision"]) is bool
        np.testing.assert_array_equal(rows[i]["pose"], base.poses[i])
        assert rows[i]["reward_terms"] == info_row(infos, i)["reward_terms"]
    frame = base.envs[0].render_frame()
    assert frame.ndim == 3


def test_goal_field_batch_equals_goal_fields_to_the_bit():
    from uncertnav_env.envs.goal_potentials import GoalFieldBatch
    from uncertnav_env.envs.tasks import FreeSpace

    world = load_world("university_floor")
    space = FreeSpace(world, 0.18, 1.2)
    rng = np.random.default_rng(2)
    fields = [space.goal_field(space.sample_start(rng)[:2], np.asarray(world.start[:2])) for _ in range(3)]
    batch = GoalFieldBatch(3)
    for i, field in enumerate(fields):
        batch.set(i, field)
    x0, y0, x1, y1 = world.bounds
    for _ in range(200):  # anywhere on the floor: inside walls, off the window, on free cells
        poses = np.column_stack([rng.uniform(x0 - 1, x1 + 1, 3), rng.uniform(y0 - 1, y1 + 1, 3), np.zeros(3)])
        out = np.zeros(3)
        batch(poses, np.ones(3, dtype=bool), out)
        assert out.tolist() == [f(p) for f, p in zip(fields, poses, strict=True)]
