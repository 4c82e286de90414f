"""The SLAM baseline: a laser-only occupancy grid with the classic inverse sensor model on ``x``.

Textbook occupancy grid mapping (Thrun et al., *Probabilistic Robotics*, table 9.1-9.2) on the raw lidar
ranges: along each beam (exact traversal, :mod:`uncertnav_env.mapping.traversal`, the same walk as the
uncertainty map) every cell before the one containing the return gets ``l_free = log(p_free / (1 - p_free))``,
the cell containing the return (a hit thickness of one cell) gets ``l_occ = log(p_occ / (1 - p_occ))``. A
max-range reading (``x >= max_range``: nothing returned) marks free space up to ``max_range`` and no hit.
The prior is 0.5 (log-odds 0); cells no beam ever crossed stay *unknown*.

:meth:`LaserOccupancyMap.trinary` thresholds it like a ROS SLAM map saved by map_saver (docs/design.md section 5.1).
Poses are taken as given; :func:`perturb_poses` makes odometry-like noisy poses for a SLAM-with-drift
baseline (the caller decides which poses the map is built from).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.special import expit

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.traversal import buffer_size, scan_inputs, traverse


class LaserOccupancyMap:
    """Log-odds occupancy grid from lidar scans (see module docstring).

    Args:
        grid: the map's grid.
        p_occ: inverse sensor model probability of the hit cell, in (0.5, 1).
        p_free: inverse sensor model probability of the cells before the hit, in (0, 0.5).
    """

    def __init__(self, grid: GridSpec, p_occ: float = 0.7, p_free: float = 0.4):
        if not (0.5 < p_occ < 1.0):
            raise ValueError(f"LaserOccupancyMap: p_occ must be in (0.5, 1), got {p_occ!r}")
        if not (0.0 < p_free < 0.5):
            raise ValueError(f"LaserOccupancyMap: p_free must be in (0, 0.5), got {p_free!r}")
        self.grid = grid
        self.p_occ = float(p_occ)
        self.p_free = float(p_free)
        self.log_odds = np.zeros(grid.shape)
        """Accumulated log-odds of occupied, ``(rows, cols)`` float64 (0 = prior 0.5)."""
        self.observations = np.zeros(grid.shape, dtype=np.int32)
        """How many beam updates each cell received; 0 = never observed (unknown)."""

    def reset(self) -> None:
        """Forget every scan."""
        self.log_odds[:] = 0.0
        self.observations[:] = 0

    def integrate(self, pose: np.ndarray, beam_angles: np.ndarray, x: np.ndarray, max_range: float) -> None:
        """Add one scan (``pose`` (3,), ``x`` (N,)) or several (``pose`` (P, 3), ``x`` (P, N)).

        ``pose`` rows are ``(x [m], y [m], yaw [rad])``; ``beam_angles`` (N,) [rad] relative to the heading;
        ``x`` measured ranges [m] (>= 0; ``>= max_range`` means no return); ``max_range`` [m].
        """
        poses, angles, ranges, _ = scan_inputs(
            pose, beam_angles, x, None, max_range, "LaserOccupancyMap.integrate"
        )
        g = self.grid
        l_occ = math.log(self.p_occ / (1.0 - self.p_occ))
        l_free = math.log(self.p_free / (1.0 - self.p_free))
        cap = buffer_size(float(max_range), g.resolution)
        _integrate_laser(
            self.log_odds, self.observations, poses, angles, ranges, float(max_range),
            g.origin[0], g.origin[1], g.resolution, l_occ, l_free, cap,
        )  # fmt: skip

    def occupancy(self) -> np.ndarray:
        """P(occupied) in [0, 1], ``(rows, cols)``; 0.5 where never observed."""
        return expit(self.log_odds)

    def trinary(self, occupied_thresh: float = 0.65, free_thresh: float = 0.196) -> np.ndarray:
        """ROS values ``(rows, cols)`` int8: 100 where P(occ) > occupied_thresh, 0 where P(occ) < free_thresh,
        -1 otherwise and wherever never observed (map_saver thresholds, docs/design.md section 5.1)."""
        if not (0.0 <= free_thresh < occupied_thresh <= 1.0):
            raise ValueError(
                f"trinary: need 0 <= free_thresh < occupied_thresh <= 1, got {free_thresh}, {occupied_thresh}"
            )
        occ = self.occupancy()
        out = np.full(self.grid.shape, -1, dtype=np.int8)
        seen = self.observations > 0
        out[seen & (occ > occupied_thresh)] = 100
        out[seen & (occ < free_thresh)] = 0
        return out


def perturb_poses(
    poses: np.ndarray, rng: np.random.Generator, sigma_xy: float, sigma_yaw: float
) -> np.ndarray:
    """Odometry-like drift: the trajectory re-integrated from noisy relative motions.

    Each step's relative motion (in the previous pose's frame) gets Gaussian noise with std ``sigma_xy``
    [m per m travelled] on each translation component and ``sigma_yaw`` [rad per (m travelled + rad
    turned)] on the rotation; the errors accumulate along the trajectory as dead-reckoning errors do.
    ``poses`` (P, 3) rows ``(x, y, yaw)`` in time order; the first pose is kept. Returns a new (P, 3) array.
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"perturb_poses: poses must have shape (P, 3), got {poses.shape}")
    if not (sigma_xy >= 0.0 and sigma_yaw >= 0.0):
        raise ValueError(f"perturb_poses: sigmas must be >= 0, got {sigma_xy!r}, {sigma_yaw!r}")
    out = poses.copy()
    if len(poses) < 2:
        return out
    c, s = np.cos(poses[:-1, 2]), np.sin(poses[:-1, 2])
    dxy = np.diff(poses[:, :2], axis=0)
    local = np.stack([c * dxy[:, 0] + s * dxy[:, 1], -s * dxy[:, 0] + c * dxy[:, 1]], axis=1)
    dyaw = np.angle(np.exp(1j * np.diff(poses[:, 2])))
    dist = np.hypot(local[:, 0], local[:, 1])
    local = local + rng.normal(size=local.shape) * (sigma_xy * dist)[:, None]
    dyaw = dyaw + rng.normal(size=dyaw.shape) * sigma_yaw * (dist + np.abs(dyaw))
    for k in range(len(local)):
        x, y, yaw = out[k]
        ck, sk = math.cos(yaw), math.sin(yaw)
        out[k + 1, 0] = x + ck * local[k, 0] - sk * local[k, 1]
        out[k + 1, 1] = y + sk * local[k, 0] + ck * local[k, 1]
        out[k + 1, 2] = yaw + dyaw[k]
    return out


@njit(cache=True)
def _integrate_laser(
    log_odds, observations, poses, angles, ranges, max_range, ox, oy, res, l_occ, l_free, cap
):
    """Inverse-sensor-model updates of every traversed cell (see module docstring)."""
    rows, cols = log_odds.shape
    out_r = np.empty(cap, np.int64)
    out_c = np.empty(cap, np.int64)
    out_d = np.empty(cap)
    for p in range(poses.shape[0]):
        px, py, yaw = poses[p, 0], poses[p, 1], poses[p, 2]
        for b in range(angles.shape[0]):
            theta = yaw + angles[b]
            dx, dy = math.cos(theta), math.sin(theta)
            hit = ranges[p, b] < max_range
            length = min(ranges[p, b], max_range)
            n = traverse(px, py, dx, dy, length, ox, oy, res, rows, cols, out_r, out_c, out_d)
            hit_r = int(math.floor((py + length * dy - oy) / res))
            hit_c = int(math.floor((px + length * dx - ox) / res))
            for i in range(n):
                r, c = out_r[i], out_c[i]
                occupied = hit and i == n - 1 and r == hit_r and c == hit_c
                log_odds[r, c] += l_occ if occupied else l_free
                observations[r, c] += 1
