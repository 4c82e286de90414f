"""Where a disc robot can go in a world: the free configuration space reachable from the start.

One raster serves every user: loading a world checks that the start and every goal are reachable
(:func:`check_reachable`, called by :func:`uncertnav_env.world.loader.load_world`), the benchmark excludes unreachable
goals on request (:func:`without_unreachable_goals`), the procedural generator validates its floors
(:mod:`uncertnav_env.world.generate`), and tasks can be sampled over reachable free space
(:meth:`Reachability.points`, :meth:`Reachability.sample`).

Raster (the world rasteriser :func:`~uncertnav_env.world.raster.rasterize_solids`, ``cells="centres"``):
every collidable solid is grown by the robot radius (its exact Minkowski sum with the disc, a polygon buffer) and
a cell is blocked when its centre lies in a grown solid, so even a 2 cm glass pane blocks a band of
cells. The reached region is the 4-connected component of the start cell; between two adjacent free centres the
robot deviates from free space by at most ``resolution**2 / (8 robot_radius)`` (1.7 mm at 0.05 m and 0.18 m).
A point (the start, a goal) is reachable when it clears every solid by the radius (exactly, on the polygons) and
its cell is reached, or, for a point whose own cell centre is too close to a solid (a goal 0.2 m from a wall lies
up to 0.035 m closer at its cell centre), when a clear straight segment leads to a reached cell within two cells.
A margin of cells around the world lets an unenclosed world leak to the raster border (``enclosed`` False).

This module imports only numpy and shapely (the flood fill joins the raster's row runs with numpy), so the
check adds about 50 ms to :func:`~uncertnav_env.world.loader.load_world` on the built-in floors and no heavy imports.
"""

from __future__ import annotations

import dataclasses
import warnings
from dataclasses import dataclass, field

import numpy as np
import shapely

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.robot import RobotConfig
from uncertnav_env.world.fileformat import WorldFileError
from uncertnav_env.world.model import World, solid_footprints
from uncertnav_env.world.raster import rasterize_solids

_ROBOT = RobotConfig()
_SNAP_CELLS = 2
"""How many cells away a point whose own cell is blocked may join a reached cell by a straight segment."""


@dataclass(frozen=True, eq=False)
class Reachability:
    """Raster reachability of a world for a disc robot (module docstring); rows grow with y, columns with x."""

    origin: tuple[float, float]
    """World ``(x, y)`` [m] of the lower-left corner of cell (0, 0)."""
    resolution: float
    """Cell size [m]."""
    free: np.ndarray
    """``(rows, cols)`` bool: a robot centred on the cell centre touches no collidable solid."""
    reached: np.ndarray
    """``(rows, cols)`` bool: free cells 4-connected to the start cell."""
    goals: np.ndarray
    """``(G,)`` bool: whether each goal is reachable from the start (:meth:`is_reachable`)."""
    start: bool
    """Whether the start itself is a valid, connected robot position (if not, nothing is reached)."""
    enclosed: bool
    """Whether the reached region stays off the raster border (the walls enclose the start)."""
    robot_radius: float
    """Disc radius [m] the raster was made for."""
    _solids: shapely.STRtree = field(repr=False)

    @property
    def grid(self) -> GridSpec:
        """The raster as a :class:`~uncertnav_env.mapping.grid.GridSpec` (same cell convention)."""
        return GridSpec(self.origin, self.resolution, self.free.shape)

    def cell(self, xy: np.ndarray) -> np.ndarray:
        """``(..., 2)`` points [m] -> ``(..., 2)`` int ``(row, col)`` (unclipped), as ``GridSpec.world_to_cell``."""
        xy = np.asarray(xy, dtype=np.float64)
        return np.floor((xy - self.origin) / self.resolution).astype(np.int64)[..., ::-1]

    def centre(self, rc: np.ndarray) -> np.ndarray:
        """``(..., 2)`` cells ``(row, col)`` -> their centres ``(..., 2)`` [m], as ``GridSpec.cell_center``."""
        rc = np.asarray(rc, dtype=np.float64)
        return (rc[..., ::-1] + 0.5) * self.resolution + self.origin

    def clear(self, geometry: shapely.Geometry) -> bool:
        """Whether ``geometry`` (a point or segment [m]) keeps more than the robot radius from every solid."""
        return len(self._solids.query(geometry, predicate="dwithin", distance=self.robot_radius)) == 0

    def is_reachable(self, xy: np.ndarray) -> np.ndarray:
        """Whether the robot can drive from the start to each point of ``xy`` ``(..., 2)`` [m]; bool ``(...)``."""
        pts = np.asarray(xy, dtype=np.float64)
        flat = pts.reshape(-1, 2)
        return np.array([self._point_reachable(p) for p in flat], dtype=bool).reshape(pts.shape[:-1])

    def _point_reachable(self, p: np.ndarray) -> bool:
        return _joined_cell(self, self.reached, p) is not None

    def points(self) -> np.ndarray:
        """Centres ``(K, 2)`` [m] of every reached cell: robot positions reachable from the start."""
        return self.centre(np.argwhere(self.reached))

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` reached cell centres ``(n, 2)`` [m] drawn uniformly (with replacement) with ``rng``."""
        cells = np.flatnonzero(self.reached)
        if len(cells) == 0:
            raise ValueError(
                "Reachability.sample: no reachable free space (the start is not a valid position)"
            )
        pick = rng.choice(cells, size=n)
        return self.centre(np.column_stack(np.unravel_index(pick, self.reached.shape)))


def flood_fill(free: np.ndarray, seed: tuple[int, int]) -> np.ndarray:
    """The 4-connected component of True cells of ``free`` ``(rows, cols)`` that holds cell ``seed``; bool.

    Components of the row runs of ``free`` (two runs in adjacent rows join when they share a column), found by
    hooking and pointer jumping over all joined pairs at once (numpy, no Python loop per cell or run)."""
    rows, cols = free.shape
    edges = np.diff(np.pad(free, ((0, 0), (1, 1))).astype(np.int8), axis=1)
    run_row, run_start = np.nonzero(edges == 1)
    run_end = np.nonzero(edges == -1)[1]  # exclusive; runs come in row-major order, starts and ends aligned
    width = cols + 1  # row-major keys: row * width + column
    below = (run_row + 1) * width
    lo = np.searchsorted(run_row * width + run_end, below + run_start, side="right")
    hi = np.searchsorted(run_row * width + run_start, below + run_end, side="left")
    count = np.maximum(hi - lo, 0)  # runs of the next row that share a column with each run
    a = np.repeat(np.arange(len(run_row)), count)
    b = np.repeat(lo, count) + np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    label = np.arange(len(run_row))
    while True:  # hook each pair's larger root onto the smaller one, then jump to the roots
        low = np.minimum(label[a], label[b])
        hooked = label.copy()
        np.minimum.at(hooked, label[a], low)
        np.minimum.at(hooked, label[b], low)
        while not np.array_equal(jumped := hooked[hooked], hooked):
            hooked = jumped
        if np.array_equal(hooked, label):
            break
        label = hooked
    mask = np.zeros((rows, cols + 1), dtype=np.int32)
    sr, sc = seed
    if not (0 <= sr < rows and 0 <= sc < cols and free[sr, sc]):
        return mask[:, :cols] > 0
    seed_run = np.searchsorted(run_row * width + run_start, sr * width + sc, side="right") - 1
    keep = label == label[seed_run]
    np.add.at(mask, (run_row[keep], run_start[keep]), 1)
    np.add.at(mask, (run_row[keep], run_end[keep]), -1)
    return np.cumsum(mask, axis=1)[:, :cols] > 0


def _joined_cell(reach: Reachability, mask: np.ndarray, p: np.ndarray) -> tuple[int, int] | None:
    """A True cell of ``mask`` that point ``p`` [m] joins, if ``p`` itself clears every solid by the robot radius:
    its own cell, or else the nearest one within ``_SNAP_CELLS`` cells that a clear straight segment leads to;
    None if none."""
    if not reach.clear(shapely.Point(p)):
        return None
    r, c = (int(v) for v in reach.cell(p))
    rows, cols = mask.shape
    if 0 <= r < rows and 0 <= c < cols and mask[r, c]:
        return r, c
    k = _SNAP_CELLS
    r0, c0 = max(0, r - k), max(0, c - k)
    near = np.argwhere(mask[r0 : r + k + 1, c0 : c + k + 1]) + [r0, c0]
    centres = reach.centre(near)
    for i in np.argsort(np.hypot(*(centres - p).T), kind="stable"):
        if reach.clear(shapely.LineString([p, centres[i]])):
            return int(near[i, 0]), int(near[i, 1])
    return None


def reachability(
    world: World,
    robot_radius: float = _ROBOT.radius,
    resolution: float = 0.05,
    robot_height: float = _ROBOT.height,
) -> Reachability:
    """Which places of ``world`` a disc robot of ``robot_radius`` [m] and ``robot_height`` [m] reaches from the
    start, on a raster of ``resolution`` [m] (module docstring). Defaults: :class:`~uncertnav_env.robot.RobotConfig`.
    """
    x0, y0, x1, y1 = world.bounds
    margin = robot_radius + 2 * resolution
    cols = int(np.ceil((x1 - x0 + 2 * margin) / resolution))
    rows = int(np.ceil((y1 - y0 + 2 * margin) / resolution))
    origin = (x0 - margin, y0 - margin)
    grid = GridSpec(origin, resolution, (rows, cols))
    free = ~rasterize_solids(world.collidable_solids(robot_height), grid, grow=robot_radius, cells="centres")
    tree = shapely.STRtree(solid_footprints(world.collidable_solids(robot_height)))
    probe = Reachability(
        origin, resolution, free, free, np.zeros(0, dtype=bool), False, False, robot_radius, tree
    )
    joined = _joined_cell(probe, free, np.asarray(world.start[:2], dtype=np.float64))
    reached = flood_fill(free, joined) if joined is not None else np.zeros_like(free)
    border = np.concatenate([reached[0], reached[-1], reached[:, 0], reached[:, -1]])
    result = dataclasses.replace(probe, reached=reached, start=joined is not None, enclosed=not border.any())
    return dataclasses.replace(result, goals=result.is_reachable(world.goal_points))


class UnreachableError(WorldFileError):
    """The start or goals of a world cannot be reached by the robot; ``places`` lists them."""

    def __init__(self, source: str, places: list[str], robot_radius: float):
        self.places = places
        super().__init__(
            source,
            "start" if places[0].startswith("start") else "goals",
            f"not reachable by a robot disc of radius {robot_radius} m from the start: " + "; ".join(places),
        )


def unreachable_places(world: World, reach: Reachability | None = None) -> list[str]:
    """The start (when it is no valid, connected position) and each goal the robot cannot reach, as
    ``"goals[3] 'kitchen' at [x, y]"`` descriptions; empty when every place is reachable."""
    reach = reach or reachability(world)
    out = [] if reach.start else [f"start at {list(world.start[:2])} (no room for the robot, or enclosed)"]
    for i, (g, ok) in enumerate(zip(world.goals, reach.goals, strict=True)):
        if not ok:
            out.append(f"goals[{i}] {g.name!r} at {list(g.xy)}")
    return out


def check_reachable(
    world: World, robot_radius: float = _ROBOT.radius, robot_height: float = _ROBOT.height
) -> None:
    """Raise :class:`UnreachableError` (a :class:`~uncertnav_env.world.fileformat.WorldFileError`) listing the start and goals
    a robot of ``robot_radius`` [m] and ``robot_height`` [m] cannot reach."""
    places = unreachable_places(world, reachability(world, robot_radius, robot_height=robot_height))
    if places:
        raise UnreachableError(world.source, places, robot_radius)


def without_unreachable_goals(
    world: World, robot_radius: float = _ROBOT.radius, robot_height: float = _ROBOT.height
) -> World:
    """``world`` without the goals the robot cannot reach, with a loud warning naming them (the benchmark's
    ``--allow-unreachable``). An unreachable start, or fewer than two goals left, is still an error."""
    reach = reachability(world, robot_radius, robot_height=robot_height)
    places = unreachable_places(world, reach)
    if not places:
        return world
    if not reach.start:
        raise UnreachableError(world.source, places, robot_radius)
    goals = tuple(g for g, ok in zip(world.goals, reach.goals, strict=True) if ok)
    if len(goals) < 2:
        raise UnreachableError(
            world.source, places + [f"only {len(goals)} reachable goal(s) left"], robot_radius
        )
    warnings.warn(
        f"{world.source}: EXCLUDED {len(places)} of {len(world.goals)} goals the robot (radius {robot_radius} m) "
        f"cannot reach: {'; '.join(places)}",
        UnreachableGoalsWarning,
        stacklevel=2,
    )
    return dataclasses.replace(world, goals=goals)


class UnreachableGoalsWarning(UserWarning):
    """Goals were excluded because the robot cannot reach them."""
