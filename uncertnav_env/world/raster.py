"""The one world rasteriser: which grid cells the solids of a world occupy, for every user.

* **Ground truth** of the paper's navigation experiment (section IV-D, docs/design.md section 5.5): the paper
  marks, by hand, the pixels of the obstacles the lidar cannot see (glass walls, tables, benches) and counts a
  plan as colliding when one of its waypoints lies in a marked pixel. The exact equivalent marks every cell whose
  square touches a solid's footprint (``cells="touched"``), so a 2 cm glass pane still occupies a continuous band
  of cells that no plan can cross without a waypoint inside it. :func:`label_solids` does the same with one label
  per obstacle (the per-obstacle breakdown of the benchmark).
* **Reachability** (:mod:`uncertnav_env.world.reachability`): the cells whose centre lies in a solid grown by the
  robot radius (``grow``, its exact Minkowski sum with the disc as a polygon buffer; ``cells="centres"``).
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
    for _, rows, cols, hit in _solid_cells(solids, grid, grow, cells):
        mask[rows, cols] |= hit
    return mask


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
