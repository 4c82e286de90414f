"""The paper's navigation experiment (section IV-D, Table II) as one program: the collision benchmark.

Pipeline (docs/design.md section 5):

1. **Mapping run** (simulator mode): a "teleoperator" who sees every obstacle drives the robot in Pymunk through
   all goals (planned on the ground-truth map, followed by pure pursuit, a full turn at every goal), then through
   viewpoints planned from the ground truth so that every exposed face of the invisible solids is seen from
   near-normal by enough beams for Algorithm 1 (:mod:`~uncertnav_env.survey.viewpoints`), while the lidar
   records poses and scans; the run reports its coverage.
2. **Maps** from that run: the SLAM baseline (laser-only occupancy grid, trinary like a ROS SLAM map) and the
   uncertainty maps of Algorithm 1 for MC Dropout, Ours-Gaussian and Ours-Laplace, plus two maps beyond the
   paper: hallucinated distances without uncertainty, and the oracle map built from the true distance y.
   Uncertainty maps pass through the ROS map_server image encoding (scale mode, occupied 0.75, free 0.02).
3. **Planning**: costmap = SLAM static layer + uncertainty layer (non-trinary, by maximum) + inflation; navfn-like
   planner; 400 goal-to-goal trips among the world's goals (seeded; never the same goal twice in a row; each trip
   starts at the previous goal; a uniform order by default, or the authors' glibc ``rand()`` order with
   ``trip_order="paper"``).
4. **Scoring**, three ways: (a) the paper's metric: a planned waypoint (a point, no radius) inside a cell of an
   obstacle the lidar cannot see; (b) the robot's disc swept along the plan touching any obstacle; (c) the trip
   driven in Pymunk colliding. Also success, SPL-style path efficiency against the shortest safe path, and
   planning time. Wilson 95% confidence intervals on every proportion.

Stages 2-4 run as independent tasks on ``jobs`` worker processes (:mod:`~uncertnav_env.collision.stages`,
:mod:`~uncertnav_env.collision.pool`), merged in a fixed order: the results are the same for any number of them.

The same evaluation runs on externally supplied ROS maps (:func:`run_external_benchmark`): no simulator, so only
(a), (b), success and SPL.
"""

from uncertnav_env.collision.config import (
    ALL_METHODS,
    EXTRA_METHODS,
    MAX_GENERATED_FLOORS,
    MAX_MC_DROPOUT_PASSES,
    METHODS,
    PAPER_METHODS,
    PAPER_TABLE_II,
    PLUS_METHODS,
    PROCEDURAL,
    BenchmarkConfig,
    BenchmarkConfigError,
    MapMethod,
    check_weights,
)
from uncertnav_env.collision.outdir import ResultFolder, ResultFolderError, ResultFolderLocked
from uncertnav_env.collision.report import (
    format_breakdown,
    format_coverage,
    format_report,
    format_table,
    no_plan_warnings,
    slam_rows_without_plan,
)
from uncertnav_env.collision.run import run_benchmark, run_external_benchmark
from uncertnav_env.collision.scenario import Scenario, external_scenario
from uncertnav_env.collision.trips import (
    TRIP_ORDERS,
    GlibcRand,
    densify,
    paper_trip_sequence,
    path_hits,
    path_length,
    trip_sequence,
    wilson_interval,
)
from uncertnav_env.survey.viewpoints import ViewpointConfig

__all__ = [
    "ALL_METHODS",
    "EXTRA_METHODS",
    "MAX_GENERATED_FLOORS",
    "MAX_MC_DROPOUT_PASSES",
    "METHODS",
    "PLUS_METHODS",
    "PROCEDURAL",
    "ViewpointConfig",
    "format_breakdown",
    "format_coverage",
    "format_report",
    "TRIP_ORDERS",
    "GlibcRand",
    "PAPER_METHODS",
    "PAPER_TABLE_II",
    "BenchmarkConfig",
    "BenchmarkConfigError",
    "MapMethod",
    "ResultFolder",
    "ResultFolderError",
    "ResultFolderLocked",
    "Scenario",
    "densify",
    "external_scenario",
    "check_weights",
    "format_table",
    "no_plan_warnings",
    "paper_trip_sequence",
    "path_hits",
    "path_length",
    "run_benchmark",
    "run_external_benchmark",
    "slam_rows_without_plan",
    "trip_sequence",
    "wilson_interval",
]
