"""Layered costmap with ROS ``costmap_2d`` semantics (paper section IV-B, docs/design.md section 5.3).

The paper's global costmap stacks, in order: a static layer on the SLAM map (trinary), a second static layer
on the uncertainty map (non-trinary, ``use_maximum``) and an inflation layer; the SLAM-only baseline omits the
second layer. :func:`build_costmap` reproduces that stack on ROS map values (int8: -1 unknown, 0..100):

1. Static layer, trinary (``costmap_2d::StaticLayer``, ``trinary_costmap: true``, ``track_unknown_space:
   true``): -1 -> :data:`NO_INFORMATION`, value >= 100 -> :data:`LETHAL_OBSTACLE`, any other value ->
   :data:`FREE_SPACE`. It overwrites the master grid (``use_maximum: false``).
2. Each extra layer, non-trinary (``trinary_costmap: false``): -1 -> NO_INFORMATION, value >= 100 -> LETHAL,
   otherwise ``uint8(value / 100 * 254)`` (truncated, as the C++ cast). Combined as
   ``CostmapLayer::updateWithMax``: a NO_INFORMATION layer cell leaves the master cell alone; otherwise the
   master cell takes the layer's cost when it is NO_INFORMATION or lower. So a known value always replaces an
   unknown one, and among known values the maximum wins.
3. Inflation (``costmap_2d::InflationLayer``) from the cells that are LETHAL after steps 1-2, with ``d`` [m]
   the distance between cell centres: LETHAL at ``d = 0``, :data:`INSCRIBED_INFLATED_OBSTACLE` for
   ``d <= robot_radius`` (the inscribed radius of a round footprint), ``uint8(252 exp(-factor (d - r)))`` out
   to ``ceil(inflation_radius / resolution)`` cells, nothing beyond. Each cell keeps the maximum of its cost
   and the inflated cost, except that a NO_INFORMATION cell changes only when the inflated cost is at least
   INSCRIBED (``inflate_unknown: false``): unknown space stays unknown outside the inscribed radius and
   becomes INSCRIBED inside it, as in ``costmap_2d``.

Difference from ``costmap_2d``: the distance to the nearest lethal cell is exact (Euclidean distance
transform); ``costmap_2d``'s wavefront keeps the obstacle it reached a cell from, which in rare
configurations is slightly farther than the nearest one and gives a lower cost there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.robot import ROBOT_RADIUS
from uncertnav_env.validate import is_number

FREE_SPACE = 0
INSCRIBED_INFLATED_OBSTACLE = 253
LETHAL_OBSTACLE = 254
NO_INFORMATION = 255
ROS_UNKNOWN = -1
"""ROS map value of an unknown cell (``nav_msgs/OccupancyGrid``)."""
ROS_LETHAL_THRESHOLD = 100
"""ROS map value from which a static layer cell is lethal (``lethal_cost_threshold``)."""


@dataclass(frozen=True)
class CostmapParams:
    """Costmap parameters, defaults as in the paper's ``move_base`` setup (docs/design.md section 5.1).

    Attributes:
        robot_radius: radius [m] of the round footprint = the inscribed radius; cells this close to a lethal
            cell are INSCRIBED (253), which the planner treats as blocked.
        inflation_radius: distance [m] from a lethal cell up to which costs are inflated.
        cost_scaling_factor: decay rate [1/m] of the inflated cost beyond the inscribed radius.
    """

    robot_radius: float = ROBOT_RADIUS
    inflation_radius: float = 0.4
    cost_scaling_factor: float = 5.0

    def __post_init__(self) -> None:
        for name in ("robot_radius", "inflation_radius", "cost_scaling_factor"):
            v = getattr(self, name)
            if not is_number(v) or v < 0:
                raise ValueError(f"CostmapParams.{name} must be a finite number >= 0, got {v!r}")
        if self.inflation_radius < self.robot_radius:
            raise ValueError(
                f"CostmapParams.inflation_radius ({self.inflation_radius} m) must be >= robot_radius "
                f"({self.robot_radius} m)"
            )


_DEFAULT_PARAMS = CostmapParams()


def _check_layer(values: np.ndarray, grid: GridSpec, name: str) -> np.ndarray:
    a = np.asarray(values)
    if a.shape != grid.shape:
        raise ValueError(f"build_costmap: {name} has shape {a.shape}, expected the grid's {grid.shape}")
    if not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"build_costmap: {name} must hold integer ROS map values, got dtype {a.dtype}")
    bad = (a != ROS_UNKNOWN) & ((a < 0) | (a > ROS_LETHAL_THRESHOLD))
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise ValueError(
            f"build_costmap: {name} holds {int(a[r, c])} at cell ({r}, {c}) (row, col; row 0 = lowest y); "
            "ROS map values are -1 or 0..100"
        )
    return a.astype(np.int16)


def static_layer_costs(values: np.ndarray, trinary: bool) -> np.ndarray:
    """ROS map values (-1, 0..100) -> uint8 costs as ``costmap_2d::StaticLayer::interpretValue``."""
    v = np.asarray(values, dtype=np.int16)
    if trinary:
        costs = np.full(v.shape, FREE_SPACE, dtype=np.uint8)
    else:
        costs = (v.astype(np.float64) / ROS_LETHAL_THRESHOLD * LETHAL_OBSTACLE).astype(np.uint8)
    costs[v >= ROS_LETHAL_THRESHOLD] = LETHAL_OBSTACLE
    costs[v == ROS_UNKNOWN] = NO_INFORMATION
    return costs


def inflate(costs: np.ndarray, resolution: float, params: CostmapParams) -> np.ndarray:
    """Inflation layer on a master grid of uint8 costs (module docstring, step 3); returns a new array."""
    out = np.array(costs, dtype=np.uint8, copy=True)
    lethal = out == LETHAL_OBSTACLE
    if not lethal.any():
        return out
    d_cells = distance_transform_edt(~lethal)
    d = d_cells * resolution
    max_cells = max(0.0, math.ceil(params.inflation_radius / resolution))
    reach = (d_cells <= max_cells) & ~lethal
    r_in = params.robot_radius
    inflated = np.zeros(out.shape, dtype=np.uint8)
    decay = (INSCRIBED_INFLATED_OBSTACLE - 1) * np.exp(-params.cost_scaling_factor * (d[reach] - r_in))
    inflated[reach] = np.where(d[reach] <= r_in, INSCRIBED_INFLATED_OBSTACLE, decay.astype(np.uint8))
    unknown = out == NO_INFORMATION
    known = ~unknown & reach
    out[known] = np.maximum(out[known], inflated[known])
    fill_unknown = unknown & (inflated >= INSCRIBED_INFLATED_OBSTACLE)
    out[fill_unknown] = inflated[fill_unknown]
    return out


def build_costmap(
    static_layer: np.ndarray,
    extra_layers: Sequence[np.ndarray],
    grid: GridSpec,
    params: CostmapParams = _DEFAULT_PARAMS,
) -> np.ndarray:
    """The paper's global costmap: trinary static layer, non-trinary extra layers by maximum, inflation.

    Args:
        static_layer: ROS map values ``(rows, cols)`` (-1 unknown, 0..100), the SLAM map.
        extra_layers: further ROS map value grids of the same shape (the uncertainty maps), non-trinary.
        grid: the grid all layers live on (its resolution scales the inflation distances).
        params: footprint and inflation parameters.

    Returns:
        uint8 costs ``(rows, cols)``: 0 free .. 252 inflated, 253 inscribed, 254 lethal, 255 unknown.
    """
    master = static_layer_costs(_check_layer(static_layer, grid, "static_layer"), trinary=True)
    for i, layer in enumerate(extra_layers):
        costs = static_layer_costs(_check_layer(layer, grid, f"extra_layers[{i}]"), trinary=False)
        take = (costs != NO_INFORMATION) & ((master == NO_INFORMATION) | (master < costs))
        master[take] = costs[take]
    return inflate(master, grid.resolution, params)
