"""Simulator mode: the mapping run through the world and the maps of every method built from it."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from uncertnav_env.collision.config import BenchmarkConfig
from uncertnav_env.collision.scenario import Scenario, method_costs, obstacle_costs
from uncertnav_env.lidar import Lidar, LidarConfig
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.ground_truth import rasterize_solids
from uncertnav_env.mapping.laser_map import LaserOccupancyMap, perturb_poses
from uncertnav_env.mapping.rosmap import RosMap
from uncertnav_env.mapping.uncertainty_map import UncertaintyMap
from uncertnav_env.physics import Physics, RobotConfig
from uncertnav_env.planning.expert import ground_truth_planner
from uncertnav_env.planning.follower import FollowerConfig, PathFollower
from uncertnav_env.world import World


@dataclass
class MappingRun:
    """Recorded mapping run: poses ``(M, 3)`` [m, m, rad]; laser x and true distance y ``(M, N)`` [m] in the
    networks' N bins; and the full-resolution laser ``slam_x`` ``(M, native_beams)`` [m] at ``slam_angles``
    [rad] that the SLAM map is built from, as gmapping uses the raw scan."""

    poses: np.ndarray
    x: np.ndarray
    y: np.ndarray
    slam_x: np.ndarray
    slam_angles: np.ndarray
    collisions: int


def tour_order(world: World) -> list[int]:
    """Goals in greedy nearest-neighbour order from the start: the route of the mapping run."""
    pts = world.goal_points
    left = list(range(len(pts)))
    here = np.asarray(world.start[:2])
    order = []
    while left:
        j = min(left, key=lambda i: float(np.hypot(*(pts[i] - here))))
        order.append(j)
        left.remove(j)
        here = pts[j]
    return order


def record_mapping_run(
    world: World,
    lidar: Lidar,
    robot: RobotConfig,
    grid: GridSpec,
    config: BenchmarkConfig,
    rng: np.random.Generator,
) -> MappingRun:
    """Drive through every goal in Pymunk, planning on the true map with a wide safety margin, and record scans."""
    physics = Physics(world, robot, dt=config.scan_period)
    planner = ground_truth_planner(world, robot.radius, robot.height, grid)
    follower_cfg = FollowerConfig(max_linear_speed=config.tour_speed, lookahead=0.5, goal_tolerance=0.25)
    poses, collisions = [physics.pose], 0

    def record(v: float, w: float) -> None:
        nonlocal collisions
        collisions += physics.step(v, w) is not None
        poses.append(physics.pose)

    goals = world.goal_points
    for j in tour_order(world):
        path = planner.plan(physics.pose[:2], goals[j])
        if path is None:
            continue
        follower = PathFollower(path, follower_cfg)
        budget = int(3 * follower.length / (config.tour_speed * config.scan_period)) + 50
        for _ in range(budget):
            if follower.done(physics.pose):
                break
            record(*follower.command(physics.pose))
        turn_rate = min(1.0, robot.max_angular_speed)
        for _ in range(math.ceil(2 * math.pi / (turn_rate * config.scan_period))):
            record(0.0, turn_rate)
    pose_arr = np.array(poses)
    x, y = lidar.scan(pose_arr, rng)
    full = replace(lidar.config, n_beams=lidar.config.native_beams)
    slam_lidar = Lidar(world, full, robot_height=lidar.robot_height)
    slam_x, _ = slam_lidar.scan(pose_arr, rng)
    return MappingRun(pose_arr, x, y, slam_x, slam_lidar.beam_angles, collisions)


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
    from uncertnav_env.models import load_estimator  # torch is imported only when maps are built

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
    invisible = rasterize_solids(world.invisible_solids(robot.height, lidar.config.height), grid)
    return Scenario(
        name=world.name,
        grid=grid,
        goals=world.goal_points,
        goal_names=[g.name for g in world.goals],
        maps=maps,
        costs=method_costs(maps, config.costmap),
        invisible=invisible,
        obstacle=obstacle,
        safe_costs=obstacle_costs(obstacle, grid, config.costmap),
        mapping_poses=run.poses,
    )
