"""A planner that knows every obstacle, glass and table tops included: the "teleoperator" of the benchmark's
mapping run and the expert of the demo. It plans on the ground-truth raster of the collidable solids with an extra
safety margin, so its routes keep clear of what the lidar cannot see."""

from __future__ import annotations

import numpy as np

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.ground_truth import rasterize_solids
from uncertnav_env.planning.costmap import CostmapParams, build_costmap
from uncertnav_env.planning.navfn import NavfnPlanner
from uncertnav_env.world import World


def ground_truth_planner(
    world: World,
    robot_radius: float,
    robot_height: float,
    grid: GridSpec | None = None,
    margin: float = 0.15,
) -> NavfnPlanner:
    """navfn-like planner over every solid a robot of ``robot_height`` [m] can hit, inflated to
    ``robot_radius + margin`` [m] (lethal) and ``robot_radius + 0.8`` [m] (cost). ``grid`` defaults to the world's
    bounds at 0.05 m."""
    grid = grid or GridSpec.around(world.bounds, 0.05, margin=1.0)
    mask = rasterize_solids(world.collidable_solids(robot_height), grid)
    params = CostmapParams(robot_radius=robot_radius + margin, inflation_radius=robot_radius + 0.8)
    return NavfnPlanner(build_costmap(np.where(mask, 100, 0).astype(np.int8), [], grid, params), grid)
