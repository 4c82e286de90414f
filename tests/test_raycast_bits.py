"""The grid kernel returns, bit for bit, the nearest hit over ALL segments computed with its own arithmetic:
whatever the traversal skips (cells, early stops, pooling reach, threads) never changes an output bit, which the
collision benchmark's counts and the vector env's equivalence rely on. The reference is brute force in numpy
(every ray against every distinct grid entry, the same float64 operations as ``raycast._hit``). Zeros are
compared as numbers: a ray that starts exactly on two segments meets them at 0.0 and -0.0, and which one it
reports follows the order of the start cell's entries, not the geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uncertnav_env.sensing.lidar import Lidar, LidarBatch
from uncertnav_env.sensing.raycast import COLLIDABLE, OPAQUE, SPECULAR, cast_scan, cast_scan_parallel
from uncertnav_env.world.generate.office import generate_office
from uncertnav_env.world.loader import load_world


def brute_force(lidar: Lidar, poses: np.ndarray, directions: np.ndarray, max_range: float, cos_glass: float):
    """Native ``(x, y)`` float64 ``(R, A)``: per ray the smallest ``t`` over every distinct entry of the grid."""
    entries = np.unique(lidar.grid.entries, axis=0)
    px, py, ex, ey, length = (entries[:, i][None, :] for i in range(5))
    flags = entries[:, 5].astype(np.int64)
    out_x = np.empty((len(poses), len(directions)))
    out_y = np.empty_like(out_x)
    for r, (ox, oy, yaw) in enumerate(poses):
        c, s = math.cos(yaw), math.sin(yaw)
        dx = (c * directions[:, 0] - s * directions[:, 1])[:, None]
        dy = (s * directions[:, 0] + c * directions[:, 1])[:, None]
        wx, wy = px - ox, py - oy
        denom = dx * ey - dy * ex
        abs_denom = np.abs(denom)
        sign = np.where(denom > 0.0, 1.0, -1.0)
        s_num = sign * (wx * dy - wy * dx)
        t_num = sign * (wx * ey - wy * ex)
        crossing = abs_denom > 1e-12 * length
        with np.errstate(divide="ignore", invalid="ignore"):
            t_cross = np.maximum(t_num / abs_denom, 0.0)
            cos_incidence = np.where(crossing, abs_denom / length, 0.0)
        hit_cross = (
            (s_num >= -1e-9 * abs_denom) & (s_num <= (1.0 + 1e-9) * abs_denom) & (t_num >= -1e-9 * abs_denom)
        )
        ta = wx * dx + wy * dy  # parallel: collinear hits at the nearer end
        tb = ta + ex * dx + ey * dy
        hit_par = (np.abs(wx * dy - wy * dx) <= 1e-9) & (np.maximum(ta, tb) >= -1e-9)
        hit = np.where(crossing, hit_cross, hit_par)
        t = np.where(crossing, t_cross, np.maximum(np.minimum(ta, tb), 0.0))
        sees = (flags & OPAQUE != 0) | ((flags & SPECULAR != 0) & (cos_incidence >= cos_glass))
        out_x[r] = np.minimum(np.where(hit & sees, t, np.inf).min(axis=1), max_range)
        out_y[r] = np.minimum(np.where(hit & (flags & COLLIDABLE != 0), t, np.inf).min(axis=1), max_range)
    return out_x, out_y


def bits(a: np.ndarray) -> np.ndarray:
    """The bit patterns of the float array ``a``, -0.0 read as 0.0 (module docstring)."""
    a = np.where(a == 0.0, 0.0, a).astype(a.dtype)
    return a.view(np.uint64 if a.dtype == np.float64 else np.uint32)


def hard_poses(lidar: Lidar, n: int, rng: np.random.Generator) -> np.ndarray:
    """Poses anywhere (also outside the grid), on segment vertices, on edges, and next to edges at yaws that
    are multiples of 45 degrees (rays along the axes and diagonals)."""
    (x0, y0), cell = lidar.grid.geometry[:2], lidar.grid.geometry[2]
    x1, y1 = x0 + lidar.grid.geometry[3] * cell, y0 + lidar.grid.geometry[4] * cell
    seg = lidar.segments
    k = rng.integers(0, len(seg), n)
    on_edge = seg[k, :2] + rng.uniform(0, 1, (n, 1)) * (seg[k, 2:] - seg[k, :2])
    return np.vstack(
        [
            np.column_stack(
                [rng.uniform(x0 - 2, x1 + 2, n), rng.uniform(y0 - 2, y1 + 2, n), rng.uniform(-7, 7, n)]
            ),
            np.column_stack([seg[k, :2], rng.uniform(-4, 4, n)]),
            np.column_stack([on_edge, rng.uniform(-4, 4, n)]),
            np.column_stack([on_edge + rng.normal(0, 1e-7, (n, 2)), rng.integers(-8, 8, n) * (math.pi / 4)]),
        ]
    )


@pytest.fixture(scope="module", params=["university_floor", "office_floor3", "procedural"])
def lidar(request):
    if request.param == "procedural":
        return Lidar(generate_office(np.random.default_rng(3)))
    return Lidar(load_world(request.param))


def test_native_scans_equal_brute_force_bit_for_bit(lidar):
    poses = hard_poses(lidar, 12, np.random.default_rng(1))
    cfg = lidar.config
    ref_x, ref_y = brute_force(
        lidar, poses, lidar._directions, cfg.max_range, math.cos(cfg.glass_return_angle)
    )
    for kernel in (cast_scan, cast_scan_parallel):  # float64 out, as the collision benchmark's sight lines
        x, y = np.empty_like(ref_x), np.empty_like(ref_y)
        assert kernel(poses, np.zeros(0, np.int64), lidar._directions, 1, cfg.max_range, lidar._cos_glass,
                      lidar._stack, np.zeros((0, 0), np.float32), 0.0, x, y) == -1  # fmt: skip
        np.testing.assert_array_equal(bits(x), bits(ref_x))
        np.testing.assert_array_equal(bits(y), bits(ref_y))


def test_arbitrary_directions_and_range_equal_brute_force(lidar):
    rng = np.random.default_rng(2)
    poses = hard_poses(lidar, 6, rng)
    directions = rng.normal(size=(48, 2))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    ref_x, ref_y = brute_force(lidar, poses, directions, 6.5, 0.9)
    x, y = np.empty_like(ref_x), np.empty_like(ref_y)
    cast_scan(poses, np.zeros(0, np.int64), directions, 1, 6.5, 0.9, lidar._stack, np.zeros((0, 0), np.float32),
              0.0, x, y)  # fmt: skip
    np.testing.assert_array_equal(bits(x), bits(ref_x))
    np.testing.assert_array_equal(bits(y), bits(ref_y))


def test_pooled_noisy_batch_scans_equal_brute_force(lidar):
    rng = np.random.default_rng(3)
    poses = hard_poses(lidar, 8, rng)
    cfg = lidar.config
    noise = rng.standard_normal((len(poses), cfg.n_beams), dtype=np.float32)
    ref_x, ref_y = brute_force(
        lidar, poses, lidar._directions, cfg.max_range, math.cos(cfg.glass_return_angle)
    )
    pool = cfg.native_beams // cfg.n_beams
    ref_x, ref_y = (r.reshape(len(poses), -1, pool).min(axis=2) for r in (ref_x, ref_y))
    noisy = np.minimum(np.maximum(ref_x + cfg.noise_std * noise.astype(np.float64), 0.0), cfg.max_range)
    ref_x = np.where(ref_x < cfg.max_range, noisy, ref_x).astype(np.float32)
    for threads in (1, 2):
        x, y = LidarBatch(threads).scan([lidar] * len(poses), poses, noise)
        np.testing.assert_array_equal(bits(x), bits(ref_x))
        np.testing.assert_array_equal(bits(y), bits(ref_y.astype(np.float32)))
