"""The one pair of world <-> grid conversions used everywhere (mapping, planning, benchmark, rendering).

Convention: cell ``(row, col)`` covers ``x in [x0 + col * res, x0 + (col + 1) * res)`` and
``y in [y0 + row * res, y0 + (row + 1) * res)``, where ``(x0, y0) = origin`` is the world position [m] of the
lower-left corner of cell ``(0, 0)``. Row index grows with ``y``, column index with ``x``: ``a[row, col]``.
ROS map images store row 0 at the *top* (highest ``y``): only :mod:`uncertnav_env.mapping.rosmap` flips.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uncertnav_env.validate import is_int


@dataclass(frozen=True)
class GridSpec:
    """A regular 2D grid in the world frame.

    Attributes:
        origin: world ``(x, y)`` [m] of the lower-left corner of cell ``(0, 0)``.
        resolution: cell edge length [m/cell], > 0.
        shape: ``(rows, cols)``, both >= 1; rows along ``y``, columns along ``x``.
    """

    origin: tuple[float, float] = (0.0, 0.0)
    resolution: float = 0.05
    shape: tuple[int, int] = (1, 1)

    def __post_init__(self) -> None:
        try:
            ox, oy = (float(v) for v in self.origin)
        except (TypeError, ValueError):
            raise ValueError(f"GridSpec.origin must be two numbers (x, y) [m], got {self.origin!r}") from None
        if not (math.isfinite(ox) and math.isfinite(oy)):
            raise ValueError(f"GridSpec.origin must be finite, got {self.origin!r}")
        try:
            res = float(self.resolution)
        except (TypeError, ValueError):
            msg = f"GridSpec.resolution must be a number [m/cell], got {self.resolution!r}"
            raise ValueError(msg) from None
        if not (math.isfinite(res) and res > 0.0):
            raise ValueError(f"GridSpec.resolution must be finite and > 0 [m/cell], got {self.resolution!r}")
        try:
            rows, cols = self.shape
        except (TypeError, ValueError):
            msg = f"GridSpec.shape must be two integers (rows, cols), got {self.shape!r}"
            raise ValueError(msg) from None
        for name, v in (("rows", rows), ("cols", cols)):
            if not is_int(v, numpy=True) or v < 1:
                raise ValueError(f"GridSpec.shape {name} must be an integer >= 1, got {v!r}")
        object.__setattr__(self, "origin", (ox, oy))
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "shape", (int(rows), int(cols)))

    @classmethod
    def around(
        cls, bounds: tuple[float, float, float, float], resolution: float = 0.05, margin: float = 1.0
    ) -> GridSpec:
        """The grid covering ``bounds = (x_min, y_min, x_max, y_max)`` [m] plus ``margin`` [m] each side."""
        x_min, y_min, x_max, y_max = (float(v) for v in bounds)
        finite = all(map(math.isfinite, (x_min, y_min, x_max, y_max)))
        if not (finite and x_max >= x_min and y_max >= y_min):
            msg = f"GridSpec.around: bounds must be finite and ordered (x_min, y_min, x_max, y_max): {bounds}"
            raise ValueError(msg)
        if not (math.isfinite(margin) and margin >= 0.0):
            raise ValueError(f"GridSpec.around: margin must be finite and >= 0 [m], got {margin!r}")
        if not (math.isfinite(resolution) and resolution > 0.0):
            raise ValueError(f"GridSpec.around: resolution must be finite, > 0 [m/cell], got {resolution!r}")
        # 1e-9 keeps an extent that is an exact multiple of the resolution from gaining a spurious cell.
        cols = max(1, math.ceil((x_max - x_min + 2.0 * margin) / resolution - 1e-9))
        rows = max(1, math.ceil((y_max - y_min + 2.0 * margin) / resolution - 1e-9))
        return cls((x_min - margin, y_min - margin), resolution, (rows, cols))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` [m] of the whole grid."""
        (ox, oy), r, (rows, cols) = self.origin, self.resolution, self.shape
        return ox, oy, ox + cols * r, oy + rows * r

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` [m] for matplotlib ``imshow(a, origin="lower", extent=...)``."""
        x_min, y_min, x_max, y_max = self.bounds
        return x_min, x_max, y_min, y_max

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """World points ``(..., 2)`` ``(x, y)`` [m] -> cells ``(..., 2)`` int64 ``(row, col)``, unclipped."""
        xy = np.asarray(xy, dtype=np.float64)
        if xy.shape[-1:] != (2,):
            raise ValueError(f"world_to_cell: xy must have shape (..., 2), got {xy.shape}")
        col = np.floor((xy[..., 0] - self.origin[0]) / self.resolution)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.resolution)
        return np.stack([row, col], axis=-1).astype(np.int64)

    def cell_center(self, rc: np.ndarray) -> np.ndarray:
        """Cells ``(..., 2)`` ``(row, col)`` -> world ``(x, y)`` [m] of their centres, float64."""
        rc = np.asarray(rc)
        if rc.shape[-1:] != (2,):
            raise ValueError(f"cell_center: rc must have shape (..., 2), got {rc.shape}")
        x = self.origin[0] + (rc[..., 1] + 0.5) * self.resolution
        y = self.origin[1] + (rc[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1).astype(np.float64)

    def contains(self, rc: np.ndarray) -> np.ndarray:
        """Whether cells ``(..., 2)`` ``(row, col)`` lie inside the grid; bool ``(...)``."""
        rc = np.asarray(rc)
        if rc.shape[-1:] != (2,):
            raise ValueError(f"contains: rc must have shape (..., 2), got {rc.shape}")
        rows, cols = self.shape
        return (rc[..., 0] >= 0) & (rc[..., 0] < rows) & (rc[..., 1] >= 0) & (rc[..., 1] < cols)
