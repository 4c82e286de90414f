"""Egocentric crops of an occupancy map: the square around a robot, rotated with it, as a uint8 image.

Crop cell ``(i, j)`` of an ``S x S`` crop of cell size ``c`` [m] covers the square centred at
``(forward, left) = ((j - (S - 1) / 2) c, (i - (S - 1) / 2) c)`` in the robot frame: column index grows along
the heading, row index to the robot's left. Its value is the **maximum** P(occupied) over ``k x k`` sample points
spread over that square (``k = ceil(c / map resolution)``), so an obstacle thinner than a crop cell (a glass
pane) is never lost by subsampling; cells outside the map read 0.5 (unknown). The result is
``round(255 * P)`` as uint8, the image encoding CNN policies expect.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from uncertnav_env.mapping.grid import GridSpec


def crop_samples(crop_resolution: float, map_resolution: float) -> int:
    """Sample points per crop-cell edge: enough to visit every map cell a crop cell covers."""
    return max(1, math.ceil(crop_resolution / map_resolution - 1e-9))


def egocentric_crop(
    log_odds: np.ndarray, grid: GridSpec, pose: np.ndarray, size: int, resolution: float, out: np.ndarray
) -> np.ndarray:
    """Write the ``(size, size)`` uint8 crop of the map ``log_odds`` (alpha-scaled log-odds of occupied on
    ``grid``) around ``pose`` (x [m], y [m], yaw [rad]) with crop cells of ``resolution`` [m] into ``out``."""
    k = crop_samples(resolution, grid.resolution)
    _crop(log_odds, grid.origin[0], grid.origin[1], grid.resolution, pose[0], pose[1], pose[2], size,
          resolution, k, out)  # fmt: skip
    return out


@njit(cache=True)
def _crop(log_odds, ox, oy, res, px, py, yaw, size, cell, k, out):
    rows, cols = log_odds.shape
    c, s = math.cos(yaw), math.sin(yaw)
    half = (size - 1) / 2.0
    for i in range(size):
        for j in range(size):
            best = -np.inf
            for a in range(k):
                left = (i - half + (a + 0.5) / k - 0.5) * cell
                for b in range(k):
                    fwd = (j - half + (b + 0.5) / k - 0.5) * cell
                    col = int(math.floor((px + c * fwd - s * left - ox) / res))
                    row = int(math.floor((py + s * fwd + c * left - oy) / res))
                    m = log_odds[row, col] if 0 <= row < rows and 0 <= col < cols else 0.0
                    best = max(best, m)
            out[i, j] = np.uint8(round(255.0 / (1.0 + math.exp(-best))))
    return out
