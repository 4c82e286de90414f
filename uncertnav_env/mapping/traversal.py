"""Exact grid traversal of a ray (Amanatides & Woo 1987), shared by every map-building kernel.

Every cell whose interior the segment ``[0, length]`` of the ray passes through is visited, in order. A ray
through a cell corner steps diagonally (the two side cells are only touched at a point). Cell indices
follow :class:`~uncertnav_env.mapping.grid.GridSpec`: ``row = floor((y - y0) / res)``,
``col = floor((x - x0) / res)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


def buffer_size(length: float, resolution: float) -> int:
    """Enough room for the cells of any ray of ``length`` [m] on a grid of ``resolution`` [m/cell]."""
    return 2 * (math.ceil(length / resolution) + 2)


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
    inf = math.inf
    if dx > 0.0:
        sx, tmx, tdx = 1, (ix + 1 - gx) / dx, 1.0 / dx
    elif dx < 0.0:
        sx, tmx, tdx = -1, (gx - ix) / -dx, -1.0 / dx
    else:
        sx, tmx, tdx = 0, inf, inf
    if dy > 0.0:
        sy, tmy, tdy = 1, (iy + 1 - gy) / dy, 1.0 / dy
    elif dy < 0.0:
        sy, tmy, tdy = -1, (gy - iy) / -dy, -1.0 / dy
    else:
        sy, tmy, tdy = 0, inf, inf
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
