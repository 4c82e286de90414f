"""Random navigation tasks: start poses and goals drawn over the reachable free space of a world, a
curriculum on the start-goal distance, geodesic goal distances for reward shaping, and the waypoint plans: on a
free space (:class:`GoalField`), on a collision-benchmark map's costmap (:class:`CostmapPlan`) or on the robot's
own maps, built during the episode (:class:`OnlinePlan`).

Free space is the reached region of :func:`uncertnav_env.world.reachability.reachability` (every solid the robot can
hit, glass and table tops included, grown by the robot radius plus :data:`CLEARANCE_MARGIN`, 4-connected to the
world's start) on a raster of :data:`SAMPLE_RESOLUTION`, so every sampled start can reach every sampled goal.
"""

from __future__ import annotations

import math
from collections import OrderedDict, deque
from functools import cached_property, lru_cache

import numpy as np
from numba import njit
from scipy.ndimage import distance_transform_edt, label

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.planning.costmap import FREE_SPACE, LETHAL_OBSTACLE, CostmapParams
from uncertnav_env.planning.navfn import COST_NEUTRAL, COST_OBS, potential, traversal_costs
from uncertnav_env.world.model import World
from uncertnav_env.world.reachability import Reachability, reachability

SAMPLE_RESOLUTION = 0.1
"""Cell size [m] of the free-space raster the tasks are drawn from."""
CLEARANCE_MARGIN = 0.1
"""Extra clearance [m] beyond the robot radius around sampled starts and goals."""
FIELD_MARGIN = 3.0
"""Margin [m] around the start-goal box of the window a geodesic field is first computed in (the whole free
space when the window does not connect them)."""


class FreeSpace:
    """The reachable free cells of ``world`` for a disc of ``robot_radius`` [m] and ``robot_height`` [m]."""

    def __init__(self, world: World, robot_radius: float, robot_height: float):
        reach = reachability(world, robot_radius + CLEARANCE_MARGIN, SAMPLE_RESOLUTION, robot_height)
        self._reach = reach
        self._nearest: np.ndarray | None = None
        self.points = reach.points()
        """Centres ``(M, 2)`` [m] of the reachable free cells."""
        if len(self.points) == 0:
            raise ValueError(
                f"world {world.name!r}: no free space reachable from the start for a robot of radius "
                f"{robot_radius} m (+ {CLEARANCE_MARGIN} m clearance)"
            )
        self.resolution = SAMPLE_RESOLUTION

    def sample_start(self, rng: np.random.Generator) -> np.ndarray:
        """A pose ``(x [m], y [m], yaw [rad])``: a free cell (jittered within it) and a uniform heading."""
        xy = self.points[rng.integers(len(self.points))] + rng.uniform(-0.5, 0.5, 2) * self.resolution * 0.5
        return np.array([xy[0], xy[1], rng.uniform(-math.pi, math.pi)])

    def sample_goal(self, rng: np.random.Generator, start_xy: np.ndarray, lo: float, hi: float) -> np.ndarray:
        """A free cell centre ``(2,)`` [m] at straight-line distance in ``[lo, hi]`` [m] of ``start_xy``; the
        nearest-to-range cell when none lies in the band (tiny rooms)."""
        d = np.hypot(*(self.points - start_xy).T)
        band = np.flatnonzero((d >= lo) & (d <= hi))
        if band.size == 0:
            band = np.array([int(np.argmin(np.maximum(lo - d, d - hi)))])
        return self.points[band[rng.integers(band.size)]].copy()

    def goal_field(self, goal_xy: np.ndarray, start_xy: np.ndarray) -> GoalField:
        """The geodesic distance to ``goal_xy`` [m] over this free space (:class:`GoalField`), computed in a
        window of :data:`FIELD_MARGIN` around the start-goal box, or everywhere when that window does not
        connect ``start_xy`` to the goal."""
        reach = self._reach
        if self._nearest is None:  # every raster cell -> its nearest reached cell, (2, rows, cols)
            self._nearest = distance_transform_edt(
                ~reach.reached, return_distances=False, return_indices=True
            )
        cells = self._nearest_reached(np.stack([goal_xy, start_xy]))
        shape = np.array(reach.reached.shape)
        pad = int(math.ceil(FIELD_MARGIN / reach.resolution))
        near = (np.maximum(cells.min(axis=0) - pad, 0), np.minimum(cells.max(axis=0) + pad + 1, shape))
        for lo, hi in (near, (np.zeros(2, int), shape)):
            window = reach.reached[lo[0] : hi[0], lo[1] : hi[1]]
            costs = np.where(window, FREE_SPACE, LETHAL_OBSTACLE).astype(np.uint8)
            pot = potential(costs, tuple(cells[0] - lo))
            if np.isfinite(pot[tuple(cells[1] - lo)]):
                break
        field = np.full(reach.reached.shape, np.inf, np.float32)
        field[lo[0] : hi[0], lo[1] : hi[1]] = pot * np.float32(reach.resolution / COST_NEUTRAL)
        return GoalField(field, reach.origin, reach.resolution, self._nearest, goal_xy)

    def _nearest_reached(self, xy: np.ndarray) -> np.ndarray:
        rc = np.clip(self._reach.cell(xy), 0, np.array(self._reach.reached.shape) - 1)
        return self._nearest[:, rc[..., 0], rc[..., 1]].T


class GoalField:
    """Geodesic distance [m] to one goal: a navfn wavefront (:func:`uncertnav_env.planning.navfn.potential`)
    over the reachable free cells, read between cell centres by bilinear interpolation of the finite corners;
    off the free space (a robot closer to a solid than the sampling clearance), the nearest free cell's value
    plus the straight distance to it; where that cell lies outside the field's window (infinite), the largest
    value of the window plus the straight-line distance to the goal. A potential for reward shaping that, unlike
    the straight-line distance, does not reward driving into a glass wall between the robot and its goal."""

    def __init__(
        self,
        field: np.ndarray,
        origin: tuple[float, float],
        resolution: float,
        nearest: np.ndarray | None,
        goal_xy,
        blocked: np.ndarray | None = None,
    ):
        self.field, self.origin, self.resolution = field, origin, resolution
        if nearest is not None:
            self._nearest = nearest
        self._blocked = blocked
        self.goal = (float(goal_xy[0]), float(goal_xy[1]))

    @cached_property
    def _nearest(self) -> np.ndarray:
        """Every cell -> its nearest free cell (row, col), ``(2, rows, cols)``: given, or computed on first use
        from ``blocked`` (the cells off the free space; an online plan's field: a few ms, needed only when the
        robot is off the free space)."""
        return distance_transform_edt(self._blocked, return_distances=False, return_indices=True)

    @cached_property
    def ceiling(self) -> float:
        """Largest finite value [m]: the base of the values outside the window (found on first use)."""
        finite = self.field[np.isfinite(self.field)]
        return float(finite.max()) if finite.size else 0.0

    def __call__(self, xy: np.ndarray) -> float:
        f, res = self.field, self.resolution
        u = (xy[0] - self.origin[0]) / res - 0.5
        v = (xy[1] - self.origin[1]) / res - 0.5
        c0, r0 = math.floor(u), math.floor(v)
        total = weight = 0.0
        for r, c, w in (
            (r0, c0, (1 - (v - r0)) * (1 - (u - c0))),
            (r0, c0 + 1, (1 - (v - r0)) * (u - c0)),
            (r0 + 1, c0, (v - r0) * (1 - (u - c0))),
            (r0 + 1, c0 + 1, (v - r0) * (u - c0)),
        ):
            if 0 <= r < f.shape[0] and 0 <= c < f.shape[1] and w > 0.0 and math.isfinite(f[r, c]):
                total += w * float(f[r, c])
                weight += w
        if weight > 0.0:
            return total / weight
        r = min(max(round(v), 0), f.shape[0] - 1)
        c = min(max(round(u), 0), f.shape[1] - 1)
        nr, nc = int(self._nearest[0, r, c]), int(self._nearest[1, r, c])
        if not math.isfinite(f[nr, nc]):
            dx, dy = xy[0] - self.goal[0], xy[1] - self.goal[1]
            return self.ceiling + math.sqrt(dx * dx + dy * dy)  # not hypot: the batch kernel's bits
        dx, dy = xy[0] - (self.origin[0] + (nc + 0.5) * res), xy[1] - (self.origin[1] + (nr + 0.5) * res)
        return float(f[nr, nc]) + math.sqrt(dx * dx + dy * dy)

    def waypoint(self, xy: np.ndarray, cells: int) -> tuple[float, float]:
        """The point [m] ``cells`` steps of steepest descent ahead of ``xy`` on the shortest free path to the
        goal: from the free cell of ``xy`` (its nearest free cell off the free space), each step moves to the
        lowest of the 8 neighbours (a diagonal only between two free cells), so ``cells`` steps cover
        ``cells`` to ``1.41 cells`` cell widths of path. The goal itself once the path reaches the goal's
        cell, or where ``xy`` lies outside the field's window."""
        f, res = self.field, self.resolution
        r = min(max(math.floor((xy[1] - self.origin[1]) / res), 0), f.shape[0] - 1)
        c = min(max(math.floor((xy[0] - self.origin[0]) / res), 0), f.shape[1] - 1)
        if not math.isfinite(f[r, c]):
            r, c = int(self._nearest[0, r, c]), int(self._nearest[1, r, c])
            if not math.isfinite(f[r, c]):
                return self.goal
        tr, tc = _descend(f, r, c, cells)
        if f[tr, tc] == 0.0:  # the goal's cell
            return self.goal
        return self.origin[0] + (tc + 0.5) * res, self.origin[1] + (tr + 0.5) * res


_NEIGHBOURS = np.array([(-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)])


@njit(cache=True)
def _descend(field, r, c, steps):
    """The cell ``steps`` moves of steepest descent from free cell ``(r, c)``: each move goes to the lowest
    8-neighbour (the first in :data:`_NEIGHBOURS` order among equals) while it is lower than the current cell; a
    diagonal counts only where both cells beside it are finite (no corner cutting past a solid)."""
    rows, cols = field.shape
    for _ in range(steps):
        best, br, bc = field[r, c], r, c
        for k in range(8):
            dr, dc = _NEIGHBOURS[k, 0], _NEIGHBOURS[k, 1]
            nr, nc = r + dr, c + dc
            if nr < 0 or nc < 0 or nr >= rows or nc >= cols:
                continue
            if dr != 0 and dc != 0:
                if not (np.isfinite(field[nr, c]) and np.isfinite(field[r, nc])):
                    continue
            if field[nr, nc] < best:
                best, br, bc = field[nr, nc], nr, nc
        if br == r and bc == c:
            break
        r, c = br, bc
    return r, c


PLANS_KEPT = 4
"""Prior-map plans a process keeps (:func:`costmap_plan`; the least recently used one is dropped)."""


class CostmapPlan:
    """Waypoints on a prior map's layered costmap (uint8 ``costs`` on ``grid``), planned as the collision
    benchmark plans: navfn's potential of the goal cell (:func:`~uncertnav_env.planning.navfn.potential`:
    inscribed, lethal and unknown cells blocked), in metres of free travel (``potential * resolution /
    COST_NEUTRAL``; inflated cells cost up to 5 times more), as a :class:`GoalField` whose
    :meth:`~GoalField.waypoint` descends it. A goal the costmap blocks (navfn would give no plan) or whose free
    region the robot is not in gives no path: the waypoint is the goal.

    The potential is computed in a window around the start-goal box (:data:`FIELD_MARGIN` beyond it, doubled
    until the whole map) that reaches the start's free cell at a potential no higher than the cheapest way out
    of the window and back (50 per cell of straight line: navfn's lower bound), so that no path leaving the
    window is shorter and the plan from the start is the whole map's (about half the time of the whole map on
    the university floor's random tasks: 2-20 m, many detours). Off the window the waypoint is the goal. One
    plan per map serves every env of the process (:func:`costmap_plan`)."""

    def __init__(self, costs: np.ndarray, grid: GridSpec):
        self.grid, self.resolution = grid, grid.resolution
        self._costs = costs
        self._blocked = traversal_costs(costs) >= COST_OBS
        self._nearest = distance_transform_edt(self._blocked, return_distances=False, return_indices=True)
        self._scale = np.float32(grid.resolution / COST_NEUTRAL)

    def goal_field(self, goal_xy: np.ndarray, start_xy: np.ndarray) -> GoalField:
        """The :class:`GoalField` of ``goal_xy`` [m] for a robot starting at ``start_xy`` [m]."""
        grid, shape = self.grid, np.array(self.grid.shape)
        field = np.full(grid.shape, np.inf, np.float32)
        g = grid.world_to_cell(np.asarray(goal_xy, dtype=np.float64))
        if grid.contains(g) and not self._blocked[g[0], g[1]]:
            s = np.clip(grid.world_to_cell(np.asarray(start_xy, dtype=np.float64)), 0, shape - 1)
            s = self._nearest[:, s[0], s[1]]
            pad = math.ceil(FIELD_MARGIN / grid.resolution)
            while True:
                lo, hi = np.maximum(np.minimum(g, s) - pad, 0), np.minimum(np.maximum(g, s) + pad + 1, shape)
                pot = potential(self._costs[lo[0] : hi[0], lo[1] : hi[1]], tuple(g - lo))
                whole = not (lo.any() or (hi < shape).any())
                if whole or pot[tuple(s - lo)] <= _way_out(lo, hi, shape, s, g):
                    break
                pad *= 2
            field[lo[0] : hi[0], lo[1] : hi[1]] = pot * self._scale
        return GoalField(field, grid.origin, self.resolution, self._nearest, goal_xy)


def _way_out(lo: np.ndarray, hi: np.ndarray, shape: np.ndarray, s: np.ndarray, g: np.ndarray) -> float:
    """A lower bound of navfn's potential at cell ``s`` over the paths from goal cell ``g`` that leave the
    window ``[lo, hi)`` of a grid of ``shape``: ``COST_NEUTRAL`` per cell of the straight way from ``g`` to the
    nearest line of cells outside a side (sides on the grid's border have none) and on to ``s`` (navfn's
    potential is at least 50 per cell of Euclidean distance), less 1% for rounding."""
    best = math.inf
    for axis in (0, 1):
        other = abs(float(s[1 - axis] - g[1 - axis]))
        if lo[axis] > 0:
            best = min(best, math.hypot(float(s[axis] + g[axis] - 2 * (lo[axis] - 1)), other))
        if hi[axis] < shape[axis]:
            best = min(best, math.hypot(float(2 * hi[axis] - s[axis] - g[axis]), other))
    return 0.99 * COST_NEUTRAL * best


_PLANS: OrderedDict[str, CostmapPlan] = OrderedDict()


def costmap_plan(world: World, name: str, weights_dir: str | None, robot_radius: float) -> CostmapPlan:
    """The :class:`CostmapPlan` of the collision benchmark's map ``name`` (``"slam"``, ``"laplace+"``, ...: a key
    of :data:`uncertnav_env.survey.methods.METHODS`) of ``world``, for the weights in ``weights_dir`` (None:
    the shipped ones) and a robot of ``robot_radius`` [m]: read from the prior-map cache, or built into it
    (:mod:`uncertnav_env.survey.prior`: a mapping run, about 20 s for a university floor), then kept for every
    env of the process with the same map (the last :data:`PLANS_KEPT`)."""
    from uncertnav_env.survey.mapping_run import SurveyConfig  # the mapping run's modules: on first use
    from uncertnav_env.survey.prior import cache_key, method, prior_map

    config = SurveyConfig(costmap=CostmapParams(robot_radius=robot_radius), weights_dir=weights_dir)
    key = cache_key(world, method(name), config)
    if key not in _PLANS:
        prior = prior_map(world, name, config)
        _PLANS[key] = CostmapPlan(prior.costs(config.costmap), prior.grid)
        while len(_PLANS) > PLANS_KEPT:
            _PLANS.popitem(last=False)
    _PLANS.move_to_end(key)
    return _PLANS[key]


ONLINE_REPLAN_EVERY = 10
"""Default steps between two replans of an online plan (:class:`OnlinePlan`, the env's
``online_replan_every``)."""
ONLINE_ALPHA = 0.03
"""Default correlation factor of an online plan's uncertainty layer (the env's ``online_alpha``): three times
the mapping run's 0.01, which an episode's few scans per cell leave near P = 0.5 (docs/environment.md, "Online
uncertainty-map plans")."""


class OnlinePlan:
    """Waypoints planned on the robot's own maps, built from its scans during the episode
    (:class:`~uncertnav_env.survey.online.OnlineMap`: the laser layer and Algorithm 1's uncertainty layer of map
    method ``method``): the env's ``waypoint_map="online:<estimator>"``.

    At :meth:`reset` both layers are unknown over a window of the floor's grid (0.05 m cells over the world's
    bounds, so no plan leaves the building through unseen space): the start-goal box and :data:`FIELD_MARGIN`
    around it. :meth:`add_scan` adds each scan and, every ``replan_every`` scans from the first, rebuilds the
    layered costmap over the window (the benchmark's: SLAM layer, uncertainty layer by maximum, inflation) and
    navfn's potential from the goal cell, unknown space allowed (ROS navfn's ``allow_unknown: true``; every
    cell no scan reached reads P = 0.5 in the uncertainty layer, cost 165 of 254, so the plan runs through
    unseen space at the cost of an undecided cell). The window takes in the robot wherever it is at a replan, and grows (its margin doubled,
    up to the whole floor, for the rest of the episode) while the robot's cell does not reach the goal within
    it but both the goal's reachable cells and the robot's free region touch a side of the window that is not
    the floor's edge. The waypoint descends the potential as on every plan (:class:`GoalField`). A replan
    whose potential does not reach the robot (a goal the costmap blocks, or the uncertainty layer closing
    every way) keeps the last plan that did, as ``move_base`` keeps following its last plan while the planner
    fails; with none, the waypoint is the goal.

    Args:
        method: the map method of the uncertainty layer (its estimator gives u-hat).
        beam_angles: the lidar's beam angles ``(N,)`` [rad].
        max_range: the lidar's range [m].
        robot_radius: the robot's radius [m] (the costmap's inscribed radius).
        replan_every: scans between two replans, an integer >= 1.
        alpha: Algorithm 1's correlation factor of the uncertainty layer, in (0, 1].
    """

    def __init__(
        self,
        method,
        beam_angles: np.ndarray,
        max_range: float,
        robot_radius: float,
        replan_every: int = ONLINE_REPLAN_EVERY,
        alpha: float = ONLINE_ALPHA,
    ):
        from uncertnav_env.survey.mapping_run import SurveyConfig  # the survey's modules: on first use
        from uncertnav_env.survey.online import OnlineMap

        config = SurveyConfig(alpha=alpha, costmap=CostmapParams(robot_radius=robot_radius))
        self.map = OnlineMap(method, beam_angles, max_range, config)
        """The robot's maps (their window: ``map.grid``)."""
        self.resolution = config.resolution
        self.replan_every = int(replan_every)
        self.field: GoalField | None = None
        """The plan of the last replan (None before the first scan of an episode)."""
        self.scans = 0
        """Scans added this episode."""
        self.replans = 0
        """Replans this episode."""
        self._scale = np.float32(self.resolution / COST_NEUTRAL)
        self._floor = GridSpec(resolution=self.resolution)
        self._goal = np.zeros(2)
        self._cells = (np.zeros(2, int), np.ones(2, int))  # the window: [lo, hi) cells of the floor's grid
        self._pad = 0
        self._reached = False  # whether self.field reached the robot when it was planned

    def reset(self, world: World, start_xy: np.ndarray, goal_xy: np.ndarray) -> None:
        """A new episode on ``world`` from ``start_xy`` [m] to ``goal_xy`` [m]: empty maps over the window."""
        self._floor = GridSpec.around(world.bounds, self.resolution, margin=0.0)
        self._goal = np.asarray(goal_xy, dtype=np.float64).copy()
        self._pad = math.ceil(FIELD_MARGIN / self.resolution)
        self.field, self.scans, self.replans, self._reached = None, 0, 0, False
        self._cells = self._window(np.asarray(start_xy, dtype=np.float64), fresh=True)
        self.map.reset(self._grid())

    def add_scan(self, pose: np.ndarray, x: np.ndarray, y_hat: np.ndarray, u_hat: np.ndarray) -> GoalField:
        """Add the scan at ``pose`` (x [m], y [m], yaw [rad]; ``x``, ``y_hat``, ``u_hat`` (N,) [m]) to the maps,
        replan when due (class docstring), and return the current plan."""
        self.map.integrate(pose, x, y_hat, u_hat)
        if self.scans % self.replan_every == 0:
            self._replan(np.asarray(pose[:2], dtype=np.float64))
        self.scans += 1
        return self.field

    def _window(self, xy: np.ndarray, fresh: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The cells ``[lo, hi)`` of the floor's grid within the margin of the box around ``xy`` and the goal,
        joined with the current window (unless ``fresh``)."""
        shape = np.array(self._floor.shape)
        ends = np.clip(self._floor.world_to_cell(np.stack([xy, self._goal])), 0, shape - 1)
        lo = np.maximum(ends.min(axis=0) - self._pad, 0)
        hi = np.minimum(ends.max(axis=0) + self._pad + 1, shape)
        if not fresh:
            lo, hi = np.minimum(lo, self._cells[0]), np.maximum(hi, self._cells[1])
        return lo, hi

    def _grid(self) -> GridSpec:
        lo, hi = self._cells
        (ox, oy), res = self._floor.origin, self.resolution
        return GridSpec((ox + lo[1] * res, oy + lo[0] * res), res, (int(hi[0] - lo[0]), int(hi[1] - lo[1])))

    def _replan(self, robot_xy: np.ndarray) -> None:
        """The costmap and navfn's potential over the window, grown until the robot reaches the goal or no bigger
        window can connect them; a plan that does not reach the robot replaces only a plan that did not either
        (class docstring)."""
        while True:
            cells = self._window(robot_xy)
            if any((a != b).any() for a, b in zip(cells, self._cells, strict=True)):
                self._cells = cells
                self.map.resize(self._grid())
            lo, hi = self._cells
            costs = self.map.costs()
            pot = potential(costs, tuple(self._floor.world_to_cell(self._goal) - lo), allow_unknown=True)
            blocked = traversal_costs(costs, allow_unknown=True) >= COST_OBS
            origin = self.map.grid.origin
            field = GoalField(pot * self._scale, origin, self.resolution, None, self._goal, blocked)
            start = _start_cell(field, blocked, self._floor.world_to_cell(robot_xy) - lo)
            reaches = bool(np.isfinite(pot[start]))
            if reaches or not _may_connect(field, blocked, start, lo, hi, self._floor):
                break
            self._pad *= 2
        if reaches or not self._reached:
            self.field, self._reached = field, reaches
        self.replans += 1


def _start_cell(field: GoalField, blocked: np.ndarray, cell: np.ndarray) -> tuple[int, int]:
    """The cell the waypoint descends from for a robot in ``cell``: that cell, or its nearest free cell where
    ``blocked`` holds it (:meth:`GoalField.waypoint`)."""
    r, c = int(cell[0]), int(cell[1])
    if blocked[r, c]:
        r, c = int(field._nearest[0, r, c]), int(field._nearest[1, r, c])
    return r, c


def _may_connect(field: GoalField, blocked: np.ndarray, start: tuple[int, int], lo, hi, floor) -> bool:
    """Whether a bigger window than ``[lo, hi)`` (cells of the ``floor`` grid) may connect the robot's free cell
    ``start`` to the goal where ``field`` does not: only if both the goal's reachable cells (finite) and the
    robot's free region (the 4-connected cells not ``blocked`` around ``start``) touch a side of the window
    that is not the floor's edge."""
    region, _ = label(~blocked)
    sides = (lo, hi, floor.shape)
    return _open_sides(np.isfinite(field.field), *sides) and _open_sides(region == region[start], *sides)


def _open_sides(cells: np.ndarray, lo: np.ndarray, hi: np.ndarray, shape: tuple[int, int]) -> bool:
    """Whether any of ``cells`` (bool, the window's) lies on a side of the window ``[lo, hi)`` that is not the
    edge of the grid of ``shape``."""
    return bool(
        (lo[0] > 0 and cells[0].any())
        or (hi[0] < shape[0] and cells[-1].any())
        or (lo[1] > 0 and cells[:, 0].any())
        or (hi[1] < shape[1] and cells[:, -1].any())
    )


class Curriculum:
    """Grows the maximum start-goal distance with success (a simple success-gated curriculum).

    The band starts at ``[lo, lo + initial]`` [m]; after every ``window`` finished episodes whose success rate
    is at least ``threshold`` the upper end grows by ``increment`` [m], up to ``hi``."""

    def __init__(
        self,
        lo: float,
        hi: float,
        initial: float = 1.0,
        increment: float = 0.5,
        window: int = 20,
        threshold: float = 0.7,
    ):
        self.lo, self.hi = lo, hi
        self.upper = min(hi, lo + initial)
        self.increment, self.threshold = increment, threshold
        self._results: deque[bool] = deque(maxlen=window)

    def band(self) -> tuple[float, float]:
        """The current ``(lo, upper)`` distance band [m]."""
        return self.lo, self.upper

    def record(self, success: bool) -> None:
        """Count one finished episode; widen the band when the window is full and good enough."""
        self._results.append(bool(success))
        if len(self._results) == self._results.maxlen and np.mean(self._results) >= self.threshold:
            self.upper = min(self.hi, self.upper + self.increment)
            self._results.clear()


@lru_cache(maxsize=4)
def robot_reachability(world: World, robot_radius: float, robot_height: float) -> Reachability:
    """Where a robot of ``robot_radius`` [m] and ``robot_height`` [m] can drive from the world's start: the
    :func:`~uncertnav_env.world.reachability.reachability` raster (0.05 m) that loading a world file checks its goals
    on; what reset options are checked against. Cached per world (the robots of a vector env share it; about
    50 ms for a university floor)."""
    return reachability(world, robot_radius, robot_height=robot_height)


def seen_free_space(world: World, lidar_height: float, robot) -> FreeSpace:
    """The free space of ``world`` without the solids the lidar misses (:meth:`World.seen_by_laser`: a perfect
    laser-built map), for a robot config ``robot`` (radius [m], height [m]); about 20 ms for a university
    floor."""
    return FreeSpace(world.seen_by_laser(robot.height, lidar_height), robot.radius, robot.height)


class FloorPool:
    """``count`` generated office floors (:func:`uncertnav_env.world.generate.generate_office`; floor ``i`` from
    ``default_rng([seed, i])``) with their lidar grids and free space, each built once on first use: a
    procedural env with ``procedural_floors`` draws one per reset instead of generating a floor (about 100 ms)
    every time. Shared (read-only) by every env of a process with the same arguments (:func:`floor_pool`)."""

    def __init__(self, count: int, seed: int, lidar_config, robot_config):
        self.count, self.seed = count, seed
        self._lidar_config, self._robot = lidar_config, robot_config
        self._floors: dict[int, tuple] = {}
        self._seen: dict[int, FreeSpace] = {}

    def seen_free_space(self, i: int) -> FreeSpace:
        """The free space of floor ``i`` as the lidar sees it (:func:`seen_free_space`), built once."""
        if i not in self._seen:
            self._seen[i] = seen_free_space(self.floor(i)[0], self._lidar_config.height, self._robot)
        return self._seen[i]

    def floor(self, i: int) -> tuple:
        """``(world, lidar, free_space)`` of floor ``i`` in ``[0, count)``."""
        if i not in self._floors:
            from uncertnav_env.sensing.lidar import Lidar
            from uncertnav_env.world.generate.office import generate_office

            world = generate_office(np.random.default_rng([self.seed, i]))
            lidar = Lidar(world, self._lidar_config, self._robot.height)
            self._floors[i] = (world, lidar, FreeSpace(world, self._robot.radius, self._robot.height))
        return self._floors[i]


@lru_cache(maxsize=4)
def floor_pool(count: int, seed: int, lidar_config, robot_config) -> FloorPool:
    """The shared :class:`FloorPool` of these arguments (configs are frozen dataclasses)."""
    return FloorPool(count, seed, lidar_config, robot_config)
