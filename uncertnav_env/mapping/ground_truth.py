"""Ground-truth rasters of world solids: the hand-annotated obstacle maps of the paper's navigation experiment.

The paper marks, by hand, the pixels of the obstacles the lidar cannot see (glass walls, tables, benches) and counts
a plan as colliding when one of its waypoints lies in a marked pixel (section IV-D, docs/design.md section 5.5). The exact
equivalent here marks every cell whose square touches a solid's footprint, so a 2 cm glass pane still occupies a
continuous band of cells that no plan can cross without a waypoint inside it.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import shapely

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.world import Solid


def rasterize_solids(solids: Iterable[Solid], grid: GridSpec) -> np.ndarray:
    """Bool ``(rows, cols)`` mask of the cells whose square intersects any solid's footprint."""
    mask = np.zeros(grid.shape, dtype=bool)
    rows, cols = grid.shape
    res = grid.resolution
    ox, oy = grid.origin
    for solid in solids:
        poly = shapely.Polygon(solid.polygon)
        x0, y0, x1, y1 = poly.bounds
        c0, c1 = max(0, int(np.floor((x0 - ox) / res))), min(cols - 1, int(np.floor((x1 - ox) / res)))
        r0, r1 = max(0, int(np.floor((y0 - oy) / res))), min(rows - 1, int(np.floor((y1 - oy) / res)))
        if c0 > c1 or r0 > r1:
            continue
        rr, cc = np.mgrid[r0 : r1 + 1, c0 : c1 + 1]
        boxes = shapely.box(ox + cc * res, oy + rr * res, ox + (cc + 1) * res, oy + (rr + 1) * res)
        mask[rr, cc] |= shapely.intersects(poly, boxes)
    return mask
