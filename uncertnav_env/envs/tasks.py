"""Random navigation tasks: start poses and goals drawn over the reachable free space of a world, and a
curriculum on the start-goal distance.

Free space is the reached region of :func:`uncertnav_env.reachability.reachability` (every solid the robot can
hit, glass and table tops included, grown by the robot radius plus :data:`CLEARANCE_MARGIN`, 4-connected to the
world's start) on a raster of :data:`SAMPLE_RESOLUTION`, so every sampled start can reach every sampled goal.
"""

from __future__ import annotations

import math
from collections import deque
from functools import lru_cache

import numpy as np

from uncertnav_env.reachability import reachability
from uncertnav_env.world import World

SAMPLE_RESOLUTION = 0.1
"""Cell size [m] of the free-space raster the tasks are drawn from."""
CLEARANCE_MARGIN = 0.1
"""Extra clearance [m] beyond the robot radius around sampled starts and goals."""


class FreeSpace:
    """The reachable free cells of ``world`` for a disc of ``robot_radius`` [m] and ``robot_height`` [m]."""

    def __init__(self, world: World, robot_radius: float, robot_height: float):
        reach = reachability(world, robot_radius + CLEARANCE_MARGIN, SAMPLE_RESOLUTION, robot_height)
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


class FloorPool:
    """``count`` generated office floors (:func:`uncertnav_env.worldgen.generate_office`; floor ``i`` from
    ``default_rng([seed, i])``) with their lidar grids and free space, each built once on first use: a
    procedural env with ``procedural_floors`` draws one per reset instead of generating a floor (about 100 ms)
    every time. Shared (read-only) by every env of a process with the same arguments (:func:`floor_pool`)."""

    def __init__(self, count: int, seed: int, lidar_config, robot_config):
        self.count, self.seed = count, seed
        self._lidar_config, self._robot = lidar_config, robot_config
        self._floors: dict[int, tuple] = {}

    def floor(self, i: int) -> tuple:
        """``(world, lidar, free_space)`` of floor ``i`` in ``[0, count)``."""
        if i not in self._floors:
            from uncertnav_env.lidar import Lidar
            from uncertnav_env.worldgen import generate_office

            world = generate_office(np.random.default_rng([self.seed, i]))
            lidar = Lidar(world, self._lidar_config, self._robot.height)
            self._floors[i] = (world, lidar, FreeSpace(world, self._robot.radius, self._robot.height))
        return self._floors[i]


@lru_cache(maxsize=4)
def floor_pool(count: int, seed: int, lidar_config, robot_config) -> FloorPool:
    """The shared :class:`FloorPool` of these arguments (configs are frozen dataclasses)."""
    return FloorPool(count, seed, lidar_config, robot_config)
