"""The one ground-truth planner: a planner that knows every obstacle, glass and table tops included.

It is the "teleoperator" of the benchmark's mapping run, the expert of the demo and of the teaching mode, the
shortest safe path of the evaluation's SPL, and the route of the data collector. It plans with navfn
(:class:`~uncertnav_env.planning.navfn.NavfnPlanner`) on the reachability raster of the collidable solids
(:func:`~uncertnav_env.world.reachability.reachability`, the one world rasteriser, ``cells="centres"``): a cell is
LETHAL when a disc of radius ``clearance`` (the robot radius plus a safety margin) centred there touches a solid,
exactly on the polygons, and the cost decays ``costmap_2d``-style out to ``cost_distance`` beyond, so routes keep
clear of what the lidar cannot see.
"""

from __future__ import annotations

import numpy as np

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.planning.costmap import CostmapParams, build_costmap
from uncertnav_env.planning.navfn import NavfnPlanner
from uncertnav_env.world.model import World
from uncertnav_env.world.reachability import Reachability, reachability

COST_DISTANCE = 0.65
"""Distance [m] beyond the lethal clearance over which the ground-truth costmap's cost decays to zero."""
_REPLAN_CELLS = 2
""":meth:`GroundTruthPlanner.lookahead` plans again once the start lies this many cells off the kept plan."""


class GroundTruthPlanner:
    """navfn on the true map of ``world`` (module docstring).

    Args:
        world: the world.
        clearance: radius [m] of the disc that must not touch a solid (robot radius plus margin).
        robot_height: height [m] of the robot (which solids it can hit).
        resolution: cell size [m] of the raster.
        cost_distance: how far [m] beyond ``clearance`` the cost reaches.
        max_fields: potential fields kept (one per goal cell; None: all), for callers with many goals.
    """

    def __init__(
        self,
        world: World,
        clearance: float,
        robot_height: float,
        resolution: float = 0.05,
        cost_distance: float = COST_DISTANCE,
        max_fields: int | None = None,
    ):
        self.reach: Reachability = reachability(world, clearance, resolution, robot_height)
        grid = self.reach.grid
        static = np.where(self.reach.free, 0, 100).astype(np.int8)
        params = CostmapParams(robot_radius=0.0, inflation_radius=cost_distance)
        self.grid: GridSpec = grid
        self.navfn = NavfnPlanner(build_costmap(static, [], grid, params), grid, max_fields=max_fields)
        self._route: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        """The last plan of :meth:`lookahead`: goal, path ``(K, 2)`` [m], arc length at each vertex [m]."""

    def plan(self, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray | None:
        """World path ``(K, 2)`` [m] from ``start_xy`` to ``goal_xy`` (:meth:`NavfnPlanner.plan`), or None."""
        return self.navfn.plan(start_xy, goal_xy)

    def lookahead(self, start_xy: np.ndarray, goal_xy: np.ndarray, distance: float) -> np.ndarray | None:
        """The point ``distance`` [m] along the plan to ``goal_xy`` from its vertex nearest ``start_xy`` (the goal
        when the rest is shorter), or None when there is no plan: where a follower steers. The plan is kept and
        reused while the goal stays the same and ``start_xy`` stays within two cells of it."""
        start = np.asarray(start_xy, dtype=np.float64)
        goal = np.asarray(goal_xy, dtype=np.float64)
        route = self._route
        if route is not None and np.array_equal(route[0], goal):
            gap = np.hypot(*(route[1] - start).T)
            k = int(np.argmin(gap))
            if gap[k] > _REPLAN_CELLS * self.grid.resolution:
                route = None
        if route is None or not np.array_equal(route[0], goal):
            path = self.plan(start, goal)
            if path is None:
                self._route = None
                return None
            arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))])
            route = self._route = (goal, path, arc)
            k = 0
        _, path, arc = route
        want = arc[k] + distance
        if arc[-1] <= want:
            return path[-1].copy()
        j = int(np.searchsorted(arc, want, side="right"))
        frac = (want - arc[j - 1]) / (arc[j] - arc[j - 1])
        return path[j - 1] + frac * (path[j] - path[j - 1])


def ground_truth_planner(
    world: World,
    robot_radius: float,
    robot_height: float,
    grid: GridSpec | None = None,
    margin: float = 0.15,
) -> GroundTruthPlanner:
    """The :class:`GroundTruthPlanner` of a robot of ``robot_radius`` [m] and ``robot_height`` [m] keeping
    ``margin`` [m] more from every solid, on cells of ``grid``'s resolution (default 0.05 m)."""
    return GroundTruthPlanner(world, robot_radius + margin, robot_height, grid.resolution if grid else 0.05)
