"""Configuration of the collision benchmark: the map methods (rows of Table II) and the run settings."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from uncertnav_env.collision.viewpoints import ViewpointConfig
from uncertnav_env.planning.costmap import CostmapParams


@dataclass(frozen=True)
class MapMethod:
    """One row of Table II: how the uncertainty layer of the costmap is made.

    ``estimator``: None (SLAM map alone), a :func:`uncertnav_env.models.load_estimator` name, or ``"oracle"``
    (the true distance y). ``spline``: the measurement model Q used in Algorithm 1. ``fixed_scale``: u-hat [m]
    used when the estimator gives none (hallucinated-only and oracle maps). ``scale_factor``: multiplies the
    estimator's u-hat before Algorithm 1 (1 in the paper's methods; for ablations of the measurement model).
    """

    key: str
    map_label: str
    model_label: str
    estimator: str | None
    spline: str = "laplace"
    fixed_scale: float | None = None
    scale_factor: float = 1.0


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
PLUS_METHODS: tuple[MapMethod, ...] = (
    MapMethod("gaussian+", "Ours H+", "Gaussian", "gaussian+", spline="gaussian"),
    MapMethod("laplace+", "Ours H+", "Laplace", "laplace+", spline="laplace"),
)
"""Beyond the paper: U on the sharper distance network H+ (the estimators ``gaussian+`` and ``laplace+``)."""


def _shipped(name: str) -> bool:
    """Whether the package ships weights for estimator ``name`` (checked without importing torch)."""
    return (Path(__file__).resolve().parent.parent / "models" / "weights" / f"{name}.pt").is_file()


ALL_METHODS: tuple[MapMethod, ...] = (
    PAPER_METHODS + EXTRA_METHODS + tuple(m for m in PLUS_METHODS if _shipped(m.estimator))
)
"""Every built-in map: the paper's four, hallucinated-only and oracle, and the H+ maps whose weights ship."""
PAPER_TABLE_II = {"slam": (23, 5.75), "mc_dropout": (76, 19.0), "gaussian": (71, 17.75), "laplace": (0, 0.0)}
"""The paper's Table II: collisions of 400 trips and percentage, per map."""


PROCEDURAL = "procedural"
"""``BenchmarkConfig.world`` value: ``floors`` generated floors of ``floor_seed``, never seen in training."""


@dataclass(frozen=True)
class BenchmarkConfig:
    """Settings of the collision benchmark (defaults: the paper's setup, docs/design.md section 5.1).

    Attributes:
        world: built-in world name, world-file path, or ``"procedural"``: ``floors`` generated floors of
            procedural floor seed ``floor_seed`` (floor ``k``: ``generate_office(default_rng([floor_seed, k]))``,
            the env's convention; seeds below the data collector's ``TRAIN_FLOOR_SEED_BASE`` are never trained
            on), each with its own mapping run, pooled.
        floors / floor_seed: see ``world``.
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
        mc_dropout_passes: stochastic passes per scan of the MC Dropout map (None: the weights file's, 50 as
            in the paper); fewer passes give a noisier u-hat at proportionally less cost.
        drive: also drive every distinct plan in Pymunk (score (c)).
        drive_speed: top speed of the pure-pursuit follower when driving the plans [m/s].
        methods: the maps to compare (default :data:`ALL_METHODS`: the paper's four, hallucinated-only, oracle,
            and the H+ maps whose weights ship).
        trip_order: ``"uniform"`` (default: start and every next goal uniform, numpy-seeded) or ``"paper"``
            (the authors' sequence: glibc ``srand(seed)``, from goal 0, ``rand() % (n - 1)`` skipping the
            current goal), see :func:`uncertnav_env.collision.trips.paper_trip_sequence`.
        allow_unreachable: exclude goals the robot cannot reach (with a warning) instead of failing.
        viewpoints: how the mapping run plans its viewpoints after the goal tour
            (:class:`~uncertnav_env.collision.viewpoints.ViewpointConfig`; ``rounds=0``: the goal tour alone).
        max_no_plan_pct: share of trips without a plan [%] on any map above which the run counts as failed
            (the CLI exits 3 unless ``--allow-no-plan``).
    """

    world: str = "university_floor"
    floors: int = 10
    floor_seed: int = 0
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
    mc_dropout_passes: int | None = None
    drive: bool = True
    drive_speed: float = 1.0
    methods: tuple[MapMethod, ...] = ALL_METHODS
    trip_order: str = "uniform"
    allow_unreachable: bool = False
    max_no_plan_pct: float = 5.0
    viewpoints: ViewpointConfig = field(default_factory=ViewpointConfig)

    def __post_init__(self) -> None:
        if self.trip_order not in ("uniform", "paper"):
            raise ValueError(
                f"BenchmarkConfig.trip_order must be 'uniform' or 'paper', got {self.trip_order!r}"
            )
        if not 0.0 <= self.max_no_plan_pct <= 100.0:
            raise ValueError(
                f"BenchmarkConfig.max_no_plan_pct must be in [0, 100], got {self.max_no_plan_pct!r}"
            )
        if self.floors < 1 or self.floor_seed < 0:
            raise ValueError(
                f"BenchmarkConfig: floors must be >= 1 and floor_seed >= 0, got {self.floors}, {self.floor_seed}"
            )
        if self.mc_dropout_passes is not None and self.mc_dropout_passes < 2:
            raise ValueError(
                f"BenchmarkConfig.mc_dropout_passes must be >= 2, got {self.mc_dropout_passes!r}"
            )
        if self.trips < 1:
            raise ValueError(f"BenchmarkConfig.trips must be >= 1, got {self.trips}")
        if not self.seeds:
            raise ValueError("BenchmarkConfig.seeds must name at least one seed")
        for name in ("resolution", "alpha", "scan_period", "tour_speed"):
            if not getattr(self, name) > 0:
                raise ValueError(f"BenchmarkConfig.{name} must be > 0, got {getattr(self, name)!r}")
        keys = [m.key for m in self.methods]
        if "slam" not in keys or len(set(keys)) != len(keys):
            raise ValueError(f"BenchmarkConfig.methods must include 'slam' and have unique keys, got {keys}")
