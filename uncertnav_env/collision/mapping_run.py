"""Simulator mode: what the benchmark adds to the survey of a world (:mod:`uncertnav_env.survey`: the mapping
run and the maps of every method): the scoring rasters of the world and the coverage of the mapping run."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from uncertnav_env.collision.config import BenchmarkConfig
from uncertnav_env.collision.scenario import Scenario, obstacle_costs
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import RosMap
from uncertnav_env.planning.costmap import LETHAL_OBSTACLE
from uncertnav_env.robot import RobotConfig
from uncertnav_env.sensing.lidar import Lidar
from uncertnav_env.survey.mapping_run import MappingRun, method_costs, oracle_log_odds, survey_world
from uncertnav_env.survey.mapping_run import record_mapping_run as record_mapping_run  # named here too
from uncertnav_env.survey.viewpoints import Faces, face_coverage, near_normal_hits, required_hits
from uncertnav_env.world.model import World
from uncertnav_env.world.raster import disc_cells, label_solids, rasterize_solids


def obstacle_labels(world: World, solids: list, grid: GridSpec) -> tuple[np.ndarray, dict[int, str]]:
    """The invisible obstacle of each cell (label = world-file obstacle index + 1; 0: none) and the label names,
    e.g. ``"obstacles[73] shelf (wood board) at (42.0, 23.4)"``."""
    labels = label_solids(solids, grid, [s.obstacle + 1 for s in solids])
    specs = world.spec.get("obstacles", []) if isinstance(world.spec, dict) else []
    names = {}
    for k in sorted({s.obstacle for s in solids}):
        mine = [s for s in solids if s.obstacle == k]
        kind = specs[k].get("kind", "?") if k < len(specs) and isinstance(specs[k], dict) else "?"
        parts = "/".join(sorted({f"{s.material} {s.part}" for s in mine}))
        x, y = np.vstack([s.polygon for s in mine]).mean(axis=0)
        names[k + 1] = f"obstacles[{k}] {kind} ({parts}) at ({x:.1f}, {y:.1f})"
    return labels, names


@dataclass
class ScoringRasters:
    """What the plans on a world are scored on, from the world alone: ``obstacle``, the cells of every obstacle
    the robot can hit; ``invisible_labels``, the invisible obstacle of each cell (0: none), named in
    ``obstacle_names``; ``disc``, the cells where the robot's disc touches an obstacle; ``safe_costs``, the
    costmap of the fully known map (the shortest safe path)."""

    obstacle: np.ndarray
    invisible_labels: np.ndarray
    obstacle_names: dict[int, str]
    disc: np.ndarray
    safe_costs: np.ndarray


def scoring_rasters(
    world: World, grid: GridSpec, robot: RobotConfig, lidar_height: float, config: BenchmarkConfig
) -> ScoringRasters:
    """The :class:`ScoringRasters` of ``world`` on ``grid`` for ``robot`` (the invisible solids: those the lidar
    at ``lidar_height`` [m] cannot see)."""
    obstacle = rasterize_solids(world.collidable_solids(robot.height), grid)
    labels, names = obstacle_labels(world, world.invisible_solids(robot.height, lidar_height), grid)
    return ScoringRasters(obstacle, labels, names, disc_cells(obstacle, grid, robot.radius),
                          obstacle_costs(obstacle, grid, config.costmap))  # fmt: skip


def coverage_evidence(
    faces: Faces, poses: np.ndarray, y: np.ndarray, lidar: Lidar, grid: GridSpec, config: BenchmarkConfig
) -> tuple[np.ndarray, np.ndarray]:
    """What the coverage of a mapping run (its ``faces``, ``poses`` and true distances ``y``) needs besides the
    costmaps: the near-normal hits per face point and the oracle map's log-odds
    (:func:`~uncertnav_env.survey.viewpoints.face_coverage`)."""
    hits = near_normal_hits(faces, poses, lidar.beam_angles, y.astype(np.float64), lidar.config.max_range,
                            grid.resolution, config.viewpoints)  # fmt: skip
    return hits, oracle_log_odds(poses, lidar, y, grid, config)


def mapping_coverage(
    run: MappingRun,
    evidence: tuple[np.ndarray, np.ndarray],
    grid: GridSpec,
    config: BenchmarkConfig,
    costs: dict[str, np.ndarray],
) -> dict:
    """:func:`~uncertnav_env.survey.viewpoints.face_coverage` of ``run`` (its :func:`coverage_evidence` and the
    costmaps ``costs`` of the maps), with the scan and viewpoint counts."""
    occupied = config.uncertainty_thresholds[0]
    hits, oracle = evidence
    lethal = {key: c == LETHAL_OBSTACLE for key, c in costs.items()}
    coverage = face_coverage(run.faces, run.viewable, hits, oracle, lethal, grid,
                             required_hits(config.alpha, occupied), occupied)  # fmt: skip
    return {
        "mapping_scans": len(run.poses),
        "viewpoints": len(run.viewpoints),
        "viewpoint_scans": int(sum(v.scans for v in run.viewpoints)),
        "mapping_run_collisions": run.collisions,
        **coverage,
    }


def build_scenario(
    world: World,
    grid: GridSpec,
    maps: dict[str, RosMap],
    costs: dict[str, np.ndarray],
    rasters: ScoringRasters,
    poses: np.ndarray | None,
    coverage: dict | None,
) -> Scenario:
    """The :class:`~uncertnav_env.collision.scenario.Scenario` of ``world`` from its maps and their costmaps, its
    scoring rasters, the mapping ``poses`` and the run's ``coverage``."""
    return Scenario(
        name=world.name,
        grid=grid,
        goals=world.goal_points,
        goal_names=[g.name for g in world.goals],
        maps=maps,
        costs=costs,
        invisible=rasters.invisible_labels > 0,
        obstacle=rasters.obstacle,
        safe_costs=rasters.safe_costs,
        disc=rasters.disc,
        invisible_labels=rasters.invisible_labels,
        obstacle_names=rasters.obstacle_names,
        mapping_poses=poses,
        coverage=coverage,
    )


def simulator_scenario(
    world: World, config: BenchmarkConfig, seed: int, progress: Callable[[str], None] = lambda _: None
) -> Scenario:
    """Mapping run + maps + costmaps + scoring rasters for one seed on ``world``, in this process (the benchmark
    itself runs these as tasks: :mod:`uncertnav_env.collision.stages`)."""
    survey = survey_world(world, config, seed, progress)
    progress("costmaps")
    rasters = scoring_rasters(world, survey.grid, survey.robot, survey.lidar.config.height, config)
    costs = method_costs(survey.maps, config.costmap)
    run = survey.run
    evidence = coverage_evidence(run.faces, run.poses, run.y, survey.lidar, survey.grid, config)
    coverage = mapping_coverage(survey.run, evidence, survey.grid, config, costs)
    return build_scenario(world, survey.grid, survey.maps, costs, rasters, survey.run.poses, coverage)
