"""The mapping run through a world and the maps of every method built from it, with their costmaps."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.laser_map import LaserOccupancyMap, perturb_poses
from uncertnav_env.mapping.rosmap import FREE_THRESH, OCCUPIED_THRESH, RosMap
from uncertnav_env.mapping.uncertainty_map import UncertaintyMap
from uncertnav_env.physics import Physics
from uncertnav_env.planning.costmap import CostmapParams, build_costmap
from uncertnav_env.planning.expert import ground_truth_planner
from uncertnav_env.planning.follower import FollowerConfig, PathFollower
from uncertnav_env.robot import RobotConfig
from uncertnav_env.sensing.lidar import Lidar, LidarConfig
from uncertnav_env.survey.methods import ALL_METHODS, MapMethod
from uncertnav_env.survey.viewpoints import (
    Faces,
    SightLine,
    Viewpoint,
    ViewpointConfig,
    candidate_viewpoints,
    face_peak,
    hits_per_scan,
    nearest_first,
    path_distances,
    peak_vote,
    plan_viewpoints,
    solid_faces,
    visibility,
)
from uncertnav_env.world.model import World
from uncertnav_env.world.reachability import reachability


@dataclass(frozen=True)
class SurveyConfig:
    """What the mapping run and its maps depend on, with the paper's defaults (docs/design.md section 5.1). The
    collision benchmark's ``BenchmarkConfig`` has these fields (and takes its defaults from here), so either
    configures every function of this module. Unchecked here: ``BenchmarkConfig`` checks the benchmark's.

    Attributes:
        resolution: map cell size [m]. alpha: Algorithm 1's correlation factor.
        scan_period: time between recorded scans [s] (the physics step). tour_speed: top speed [m/s].
        pose_noise_xy / pose_noise_yaw: std of odometry-like noise on the mapping poses [m] / [rad].
        slam_thresholds / uncertainty_thresholds: (occupied, free) of the trinary SLAM map (ROS map_saver) and
            of the scale-mode uncertainty maps.
        costmap: robot radius (the mapping run's robot too), inflation radius, cost scaling.
        weights_dir: folder of the networks' weights files (None: the shipped weights).
        mc_dropout_passes: stochastic passes per scan of the MC Dropout map (None: the weights file's).
        methods: the maps to build. viewpoints: the viewpoint planner after the goal tour.
    """

    resolution: float = 0.05
    alpha: float = 0.01
    scan_period: float = 0.1
    tour_speed: float = 0.4
    pose_noise_xy: float = 0.0
    pose_noise_yaw: float = 0.0
    slam_thresholds: tuple[float, float] = (OCCUPIED_THRESH, FREE_THRESH)
    uncertainty_thresholds: tuple[float, float] = (0.75, 0.02)
    costmap: CostmapParams = field(default_factory=CostmapParams)
    weights_dir: str | None = None
    mc_dropout_passes: int | None = None
    methods: tuple[MapMethod, ...] = ALL_METHODS
    viewpoints: ViewpointConfig = field(default_factory=ViewpointConfig)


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

    def __init__(self, world: World, robot: RobotConfig, grid: GridSpec, lidar: Lidar, config: SurveyConfig):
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
    """Face points, candidate viewpoints and their visibility, computed once per world (:mod:`.viewpoints`)."""

    def __init__(self, world: World, lidar: Lidar, robot: RobotConfig, grid: GridSpec, config: SurveyConfig):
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
        self._oracle = UncertaintyMap(grid, alpha=config.alpha, model="laplace")
        self._seen = 0  # poses integrated into _oracle (the first ones of every call's poses)

    def next_viewpoints(self, poses: np.ndarray) -> list[Viewpoint]:
        """Viewpoints for the face points whose cells do not pass the occupied threshold in the oracle map of
        the scans at ``poses`` so far: each needs ``hit_margin`` times the peak-vote beams its log-odds lacks.
        ``poses`` begins with those of the previous call: only the new ones are scanned and added to the map
        (the same sums in the same order as :func:`oracle_log_odds` of them all)."""
        new = poses[self._seen :]
        _, y = self.lidar.scan(new)
        lidar, occupied = self.lidar, self.config.uncertainty_thresholds[0]
        self._oracle.integrate(new, lidar.beam_angles, y, self.grid.resolution, lidar.config.max_range)
        self._seen = len(poses)
        peak = face_peak(self.faces, self._oracle.log_odds, self.grid)
        lacking = math.log(occupied / (1 - occupied)) - peak
        need = np.clip(lacking, 0.0, None) / peak_vote(self.config.alpha) * self.cfg.hit_margin
        if self.cfg.faces == "invisible":
            need = np.where(self.faces.invisible, need, 0.0)
        return plan_viewpoints(self.faces, self.candidates, self.pairs, self.per_scan, need, self.cfg)


def oracle_log_odds(
    poses: np.ndarray, lidar: Lidar, y: np.ndarray, grid: GridSpec, config: SurveyConfig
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
    config: SurveyConfig,
    rng: np.random.Generator,
) -> MappingRun:
    """The goal tour (every goal, nearest first, a full turn at each), then ``config.viewpoints.rounds`` rounds
    of planned viewpoints for the faces not yet lethal in the oracle map (:mod:`.viewpoints`); records the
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
    config: SurveyConfig,
    rng: np.random.Generator,
    progress: Callable[[str], None] = lambda _: None,
) -> dict[str, RosMap]:
    """The ROS map of every method: the trinary SLAM map and the scale-mode uncertainty maps, encoded as the
    8-bit map_server images the paper's costmap read."""
    poses = mapping_poses(run, config, rng)
    progress("SLAM map")
    maps = {"slam": slam_map(poses, run.slam_angles, run.slam_x, lidar.config.max_range, grid, config)}
    for method in config.methods:
        if method.estimator is not None:
            progress(f"{method.key} map")
            maps[method.key] = method_map(method, poses, lidar.beam_angles, run.x, run.y, lidar.config.max_range,
                                          grid, config)  # fmt: skip
    return maps


def mapping_poses(run: MappingRun, config: SurveyConfig, rng: np.random.Generator) -> np.ndarray:
    """The poses ``(M, 3)`` the maps are built at: the run's, with ``config``'s pose noise drawn from ``rng``
    (the run's own poses when there is none)."""
    if config.pose_noise_xy > 0 or config.pose_noise_yaw > 0:
        return perturb_poses(run.poses, rng, config.pose_noise_xy, config.pose_noise_yaw)
    return run.poses


def slam_map(
    poses: np.ndarray,
    angles: np.ndarray,
    x: np.ndarray,
    max_range: float,
    grid: GridSpec,
    config: SurveyConfig,
) -> RosMap:
    """The trinary SLAM map of the full-resolution scans ``x`` ``(M, B)`` [m] at beam ``angles`` [rad] from
    ``poses`` (:attr:`MappingRun.slam_x`)."""
    slam = LaserOccupancyMap(grid)
    slam.integrate(poses, angles, x, max_range)
    return slam_encoding(slam, config)


def slam_encoding(slam: LaserOccupancyMap, config: SurveyConfig) -> RosMap:
    """The trinary SLAM map of a laser occupancy grid, as map_saver writes it (``config.slam_thresholds``)."""
    occupied, free = config.slam_thresholds
    return RosMap.from_ros_values(slam.trinary(occupied, free), slam.grid, occupied, free)


def method_map(
    method: MapMethod,
    poses: np.ndarray,
    angles: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    max_range: float,
    grid: GridSpec,
    config: SurveyConfig,
) -> RosMap:
    """The scale-mode uncertainty map of ``method`` (one with an estimator) from the scans ``x`` ``(M, N)`` [m]
    at beam ``angles`` [rad] from ``poses`` (``y``: the true distances, the oracle's input)."""
    from uncertnav_env.models import MCDropoutEstimator, load_estimator  # torch only when maps are built

    if method.estimator == "oracle":
        y_hat, u_hat = y, None
    else:
        # torch, not onnxruntime: the benchmark's maps stay bit-identical to the committed results (onnxruntime
        # agrees to 2e-5 m, enough to move two pixels of a map by one grey level)
        estimator = load_estimator(method.estimator, weights_dir=config.weights_dir, backend="torch")
        if config.mc_dropout_passes is not None and isinstance(estimator, MCDropoutEstimator):
            estimator.passes = config.mc_dropout_passes
        if estimator.max_range != max_range or estimator.n_beams != len(angles):
            raise ValueError(
                f"estimator {method.estimator!r} was trained for {estimator.n_beams} beams and "
                f"{estimator.max_range} m, the lidar has {len(angles)} beams and {max_range} m"
            )
        y_hat, u_hat = estimator.predict(x)
    scale = u_hat * method.scale_factor if u_hat is not None else method.fixed_scale
    umap = UncertaintyMap(grid, alpha=config.alpha, model=method.spline)
    umap.integrate(poses, angles, y_hat, scale, max_range)
    return uncertainty_encoding(umap, config)


def uncertainty_encoding(umap: UncertaintyMap, config: SurveyConfig) -> RosMap:
    """The scale-mode map image of an uncertainty map (``config.uncertainty_thresholds``): every cell known,
    one never reached reads P(occupied) = 0.5."""
    occupied, free = config.uncertainty_thresholds
    return RosMap.from_occupancy(umap.occupancy(), umap.grid, "scale", occupied, free)


def layered_costs(slam: RosMap, layer: RosMap | None, params: CostmapParams) -> np.ndarray:
    """One method's global costmap: the SLAM static layer, plus its uncertainty map ``layer`` (None for the
    SLAM map alone) as a non-trinary second static layer (combined by maximum), inflated (docs/design.md
    section 5.3)."""
    extra = [] if layer is None else [layer.ros_values()]
    return build_costmap(slam.ros_values(), extra, slam.grid, params)


def method_costs(maps: dict[str, RosMap], params: CostmapParams) -> dict[str, np.ndarray]:
    """The global costmap of every method of ``maps`` (:func:`layered_costs` on ``maps["slam"]``)."""
    slam = maps["slam"]
    return {key: layered_costs(slam, None if key == "slam" else m, params) for key, m in maps.items()}


@dataclass
class Survey:
    """A world's mapping run and its maps, with the robot, lidar and grid they were made with."""

    robot: RobotConfig
    lidar: Lidar
    grid: GridSpec
    run: MappingRun
    maps: dict[str, RosMap]


def survey_world(
    world: World, config: SurveyConfig, seed: int, progress: Callable[[str], None] = lambda _: None
) -> Survey:
    """The mapping run of ``world`` for ``seed`` and the maps of ``config.methods`` built from it: the collision
    benchmark's first two stages (a robot of the costmap's radius, the default lidar, a grid with 1 m of
    margin around the world's bounds)."""
    robot, lidar, grid = survey_setup(world, config)
    rng = np.random.default_rng(seed)
    progress("mapping run")
    run = record_mapping_run(world, lidar, robot, grid, config, rng)
    maps = build_method_maps(run, lidar, grid, config, rng, progress)
    return Survey(robot, lidar, grid, run, maps)


def survey_setup(world: World, config: SurveyConfig) -> tuple[RobotConfig, Lidar, GridSpec]:
    """The robot (of the costmap's radius), the default lidar and the grid (1 m of margin around the world's
    bounds) of the survey of ``world``."""
    robot = RobotConfig(radius=config.costmap.robot_radius)
    lidar = Lidar(world, LidarConfig(), robot_height=robot.height)
    return robot, lidar, GridSpec.around(world.bounds, config.resolution, margin=1.0)
