"""Simulator mode: the mapping run through the world and the maps of every method built from it."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from uncertnav_env.collision.config import BenchmarkConfig
from uncertnav_env.collision.scenario import Scenario, method_costs, obstacle_costs
from uncertnav_env.collision.viewpoints import (
    Faces,
    SightLine,
    Viewpoint,
    candidate_viewpoints,
    face_coverage,
    face_peak,
    hits_per_scan,
    near_normal_hits,
    nearest_first,
    path_distances,
    peak_vote,
    plan_viewpoints,
    required_hits,
    solid_faces,
    visibility,
)
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.laser_map import LaserOccupancyMap, perturb_poses
from uncertnav_env.mapping.rosmap import RosMap
from uncertnav_env.mapping.uncertainty_map import UncertaintyMap
from uncertnav_env.physics import Physics
from uncertnav_env.planning.costmap import LETHAL_OBSTACLE
from uncertnav_env.planning.expert import ground_truth_planner
from uncertnav_env.planning.follower import FollowerConfig, PathFollower
from uncertnav_env.robot import RobotConfig
from uncertnav_env.sensing.lidar import Lidar, LidarConfig
from uncertnav_env.world.model import World
from uncertnav_env.world.raster import disc_cells, label_solids, rasterize_solids
from uncertnav_env.world.reachability import reachability


@dataclass
class MappingRun:
    """Recorded mapping run: poses ``(M, 3)`` [m, m, rad]; laser x and true distance y ``(M, N)`` [m] in the
    networks' N bins; and the full-resolution laser ``slam_x`` ``(M, native_beams)`` [m] at ``slam_angles``
    [rad] that the SLAM map is built from, as gmapping uses the raw scan. ``faces``: the exposed face points
    the viewpoints were planned for, ``viewable`` ``(F,)`` which of them some candidate viewpoint sees,
    ``viewpoints`` those visited after the goal tour."""

    poses: np.ndarray
    x: np.ndarray
    y: np.ndarray
    slam_x: np.ndarray
    slam_angles: np.ndarray
    collisions: int
    faces: Faces
    viewable: np.ndarray
    viewpoints: list[Viewpoint]


def tour_order(world: World) -> list[int]:
    """Goals in greedy nearest-neighbour order from the start: the route of the mapping run."""
    return nearest_first(world.goal_points, np.asarray(world.start[:2]))


_MARGINS = (0.15, 0.03)
"""Safety margins [m] beyond the robot radius of the mapping run's routes: the wide one wherever it leads, the
narrow one into places only a passage barely wider than the robot leads to."""
_GOAL_TURN_RATE = 1.0
"""Turn rate [rad/s] of the full turn at every goal of the goal tour."""
_IN_VIEW = math.radians(120.0)
"""A viewpoint's face points must lie within this angle of the heading (the lidar sees +-135 deg) before its
sweep starts; otherwise the robot first turns to face their mean direction."""


class _Drive:
    """The mapping run's robot: drives planned paths on the true map in Pymunk and turns on the spot, keeping
    every pose (one per ``scan_period``)."""

    def __init__(
        self, world: World, robot: RobotConfig, grid: GridSpec, lidar: Lidar, config: BenchmarkConfig
    ):
        self.physics = Physics(world, robot, dt=config.scan_period)
        self.planners = [
            ground_truth_planner(world, robot.radius, robot.height, grid, margin=m) for m in _MARGINS
        ]
        self.follower = FollowerConfig(max_linear_speed=config.tour_speed, lookahead=0.5, goal_tolerance=0.25)
        self.travel = replace(
            self.follower, max_linear_speed=max(config.tour_speed, config.viewpoints.travel_speed)
        )
        self.robot, self.config = robot, config
        self.sweep_rate = lidar.config.fov / lidar.config.n_beams / 2 / config.scan_period
        """Turn rate [rad/s] of a viewpoint's sweep: half a beam bin per scan."""
        self.poses, self.collisions = [self.physics.pose], 0

    def _step(self, v: float, w: float) -> None:
        self.collisions += self.physics.step(v, w) is not None
        self.poses.append(self.physics.pose)

    def go(self, xy: np.ndarray, follower_cfg: FollowerConfig | None = None) -> bool:
        """Drive to ``xy`` [m] (at the tour speed, or as ``follower_cfg`` says); False when the true map has no
        path there."""
        start, goal = self.physics.pose[:2], np.asarray(xy, dtype=np.float64)
        path = next(
            (p for p in (planner.plan(start, goal) for planner in self.planners) if p is not None), None
        )
        if path is None:
            return False
        follower_cfg = follower_cfg or self.follower
        follower = PathFollower(path, follower_cfg)
        budget = int(3 * follower.length / (follower_cfg.max_linear_speed * self.config.scan_period)) + 50
        for _ in range(budget):
            if follower.done(self.physics.pose):
                break
            self._step(*follower.command(self.physics.pose))
        return True

    def turn(self, angle: float, rate: float) -> None:
        """Turn on the spot by ``angle`` [rad] (counter-clockwise when positive) at ``rate`` [rad/s]."""
        w = math.copysign(min(rate, self.robot.max_angular_speed), angle)
        for _ in range(math.ceil(abs(angle) / (abs(w) * self.config.scan_period) - 1e-9)):
            self._step(0.0, w)

    def scan_at(self, view: Viewpoint) -> None:
        """Drive to a viewpoint (at the travel speed), face its points if they are out of view, and sweep through
        its scans."""
        if not self.go(np.array(view.xy), self.travel):
            return
        off = (view.heading - self.physics.pose[2] + math.pi) % (2 * math.pi) - math.pi
        if abs(off) > math.pi - _IN_VIEW:
            self.turn(off, self.robot.max_angular_speed)
        for _ in range(view.scans):
            self._step(0.0, self.sweep_rate)


class _ViewpointPlanner:
    """Face points, candidate viewpoints and their visibility, computed once per world (:mod:`viewpoints`)."""

    def __init__(
        self, world: World, lidar: Lidar, robot: RobotConfig, grid: GridSpec, config: BenchmarkConfig
    ):
        cfg = self.cfg = config.viewpoints
        reach = self.reach = reachability(world, robot.radius, config.resolution, robot.height)
        self.faces = solid_faces(world, reach, robot.height, lidar.config.height, cfg.sample_spacing)
        self.candidates = candidate_viewpoints(reach, cfg)
        self.pairs = visibility(self.faces, self.candidates, SightLine(world, lidar), cfg)
        self.per_scan = hits_per_scan(self.pairs[2], self.pairs[3], lidar.config.n_beams, lidar.config.fov,
                                      config.resolution)  # fmt: skip
        self.viewable = np.zeros(len(self.faces), dtype=bool)
        self.viewable[self.pairs[1]] = True
        self.lidar, self.grid, self.config = lidar, grid, config

    def next_viewpoints(self, poses: np.ndarray) -> list[Viewpoint]:
        """Viewpoints for the face points whose cells do not pass the occupied threshold in the oracle map of
        the scans at ``poses`` so far: each needs ``hit_margin`` times the peak-vote beams its log-odds lacks."""
        _, y = self.lidar.scan(poses)
        occupied = self.config.uncertainty_thresholds[0]
        lacking = math.log(occupied / (1 - occupied)) - face_peak(
            self.faces, oracle_log_odds(poses, self.lidar, y, self.grid, self.config), self.grid
        )
        need = np.clip(lacking, 0.0, None) / peak_vote(self.config.alpha) * self.cfg.hit_margin
        if self.cfg.faces == "invisible":
            need = np.where(self.faces.invisible, need, 0.0)
        return plan_viewpoints(self.faces, self.candidates, self.pairs, self.per_scan, need, self.cfg)


def oracle_log_odds(
    poses: np.ndarray, lidar: Lidar, y: np.ndarray, grid: GridSpec, config: BenchmarkConfig
) -> np.ndarray:
    """Algorithm 1's log-odds on the true distance ``y`` ``(M, N)`` [m] with a one-cell u-hat (the oracle map)."""
    umap = UncertaintyMap(grid, alpha=config.alpha, model="laplace")
    umap.integrate(poses, lidar.beam_angles, y, grid.resolution, lidar.config.max_range)
    return umap.log_odds


def record_mapping_run(
    world: World,
    lidar: Lidar,
    robot: RobotConfig,
    grid: GridSpec,
    config: BenchmarkConfig,
    rng: np.random.Generator,
) -> MappingRun:
    """The goal tour (every goal, nearest first, a full turn at each), then ``config.viewpoints.rounds`` rounds
    of planned viewpoints for the faces not yet lethal in the oracle map (:mod:`viewpoints`); records the
    scans of every pose."""
    drive = _Drive(world, robot, grid, lidar, config)
    goals = world.goal_points
    for j in tour_order(world):
        if drive.go(goals[j]):
            drive.turn(2 * math.pi, _GOAL_TURN_RATE)
    views = _ViewpointPlanner(world, lidar, robot, grid, config)
    visited: list[Viewpoint] = []
    for _ in range(config.viewpoints.rounds):
        todo = views.next_viewpoints(np.array(drive.poses))
        if not todo:
            break
        here = drive.physics.pose[:2]
        points = np.array([v.xy for v in todo])
        for k in nearest_first(
            points, here, path_distances(views.reach, here, points, config.viewpoints.lattice)
        ):
            drive.scan_at(todo[k])
        visited += todo
    pose_arr = np.array(drive.poses)
    x, y = lidar.scan(pose_arr, rng)
    full = replace(lidar.config, n_beams=lidar.config.native_beams)
    slam_lidar = Lidar(world, full, robot_height=lidar.robot_height)
    slam_x, _ = slam_lidar.scan(pose_arr, rng)
    return MappingRun(pose_arr, x, y, slam_x, slam_lidar.beam_angles, drive.collisions, views.faces,
                      views.viewable, visited)  # fmt: skip


def build_method_maps(
    run: MappingRun,
    lidar: Lidar,
    grid: GridSpec,
    config: BenchmarkConfig,
    rng: np.random.Generator,
    progress: Callable[[str], None] = lambda _: None,
) -> dict[str, RosMap]:
    """The ROS map of every method: the trinary SLAM map and the scale-mode uncertainty maps, encoded as the
    8-bit map_server images the paper's costmap read."""
    from uncertnav_env.models import MCDropoutEstimator, load_estimator  # torch only when maps are built

    poses = run.poses
    if config.pose_noise_xy > 0 or config.pose_noise_yaw > 0:
        poses = perturb_poses(poses, rng, config.pose_noise_xy, config.pose_noise_yaw)
    angles, max_range = lidar.beam_angles, lidar.config.max_range
    progress("SLAM map")
    slam = LaserOccupancyMap(grid)
    slam.integrate(poses, run.slam_angles, run.slam_x, max_range)
    occupied, free = config.slam_thresholds
    maps = {"slam": RosMap.from_ros_values(slam.trinary(occupied, free), grid, occupied, free)}
    occupied, free = config.uncertainty_thresholds
    for method in config.methods:
        if method.estimator is None:
            continue
        progress(f"{method.key} map")
        if method.estimator == "oracle":
            y_hat, u_hat = run.y, None
        else:
            estimator = load_estimator(method.estimator, weights_dir=config.weights_dir)
            if config.mc_dropout_passes is not None and isinstance(estimator, MCDropoutEstimator):
                estimator.passes = config.mc_dropout_passes
            if estimator.max_range != max_range or estimator.n_beams != len(angles):
                raise ValueError(
                    f"estimator {method.estimator!r} was trained for {estimator.n_beams} beams and "
                    f"{estimator.max_range} m, the lidar has {len(angles)} beams and {max_range} m"
                )
            y_hat, u_hat = estimator.predict(run.x)
        scale = u_hat * method.scale_factor if u_hat is not None else method.fixed_scale
        umap = UncertaintyMap(grid, alpha=config.alpha, model=method.spline)
        umap.integrate(poses, angles, y_hat, scale, max_range)
        maps[method.key] = RosMap.from_occupancy(umap.occupancy(), grid, "scale", occupied, free)
    return maps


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


def mapping_coverage(
    run: MappingRun, lidar: Lidar, grid: GridSpec, config: BenchmarkConfig, costs: dict[str, np.ndarray]
) -> dict:
    """:func:`~uncertnav_env.collision.viewpoints.face_coverage` of ``run``, with the scan and viewpoint counts."""
    occupied = config.uncertainty_thresholds[0]
    hits = near_normal_hits(run.faces, run.poses, lidar.beam_angles, run.y.astype(np.float64),
                            lidar.config.max_range, grid.resolution, config.viewpoints)  # fmt: skip
    lethal = {key: c == LETHAL_OBSTACLE for key, c in costs.items()}
    coverage = face_coverage(run.faces, run.viewable, hits, oracle_log_odds(run.poses, lidar, run.y, grid, config),
                             lethal, grid, required_hits(config.alpha, occupied), occupied)  # fmt: skip
    return {
        "mapping_scans": len(run.poses),
        "viewpoints": len(run.viewpoints),
        "viewpoint_scans": int(sum(v.scans for v in run.viewpoints)),
        "mapping_run_collisions": run.collisions,
        **coverage,
    }


def simulator_scenario(
    world: World, config: BenchmarkConfig, seed: int, progress: Callable[[str], None]
) -> Scenario:
    """Mapping run + maps + costmaps + scoring rasters for one seed on ``world`` (loaded once per benchmark)."""
    robot = RobotConfig(radius=config.costmap.robot_radius)
    lidar = Lidar(world, LidarConfig(), robot_height=robot.height)
    grid = GridSpec.around(world.bounds, config.resolution, margin=1.0)
    rng = np.random.default_rng(seed)
    progress("mapping run")
    run = record_mapping_run(world, lidar, robot, grid, config, rng)
    maps = build_method_maps(run, lidar, grid, config, rng, progress)
    progress("costmaps")
    obstacle = rasterize_solids(world.collidable_solids(robot.height), grid)
    invisible_solids = world.invisible_solids(robot.height, lidar.config.height)
    labels, names = obstacle_labels(world, invisible_solids, grid)
    costs = method_costs(maps, config.costmap)
    return Scenario(
        name=world.name,
        grid=grid,
        goals=world.goal_points,
        goal_names=[g.name for g in world.goals],
        maps=maps,
        costs=costs,
        invisible=labels > 0,
        obstacle=obstacle,
        safe_costs=obstacle_costs(obstacle, grid, config.costmap),
        disc=disc_cells(obstacle, grid, robot.radius),
        invisible_labels=labels,
        obstacle_names=names,
        mapping_poses=run.poses,
        coverage=mapping_coverage(run, lidar, grid, config, costs),
    )
