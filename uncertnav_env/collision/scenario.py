"""A scenario: the grid, goals, ROS maps, costmaps and scoring rasters the trips are planned and scored on; from
the simulator (:mod:`~uncertnav_env.collision.mapping_run`) or from external ROS map files."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
from scipy import ndimage

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.collision.config import PAPER_METHODS, BenchmarkConfig, MapMethod
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import RosMap, read_ros_map, write_ros_map
from uncertnav_env.planning.costmap import (
    INSCRIBED_INFLATED_OBSTACLE,
    ROS_LETHAL_THRESHOLD,
    ROS_UNKNOWN,
    CostmapParams,
    build_costmap,
)
from uncertnav_env.survey.mapping_run import method_costs
from uncertnav_env.world.fileformat import WorldFileError, load_goals
from uncertnav_env.world.raster import disc_cells
from uncertnav_env.world.reachability import UnreachableGoalsWarning, flood_fill


@dataclass
class Scenario:
    """Everything the trips need: the grid, the goals, the costmap of each method, and the scoring rasters.

    ``maps``: the ROS map of each method key (``"slam"``: the trinary SLAM map; others: the scale-mode
    uncertainty map that is the costmap's second static layer); ``invisible``: cells of obstacles the lidar cannot
    see (metric (a)); ``obstacle``: cells of every obstacle the robot can hit (metric (b), after dilation by the
    robot radius); ``safe_costs``: the costmap of the shortest safe path (every obstacle known) for SPL;
    ``disc``: cells where the robot's disc centred there touches an obstacle (metric (b),
    :func:`~uncertnav_env.world.raster.disc_cells`); ``invisible_labels``: the invisible obstacle of each
    cell (0: none), named in ``obstacle_names`` (the per-obstacle breakdown); ``coverage``: what the mapping
    run observed (:func:`~uncertnav_env.survey.viewpoints.face_coverage`; None on external maps).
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
    disc: np.ndarray
    invisible_labels: np.ndarray
    obstacle_names: dict[int, str]
    mapping_poses: np.ndarray | None = None
    excluded_goals: list[str] = field(default_factory=list)
    """Goals left out because the robot cannot use them (``allow_unreachable``), with the reason."""
    coverage: dict | None = None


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
    shortest safe path: ground truth plus the SLAM map's occupied cells.

    Every goal must lie in known free space of the SLAM map, outside the robot radius of its obstacles, and in
    one free region with the other goals (:func:`goal_problems`); unusable goals are a
    :class:`~uncertnav_env.world.fileformat.WorldFileError` listing them, or excluded with a warning when
    ``config.allow_unreachable``."""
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
    costs = method_costs(maps, config.costmap)
    xy = np.array([g.xy for g in goals], dtype=np.float64).reshape(-1, 2)
    problems = goal_problems(xy, maps["slam"], costs["slam"], Path(slam_map))
    keep = _usable_goals(problems, [g.name for g in goals], Path(goals_file), config.allow_unreachable)
    excluded = [
        f"goals[{k}] {g.name!r}: {p}" for k, (g, p) in enumerate(zip(goals, problems, strict=True)) if p
    ]
    labels, n_labels = ndimage.label(invisible, structure=np.ones((3, 3)))
    centres = ndimage.center_of_mass(invisible, labels, range(1, n_labels + 1))
    scenario = Scenario(
        name=Path(slam_map).stem,
        grid=grid,
        goals=xy[keep],
        goal_names=[g.name for g, k in zip(goals, keep, strict=True) if k],
        maps=maps,
        costs=costs,
        invisible=invisible,
        obstacle=obstacle,
        safe_costs=obstacle_costs(obstacle, grid, config.costmap),
        disc=disc_cells(obstacle, grid, config.costmap.robot_radius),
        invisible_labels=labels.astype(np.int32),
        obstacle_names={
            k + 1: "ground-truth component at ({:.1f}, {:.1f})".format(*grid.cell_center(np.array(c)))
            for k, c in enumerate(centres)
        },
        excluded_goals=excluded,
    )
    return scenario, methods


def goal_problems(xy: np.ndarray, slam: RosMap, slam_costs: np.ndarray, slam_path: Path) -> list[str | None]:
    """Why each goal ``(G, 2)`` [m] cannot be used on the SLAM map (None: usable): outside the map, not in known
    free space (occupied or unknown), within the robot radius of an occupied cell (inscribed: no plan can reach
    it), or in a free region apart from the one that holds most goals (the goals cannot reach each other)."""
    grid = slam.grid
    rc = grid.world_to_cell(xy)
    inside = grid.contains(rc)
    r, c = np.where(inside, rc[:, 0], 0), np.where(inside, rc[:, 1], 0)
    values, passable = slam.ros_values()[r, c], slam_costs < INSCRIBED_INFLATED_OBSTACLE
    hint = " (the map says negate: 1; is its image inverted?)" if slam.negate else ""
    x0, y0, x1, y1 = grid.bounds
    problems: list[str | None] = []
    for k in range(len(xy)):
        if not inside[k]:
            problems.append(f"outside the SLAM map {slam_path} (x {x0:g}..{x1:g}, y {y0:g}..{y1:g} m)")
        elif values[k] == ROS_UNKNOWN:
            problems.append(f"in unknown space of the SLAM map {slam_path}{hint}")
        elif values[k] >= ROS_LETHAL_THRESHOLD:
            problems.append(f"in an occupied cell of the SLAM map {slam_path}{hint}")
        elif not passable[r[k], c[k]]:
            problems.append(f"within the robot radius of an obstacle of the SLAM map {slam_path}")
        else:
            problems.append(None)
    ok = [k for k, p in enumerate(problems) if p is None]
    regions = {}
    for k in ok:  # the free region of each usable goal, by flood fill on the SLAM costmap
        if not any(region[r[k], c[k]] for region in regions.values()):
            regions[k] = flood_fill(passable, (int(r[k]), int(c[k])))
    if len(regions) > 1:
        members = {k: [j for j in ok if region[r[j], c[j]]] for k, region in regions.items()}
        main = max(members, key=lambda k: len(members[k]))
        for k, group in members.items():
            for j in group if k != main else ():
                problems[j] = (
                    "cannot be reached from the other goals on the SLAM map (a separate free region)"
                )
    return problems


def _usable_goals(
    problems: list[str | None], names: list[str], source: Path, allow_unreachable: bool
) -> np.ndarray:
    """Mask of the goals to use: every goal, or an error listing the unusable ones; with ``allow_unreachable``
    they are excluded with a warning instead (at least two goals must remain)."""
    bad = [f"goals[{k}] {names[k]!r}: {p}" for k, p in enumerate(problems) if p is not None]
    keep = np.array([p is None for p in problems], dtype=bool)
    if not bad:
        return keep
    if not allow_unreachable or keep.sum() < 2:
        left = "" if not allow_unreachable else f"; only {int(keep.sum())} usable goal(s) left"
        raise WorldFileError(str(source), "goals", "unusable on the SLAM map: " + "; ".join(bad) + left)
    warnings.warn(
        f"{source}: EXCLUDED {len(bad)} of {len(names)} goals: " + "; ".join(bad),
        UnreachableGoalsWarning,
        stacklevel=3,
    )
    return keep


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
