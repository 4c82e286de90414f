"""The batched map kernel (uncertnav_env.mapping.batch): every robot's Algorithm-1 update and egocentric crop in
one call, equal to the bit to the per-robot maps (UncertaintyMap.integrate) and to the crop's definition computed
sample by sample; the map wrappers on top of it, in both autoreset modes and on procedural floors."""

from __future__ import annotations

import copy
import math

import gymnasium as gym
import numpy as np
import pytest
from numba import njit

import uncertnav_env  # noqa: F401  (registers the ids)
from uncertnav_env.envs.map_wrapper import MIN_UNCERTAINTY, UncertaintyMapVectorWrapper, UncertaintyMapWrapper
from uncertnav_env.mapping.batch import MapBatch
from uncertnav_env.mapping.crop import _encode, _lookup, crop_samples, egocentric_crop, encode_tables
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.uncertainty_map import UncertaintyMap


def reference_crop(log_odds, grid, pose, size, resolution):
    """The crop's definition (uncertnav_env.mapping.crop), sample by sample with numpy and math.exp."""
    k = crop_samples(resolution, grid.resolution)
    half = (size - 1) / 2.0
    offsets = np.array([(i - half + (a + 0.5) / k - 0.5) * resolution for i in range(size) for a in range(k)])
    left, fwd = offsets[:, None], offsets[None, :]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    col = np.floor((pose[0] + c * fwd - s * left - grid.origin[0]) / grid.resolution)
    row = np.floor((pose[1] + s * fwd + c * left - grid.origin[1]) / grid.resolution)
    rows, cols = grid.shape
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    values = np.where(
        inside, log_odds[np.clip(row, 0, rows - 1).astype(int), np.clip(col, 0, cols - 1).astype(int)], 0.0
    )
    best = values.reshape(size, k, size, k).max(axis=(1, 3))
    return np.array([[round(255.0 / (1.0 + math.exp(-m))) for m in line] for line in best], np.uint8)


def _random_map(rng, grid):
    log_odds = rng.normal(0.0, 1.5, grid.shape)
    log_odds[rng.random(grid.shape) < 0.3] = 0.0  # unknown cells
    return log_odds


def test_crop_kernel_equals_the_definition_sample_by_sample():
    rng = np.random.default_rng(0)
    grid = GridSpec((-1.15, -0.35), 0.1, (120, 170))
    log_odds = _random_map(rng, grid)
    poses = [(rng.uniform(-3, 20), rng.uniform(-3, 14), rng.uniform(-4, 4)) for _ in range(12)]
    poses += [
        (3.0, 2.0, 0.0),
        (5.05, 4.15, math.pi / 2),
        (2.0, 6.0, -math.pi),
        (8.0, 3.0, math.pi / 4),
    ]  # on borders
    for n, pose in enumerate(poses):
        size, resolution = [(64, 20.0 / 64), (21, 0.2), (9, 0.1), (16, 0.05)][n % 4]
        got = egocentric_crop(
            log_odds, grid, np.array(pose), size, resolution, np.empty((size, size), np.uint8)
        )
        np.testing.assert_array_equal(
            got, reference_crop(log_odds, grid, pose, size, resolution), err_msg=str(pose)
        )


def test_a_sample_on_a_cell_border_takes_the_exact_division():
    # 0.3 / 0.1 rounds to 2.9999999999999996 (cell 2) while 0.3 * (1 / 0.1) rounds to 3.0000000000000004 (cell 3)
    assert math.floor(0.3 / 0.1) == 2 and math.floor(0.3 * (1 / 0.1)) == 3
    grid = GridSpec((0.0, 0.0), 0.1, (1, 5))
    log_odds = np.array([[0.0, 0.0, 2.0, -2.0, 0.0]])
    crop = egocentric_crop(log_odds, grid, np.array([0.3, 0.05, 0.0]), 1, 0.1, np.empty((1, 1), np.uint8))
    assert crop[0, 0] == round(255 / (1 + math.exp(-2.0)))  # cell 2, as floor((x - x0) / res)


def test_encoding_lookup_equals_round_255_p():
    thresholds, _ = encode_tables()
    assert thresholds[0] == -np.inf and thresholds[256] == np.inf and np.all(np.diff(thresholds) > 0)
    rng = np.random.default_rng(1)
    inner = thresholds[1:256]
    m = np.concatenate([rng.normal(0, 3, 20_000), inner, np.nextafter(inner, -np.inf), np.nextafter(inner, np.inf),
                        [0.0, -0.0, 8.0, -8.0, 1e300, -1e300, 5e-324]])  # fmt: skip
    got, want = _encode_both(m, *encode_tables())
    np.testing.assert_array_equal(got, want)


@njit
def _encode_both(m, thresholds, buckets):
    out = np.empty((2, m.size), np.int64)
    for i in range(m.size):
        out[0, i], out[1, i] = _lookup(m[i], thresholds, buckets), _encode(m[i])
    return out[0], out[1]


@pytest.mark.parametrize("threads", [1, 2])
def test_map_batch_equals_per_robot_maps_and_crops(threads):
    rng = np.random.default_rng(2)
    grids = [GridSpec((-1.0, -1.0), 0.1, (90, 140)), GridSpec((-3.3, 0.7), 0.1, (160, 75))]
    batch = MapBatch(4, 0.1, 0.02, "gaussian", 24, 0.25, threads=threads)
    angles = np.linspace(-2.3, 2.3, 48)
    refs = []
    for i in range(4):
        batch.reset(i, grids[i % 2])
        refs.append(UncertaintyMap(grids[i % 2], alpha=0.02, model="gaussian"))
    for step in range(4):
        robots = np.array([3, 0, 2] if step % 2 else [0, 1, 2, 3])
        poses = np.column_stack([rng.uniform(0, 6, robots.size), rng.uniform(1, 6, robots.size),
                                 rng.uniform(-4, 4, robots.size)])  # fmt: skip
        y_hat = rng.uniform(0.0, 9.0, (robots.size, angles.size)).astype(np.float32)
        u_hat = rng.uniform(1e-3, 1.5, (robots.size, angles.size)).astype(np.float32)
        crops = batch.update(robots, poses, angles, y_hat, u_hat, 8.0)
        assert crops.shape == (robots.size, 1, 24, 24) and crops.dtype == np.uint8
        for r, i in enumerate(robots):
            refs[i].integrate(poses[r], angles, y_hat[r], u_hat[r], 8.0)
            np.testing.assert_array_equal(batch.maps[i].log_odds, refs[i].log_odds)
            want = reference_crop(refs[i].log_odds, refs[i].grid, poses[r], 24, 0.25)
            np.testing.assert_array_equal(crops[r, 0], want)
    batch.reset(1, grids[1])  # a new grid: a new map
    assert batch.maps[1].grid == grids[1] and not batch.maps[1].log_odds.any()


def test_map_batch_rejects_bad_input():
    batch = MapBatch(2, 0.1, 0.01, "laplace", 8, 0.2)
    angles = np.zeros(3)
    with pytest.raises(RuntimeError, match="reset"):
        batch.update([0], np.zeros((1, 3)), angles, np.ones((1, 3)), 0.1, 5.0)
    for i in range(2):
        batch.reset(i, GridSpec(resolution=0.1, shape=(10, 10)))
    with pytest.raises(ValueError, match="once"):
        batch.update([1, 1], np.zeros((2, 3)), angles, np.ones((2, 3)), 0.1, 5.0)
    with pytest.raises(ValueError, match=r"\[0, 2\)"):
        batch.update([2], np.zeros((1, 3)), angles, np.ones((1, 3)), 0.1, 5.0)
    with pytest.raises(ValueError, match="u_hat"):
        batch.update([0], np.zeros((1, 3)), angles, np.ones((1, 3)), 0.0, 5.0)
    with pytest.raises(ValueError, match="expected robots"):
        batch.update([0], np.zeros((1, 3)), angles, np.ones((1, 4)), 0.1, 5.0)
    with pytest.raises(ValueError, match="resolution"):
        batch.reset(0, GridSpec(resolution=0.05, shape=(10, 10)))


class _Reference:
    """The per-robot maps of the vector wrapper, built from the vector env's arrays one robot at a time."""

    def __init__(self, base, wrapper):
        self.base, self.config, self.maps = base, wrapper.config, {}
        self.angles, self.max_range = (
            base.envs[0].lidar_config.beam_angles,
            base.envs[0].lidar_config.max_range,
        )

    def clear(self, i):
        grid = GridSpec.around(self.base.envs[i].world.bounds, self.config.resolution, self.config.margin)
        self.maps[i] = UncertaintyMap(grid, alpha=self.config.alpha, model=self.config.model)

    def crop(self, i, pose, scan):
        _, y, y_hat, u_hat = scan
        if self.config.source == "estimate":
            y, u = y_hat, np.maximum(u_hat, MIN_UNCERTAINTY)
        else:
            u = self.config.oracle_uncertainty
        m = self.maps[i]
        m.integrate(pose, self.angles, y, u, self.max_range)
        return reference_crop(m.log_odds, m.grid, pose, self.config.crop_size, self.config.crop_resolution)[
            None
        ]


@pytest.mark.timeout(300)
@pytest.mark.parametrize(("mode", "uncertainty", "source"), [("NextStep", "laplace+", "estimate"),
                                                             ("SameStep", None, "oracle")])  # fmt: skip
def test_vector_wrapper_equals_per_robot_maps_through_autoresets_on_procedural_floors(
    mode, uncertainty, source
):
    n, steps = 3, 14
    kwargs = {"uncertainty": uncertainty} if uncertainty else {}
    venv = UncertaintyMapVectorWrapper(
        gym.make_vec("UncertNavProcedural-v0", n, vectorization_mode="vector_entry_point", max_episode_steps=4,
                     procedural_floors=2, autoreset_mode=mode, **kwargs),
        crop_size=20, source=source,
    )  # fmt: skip
    base = venv.unwrapped
    ref = _Reference(base, venv)
    obs, _ = venv.reset(seed=5)
    for i in range(n):
        ref.clear(i)
    scans = lambda i: tuple(None if s is None else s[i] for s in base.last_scans)  # noqa: E731
    for i in range(n):
        np.testing.assert_array_equal(obs["map"][i], ref.crop(i, base.poses[i], scans(i)))
    assert len({ref.maps[i].grid for i in range(n)}) > 1  # the robots' floors differ
    starts, worlds_changed, ended = np.zeros(n, bool), 0, 0
    rng = np.random.default_rng(0)
    for _ in range(steps):
        worlds = [env.world for env in base.envs]
        obs, _, term, trunc, infos = venv.step(
            rng.uniform([0.2, -1.0], [1.0, 1.0], (n, 2)).astype(np.float32)
        )
        done = term | trunc
        ended += int(done.sum())
        if mode == "SameStep":
            for i in np.flatnonzero(done):
                pose, scan = base.final_scans[int(i)]
                np.testing.assert_array_equal(infos["final_obs"][i]["map"], ref.crop(i, pose, scan))
            starts = done
        for i in range(n):
            if starts[i]:
                worlds_changed += base.envs[i].world is not worlds[i]
                ref.clear(i)
            np.testing.assert_array_equal(obs["map"][i], ref.crop(i, base.poses[i], scans(i)))
            np.testing.assert_array_equal(venv.uncertainty_maps[i].log_odds, ref.maps[i].log_odds)
        if mode == "NextStep":
            starts = done
    assert ended >= n and worlds_changed >= 1  # autoresets happened, some onto another floor
    venv.close()


def test_a_deep_copy_of_the_wrappers_continues_identically():
    single = UncertaintyMapWrapper(gym.make("UncertNavTeaching-v0"), source="oracle", crop_size=16)
    vector = UncertaintyMapVectorWrapper(
        gym.make_vec("UncertNavTeaching-v0", 2, vectorization_mode="vector_entry_point"),
        source="oracle",
        crop_size=16,
    )
    single.reset(seed=0)
    vector.reset(seed=0)
    for env, action in (
        (single, np.array([0.5, 0.2], np.float32)),
        (vector, np.full((2, 2), 0.5, np.float32)),
    ):
        env.step(action)
        twin = copy.deepcopy(env)
        for _ in range(3):
            np.testing.assert_array_equal(env.step(action)[0]["map"], twin.step(action)[0]["map"])
