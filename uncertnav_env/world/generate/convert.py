"""Floors converted the way a real building's maps are (:func:`converted`): a world rendered to two ROS maps on an
axis grid, a SLAM-like map of what a 2D lidar sees (with a laser SLAM's ragged edges and speckle, everything outside
the building unknown) and a map of the obstacles it misses (:func:`laser_maps`), then converted back with
:func:`~uncertnav_env.world.from_map.from_ros_map`, strictly: walls and glass of map cells, every invisible cell
glass (table tops too), glass without mullions where the world had bare panes. Lengths in metres."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import yaml

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import RosMap, write_ros_map
from uncertnav_env.robot import RobotConfig
from uncertnav_env.world.from_map import SYNTHETIC_EDGE_NOISE, SYNTHETIC_SPECKLE, from_ros_map
from uncertnav_env.world.generate.config import SCAN_PLANE
from uncertnav_env.world.model import World
from uncertnav_env.world.raster import rasterize_solids

MAP_RESOLUTION = 0.05
"""Cell size [m] of the rendered maps (the benchmark's map resolution)."""
MAP_MARGIN = 2.0
"""Unknown band [m] around the floor in the rendered maps."""
NOISE_CLEAR = 0.5
"""No ragged edge or speckle within this distance [m] of a goal."""


def laser_maps(
    world: World, rng: np.random.Generator, resolution: float = MAP_RESOLUTION
) -> tuple[RosMap, RosMap]:
    """``(slam, invisible)`` ROS maps of ``world`` on the axis grid around it: ``slam`` marks the cells the
    solids a 2D lidar sees touch (opaque, in the scan plane :data:`SCAN_PLANE`), with a laser SLAM's ragged edges
    and speckle (:data:`~uncertnav_env.world.from_map.SYNTHETIC_EDGE_NOISE`, ``SYNTHETIC_SPECKLE``; none within
    :data:`NOISE_CLEAR` of a goal or the start), everything outside the building unknown; ``invisible`` marks the
    other cells of the solids the robot can hit (glass, table tops, rails)."""
    from scipy import ndimage

    robot = RobotConfig()
    hidden = world.invisible_solids(robot.height, SCAN_PLANE)
    hidden_ids = {id(s) for s in hidden}
    seen = [s for s in world.solids if id(s) not in hidden_ids and s.collidable(robot.height)]
    grid = GridSpec.around(world.bounds, resolution, margin=MAP_MARGIN)
    occupied = rasterize_solids(seen, grid)
    centres = grid.cell_center(np.argwhere(np.ones(grid.shape, dtype=bool))).reshape(*grid.shape, 2)
    places = np.vstack([world.goal_points, np.asarray(world.start[:2])[None]])
    clear = np.zeros(grid.shape, dtype=bool)
    for xy in places:
        clear |= np.hypot(*(centres - xy).transpose(2, 0, 1)) < NOISE_CLEAR
    beside = ndimage.binary_dilation(occupied) & ~occupied
    edge = occupied & ~ndimage.binary_erosion(occupied)
    add, remove = SYNTHETIC_EDGE_NOISE
    noisy = (occupied | (beside & (rng.random(grid.shape) < add))) & ~(
        edge & (rng.random(grid.shape) < remove)
    )
    noisy |= rng.random(grid.shape) < SYNTHETIC_SPECKLE
    occupied = np.where(clear, occupied, noisy)
    outside, _ = ndimage.label(~occupied)
    border = np.unique(np.concatenate([outside[0], outside[-1], outside[:, 0], outside[:, -1]]))
    unknown = np.isin(outside, border[border > 0])
    invisible = rasterize_solids(hidden, grid) & ~occupied & ~unknown
    slam = np.where(unknown, -1, np.where(occupied, 100, 0)).astype(np.int8)
    return RosMap.from_ros_values(slam, grid), RosMap.from_ros_values(
        np.where(invisible, 100, 0).astype(np.int8), grid
    )


def converted(source: World, rng: np.random.Generator, folder: str | os.PathLike[str]) -> World:
    """``source`` converted (module docstring), named ``converted_<name>``; its maps and goals file
    (``<name>_slam.yaml``, ``<name>_invisible.yaml``, ``<name>_goals.yaml``) are written into ``folder``."""
    slam, invisible = laser_maps(source, rng)
    folder = Path(folder)
    paths = {part: folder / f"{source.name}_{part}.yaml" for part in ("slam", "invisible", "goals")}
    write_ros_map(paths["slam"], slam)
    write_ros_map(paths["invisible"], invisible)
    goals = [{"name": g.name, "xy": list(g.xy)} for g in source.goals]
    atomic_write_text(
        paths["goals"], yaml.safe_dump({"format": "uncertnav-goals", "version": 1, "goals": goals})
    )
    return from_ros_map(
        paths["slam"], paths["invisible"], goals=paths["goals"], name=f"converted_{source.name}"
    )
