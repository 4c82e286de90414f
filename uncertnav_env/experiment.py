"""The paper's navigation experiment (section IV-D, Table II) as one program: the collision benchmark.

Pipeline (SPEC.md section 5):

1. **Mapping run** (simulator mode): a "teleoperator" who sees every obstacle drives the robot in Pymunk through
   all goals (planned on the ground-truth map, followed by pure pursuit, a full turn at every goal) while the lidar
   records poses and scans.
2. **Maps** from that run: the SLAM baseline (laser-only occupancy grid, trinary like a ROS SLAM map) and the
   uncertainty maps of Algorithm 1 for MC Dropout, Ours-Gaussian and Ours-Laplace, plus two maps beyond the
   paper: hallucinated distances without uncertainty, and the oracle map built from the true distance y.
   Uncertainty maps pass through the ROS map_server image encoding (scale mode, occupied 0.75, free 0.02).
3. **Planning**: costmap = SLAM static layer + uncertainty layer (non-trinary, by maximum) + inflation; navfn-like
   planner; 400 goal-to-goal trips among the world's goals (seeded; never the same goal twice in a row; each trip
   starts at the previous goal).
4. **Scoring**, three ways: (a) the paper's metric: a planned waypoint (a point, no radius) inside a cell of an
   obstacle the lidar cannot see; (b) the robot's disc swept along the plan touching any obstacle; (c) the trip
   driven in Pymunk colliding. Also success, SPL-style path efficiency against the shortest safe path, and
   planning time. Wilson 95% confidence intervals on every proportion.

The same evaluation runs on externally supplied ROS maps (:func:`run_external_benchmark`): no simulator, so only
(a), (b), success and SPL.
"""

from __future__ import annotations

import csv
import io
import json
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml
from scipy import ndimage
from tqdm import tqdm

from uncertnav_env.atomic import atomic_write_bytes, atomic_write_text
from uncertnav_env.lidar import Lidar, LidarConfig
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.ground_truth import rasterize_solids
from uncertnav_env.mapping.laser_map import LaserOccupancyMap, perturb_poses
from uncertnav_env.mapping.rosmap import RosMap, read_ros_map, write_ros_map
from uncertnav_env.mapping.uncertainty_map import UncertaintyMap
from uncertnav_env.physics import Physics, RobotConfig
from uncertnav_env.planning.costmap import CostmapParams, build_costmap
from uncertnav_env.planning.expert import ground_truth_planner
from uncertnav_env.planning.follower import FollowerConfig, PathFollower
from uncertnav_env.planning.navfn import NavfnPlanner
from uncertnav_env.world import World, load_goals, load_world


@dataclass(frozen=True)
class MapMethod:
    """One row of Table II: how the uncertainty layer of the costmap is made.

    ``estimator``: None (SLAM map alone), a :func:`uncertnav_env.models.load_estimator` name, or ``"oracle"``
    (the true distance y). ``spline``: the measurement model Q used in Algorithm 1. ``fixed_scale``: u-hat [m]
    used when the estimator gives none (hallucinated-only and oracle maps).
    """

    key: str
    map_label: str
    model_label: str
    estimator: str | None
    spline: str = "laplace"
    fixed_scale: float | None = None


PAPER_METHODS: tuple[MapMethod, ...] = (
    MapMethod("slam", "SLAM only", "no uncertainty", None),
    MapMethod("mc_dropout", "MC Dropout", "Gaussian", "mc_dropout", spline="gaussian"),
    MapMethod("gaussian", "Ours", "Gaussian", "gaussian", spline="gaussian"),
    MapMethod("laplace", "Ours", "Laplace", "laplace", spline="laplace"),
)
EXTRA_METHODS: tuple[MapMethod, ...] = (
    MapMethod(
        "hallucinated", "Hallucinated", "no uncertainty", "hallucination", spline="laplace", fixed_scale=0.05
    ),
    MapMethod("oracle", "Oracle", "true distance", "oracle", spline="laplace", fixed_scale=0.05),
)
PAPER_TABLE_II = {"slam": (23, 5.75), "mc_dropout": (76, 19.0), "gaussian": (71, 17.75), "laplace": (0, 0.0)}
"""The paper's Table II: collisions of 400 trips and percentage, per map."""


@dataclass(frozen=True)
class BenchmarkConfig:
    """Settings of the collision benchmark (defaults: the paper's setup, SPEC.md section 5).

    Attributes:
        world: built-in world name or world-file path.
        trips: goal-to-goal trips per map [count] (paper: 400).
        seeds: one full run (mapping run, maps, trips) per seed.
        resolution: map cell size [m] (paper: 0.05).
        alpha: Algorithm 1's correlation factor (paper: 0.01).
        scan_period: time between recorded scans in the mapping run [s].
        tour_speed: top speed of the mapping run [m/s].
        pose_noise_xy / pose_noise_yaw: std of odometry-like pose noise on the mapping poses [m] / [rad]
            (0: known poses, like the paper's amcl-registered poses).
        slam_thresholds: (occupied, free) thresholds of the trinary SLAM map (ROS map_saver: 0.65 / 0.196).
        uncertainty_thresholds: (occupied, free) of the scale-mode uncertainty maps (paper: 0.75 / 0.02).
        costmap: robot radius, inflation radius, cost scaling (paper: 0.18 / 0.4 / 5.0).
        weights_dir: folder of the networks' weights files (None: the shipped weights).
        drive: also drive every distinct plan in Pymunk (score (c)).
        drive_speed: top speed of the pure-pursuit follower when driving the plans [m/s].
        extra_methods: include the maps beyond the paper (hallucinated-only, oracle).
    """

    world: str = "university_floor"
    trips: int = 400
    seeds: tuple[int, ...] = (0,)
    resolution: float = 0.05
    alpha: float = 0.01
    scan_period: float = 0.1
    tour_speed: float = 0.4
    pose_noise_xy: float = 0.0
    pose_noise_yaw: float = 0.0
    slam_thresholds: tuple[float, float] = (0.65, 0.196)
    uncertainty_thresholds: tuple[float, float] = (0.75, 0.02)
    costmap: CostmapParams = field(default_factory=CostmapParams)
    weights_dir: str | None = None
    drive: bool = True
    drive_speed: float = 1.0
    extra_methods: bool = True

    def __post_init__(self) -> None:
        if self.trips < 1:
            raise ValueError(f"BenchmarkConfig.trips must be >= 1, got {self.trips}")
        if not self.seeds:
            raise ValueError("BenchmarkConfig.seeds must name at least one seed")
        for name in ("resolution", "alpha", "scan_period", "tour_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"BenchmarkConfig.{name} must be > 0, got {getattr(self, name)!r}")

    @property
    def methods(self) -> tuple[MapMethod, ...]:
        return PAPER_METHODS + (EXTRA_METHODS if self.extra_methods else ())


# ---------------------------------------------------------------------------------------------------------
# Statistics


def wilson_interval(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score 95% interval of a proportion k/n, as fractions."""
    if n == 0:
        return (0.0, 1.0)
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def trip_sequence(n_goals: int, trips: int, rng: np.random.Generator) -> np.ndarray:
    """Goal indices ``(trips + 1,)``: trip i goes from ``seq[i]`` to ``seq[i + 1]``; no goal twice in a row."""
    if n_goals < 2:
        raise ValueError(f"the benchmark needs at least 2 goals, the world has {n_goals}")
    seq = np.empty(trips + 1, dtype=np.int64)
    seq[0] = rng.integers(n_goals)
    for i in range(1, trips + 1):
        step = rng.integers(1, n_goals)  # uniform over the other goals
        seq[i] = (seq[i - 1] + step) % n_goals
    return seq


# ---------------------------------------------------------------------------------------------------------
# Scenario: the maps a trip is planned and scored on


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


# ---------------------------------------------------------------------------------------------------------
# Simulator mode: mapping run and maps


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
        scale = u_hat if u_hat is not None else method.fixed_scale
        umap = UncertaintyMap(grid, alpha=config.alpha, model=method.spline)
        umap.integrate(poses, angles, y_hat, scale, max_range)
        maps[method.key] = RosMap.from_occupancy(umap.occupancy(), grid, "scale", occupied, free)
    return maps


def simulator_scenario(config: BenchmarkConfig, seed: int, progress: Callable[[str], None]) -> Scenario:
    """Mapping run + maps + costmaps + scoring rasters for one seed on ``config.world``."""
    world = load_world(config.world)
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


# ---------------------------------------------------------------------------------------------------------
# Trips and scoring


@dataclass
class TripResult:
    """Scores of one planned trip on one map."""

    start: int
    goal: int
    planned: bool
    invisible_hit: bool
    disc_hit: bool
    driven_hit: bool | None
    reached: bool | None
    length: float
    safe_length: float

    @property
    def success(self) -> bool:
        """A plan exists and none of its waypoints lies in an invisible obstacle (the paper's metric)."""
        return self.planned and not self.invisible_hit


def path_length(path: np.ndarray) -> float:
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T))) if len(path) > 1 else 0.0


def path_hits(path: np.ndarray, mask: np.ndarray, grid: GridSpec) -> bool:
    """Whether any waypoint of ``path`` (K, 2) [m] lies in a True cell of ``mask``."""
    rc = grid.world_to_cell(path)
    inside = grid.contains(rc)
    return bool(np.any(mask[rc[inside, 0], rc[inside, 1]]))


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """Waypoints at most ``step`` [m] apart along ``path`` (so point scoring cannot skip a thin obstacle)."""
    if len(path) < 2:
        return path
    seg = np.diff(path, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / step).astype(np.int64))
    which = np.repeat(np.arange(len(seg)), n)
    frac = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n) + 1) / n[which]
    return np.vstack([path[:1], path[which] + seg[which] * frac[:, None]])


def drive_trip(physics: Physics, path: np.ndarray, follower_cfg: FollowerConfig) -> tuple[bool, bool]:
    """Drive ``path`` in Pymunk with pure pursuit; returns (collided, reached)."""
    d = path[1] - path[0] if len(path) > 1 else np.array([1.0, 0.0])
    physics.reset((path[0, 0], path[0, 1], math.atan2(d[1], d[0])))
    follower = PathFollower(path, follower_cfg)
    budget = int(3 * follower.length / (follower_cfg.max_linear_speed * physics.dt)) + 50
    for _ in range(budget):
        pose = physics.pose
        if follower.done(pose):
            return False, True
        if physics.step(*follower.command(pose)) is not None:
            return True, False
    return False, follower.done(physics.pose)


class Referee:
    """Scores plans on one scenario: the three collision checks and the shortest safe path (cached per pair).

    Built once per scenario and shared by every method, so the disc raster and the safe-path fields are computed
    once."""

    def __init__(self, scenario: Scenario, config: BenchmarkConfig, physics: Physics | None):
        self.scenario, self.physics = scenario, physics
        grid = scenario.grid
        clearance = ndimage.distance_transform_edt(~scenario.obstacle) * grid.resolution
        self.disc = clearance <= config.costmap.robot_radius
        """Cells where the robot's disc centred there would touch an obstacle (metric (b))."""
        self.follower = FollowerConfig(
            max_linear_speed=config.drive_speed, lookahead=0.4, goal_tolerance=0.15
        )
        self._safe = NavfnPlanner(scenario.safe_costs, grid)
        self._safe_lengths: dict[tuple[int, int], float] = {}

    def safe_length(self, a: int, b: int) -> float:
        """Length [m] of the shortest safe path from goal ``a`` to goal ``b`` (NaN if there is none)."""
        if (a, b) not in self._safe_lengths:
            goals = self.scenario.goals
            safe = self._safe.plan(goals[a], goals[b])
            self._safe_lengths[a, b] = path_length(safe) if safe is not None else math.nan
        return self._safe_lengths[a, b]

    def score(self, a: int, b: int, path: np.ndarray | None) -> TripResult:
        """Score the plan ``path`` (or its absence) of the trip from goal ``a`` to goal ``b``."""
        if path is None:
            return TripResult(a, b, False, False, False, None, None, math.nan, self.safe_length(a, b))
        grid = self.scenario.grid
        dense = densify(path, grid.resolution / 2)
        driven = drive_trip(self.physics, path, self.follower) if self.physics is not None else (None, None)
        return TripResult(
            a,
            b,
            planned=True,
            invisible_hit=path_hits(dense, self.scenario.invisible, grid),
            disc_hit=path_hits(dense, self.disc, grid),
            driven_hit=driven[0],
            reached=driven[1],
            length=path_length(path),
            safe_length=self.safe_length(a, b),
        )


def run_trips(
    referee: Referee,
    method: MapMethod,
    sequence: np.ndarray,
    bar: tqdm | None = None,
) -> tuple[list[TripResult], dict[tuple[int, int], np.ndarray], float]:
    """Plan and score every trip of ``sequence`` on ``method``'s costmap. Every trip is planned (and timed: the
    cached potential field of its goal makes repeated goals cheap, as in the paper's 400 trips among 15 goals);
    distinct (start, goal) pairs are scored once, since planning is deterministic. Returns the results, the plans
    and the planning time [s]."""
    scenario = referee.scenario
    planner = NavfnPlanner(scenario.costs[method.key], scenario.grid)
    cache: dict[tuple[int, int], TripResult] = {}
    plans: dict[tuple[int, int], np.ndarray] = {}
    plan_time = 0.0
    results = []
    for a, b in zip(sequence[:-1].tolist(), sequence[1:].tolist(), strict=True):
        t0 = time.perf_counter()
        path = planner.plan(scenario.goals[a], scenario.goals[b])
        plan_time += time.perf_counter() - t0
        if (a, b) not in cache:
            cache[a, b] = referee.score(a, b, path)
            if path is not None:
                plans[a, b] = path
        results.append(cache[a, b])
        if bar is not None:
            bar.update(1)
    return results, plans, plan_time


def summarize(method: MapMethod, results: Sequence[TripResult], plan_time: float) -> dict:
    """One table row: counts, percentages and Wilson 95% intervals of the three collision scores, etc."""
    n = len(results)
    row: dict = {"key": method.key, "map": method.map_label, "model": method.model_label, "trips": n}

    def prop(name: str, k: int, denom: int) -> None:
        lo, hi = wilson_interval(k, denom)
        row[name] = k
        row[f"{name}_pct"] = 100.0 * k / denom if denom else math.nan
        row[f"{name}_ci95"] = [100.0 * lo, 100.0 * hi]

    prop("collisions", sum(r.invisible_hit for r in results), n)
    prop("disc_collisions", sum(r.disc_hit for r in results), n)
    driven = [r for r in results if r.driven_hit is not None]
    if driven:
        prop("driven_collisions", sum(r.driven_hit for r in driven), len(driven))
        row["driven_reached_pct"] = 100.0 * sum(bool(r.reached) for r in driven) / len(driven)
    prop("no_plan", sum(not r.planned for r in results), n)
    row["success_pct"] = 100.0 * sum(r.success for r in results) / n
    spl = [
        (r.safe_length / max(r.length, r.safe_length)) if r.success and math.isfinite(r.safe_length) else 0.0
        for r in results
    ]
    row["spl"] = float(np.mean(spl))
    row["plan_ms_per_trip"] = 1000.0 * plan_time / n
    if method.key in PAPER_TABLE_II:
        row["paper_collisions"], row["paper_pct"] = PAPER_TABLE_II[method.key]
    return row


def pool_seeds(
    methods: Sequence[MapMethod], per_seed: Sequence[dict[str, list[TripResult]]], rows: list[dict]
) -> list[dict]:
    """Rows over the trips of every seed together (``seed: "all"``), for runs with several seeds."""
    pooled = []
    for m in methods:
        results = [r for trips in per_seed for r in trips[m.key]]
        plan_s = sum(r["plan_ms_per_trip"] * r["trips"] for r in rows if r["key"] == m.key) / 1000.0
        pooled.append({"seed": "all", **summarize(m, results, plan_s), "n_seeds": len(per_seed)})
    return pooled


def evaluate(
    scenario: Scenario,
    methods: Sequence[MapMethod],
    config: BenchmarkConfig,
    seed: int,
    physics: Physics | None,
) -> tuple[list[dict], dict[str, dict[tuple[int, int], np.ndarray]], dict[str, list[TripResult]]]:
    """Run the trips of ``seed`` on every method; returns table rows, plans and per-trip results per method."""
    sequence = trip_sequence(len(scenario.goals), config.trips, np.random.default_rng([seed, 400]))
    rows, plans, trips = [], {}, {}
    referee = Referee(scenario, config, physics)
    with tqdm(
        total=config.trips * len(methods), desc=f"trips (seed {seed})", unit="trip", leave=False
    ) as bar:
        for method in methods:
            results, method_plans, plan_time = run_trips(referee, method, sequence, bar)
            rows.append({"seed": seed, **summarize(method, results, plan_time)})
            plans[method.key], trips[method.key] = method_plans, results
    return rows, plans, trips


# ---------------------------------------------------------------------------------------------------------
# Output: table, CSV/JSON, figures


TABLE_COLUMNS = (
    ("Map", "map"),
    ("Model", "model"),
    ("n. of collision", "collisions"),
    ("Percentage", "collisions_pct"),
)


def format_table(rows: Sequence[dict]) -> str:
    """Markdown table in the paper's layout (Map, Model, n. of collision, Percentage) plus the extra columns."""
    head = (
        "| Map | Model | n. of collision | Percentage | 95% CI | disc collisions | driven collisions "
        "| success | SPL | plan ms/trip | paper |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    )
    lines = []
    for r in rows:
        ci = r["collisions_ci95"]
        driven = (
            f"{r['driven_collisions']} ({r['driven_collisions_pct']:.2f}%)"
            if "driven_collisions" in r
            else "n/a"
        )
        paper = f"{r['paper_collisions']} ({r['paper_pct']:.2f}%)" if "paper_collisions" in r else "-"
        seed = ""
        if r.get("n_seeds", 1) > 1:
            seed = " (all seeds)" if r["seed"] == "all" else f" (seed {r['seed']})"
        lines.append(
            f"| {r['map']}{seed} | {r['model']} | {r['collisions']} | {r['collisions_pct']:.2f}% | "
            f"{ci[0]:.1f}-{ci[1]:.1f}% | {r['disc_collisions']} ({r['disc_collisions_pct']:.2f}%) | {driven} | "
            f"{r['success_pct']:.1f}% | {r['spl']:.3f} | {r['plan_ms_per_trip']:.2f} | {paper} |"
        )
    return head + "\n".join(lines) + "\n"


def rows_to_csv(rows: Sequence[dict]) -> str:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: (json.dumps(v) if isinstance(v, list) else v) for k, v in r.items()})
    return buf.getvalue()


def write_outputs(
    out_dir: Path,
    rows: list[dict],
    meta: dict,
    scenario: Scenario,
    methods: Sequence[MapMethod],
    plans: dict[str, dict[tuple[int, int], np.ndarray]],
    trips: dict[str, list[TripResult]],
    write_maps: bool = True,
) -> dict[str, Path]:
    """Write results.json, results.csv, table.md, the two figures and (``write_maps``) the maps as ROS files;
    returns their paths."""
    from uncertnav_env import figures  # matplotlib only when writing figures

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "json": out_dir / "results.json",
        "csv": out_dir / "results.csv",
        "table": out_dir / "table.md",
        "fig_maps": out_dir / "fig6_maps.png",
        "fig_paths": out_dir / "fig7_paths.png",
    }
    atomic_write_text(paths["json"], json.dumps({"meta": meta, "rows": rows}, indent=2) + "\n")
    atomic_write_text(paths["csv"], rows_to_csv(rows))
    atomic_write_text(paths["table"], format_table(rows))
    atomic_write_bytes(paths["fig_maps"], figures.maps_figure(scenario, methods))
    atomic_write_bytes(paths["fig_paths"], figures.paths_figure(scenario, methods, plans, trips))
    if write_maps:
        paths |= {f"map_{k}": p for k, p in write_scenario_maps(out_dir / "maps", scenario).items()}
    return paths


class StageTimer:
    """Seconds spent per named stage (the ``progress`` callback of the pipeline), shown on a progress bar."""

    def __init__(self, bar: tqdm):
        self.bar, self.seconds = bar, {}
        self._stage, self._since = None, time.perf_counter()

    def __call__(self, stage: str | None) -> None:
        now = time.perf_counter()
        if self._stage is not None:
            self.seconds[self._stage] = self.seconds.get(self._stage, 0.0) + now - self._since
        self._stage, self._since = stage, now
        if stage is not None:
            self.bar.set_postfix_str(stage)


def run_benchmark(config: BenchmarkConfig, out_dir: Path) -> tuple[list[dict], dict[str, Path]]:
    """The whole simulator-mode benchmark; returns the table rows and the written files."""
    t_start = time.perf_counter()
    rows: list[dict] = []
    stage_bar = tqdm(total=len(config.seeds), desc="seeds", unit="seed", leave=False)
    timer = StageTimer(stage_bar)
    per_seed = []
    world = load_world(config.world)
    physics = (
        Physics(world, RobotConfig(radius=config.costmap.robot_radius), dt=0.1) if config.drive else None
    )
    for seed in config.seeds:
        scenario = simulator_scenario(config, seed, timer)
        timer("trips")
        seed_rows, plans, trips = evaluate(scenario, config.methods, config, seed, physics)
        rows += [{**r, "n_seeds": len(config.seeds)} for r in seed_rows]
        per_seed.append(trips)
        stage_bar.update(1)
    if len(config.seeds) > 1:
        rows += pool_seeds(config.methods, per_seed, rows)
    timer(None)
    stage_bar.close()
    meta = {
        "mode": "simulator",
        "config": _jsonable(asdict(config)),
        "world": scenario.name,
        "grid": {
            "origin": scenario.grid.origin,
            "resolution": scenario.grid.resolution,
            "shape": scenario.grid.shape,
        },
        "goals": dict(zip(scenario.goal_names, scenario.goals.tolist(), strict=True)),
        "mapping_scans": int(len(scenario.mapping_poses)) if scenario.mapping_poses is not None else 0,
        "stage_seconds": timer.seconds,
        "wall_time_s": time.perf_counter() - t_start,
    }
    paths = write_outputs(out_dir, rows, meta, scenario, config.methods, plans, trips)
    return rows, paths


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


# ---------------------------------------------------------------------------------------------------------
# External maps (no simulator)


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


def run_external_benchmark(
    config: BenchmarkConfig,
    slam_map: Path,
    uncertainty_maps: dict[str, Path],
    ground_truth: Path,
    goals_file: Path,
    out_dir: Path,
) -> tuple[list[dict], dict[str, Path]]:
    """The benchmark on externally supplied maps; scores (a), (b), success and SPL (no driving)."""
    t_start = time.perf_counter()
    scenario, methods = external_scenario(slam_map, uncertainty_maps, ground_truth, goals_file, config)
    rows: list[dict] = []
    per_seed = []
    for seed in config.seeds:
        seed_rows, plans, trips = evaluate(scenario, methods, config, seed, physics=None)
        rows += [{**r, "n_seeds": len(config.seeds)} for r in seed_rows]
        per_seed.append(trips)
    if len(config.seeds) > 1:
        rows += pool_seeds(methods, per_seed, rows)
    meta = {
        "mode": "external maps",
        "slam_map": str(slam_map),
        "uncertainty_maps": {k: str(v) for k, v in uncertainty_maps.items()},
        "ground_truth": str(ground_truth),
        "goals": str(goals_file),
        "config": _jsonable(asdict(config)),
        "world": scenario.name,
        "wall_time_s": time.perf_counter() - t_start,
    }
    return rows, write_outputs(out_dir, rows, meta, scenario, methods, plans, trips, write_maps=False)
