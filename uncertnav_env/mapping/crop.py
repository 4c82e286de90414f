"""Egocentric crops of an occupancy map: the square around a robot, rotated with it, as a uint8 image.

Crop cell ``(i, j)`` of an ``S x S`` crop of cell size ``c`` [m] covers the square centred at
``(forward, left) = ((j - (S - 1) / 2) c, (i - (S - 1) / 2) c)`` in the robot frame: column index grows along
the heading, row index to the robot's left. Its value is the **maximum** P(occupied) over ``k x k`` sample points
spread over that square (``k = ceil(c / map resolution)``), so an obstacle thinner than a crop cell (a glass
pane) is never lost by subsampling; cells outside the map read 0.5 (unknown). The result is
``round(255 * P)`` as uint8, the image encoding CNN policies expect.

The kernel (:func:`crop_into`) gives exactly what the definition computed sample by sample gives
(``floor((x - x0) / res)`` of every sample's world position, then ``round(255 / (1 + exp(-max)))``) at a
fraction of the cost: the samples' cells come from one multiplication per coordinate, with the division redone
only where the product lies within :data:`NEAR` of a cell border, and the encoding of the maximum is a lookup of
the 255 log-odds where ``round(255 P)`` steps (:func:`encode_tables`), which commutes with the maximum because
the encoding is monotone.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numba import njit

from uncertnav_env.mapping.grid import GridSpec

NEAR = 1e-9
"""Distance [cells] from a cell border within which a sample's cell is recomputed with the exact division: the
product by ``1 / res`` is within ``4e-16 |q|`` of it, so this is exact for maps under :data:`MAX_CELLS` cells a
side."""
MAX_CELLS = 2**20
"""The largest map side [cells] the crop kernel handles exactly."""
_ENCODE_LO = -8.0
_ENCODE_PER = 128.0
_ENCODE_BUCKETS = 2048
"""The encoding lookup's buckets: ``1 / 128`` of log-odds on ``[-8, 8)``, narrower than half the smallest step
between two encoding thresholds (``0.0157``), so each bucket needs one correction at most."""


def crop_samples(crop_resolution: float, map_resolution: float) -> int:
    """Sample points per crop-cell edge: enough to visit every map cell a crop cell covers."""
    return max(1, math.ceil(crop_resolution / map_resolution - 1e-9))


@functools.cache
def crop_offsets(size: int, resolution: float, map_resolution: float) -> tuple[np.ndarray, np.ndarray, int]:
    """The sample offsets [m] from the robot of an ``size x size`` crop of cells of ``resolution`` [m] on a map of
    ``map_resolution`` [m]: ``(by_row, by_sample, k)``, ``by_row[i k + a]`` the offset of sample ``a`` of crop
    cell ``i`` (k samples per cell edge) and ``by_sample[b size + j] = by_row[j k + b]`` (read-only)."""
    k = crop_samples(resolution, map_resolution)
    half = (size - 1) / 2.0
    by_row = np.array([(i - half + (a + 0.5) / k - 0.5) * resolution for i in range(size) for a in range(k)])
    by_sample = np.ascontiguousarray(by_row.reshape(size, k).T).ravel()
    for a in (by_row, by_sample):
        a.setflags(write=False)
    return by_row, by_sample, k


@functools.cache
def encode_tables() -> tuple[np.ndarray, np.ndarray]:
    """``(thresholds, buckets)``: ``thresholds[v]`` (v = 1..255) the smallest log-odds whose
    ``round(255 / (1 + exp(-m)))`` is ``>= v`` (``thresholds[0] = -inf``, ``thresholds[256] = inf``), and
    ``buckets[u]`` how many of them lie at or below the bucket edge ``u / 128 - 8`` (read-only)."""
    thresholds = _encode_thresholds()
    edges = np.arange(_ENCODE_BUCKETS) / _ENCODE_PER + _ENCODE_LO
    buckets = np.searchsorted(thresholds[1:256], edges, side="right")
    for a in (thresholds, buckets):
        a.setflags(write=False)
    return thresholds, buckets


def egocentric_crop(
    log_odds: np.ndarray, grid: GridSpec, pose: np.ndarray, size: int, resolution: float, out: np.ndarray
) -> np.ndarray:
    """Write the ``(size, size)`` uint8 crop of the map ``log_odds`` (alpha-scaled log-odds of occupied on
    ``grid``) around ``pose`` (x [m], y [m], yaw [rad]) with crop cells of ``resolution`` [m] into ``out``."""
    check_map_size(grid)
    by_row, by_sample, k = crop_offsets(int(size), float(resolution), grid.resolution)
    thresholds, buckets = encode_tables()
    pose = np.asarray(pose, dtype=np.float64)
    crop_into(np.ascontiguousarray(log_odds, dtype=np.float64), grid.origin[0], grid.origin[1], grid.resolution,
              pose, by_row, by_sample, k, thresholds, buckets, out)  # fmt: skip
    return out


def check_map_size(grid: GridSpec) -> None:
    """Raise ``ValueError`` for a map too large for the crop kernel (:data:`MAX_CELLS`)."""
    if max(grid.shape) >= MAX_CELLS:
        raise ValueError(
            f"egocentric crop: the map's shape {grid.shape} exceeds {MAX_CELLS - 1} cells a side"
        )


@njit(cache=True)
def _encode(m):
    return round(255.0 / (1.0 + math.exp(-m)))


@njit(cache=True)
def _encode_thresholds():
    """See :func:`encode_tables` (bisection on the encoding itself, so the lookup equals it)."""
    out = np.empty(257)
    out[0], out[256] = -np.inf, np.inf
    for v in range(1, 256):
        lo, hi = -800.0, 800.0  # _encode(lo) = 0 < v <= 255 = _encode(hi)
        while True:
            mid = 0.5 * (lo + hi)
            if mid == lo or mid == hi:
                break
            if _encode(mid) >= v:
                hi = mid
            else:
                lo = mid
        while _encode(np.nextafter(hi, -np.inf)) >= v:
            hi = np.nextafter(hi, -np.inf)
        out[v] = hi
    return out


@njit(cache=True, inline="always")
def _lookup(m, thresholds, buckets):
    """``round(255 / (1 + exp(-m)))`` through :func:`encode_tables`."""
    u = int(min(max(np.floor((m - _ENCODE_LO) * _ENCODE_PER), 0.0), _ENCODE_BUCKETS - 1.0))
    v = buckets[u]
    v += m >= thresholds[v + 1]
    v -= m < thresholds[v]
    return v


@njit(cache=True)
def crop_into(log_odds, ox, oy, res, pose, by_row, by_sample, k, thresholds, buckets, out):
    """Write the ``(S, S)`` uint8 crop ``out`` of ``log_odds`` (C-contiguous, its grid's lower-left corner at
    ``(ox, oy)`` [m], cells of ``res`` [m]) around ``pose`` (3,); ``by_row``, ``by_sample``, ``k`` of
    :func:`crop_offsets`, ``thresholds``, ``buckets`` of :func:`encode_tables`."""
    size = out.shape[0]
    rows, cols = log_odds.shape
    flat = log_odds.ravel()
    inv = 1.0 / res
    c, s = math.cos(pose[2]), math.sin(pose[2])
    n_samples = by_sample.shape[0]
    x_fwd = np.empty(n_samples)  # the world position of sample b of crop column j, before the row's offset
    y_fwd = np.empty(n_samples)
    cell = np.empty(n_samples)  # flat map index, -1 outside the map
    value = np.empty(n_samples)
    best = np.empty(size)
    for n in range(n_samples):
        x_fwd[n] = pose[0] + c * by_sample[n]
        y_fwd[n] = pose[1] + s * by_sample[n]
    for i in range(size):
        best[:] = -np.inf
        for a in range(k):
            left = by_row[i * k + a]
            x_left, y_left = s * left, c * left
            near = 0
            for n in range(n_samples):
                qx = ((x_fwd[n] - x_left) - ox) * inv
                qy = ((y_fwd[n] + y_left) - oy) * inv
                fx, fy = np.floor(qx), np.floor(qy)
                near += (qx - fx < NEAR) | (qx - fx > 1.0 - NEAR) | (qy - fy < NEAR) | (qy - fy > 1.0 - NEAR)
                inside = (fx >= 0.0) & (fx < cols) & (fy >= 0.0) & (fy < rows)
                cell[n] = fy * cols + fx if inside else -1.0
            if near:  # a sample close to a cell border: the exact division for this sample row
                for n in range(n_samples):
                    fx = np.floor(((x_fwd[n] - x_left) - ox) / res)
                    fy = np.floor(((y_fwd[n] + y_left) - oy) / res)
                    inside = (fx >= 0.0) & (fx < cols) & (fy >= 0.0) & (fy < rows)
                    cell[n] = fy * cols + fx if inside else -1.0
            for n in range(n_samples):
                m = int(cell[n])
                value[n] = flat[m] if m >= 0 else 0.0
            for b in range(k):
                np.maximum(best, value[b * size : (b + 1) * size], best)
        for j in range(size):
            out[i, j] = _lookup(best[j], thresholds, buckets)
    return out
