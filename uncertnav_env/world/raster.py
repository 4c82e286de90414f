"""The one world rasteriser: which grid cells the solids of a world occupy, for every user.

* **Ground truth** of the paper's navigation experiment (section IV-D, docs/design.md section 5.5): the paper
  marks, by hand, the pixels of the obstacles the lidar cannot see (glass walls, tables, benches) and counts a
  plan as colliding when one of its waypoints lies in a marked pixel. The exact equivalent marks every cell whose
  square touches a solid's footprint (``cells="touched"``), so a 2 cm glass pane still occupies a continuous band
  of cells that no plan can cross without a waypoint inside it. :func:`label_solids` does the same with one label
  per obstacle (the per-obstacle breakdown of the benchmark).
* **Reachability** (:mod:`uncertnav_env.world.reachability`): the cells whose centre lies in a solid grown by the
  robot radius (``grow``, its exact Minkowski sum with the disc as a polygon buffer; ``cells="centres"``).
  Axis-aligned rectangles (every block of a map-derived world) get the same cells from their bounds, without
  a GEOS call each (a floor of 10k blocks: 6 times faster).
* **The scoring disc** of the benchmark: the ground-truth cells dilated by the robot radius on the grid
  (:func:`disc_cells`), as ``costmap_2d`` inflates, so a plan that keeps out of the inscribed radius of the known
  obstacles never touches them.

Imports numpy and shapely only (the reachability check of ``load_world`` uses it).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from typing import Literal

import numpy as np
import shapely

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.world.model import Solid, solid_footprints

CellRule = Literal["touched", "centres"]
BUFFER_SEGMENTS = 4
"""Segments per quarter circle of a grown solid's rounded corners (inscribed: the grown solid is slightly smaller
than the exact one, by at most ``grow (1 - cos(pi / 16))`` = 3.5 mm at 0.18 m)."""


def _solid_cells(
    solids: Iterable[Solid], grid: GridSpec, grow: float, cells: CellRule
) -> Iterator[tuple[int, slice, slice, np.ndarray]]:
    """``(k, rows, cols, hit)`` per solid ``k``: the cells of its bounding box and which of them it occupies."""
    if cells not in ("touched", "centres"):
        raise ValueError(f"rasterize_solids: cells must be 'touched' or 'centres', got {cells!r}")
    rows, cols = grid.shape
    res = grid.resolution
    ox, oy = grid.origin
    footprints = solid_footprints(solids)
    if grow > 0:
        footprints = shapely.buffer(footprints, grow, quad_segs=BUFFER_SEGMENTS)
    for k, poly in enumerate(footprints):
        x0, y0, x1, y1 = poly.bounds
        c0, c1 = max(0, int(np.floor((x0 - ox) / res))), min(cols - 1, int(np.floor((x1 - ox) / res)))
        r0, r1 = max(0, int(np.floor((y0 - oy) / res))), min(rows - 1, int(np.floor((y1 - oy) / res)))
        if c0 > c1 or r0 > r1:
            continue
        if cells == "touched":
            rr, cc = np.mgrid[r0 : r1 + 1, c0 : c1 + 1]
            hit = shapely.intersects(
                poly, shapely.box(ox + cc * res, oy + rr * res, ox + (cc + 1) * res, oy + (rr + 1) * res)
            )
        else:
            cx = ox + (np.arange(c0, c1 + 1) + 0.5) * res
            cy = oy + (np.arange(r0, r1 + 1) + 0.5) * res
            hit = shapely.contains_xy(poly, cx[None, :], cy[:, None])
        yield k, slice(r0, r1 + 1), slice(c0, c1 + 1), hit


def rasterize_solids(
    solids: Iterable[Solid], grid: GridSpec, grow: float = 0.0, cells: CellRule = "touched"
) -> np.ndarray:
    """Bool ``(rows, cols)`` mask of the cells the solids occupy, each footprint grown by ``grow`` [m]:
    ``cells="touched"`` marks every cell whose square intersects a footprint, ``"centres"`` every cell whose
    centre lies inside one (module docstring)."""
    mask = np.zeros(grid.shape, dtype=bool)
    if cells == "centres":  # axis-aligned rectangles (map-derived worlds are made of them) without a loop
        solids, boxes = _split_rectangles(solids)
        _fill_rectangle_centres(mask, solids[: len(boxes)], boxes, grid, max(float(grow), 0.0))
        solids = solids[len(boxes) :]
    for _, rows, cols, hit in _solid_cells(solids, grid, grow, cells):
        mask[rows, cols] |= hit
    return mask


SURE_MARGIN = 1e-7
"""Distance [m] from a grown rectangle's boundary within which :func:`_fill_rectangle_centres` leaves a cell
centre to GEOS (the float noise of the buffer's vertices is a million times smaller)."""
_PAIRS_PER_CHUNK = 1 << 20
"""Cell-solid pairs :func:`_fill_rectangle_centres` tests at once (bounds its memory)."""


def _split_rectangles(solids: Iterable[Solid]) -> tuple[list[Solid], np.ndarray]:
    """``solids`` reordered with the axis-aligned rectangles first, and their bounds ``(K, 4)`` rows
    ``x_min, y_min, x_max, y_max`` [m]: four vertices whose edges alternate between horizontal and vertical."""
    solids = list(solids)
    four = [k for k, s in enumerate(solids) if len(s.polygon) == 4]
    if not four:
        return solids, np.zeros((0, 4))
    pts = np.stack([solids[k].polygon for k in four])
    d = np.roll(pts, -1, axis=1) - pts
    flat, upright = (d[..., 1] == 0) & (d[..., 0] != 0), (d[..., 0] == 0) & (d[..., 1] != 0)
    ok = (flat[:, 0::2].all(axis=1) & upright[:, 1::2].all(axis=1)) | (
        upright[:, 0::2].all(axis=1) & flat[:, 1::2].all(axis=1)
    )
    keep = set(np.asarray(four)[ok].tolist())
    ordered = [solids[k] for k in sorted(keep)] + [s for k, s in enumerate(solids) if k not in keep]
    return ordered, np.hstack([pts[ok].min(axis=1), pts[ok].max(axis=1)])


def _fill_rectangle_centres(
    mask: np.ndarray, solids: Sequence[Solid], boxes: np.ndarray, grid: GridSpec, grow: float
) -> None:
    """Mark the cells of ``mask`` whose centre lies inside an axis-aligned rectangle ``boxes[k]`` (of
    ``solids[k]``) grown by ``grow`` [m] as :func:`_solid_cells` grows it (a GEOS buffer with inscribed corner
    arcs); the same cells, from the rectangles' bounds instead of one GEOS call per solid.

    The centres in the cross of the rectangle stretched by ``grow`` along x or along y (minus
    :data:`SURE_MARGIN`) are inside: filled as boxes. Each centre left (the four corner blocks, and any row or
    column of centres on the cross's edge) is compared with the boundary beside it: the straight offset edge,
    or beyond a corner the chord of the arc's sector it lies in (the arc's :data:`BUFFER_SEGMENTS` chords per
    quarter circle join points of the circle of radius ``grow`` at equal angles, as GEOS places them). GEOS
    decides the centres within the margin of the boundary, on the grown polygon of that solid."""
    if not len(boxes):
        return
    rows, cols = grid.shape
    res, (ox, oy), e = grid.resolution, grid.origin, SURE_MARGIN
    x0, y0, x1, y1 = boxes.T

    def after(v: np.ndarray, o: float) -> np.ndarray:  # first index whose centre o + (i + 0.5) res exceeds v
        return np.floor((v - o) / res - 0.5).astype(np.int64) + 1

    c_lo, c_end = after(x0 - grow - e, ox), after(x1 + grow + e, ox)  # the candidates: the grown bounds
    r_lo, r_end = after(y0 - grow - e, oy), after(y1 + grow + e, oy)
    c_a = np.clip(after(x0 + e, ox), c_lo, c_end)  # columns [c_a, c_b): centres strictly within [x0, x1]
    c_b = np.clip(after(x1 - e, ox), c_a, c_end)
    r_a = np.clip(after(y0 + e, oy), r_lo, r_end)
    r_b = np.clip(after(y1 - e, oy), r_a, r_end)
    rv_a = np.clip(after(y0 - grow + e, oy), r_lo, r_a)  # rows of the cross's vertical bar
    rv_b = np.clip(after(y1 + grow - e, oy), r_b, r_end)
    ch_a = np.clip(after(x0 - grow + e, ox), c_lo, c_a)  # columns of its horizontal bar
    ch_b = np.clip(after(x1 + grow - e, ox), c_b, c_end)
    k = np.arange(len(boxes))
    sure = [(c_a, c_b, rv_a, rv_b), (ch_a, ch_b, r_a, r_b)]
    left = [
        (c_lo, c_a, r_lo, r_a), (c_lo, c_a, r_b, r_end), (c_b, c_end, r_lo, r_a), (c_b, c_end, r_b, r_end),
        (c_a, c_b, r_lo, rv_a), (c_a, c_b, rv_b, r_end), (c_lo, ch_a, r_a, r_b), (ch_b, c_end, r_a, r_b),
    ]  # fmt: skip
    _fill_boxes(mask, *(np.concatenate(parts) for parts in zip(*sure, strict=True)))
    ks, c0, c1, r0, r1 = (np.concatenate(parts) for parts in zip(*((k, *b) for b in left), strict=True))
    c0, c1, r0, r1 = np.maximum(c0, 0), np.minimum(c1, cols), np.maximum(r0, 0), np.minimum(r1, rows)
    n = np.maximum(c1 - c0, 0) * np.maximum(r1 - r0, 0)
    ks, c0, c1, r0, n = ks[n > 0], c0[n > 0], c1[n > 0], r0[n > 0], n[n > 0]
    arc = np.pi / (2 * BUFFER_SEGMENTS)  # angle [rad] of each chord of a corner's quarter circle
    ends = np.cumsum(n)
    for lo, hi in _chunks(ends, _PAIRS_PER_CHUNK):
        counts = n[lo:hi]
        box = np.repeat(np.arange(lo, hi), counts)
        offset = np.arange(counts.sum()) - np.repeat(ends[lo:hi] - counts, counts)
        width = (c1 - c0)[box]
        r, c = r0[box] + offset // width, c0[box] + offset % width
        cx, cy = ox + (c + 0.5) * res, oy + (r + 0.5) * res  # as _solid_cells computes them
        kk = ks[box]
        dx = np.maximum(np.maximum(x0[kk] - cx, cx - x1[kk]), 0.0)  # beyond the rectangle along x [m]
        dy = np.maximum(np.maximum(y0[kk] - cy, cy - y1[kk]), 0.0)
        reach = dx + dy  # beside an edge: the distance to it, to compare with grow
        corner = (dx > 0.0) & (dy > 0.0)  # beyond a corner: the reach towards the chord of its sector
        sector = np.clip(np.floor(np.arctan2(dy[corner], dx[corner]) / arc), 0, BUFFER_SEGMENTS - 1)
        middle = (sector + 0.5) * arc
        reach[corner] = (dx[corner] * np.cos(middle) + dy[corner] * np.sin(middle)) / np.cos(arc / 2)
        inside = reach < grow - e
        unsure = np.flatnonzero(~inside & (reach <= grow + e))
        if len(unsure):
            which, index = np.unique(kk[unsure], return_inverse=True)
            polygons = solid_footprints([solids[i] for i in which.tolist()])
            if grow > 0:
                polygons = shapely.buffer(polygons, grow, quad_segs=BUFFER_SEGMENTS)
            inside[unsure] = shapely.contains_xy(polygons[index], cx[unsure], cy[unsure])
        mask[r[inside], c[inside]] = True


def _chunks(ends: np.ndarray, size: int) -> Iterator[tuple[int, int]]:
    """Consecutive ranges ``[lo, hi)`` of items whose cumulative counts ``ends`` add up to about ``size``."""
    lo = 0
    while lo < len(ends):
        base = ends[lo - 1] if lo else 0
        hi = max(lo + 1, int(np.searchsorted(ends, base + size, side="right")))
        yield lo, hi
        lo = hi


def _fill_boxes(mask: np.ndarray, c0: np.ndarray, c1: np.ndarray, r0: np.ndarray, r1: np.ndarray) -> None:
    """Set the cells ``[r0, r1) x [c0, c1)`` of ``mask`` (clipped to it) for every box: a 2D difference
    array summed up, so the cost does not grow with the boxes' areas."""
    rows, cols = mask.shape
    c0, c1, r0, r1 = np.maximum(c0, 0), np.minimum(c1, cols), np.maximum(r0, 0), np.minimum(r1, rows)
    ok = (c1 > c0) & (r1 > r0)
    c0, c1, r0, r1 = c0[ok], c1[ok], r0[ok], r1[ok]
    diff = np.zeros((rows + 1, cols + 1), dtype=np.int32)
    for r, c, sign in ((r0, c0, 1), (r0, c1, -1), (r1, c0, -1), (r1, c1, 1)):
        np.add.at(diff, (r, c), sign)
    np.cumsum(diff, axis=0, out=diff)
    np.cumsum(diff, axis=1, out=diff)
    mask |= diff[:rows, :cols] > 0


def label_solids(solids: Sequence[Solid], grid: GridSpec, labels: Sequence[int]) -> np.ndarray:
    """Int32 ``(rows, cols)``: ``labels[k]`` (> 0) in the cells touched by ``solids[k]``, 0 elsewhere; where
    solids overlap, the later one's label."""
    out = np.zeros(grid.shape, dtype=np.int32)
    for k, rows, cols, hit in _solid_cells(solids, grid, 0.0, "touched"):
        out[rows, cols][hit] = labels[k]
    return out


def disc_cells(mask: np.ndarray, grid: GridSpec, radius: float) -> np.ndarray:
    """Cells whose centre lies within ``radius`` [m] of the centre of a True cell of ``mask``: where the robot's
    disc, centred in the cell, touches an occupied cell (the scoring disc; ``costmap_2d``'s inscribed cells)."""
    from scipy import ndimage  # here, so that the reachability check of load_world does not import scipy

    return ndimage.distance_transform_edt(~mask) * grid.resolution <= radius
