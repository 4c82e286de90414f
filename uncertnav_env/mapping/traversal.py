"""Exact grid traversal of a ray (Amanatides & Woo 1987) and the scan-input checks, shared by every map builder.

Every cell whose interior the segment ``[0, length]`` of the ray passes through is visited, in order. A ray
through a cell corner steps diagonally (the two side cells are only touched at a point). Cell indices
follow :class:`~uncertnav_env.mapping.grid.GridSpec`: ``row = floor((y - y0) / res)``,
``col = floor((x - x0) / res)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def scan_inputs(
    pose: np.ndarray,
    beam_angles: np.ndarray,
    ranges: np.ndarray,
    u: np.ndarray | float | None,
    max_range,
    who,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Validate and bring scans to ``poses (P, 3)``, ``angles (N,)``, ``ranges (P, N)``, ``u (P, N)``."""
    poses = np.asarray(pose, dtype=np.float64)
    angles = np.ascontiguousarray(beam_angles, dtype=np.float64)
    r = np.asarray(ranges, dtype=np.float64)
    if angles.ndim != 1:
        raise ValueError(f"{who}: beam_angles must have shape (N,), got {angles.shape}")
    single = poses.ndim == 1
    poses = np.atleast_2d(poses)
    if poses.ndim != 2 or poses.shape[1] != 3:
        raise ValueError(f"{who}: pose must have shape (3,) or (P, 3), got {np.shape(pose)}")
    want = (angles.size,) if single else (poses.shape[0], angles.size)
    if r.shape != want:
        raise ValueError(f"{who}: ranges must have shape {want} to match pose and beam_angles, got {r.shape}")
    r = np.ascontiguousarray(r.reshape(poses.shape[0], angles.size))
    if not (np.all(np.isfinite(poses)) and np.all(np.isfinite(angles))):
        raise ValueError(f"{who}: pose and beam_angles must be finite")
    if not (np.all(np.isfinite(r)) and np.all(r >= 0.0)):
        raise ValueError(f"{who}: ranges must be finite and >= 0 [m]")
    if not (math.isfinite(max_range) and max_range > 0.0):
        raise ValueError(f"{who}: max_range must be finite and > 0 [m], got {max_range!r}")
    if u is not None:
        u = np.asarray(u, dtype=np.float64)
        if u.ndim == 0:
            u = np.full(r.shape, float(u))
        elif u.shape != want:
            raise ValueError(f"{who}: u_hat must be a scalar or have shape {want}, got {u.shape}")
        u = np.ascontiguousarray(u.reshape(r.shape))
    return np.ascontiguousarray(poses), angles, r, u


def buffer_size(length: float, resolution: float) -> int:
    """Enough room for the cells of any ray of ``length`` [m] on a grid of ``resolution`` [m/cell]."""
    return 2 * (math.ceil(length / resolution) + 2)


@njit(cache=True)
def _axis_start(g: float, i: int, d: float) -> tuple[int, float, float]:
    """Amanatides-Woo set-up along one axis, in cells: the step (-1, 0, 1), the ray length to the first cell
    border from position ``g`` in cell ``i`` along direction component ``d``, and the length between borders."""
    if d > 0.0:
        return 1, (i + 1 - g) / d, 1.0 / d
    if d < 0.0:
        return -1, (g - i) / -d, -1.0 / d
    return 0, math.inf, math.inf


@njit(cache=True)
def traverse(
    px: float,
    py: float,
    dx: float,
    dy: float,
    length: float,
    ox: float,
    oy: float,
    res: float,
    rows: int,
    cols: int,
    out_r: np.ndarray,
    out_c: np.ndarray,
    out_d: np.ndarray,
) -> int:
    """Cells of the ray from ``(px, py)`` [m] along the unit vector ``(dx, dy)`` up to ``length`` [m].

    Writes the in-grid cells to ``out_r``, ``out_c`` and, in ``out_d``, the distance [m] along the ray of the
    projection of each cell centre; returns how many were written (at most the buffers' size; see
    :func:`buffer_size`). Cells outside the grid are skipped; the walk stops once it cannot re-enter it.
    """
    gx = (px - ox) / res
    gy = (py - oy) / res
    end = length / res
    ix = int(math.floor(gx))
    iy = int(math.floor(gy))
    sx, tmx, tdx = _axis_start(gx, ix, dx)
    sy, tmy, tdy = _axis_start(gy, iy, dy)
    cap = out_r.shape[0]
    n = 0
    while n < cap:
        if 0 <= ix < cols and 0 <= iy < rows:
            out_r[n] = iy
            out_c[n] = ix
            out_d[n] = ((ix + 0.5 - gx) * dx + (iy + 0.5 - gy) * dy) * res
            n += 1
        elif (
            (ix < 0 and sx <= 0)
            or (ix >= cols and sx >= 0)
            or (iy < 0 and sy <= 0)
            or (iy >= rows and sy >= 0)
        ):
            break
        if tmx < tmy:
            if tmx >= end:
                break
            ix += sx
            tmx += tdx
        elif tmy < tmx:
            if tmy >= end:
                break
            iy += sy
            tmy += tdy
        else:
            if tmx >= end:
                break
            ix += sx
            tmx += tdx
            iy += sy
            tmy += tdy
    return n
