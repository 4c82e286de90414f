"""Configuration of the collision benchmark: the run settings, and the map methods (rows of Table II; their one
home is :mod:`uncertnav_env.survey.methods`, named here too)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from uncertnav_env.models.registry import SHIPPED_WEIGHTS_DIR
from uncertnav_env.physics import DT_RANGE
from uncertnav_env.planning.costmap import CostmapParams
from uncertnav_env.survey.mapping_run import SurveyConfig
from uncertnav_env.survey.methods import ALL_METHODS, MapMethod  # the map methods' one home; named here too:
from uncertnav_env.survey.methods import EXTRA_METHODS as EXTRA_METHODS
from uncertnav_env.survey.methods import METHODS as METHODS
from uncertnav_env.survey.methods import PAPER_METHODS as PAPER_METHODS
from uncertnav_env.survey.methods import PLUS_METHODS as PLUS_METHODS
from uncertnav_env.survey.viewpoints import ViewpointConfig
from uncertnav_env.validate import is_int, is_number

PAPER_TABLE_II = {"slam": (23, 5.75), "mc_dropout": (76, 19.0), "gaussian": (71, 17.75), "laplace": (0, 0.0)}
"""The paper's Table II: collisions of 400 trips and percentage, per map."""


PROCEDURAL = "procedural"
"""``BenchmarkConfig.world`` value: ``floors`` generated floors of ``floor_seed``, never seen in training."""
MAX_GENERATED_FLOORS = 1000
"""Most generated floors of one benchmark (``floors``) or sweep (``procedural:N``): each floor is a mapping
run of about a minute per seed, so 1000 floors are already a day's work."""
MAX_MC_DROPOUT_PASSES = 1000
"""Most stochastic passes per scan of the MC Dropout map (20 times the paper's 50; cost grows linearly)."""


class BenchmarkConfigError(ValueError):
    """A bad benchmark setting: ``field`` names the :class:`BenchmarkConfig` attribute (``seeds[1]`` for an
    entry), ``reason`` says what is wrong with its value; the message is ``BenchmarkConfig.FIELD: REASON``."""

    def __init__(self, field: str, reason: str):
        self.field, self.reason = field, reason
        super().__init__(f"BenchmarkConfig.{field}: {reason}")


def check_pose_noise(xy: float, yaw: float) -> None:
    """Raise :class:`BenchmarkConfigError` unless ``xy`` [m] and ``yaw`` [rad] are pose-noise stds: finite
    and >= 0 (NaN would silently apply no noise and make results.json invalid JSON)."""
    for name, value, what in (
        ("pose_noise_xy", xy, "the xy std [m]"),
        ("pose_noise_yaw", yaw, "the yaw std [rad]"),
    ):
        if not is_number(value) or value < 0:
            raise BenchmarkConfigError(name, f"{what} must be a finite number >= 0, got {value!r}")


def check_seeds(seeds: Sequence[int], trip_order: str = "uniform") -> None:
    """Raise :class:`BenchmarkConfigError` unless ``seeds`` are integers >= 0 that give distinct runs: runs
    are pooled as independent, so no seed may repeat, and with the ``"paper"`` trip order not both 0 and 1
    (glibc's ``srand(0)`` seeds 1: the same trip sequence)."""
    if not seeds:
        raise BenchmarkConfigError("seeds", "must name at least one seed")
    first: dict[int, int] = {}  # trip sequence -> its first seed
    for i, seed in enumerate(seeds):
        if not is_int(seed) or seed < 0:
            raise BenchmarkConfigError(f"seeds[{i}]", f"expected an integer >= 0, got {seed!r}")
        sequence = 1 if trip_order == "paper" and seed == 0 else seed
        if sequence in first:
            reason = f"duplicate seed {seed}"
            if first[sequence] != seed:
                reason = (
                    f"seeds {first[sequence]} and {seed} give the same trip order 'paper' "
                    "(glibc's srand(0) seeds 1)"
                )
            raise BenchmarkConfigError(
                f"seeds[{i}]",
                f"{reason}; each seed is one run and runs are pooled as independent, so a repeated "
                "run would count the same trips twice",
            )
        first[sequence] = seed


def check_weights(methods: Sequence[MapMethod], weights_dir: str | None) -> None:
    """Raise :class:`BenchmarkConfigError` (field ``weights_dir``) unless the weights folder (None: the
    shipped weights) holds ``<estimator>.pt`` for every learned estimator of ``methods``."""
    folder = SHIPPED_WEIGHTS_DIR if weights_dir is None else Path(weights_dir)
    if not folder.is_dir():
        raise BenchmarkConfigError("weights_dir", f"no folder {str(folder)!r}")
    needed = {m.estimator: m.key for m in methods if m.estimator not in (None, "oracle")}
    missing = [
        f"{name}.pt (method {key!r})" for name, key in needed.items() if not (folder / f"{name}.pt").is_file()
    ]
    if missing:
        where = "the shipped weights" if weights_dir is None else repr(str(folder))
        raise BenchmarkConfigError("weights_dir", f"no {', '.join(missing)} in {where}")


@dataclass(frozen=True)
class BenchmarkConfig:
    """Settings of the collision benchmark (defaults: the paper's setup, docs/design.md section 5.1).

    Attributes:
        world: built-in world name, world-file path, or ``"procedural"``: ``floors`` generated floors of
            procedural floor seed ``floor_seed`` (floor ``k``: ``generate_office(default_rng([floor_seed, k]))``,
            the env's convention; seeds below the data collector's ``TRAIN_FLOOR_SEED_BASE`` are never trained
            on), each with its own mapping run, pooled.
        floors / floor_seed: see ``world`` (1 to :data:`MAX_GENERATED_FLOORS` floors).
        trips: goal-to-goal trips per map [count] (paper: 400).
        seeds: one full run (mapping run, maps, trips) per seed; runs are pooled as independent, so seeds may
            not repeat, nor (with ``trip_order="paper"``) be both 0 and 1 (:func:`check_seeds`).
        resolution: map cell size [m] (paper: 0.05).
        alpha: Algorithm 1's correlation factor (paper: 0.01).
        scan_period: time between recorded scans in the mapping run [s] (the physics step: within
            :data:`~uncertnav_env.physics.DT_RANGE`).
        tour_speed: top speed of the mapping run [m/s] (finite, > 0).
        pose_noise_xy / pose_noise_yaw: std of odometry-like pose noise on the mapping poses [m] / [rad]
            (0: known poses, like the paper's amcl-registered poses; finite, >= 0).
        slam_thresholds: (occupied, free) thresholds of the trinary SLAM map (ROS map_saver: 0.65 / 0.196).
        uncertainty_thresholds: (occupied, free) of the scale-mode uncertainty maps (paper: 0.75 / 0.02).
        costmap: robot radius, inflation radius, cost scaling (paper: 0.18 / 0.4 / 5.0).
        weights_dir: folder of the networks' weights files (None: the shipped weights); checked by
            :func:`check_weights` when the benchmark starts.
        mc_dropout_passes: stochastic passes per scan of the MC Dropout map (None: the weights file's, 50 as
            in the paper; 2 to :data:`MAX_MC_DROPOUT_PASSES`); fewer passes give a noisier u-hat at
            proportionally less cost.
        drive: also drive every distinct plan in Pymunk (score (c)).
        drive_speed: top speed of the pure-pursuit follower when driving the plans [m/s].
        methods: the maps to compare (default :data:`ALL_METHODS`: the paper's four, hallucinated-only, oracle,
            and the H+ maps whose weights ship).
        trip_order: ``"uniform"`` (default: start and every next goal uniform, numpy-seeded) or ``"paper"``
            (the authors' sequence: glibc ``srand(seed)``, from goal 0, ``rand() % (n - 1)`` skipping the
            current goal), see :func:`uncertnav_env.collision.trips.paper_trip_sequence`.
        allow_unreachable: exclude goals the robot cannot reach (with a warning) instead of failing.
        viewpoints: how the mapping run plans its viewpoints after the goal tour
            (:class:`~uncertnav_env.survey.viewpoints.ViewpointConfig`; ``rounds=0``: the goal tour alone).
    """

    world: str = "university_floor"
    floors: int = 10
    floor_seed: int = 0
    trips: int = 400
    seeds: tuple[int, ...] = (0,)
    resolution: float = SurveyConfig.resolution  # the mapping run's settings: SurveyConfig's defaults
    alpha: float = SurveyConfig.alpha
    scan_period: float = SurveyConfig.scan_period
    tour_speed: float = SurveyConfig.tour_speed
    pose_noise_xy: float = SurveyConfig.pose_noise_xy
    pose_noise_yaw: float = SurveyConfig.pose_noise_yaw
    slam_thresholds: tuple[float, float] = SurveyConfig.slam_thresholds
    uncertainty_thresholds: tuple[float, float] = SurveyConfig.uncertainty_thresholds
    costmap: CostmapParams = field(default_factory=CostmapParams)
    weights_dir: str | None = None
    mc_dropout_passes: int | None = None
    drive: bool = True
    drive_speed: float = 1.0
    methods: tuple[MapMethod, ...] = ALL_METHODS
    trip_order: str = "uniform"
    allow_unreachable: bool = False
    viewpoints: ViewpointConfig = field(default_factory=ViewpointConfig)

    def __post_init__(self) -> None:
        if self.trip_order not in ("uniform", "paper"):
            raise BenchmarkConfigError("trip_order", f"must be 'uniform' or 'paper', got {self.trip_order!r}")
        if not 1 <= self.floors <= MAX_GENERATED_FLOORS:
            raise BenchmarkConfigError("floors", f"must be 1 to {MAX_GENERATED_FLOORS}, got {self.floors}")
        if self.floor_seed < 0:
            raise BenchmarkConfigError("floor_seed", f"must be >= 0, got {self.floor_seed}")
        passes = self.mc_dropout_passes
        if passes is not None and not 2 <= passes <= MAX_MC_DROPOUT_PASSES:
            raise BenchmarkConfigError(
                "mc_dropout_passes", f"must be 2 to {MAX_MC_DROPOUT_PASSES}, got {passes!r}"
            )
        if self.trips < 1:
            raise BenchmarkConfigError("trips", f"must be >= 1, got {self.trips}")
        check_seeds(self.seeds, self.trip_order)
        for name in ("resolution", "alpha", "scan_period", "tour_speed"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise BenchmarkConfigError(name, f"must be a finite number > 0, got {value!r}")
        lo, hi = DT_RANGE  # the mapping run steps the physics once per scan
        if not lo <= self.scan_period <= hi:
            raise BenchmarkConfigError(
                "scan_period", f"must lie in [{lo:g}, {hi:g}] s, got {self.scan_period!r}"
            )
        check_pose_noise(self.pose_noise_xy, self.pose_noise_yaw)
        keys = [m.key for m in self.methods]
        if "slam" not in keys or len(set(keys)) != len(keys):
            raise BenchmarkConfigError("methods", f"must include 'slam' and have unique keys, got {keys}")
