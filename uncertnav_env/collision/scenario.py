"""A scenario: the grid, goals, ROS maps, costmaps and scoring rasters the trips are planned and scored on; from
the simulator (:mod:`~uncertnav_env.collision.mapping_run`) or from external ROS map files."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.collision.config import PAPER_METHODS, BenchmarkConfig, MapMethod
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import RosMap, read_ros_map, write_ros_map
from uncertnav_env.planning.costmap import CostmapParams, build_costmap
from uncertnav_env.world import load_goals


@dataclass
class Scenario:
    """Everything the trips need: the grid, the goals, the costmap of each method, and the scoring rasters.

    ``maps``: the ROS map of each method key (``"slam"``: the trinary SLAM map; others: the scale-mode
    uncertainty map that is the costmap's second static layer); ``invisible``: cells of obstacles the lidar cannot
    see (metric (a)); ``obstacle``: cells of every obstacle the robot can hit (metric (b), after dilation by the
    robot radius); ``safe_costs``: the costmap of the shortest safe path (every obstacle known) for SPL.
    """

    name: str
    grid: GridSpec
    goals: np.ndarray
    goal_names: list[str]
    maps: dict[str, RosMap]
    costs: dict[str, np.ndarray]
    invisible: np.ndarray
    obstacle: np.ndarray
    safe_costs: np.ndarray
    mapping_poses: np.ndarray | None = None


def method_costs(maps: dict[str, RosMap], params: CostmapParams) -> dict[str, np.ndarray]:
    """The global costmap of every method: the SLAM static layer, plus the method's uncertainty map as a
    non-trinary second static layer (combined by maximum), inflated (SPEC.md section 5)."""
    slam = maps["slam"]
    slam_values = slam.ros_values()
    return {
        key: build_costmap(slam_values, [] if key == "slam" else [m.ros_values()], slam.grid, params)
        for key, m in maps.items()
    }


def obstacle_costs(mask: np.ndarray, grid: GridSpec, params: CostmapParams) -> np.ndarray:
    """Costmap of a fully known map whose obstacles are ``mask`` (free elsewhere)."""
    return build_costmap(np.where(mask, 100, 0).astype(np.int8), [], grid, params)


def external_scenario(
    slam_map: Path,
    uncertainty_maps: dict[str, Path],
    ground_truth: Path,
    goals_file: Path,
    config: BenchmarkConfig,
) -> tuple[Scenario, list[MapMethod]]:
    """Scenario from ROS map_server files: a SLAM map, any number of uncertainty maps (same grid), a ground-truth
    map whose occupied cells are the invisible obstacles, and a goals file. Obstacles for the disc score and the
    shortest safe path: ground truth plus the SLAM map's occupied cells."""
    if "slam" in uncertainty_maps:
        raise ValueError("'slam' names the SLAM map; give the uncertainty maps other names")
    maps = {"slam": read_ros_map(slam_map)} | {name: read_ros_map(p) for name, p in uncertainty_maps.items()}
    grid = maps["slam"].grid
    gt = read_ros_map(ground_truth)
    for path, m in [(ground_truth, gt), *((uncertainty_maps[n], maps[n]) for n in uncertainty_maps)]:
        if m.grid != grid:
            raise ValueError(f"{path}: grid {m.grid} differs from the SLAM map's {grid} ({slam_map})")
    goals = load_goals(goals_file)
    invisible = gt.ros_values() == 100
    obstacle = invisible | (maps["slam"].ros_values() == 100)
    methods = [PAPER_METHODS[0]] + [
        MapMethod(name, name, "external map", "external") for name in uncertainty_maps
    ]
    scenario = Scenario(
        name=Path(slam_map).stem,
        grid=grid,
        goals=np.array([g.xy for g in goals]),
        goal_names=[g.name for g in goals],
        maps=maps,
        costs=method_costs(maps, config.costmap),
        invisible=invisible,
        obstacle=obstacle,
        safe_costs=obstacle_costs(obstacle, grid, config.costmap),
    )
    return scenario, methods


def write_scenario_maps(folder: Path, scenario: Scenario) -> dict[str, Path]:
    """Write every map of ``scenario`` as ROS map_server files, the ground truth of the invisible obstacles as a
    trinary map, and the goals file: exactly the inputs of the external-maps mode (``--slam-map`` ...)."""
    paths = {}
    for key, m in scenario.maps.items():
        paths[key] = folder / f"{key}.yaml"
        write_ros_map(paths[key], m)
    gt_values = np.where(scenario.invisible, 100, 0).astype(np.int8)
    paths["ground_truth"] = folder / "ground_truth.yaml"
    write_ros_map(paths["ground_truth"], RosMap.from_ros_values(gt_values, scenario.grid))
    goals = {
        "format": "uncertnav-goals",
        "version": 1,
        "goals": [
            {"name": n, "xy": xy} for n, xy in zip(scenario.goal_names, scenario.goals.tolist(), strict=True)
        ],
    }
    paths["goals"] = folder / "goals.yaml"
    atomic_write_text(paths["goals"], yaml.safe_dump(goals, sort_keys=False, default_flow_style=None))
    return paths
