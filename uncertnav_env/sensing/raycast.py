"""Exact 2D ray casting against line segments, accelerated by a uniform grid (numba kernels).

Pure functions over arrays, no world or env objects. The kernels use numba's ``error_model="numpy"`` (no
zero-division checks: every division is guarded), about 5% faster on map-derived worlds. The segments are
bucketed once into a uniform grid of square cells (:func:`build_segment_grid`, per-cell segment lists in CSR arrays); each ray walks the cells it
crosses in order with the Amanatides-Woo DDA ("A fast voxel traversal algorithm for ray tracing", 1987) and
tests only the segments of those cells, so its cost depends on the clutter near the ray, not on the total
number of segments, and it stops at the first confirmed hit or at the maximum range. What every ray from one
origin shares (its first cell and the offsets to that cell's borders) is set up once per pose.

One traversal yields both distances of the paper's eq. 1 per ray:

* ``x``: first segment the lidar sees: flag :data:`OPAQUE`, or flag :data:`SPECULAR` (glass) when the angle
  between the ray and the segment normal is at most the specular return angle;
* ``y``: first segment flagged :data:`COLLIDABLE` (anything the robot can hit).

A hit is final once it lies no further than the exit of the current cell: a segment that spans several cells
can be met in an early cell at a distance beyond it, and must not stop the walk before the cells in between
have been tested. Rays that start on a segment report 0; rays that start inside a solid's footprint report the
distance to where they leave it (the same as intersecting the ray with the polygon boundary).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

OPAQUE = 1
"""Segment flag: the lidar returns from it at any incidence."""
SPECULAR = 2
"""Segment flag: the lidar returns only within the specular cone around its normal (glass)."""
COLLIDABLE = 4
"""Segment flag: the robot can hit it (counts for the true distance ``y``)."""

_S_EPS = 1e-9
"""Tolerance on the segment parameter in [0, 1], so that rays through a shared vertex never slip between."""
_T_EPS = 1e-9
"""Tolerance [m] for hits just behind the ray origin (a ray starting on a segment)."""
_PARALLEL = 1e-12
"""|sin| of the ray-segment angle below which they are treated as parallel."""
_PAD = 1e-6
"""Padding [m] of each cell when bucketing segments, so that hits on cell borders are found in either cell."""


MERGE_TOLERANCE = 1e-9
"""Direction [rad] and offset [m] within which two segments count as collinear for :func:`merge_collinear`."""
DENSE_CELL_ENTRIES = 7.0
"""Mean segments per non-empty cell above which :func:`adaptive_cell_size` shrinks the cells. Measured
(docs/design.md): the built-in floors hold 3-4 at 1 m and scan fastest there; map-derived worlds hold 11-12 at
1 m and scan fastest at 0.5 m (6-6.5), 15-20% faster than at 1 m, with finer cells slower again."""
MIN_CELL_SIZE = 0.25
"""Smallest cell [m] :func:`adaptive_cell_size` picks: below it the cells a ray steps through cost more than
the segments they save (a 0.05 m map cell is the smallest segment of a map-derived world)."""
MAX_CELLS = 4_000_000
"""Most cells of a grid :func:`adaptive_cell_size` picks (32 MB of cell offsets)."""


def merge_collinear(segments: np.ndarray, flags: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Join segments ``(S, 4)`` of equal ``flags`` ``(S,)`` that lie on one line and touch or overlap into one
    segment each: the same point set, so every ray meets the result exactly where it met the first of them.

    Map-derived worlds are made of abutting rectangles whose edges continue one another along walls; joined,
    they are fewer and longer segments (fewer tests per grid cell). Lines are compared within
    :data:`MERGE_TOLERANCE`; merged endpoints are original vertices. Returns ``(segments, flags)``."""
    seg = np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 4)
    flags = np.asarray(flags, dtype=np.int64).reshape(-1)
    point = (seg[:, 0] == seg[:, 2]) & (seg[:, 1] == seg[:, 3])  # zero length: no line to merge along
    if len(seg) - np.count_nonzero(point) < 2:
        return seg.copy(), flags.copy()
    if point.any():
        merged, merged_flags = merge_collinear(seg[~point], flags[~point])
        return np.vstack([merged, seg[point]]), np.concatenate([merged_flags, flags[point]])
    p, q = seg[:, :2], seg[:, 2:]
    back = (q[:, 0] < p[:, 0]) | ((q[:, 0] == p[:, 0]) & (q[:, 1] < p[:, 1]))  # orient along +x (or +y)
    p, q = np.where(back[:, None], q, p), np.where(back[:, None], p, q)
    d = q - p
    u = d / np.hypot(d[:, 0], d[:, 1])[:, None]
    a, b = np.sum(u * p, axis=1), np.sum(u * q, axis=1)  # extent along the line
    key_angle = np.round(np.arctan2(u[:, 1], u[:, 0]) / MERGE_TOLERANCE).astype(np.int64)
    key_offset = np.round((u[:, 0] * p[:, 1] - u[:, 1] * p[:, 0]) / MERGE_TOLERANCE).astype(np.int64)
    order = np.lexsort((a, key_offset, key_angle, flags))
    new_line = np.ones(len(seg), dtype=np.bool_)
    new_line[1:] = (np.diff(flags[order]) != 0) | (np.diff(key_angle[order]) != 0)
    new_line[1:] |= np.diff(key_offset[order]) != 0
    run, last = _merge_runs(new_line, a[order], b[order], MERGE_TOLERANCE)
    first = np.flatnonzero(np.r_[True, np.diff(run) != 0])
    merged = np.hstack([p[order][first], q[order][last]])
    return merged, flags[order][first]


@njit(cache=True)
def _merge_runs(new_line, a, b, tol):
    """Runs of sorted intervals ``[a, b]`` on one line that touch or overlap: the run of each interval, and per
    run the interval reaching furthest (its end is the run's)."""
    run = np.empty(len(a), dtype=np.int64)
    last = np.empty(len(a), dtype=np.int64)
    r, reach = -1, 0.0
    for i in range(len(a)):
        if new_line[i] or a[i] > reach + tol:
            r += 1
            reach = b[i]
            last[r] = i
        elif b[i] > reach:
            reach = b[i]
            last[r] = i
        run[i] = r
    return run, last[: r + 1]


def adaptive_cell_size(segments: np.ndarray, flags: np.ndarray, base: float = 1.0) -> float:
    """The cell size [m] for :func:`build_segment_grid`: ``base``, divided by sqrt(2) (half the cell area)
    while the non-empty cells hold more than :data:`DENSE_CELL_ENTRIES` segments on average, down to
    :data:`MIN_CELL_SIZE` and at most :data:`MAX_CELLS` cells. Sparse floors keep ``base``; map-derived
    worlds, whose 1 m cells hold a dozen short segments, get cells of 0.5 m."""
    halvings = 0
    while base / 2 ** ((halvings + 1) / 2) >= MIN_CELL_SIZE - 1e-12:
        grid = build_segment_grid(segments, flags, base / 2 ** (halvings / 2))
        counts = np.diff(grid.cell_start)
        if not counts.any() or counts.sum() <= DENSE_CELL_ENTRIES * np.count_nonzero(counts):
            break
        if grid.n_cells * 2 > MAX_CELLS:
            break
        halvings += 1
    return base / 2 ** (halvings / 2)


@dataclass(frozen=True, eq=False)
class SegmentGrid:
    """Segments bucketed in a uniform grid, laid out for :func:`cast_scan`.

    ``geometry`` is ``(x0 [m], y0 [m], cell [m], nx, ny)``: lower-left corner, cell size and cell counts.
    Cell ``(ix, iy)`` has index ``iy * nx + ix``; its entries are rows ``cell_start[c]:cell_start[c + 1]`` of
    ``entries``, each ``(px, py, ex, ey, length, flags)``: a segment from ``p`` to ``p + e`` [m] (segments are
    repeated in every cell they cross, for contiguous access).
    """

    geometry: np.ndarray
    cell_start: np.ndarray
    entries: np.ndarray

    @property
    def n_cells(self) -> int:
        return int(self.geometry[3] * self.geometry[4])


def build_segment_grid(segments: np.ndarray, flags: np.ndarray, cell_size: float = 1.0) -> SegmentGrid:
    """Bucket ``segments`` ``(S, 4)`` rows ``x0, y0, x1, y1`` [m] with integer ``flags`` ``(S,)`` (a bit
    combination of :data:`OPAQUE`, :data:`SPECULAR`, :data:`COLLIDABLE`) into cells of ``cell_size`` [m]."""
    segments = np.ascontiguousarray(segments, dtype=np.float64).reshape(-1, 4)
    flags = np.asarray(flags, dtype=np.int64).reshape(-1)
    if len(flags) != len(segments):
        raise ValueError(f"flags: expected {len(segments)} entries (one per segment), got {len(flags)}")
    if not np.all(np.isfinite(segments)):
        raise ValueError("segments: coordinates must be finite")
    if not (math.isfinite(cell_size) and cell_size > 0):
        raise ValueError(f"cell_size: expected a positive number [m], got {cell_size!r}")
    if len(segments) == 0:
        geometry = np.array([0.0, 0.0, cell_size, 1.0, 1.0])
        return SegmentGrid(geometry, np.zeros(2, dtype=np.int64), np.zeros((0, 6)))
    xs, ys = segments[:, 0::2], segments[:, 1::2]
    margin = 0.01 * cell_size
    x0, y0 = float(xs.min()) - margin, float(ys.min()) - margin
    nx = max(1, math.ceil((float(xs.max()) + margin - x0) / cell_size))
    ny = max(1, math.ceil((float(ys.max()) + margin - y0) / cell_size))
    lo_x = np.clip(np.floor((xs.min(axis=1) - _PAD - x0) / cell_size), 0, nx - 1).astype(np.int64)
    hi_x = np.clip(np.floor((xs.max(axis=1) + _PAD - x0) / cell_size), 0, nx - 1).astype(np.int64)
    lo_y = np.clip(np.floor((ys.min(axis=1) - _PAD - y0) / cell_size), 0, ny - 1).astype(np.int64)
    hi_y = np.clip(np.floor((ys.max(axis=1) + _PAD - y0) / cell_size), 0, ny - 1).astype(np.int64)
    capacity = int(np.sum((hi_x - lo_x + 1) * (hi_y - lo_y + 1)))
    pair_cell = np.empty(capacity, dtype=np.int64)
    pair_seg = np.empty(capacity, dtype=np.int64)
    n = _bucket(segments, x0, y0, cell_size, nx, lo_x, hi_x, lo_y, hi_y, pair_cell, pair_seg)
    order = np.argsort(pair_cell[:n], kind="stable")
    cells, segs = pair_cell[:n][order], pair_seg[:n][order]
    cell_start = np.zeros(nx * ny + 1, dtype=np.int64)
    np.cumsum(np.bincount(cells, minlength=nx * ny), out=cell_start[1:])
    p, e = segments[:, :2], segments[:, 2:] - segments[:, :2]
    data = np.column_stack([p, e, np.hypot(e[:, 0], e[:, 1]), flags.astype(np.float64)])
    geometry = np.array([x0, y0, cell_size, float(nx), float(ny)])
    return SegmentGrid(geometry, cell_start, np.ascontiguousarray(data[segs]))


@njit(cache=True)
def _bucket(segments, x0, y0, cell, nx, lo_x, hi_x, lo_y, hi_y, pair_cell, pair_seg):
    """Write the (cell, segment) pairs of every padded cell a segment crosses; returns their number.

    A cell in the segment's bounding box is crossed unless all four (padded) corners lie strictly on one side
    of the segment's line (separating-axis test for a segment against a box)."""
    n = 0
    for k in range(segments.shape[0]):
        ax, ay, bx, by = segments[k, 0], segments[k, 1], segments[k, 2], segments[k, 3]
        nxv, nyv = ay - by, bx - ax
        for iy in range(lo_y[k], hi_y[k] + 1):
            cy0 = y0 + iy * cell - _PAD
            cy1 = cy0 + cell + 2 * _PAD
            for ix in range(lo_x[k], hi_x[k] + 1):
                cx0 = x0 + ix * cell - _PAD
                cx1 = cx0 + cell + 2 * _PAD
                s0 = nxv * (cx0 - ax) + nyv * (cy0 - ay)
                s1 = nxv * (cx1 - ax) + nyv * (cy0 - ay)
                s2 = nxv * (cx0 - ax) + nyv * (cy1 - ay)
                s3 = nxv * (cx1 - ax) + nyv * (cy1 - ay)
                if (s0 > 0 and s1 > 0 and s2 > 0 and s3 > 0) or (s0 < 0 and s1 < 0 and s2 < 0 and s3 < 0):
                    continue
                pair_cell[n] = iy * nx + ix
                pair_seg[n] = k
                n += 1
    return n


@njit(cache=True, inline="always", error_model="numpy")
def _clip_to_grid(ox, oy, dx, dy, max_range, geometry):
    """The part ``[t0, t1]`` of the ray ``o + t d``, ``t`` in ``[0, max_range]``, inside the grid box (slab
    method); ``t0 > t1`` when it misses the box."""
    x0, y0, cell = geometry[0], geometry[1], geometry[2]
    t0, t1 = _slab(ox, dx, x0, x0 + geometry[3] * cell, 0.0, max_range)
    return _slab(oy, dy, y0, y0 + geometry[4] * cell, t0, t1)


@njit(cache=True, inline="always", error_model="numpy")
def _slab(o, d, lo, hi, t0, t1):
    """``[t0, t1]`` narrowed to where the ray's coordinate ``o + t d`` lies in ``[lo, hi]`` (``t0 > t1``: none)."""
    if d != 0.0:
        inv = 1.0 / d
        ta, tb = (lo - o) * inv, (hi - o) * inv
        return max(t0, min(ta, tb)), min(t1, max(ta, tb))
    if o < lo or o > hi:
        return 1.0, 0.0
    return t0, t1


@njit(cache=True, inline="always", error_model="numpy")
def _hit(k, ox, oy, dx, dy, entries):
    """Ray parameter ``t >= 0`` where the ray meets entry ``k`` (-1 if not) and ``|cross(d, e)|``: the |cos|
    of the angle between ray and segment normal times the segment's length (0 for a collinear, grazing hit;
    divided only for glass, where the angle matters)."""
    ex, ey, length = entries[k, 2], entries[k, 3], entries[k, 4]
    wx, wy = entries[k, 0] - ox, entries[k, 1] - oy
    denom = dx * ey - dy * ex  # cross(d, e) = |e| sin(angle between ray and segment)
    abs_denom = abs(denom)
    if abs_denom > _PARALLEL * length:
        # s = s_num / denom in [0, 1] and t = t_num / denom >= 0, tested without dividing
        sign = 1.0 if denom > 0.0 else -1.0
        s_num = sign * (wx * dy - wy * dx)
        if s_num < -_S_EPS * abs_denom or s_num > (1.0 + _S_EPS) * abs_denom:
            return -1.0, 0.0
        t_num = sign * (wx * ey - wy * ex)
        if t_num < -_T_EPS * abs_denom:
            return -1.0, 0.0
        return max(t_num / abs_denom, 0.0), abs_denom
    # parallel: a hit only when collinear, at the nearer end
    if abs(wx * dy - wy * dx) > _T_EPS:
        return -1.0, 0.0
    ta = wx * dx + wy * dy
    tb = ta + ex * dx + ey * dy
    if max(ta, tb) < -_T_EPS:
        return -1.0, 0.0
    return max(min(ta, tb), 0.0), 0.0


@njit(cache=True, inline="always", error_model="numpy")
def _start_cell(px, py, ox, oy, geometry):
    """The cell ``(ix, iy)`` of the grid point ``p`` (clamped into the grid) and the offsets [m] from the origin
    ``o`` to that cell's borders: ``(ix, iy, x_hi, x_lo, y_hi, y_lo)`` (the Amanatides-Woo set-up shared by
    every ray from ``o`` that starts in this cell)."""
    x0, y0, cell = geometry[0], geometry[1], geometry[2]
    nx, ny = int(geometry[3]), int(geometry[4])
    inv_cell = 1.0 / cell
    ix = min(max(int(math.floor((px - x0) * inv_cell)), 0), nx - 1)
    iy = min(max(int(math.floor((py - y0) * inv_cell)), 0), ny - 1)
    return (
        ix,
        iy,
        x0 + (ix + 1) * cell - ox,
        x0 + ix * cell - ox,
        y0 + (iy + 1) * cell - oy,
        y0 + iy * cell - oy,
    )


@njit(cache=True, inline="always", error_model="numpy")
def _axis(d, hi, lo, cell, i, n):
    """Amanatides-Woo set-up along one axis for direction component ``d`` in cell ``i`` of ``n`` whose borders
    lie ``hi`` and ``lo`` [m] from the origin: (step, ray parameter of the next border, parameter between
    borders, steps left before the grid's edge)."""
    if d > 0.0:
        inv = 1.0 / d
        return 1, hi * inv, cell * inv, n - 1 - i
    if d < 0.0:
        inv = 1.0 / d
        return -1, lo * inv, -cell * inv, i
    return 0, np.inf, np.inf, 0


@njit(cache=True, inline="always", error_model="numpy")
def _walk(ox, oy, dx, dy, max_range, t1, cos_glass, geometry, start, cell_start, entries):
    """Distances ``(x, y)`` [m] along the unit ray ``o + t d`` (``max_range`` where nothing is hit), walking
    the cells from ``start`` (:func:`_start_cell`) until the hits are final, the ray parameter passes ``t1``
    or the ray leaves the grid."""
    best_x = max_range
    best_y = max_range
    cell, nx, ny = geometry[2], int(geometry[3]), int(geometry[4])
    ix, iy, x_hi, x_lo, y_hi, y_lo = start
    step_x, t_max_x, t_delta_x, left_x = _axis(dx, x_hi, x_lo, cell, ix, nx)
    step_y, t_max_y, t_delta_y, left_y = _axis(dy, y_hi, y_lo, cell, iy, ny)
    step_y *= nx
    c = iy * nx + ix
    while True:
        k, end = np.uint64(cell_start[c]), np.uint64(cell_start[c + 1])  # unsigned: no negative-index checks
        while k < end:
            t, cross = _hit(k, ox, oy, dx, dy, entries)
            if t >= 0.0 and (t < best_x or t < best_y):
                flags = int(entries[k, 5])
                if t < best_y and flags & COLLIDABLE:
                    best_y = t
                if t < best_x and (
                    flags & OPAQUE or (flags & SPECULAR and cross / entries[k, 4] >= cos_glass)
                ):
                    best_x = t
            k += np.uint64(1)
        t_exit = min(t_max_x, t_max_y)
        if t_exit >= t1 or (best_x <= t_exit and best_y <= t_exit):
            break
        if t_max_x < t_max_y:
            if left_x == 0:
                break
            left_x -= 1
            c += step_x
            t_max_x += t_delta_x
        else:
            if left_y == 0:
                break
            left_y -= 1
            c += step_y
            t_max_y += t_delta_y
    return best_x, best_y


@njit(cache=True, error_model="numpy")
def _cast_ray(ox, oy, dx, dy, max_range, cos_glass, geometry, cell_start, entries):
    """Distances ``(x, y)`` [m] along the unit ray ``o + t d`` from an origin outside the grid (clipped to
    it); ``max_range`` where nothing is hit."""
    t0, t1 = _clip_to_grid(ox, oy, dx, dy, max_range, geometry)
    if t0 > t1:
        return max_range, max_range
    start = _start_cell(ox + t0 * dx, oy + t0 * dy, ox, oy, geometry)
    return _walk(ox, oy, dx, dy, max_range, t1, cos_glass, geometry, start, cell_start, entries)


@dataclass(frozen=True, eq=False)
class GridStack:
    """Several :class:`SegmentGrid` (one per world) laid end to end, so one kernel call can cast rays in
    different worlds: grid ``w`` has geometry ``geometries[w]``; its cell ``c`` holds the entries
    ``cell_start[cell_base[w] + c] : cell_start[cell_base[w] + c + 1]`` of the concatenated ``entries``."""

    geometries: np.ndarray
    cell_base: np.ndarray
    cell_start: np.ndarray
    entries: np.ndarray


def stack_grids(grids: list[SegmentGrid] | tuple[SegmentGrid, ...]) -> GridStack:
    """Concatenate ``grids`` into one :class:`GridStack` (one grid: no copy of its entries)."""
    if len(grids) == 1:
        g = grids[0]
        return GridStack(g.geometry[None, :], np.zeros(1, dtype=np.int64), g.cell_start, g.entries)
    sizes = np.array([len(g.cell_start) for g in grids], dtype=np.int64)
    cell_base = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    entry_base = np.concatenate([[0], np.cumsum([len(g.entries) for g in grids])[:-1]]).astype(np.int64)
    cell_start = np.concatenate([g.cell_start + off for g, off in zip(grids, entry_base, strict=True)])
    entries = np.ascontiguousarray(np.vstack([g.entries.reshape(-1, 6) for g in grids]))
    return GridStack(np.vstack([g.geometry for g in grids]), cell_base, cell_start, entries)


@njit(cache=True, error_model="numpy")
def _scan_pose(
    r, poses, world, directions, pool, max_range, cos_glass, stack, noise, noise_std, out_x, out_y
):
    """Cast and min-pool every ray of pose ``r`` (see :func:`cast_scan`); False if the pose is not finite."""
    geometries, cell_base, cell_start, entries = stack
    ox, oy, yaw = poses[r, 0], poses[r, 1], poses[r, 2]
    if not (math.isfinite(ox) and math.isfinite(oy) and math.isfinite(yaw)):
        return False
    w = world[r] if world.shape[0] > 0 else 0
    geometry, cells = geometries[w], cell_start[cell_base[w] :]
    x0, y0, cell = geometry[0], geometry[1], geometry[2]
    inside = x0 <= ox <= x0 + geometry[3] * cell and y0 <= oy <= y0 + geometry[4] * cell
    start = _start_cell(ox, oy, ox, oy, geometry)  # every ray's first cell when the origin is inside the grid
    c, s = math.cos(yaw), math.sin(yaw)
    for b in range(directions.shape[0] // pool):
        min_x = max_range
        min_y = max_range
        for j in range(b * pool, (b + 1) * pool):
            dx = c * directions[j, 0] - s * directions[j, 1]
            dy = s * directions[j, 0] + c * directions[j, 1]
            reach = max(min_x, min_y)  # a hit beyond both minima of the bin cannot lower them
            if inside:
                hx, hy = _walk(ox, oy, dx, dy, reach, reach, cos_glass, geometry, start, cells, entries)
            else:
                hx, hy = _cast_ray(ox, oy, dx, dy, reach, cos_glass, geometry, cells, entries)
            min_x = min(min_x, hx)
            min_y = min(min_y, hy)
        if noise.shape[0] > 0 and min_x < max_range:
            min_x = min(max(min_x + noise_std * noise[r, b], 0.0), max_range)
        out_x[r, b] = min_x
        out_y[r, b] = min_y
    return True


@njit(cache=True, error_model="numpy")
def cast_scan(poses, world, directions, pool, max_range, cos_glass, stack, noise, noise_std, out_x, out_y):
    """Cast every ray of ``directions`` ``(A, 2)`` (unit vectors in the robot frame) from every pose of
    ``poses`` ``(R, 3)`` (x [m], y [m], yaw [rad]) and min-pool groups of ``pool`` consecutive rays.

    ``stack`` is the tuple ``(geometries, cell_base, cell_start, entries)`` of a :class:`GridStack`; pose
    ``r`` is cast in grid ``world[r]`` (``world`` empty: grid 0 for all). Writes ``out_x``, ``out_y``
    ``(R, A // pool)`` (any float dtype): the lidar distance and the true distance [m] (``max_range`` for no
    return). ``cos_glass`` is the cosine of the specular return angle. ``noise`` is empty (no noise) or
    ``(R, A // pool)`` standard normal draws: each returned ``x`` becomes
    ``clip(x + noise_std * noise, 0, max_range)``; ``y`` is never noisy. Returns -1, or the index of the first
    pose that is not finite (its rows and those after it are left unwritten).
    """
    for r in range(poses.shape[0]):
        if not _scan_pose(
            r, poses, world, directions, pool, max_range, cos_glass, stack, noise, noise_std, out_x, out_y
        ):
            return r
    return -1


@njit(cache=True, parallel=True, error_model="numpy")
def cast_scan_parallel(
    poses, world, directions, pool, max_range, cos_glass, stack, noise, noise_std, out_x, out_y
):
    """:func:`cast_scan` with the poses spread over numba's threads (for batches of many robots); returns
    -1, or the index of a pose that is not finite (the other rows are written)."""
    ok = np.empty(poses.shape[0], dtype=np.bool_)
    for r in prange(poses.shape[0]):
        ok[r] = _scan_pose(
            r, poses, world, directions, pool, max_range, cos_glass, stack, noise, noise_std, out_x, out_y
        )
    for r in range(poses.shape[0]):
        if not ok[r]:
            return r
    return -1
