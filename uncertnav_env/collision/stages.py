"""One simulator-mode run of the benchmark (a world and a seed) as tasks of a
:class:`~uncertnav_env.collision.pool.TaskPool`:

* before the mapping run: the world's scoring rasters and the safe path lengths of the trips' pairs;
* the mapping run, in this process (it draws from the run's random generator, as do the pose noises);
* the map of each method from the scans of the mapping run (the slowest, MC Dropout's, first), then the
  coverage evidence of the mapping run;
* per method, once its map and the SLAM map are in: its costmap and the plan of every trip;
* the scoring of the plans (the three collision scores; a plan that several maps share once), in chunks;
* the figures of the run, once its maps and then its plans are in.

Every task is a function of its inputs alone, and the results are merged by key in the methods' order, so the
run's numbers do not depend on how many workers ran the tasks or in which order they finished.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, replace

import numpy as np

from uncertnav_env.collision.config import BenchmarkConfig
from uncertnav_env.collision.mapping_run import (
    ScoringRasters,
    build_scenario,
    coverage_evidence,
    mapping_coverage,
    record_mapping_run,
    scoring_rasters,
)
from uncertnav_env.collision.pool import TaskPool
from uncertnav_env.collision.scenario import Scenario
from uncertnav_env.collision.trips import (
    PathScore,
    Referee,
    TripResult,
    distinct_pairs,
    found_plans,
    goal_sequence,
    path_key,
    plan_trips,
    summarize,
    trip_results,
)
from uncertnav_env.mapping.grid import GridSpec
from uncertnav_env.mapping.rosmap import RosMap
from uncertnav_env.physics import Physics
from uncertnav_env.planning.costmap import CostmapParams
from uncertnav_env.robot import RobotConfig
from uncertnav_env.survey.mapping_run import layered_costs, mapping_poses, method_map, slam_map, survey_setup
from uncertnav_env.world.model import World

SLOWEST_FIRST = ("mc_dropout",)
"""Estimators whose maps are submitted first: MC Dropout's 50 passes per scan take longer than every other map
together, so the other maps, plans and scores fill the other workers meanwhile."""
SCORE_CHUNK = 40
"""Plans per scoring task (a few seconds of driving: small enough to share the last ones out evenly)."""
DRIVE_DT = 0.1
"""Physics step [s] of the driven score (c)."""


@dataclass
class RunOutcome:
    """A finished run: its scenario, table rows (one per method), plans and trip results per method key, and
    (when asked for) its figures as PNG bytes (``"fig_maps"``, ``"fig_paths"``)."""

    scenario: Scenario
    rows: list[dict]
    plans: dict[str, dict[tuple[int, int], np.ndarray]]
    trips: dict[str, list[TripResult]]
    figures: dict[str, bytes]


class SimulatorRun:
    """The tasks of one run, submitted to ``pool`` under keys ``(tag, kind, name)``: :meth:`start` submits
    the first ones and drives the mapping run; :meth:`take` gets each finished task of the run (the caller
    routes results by ``tag``) and submits what it unblocks; :attr:`outcome` is set once the last one is in.
    ``with_figures``: also render the figures of the run."""

    def __init__(
        self,
        world: World,
        config: BenchmarkConfig,
        seed: int,
        pool: TaskPool,
        tag: Hashable,
        with_figures: bool,
    ):
        self.world, self.config, self.seed, self.pool, self.tag = world, config, seed, pool, tag
        self.with_figures = with_figures
        self.methods = config.methods
        self.sequence = goal_sequence(len(world.goals), config, seed)
        self.pairs = distinct_pairs(self.sequence)
        self.robot, self.lidar, self.grid = survey_setup(world, config)
        self.seconds: dict[str, tuple[float, float]] = {}
        """Wall and CPU seconds of the stages run in this process (the mapping run)."""
        self.rasters: ScoringRasters | None = None
        self.evidence: tuple[np.ndarray, np.ndarray] | None = None
        self.safe_lengths: dict[tuple[int, int], float] = {}
        self.maps: dict[str, RosMap] = {}
        self.costs: dict[str, np.ndarray] = {}
        self.plans: dict[str, dict[tuple[int, int], np.ndarray | None]] = {}
        self.plan_time: dict[str, float] = {}
        self.scores: dict[bytes, PathScore] = {}
        self.figures: dict[str, bytes] = {}
        self.outcome: RunOutcome | None = None
        self._scoring: dict[bytes, np.ndarray] = {}  # plans not scored yet, by path_key
        self._unscored: list[bytes] = []  # of those, the ones in no scoring task yet
        self._figures_asked: list[str] = []
        self._scenario: Scenario | None = None
        self._result: RunOutcome | None = None

    def _submit(self, kind: str, name: Hashable, fn: Callable, *args) -> None:
        self.pool.submit((self.tag, kind, name), fn, *args)

    def start(self) -> None:
        """Submit the tasks that need no mapping run, drive the mapping run here, submit the maps."""
        self._submit("rasters", "", _rasters_task, self.world, self.grid, self.robot, self.lidar.config.height,
                     self.config, self.pairs)  # fmt: skip
        t0, c0 = time.perf_counter(), time.process_time()
        rng = np.random.default_rng(self.seed)
        run = self.run = record_mapping_run(self.world, self.lidar, self.robot, self.grid, self.config, rng)
        poses = mapping_poses(run, self.config, rng)
        self.seconds["mapping run"] = (time.perf_counter() - t0, time.process_time() - c0)
        angles, max_range = self.lidar.beam_angles, self.lidar.config.max_range
        learned = sorted((m for m in self.methods if m.estimator is not None),
                         key=lambda m: m.estimator not in SLOWEST_FIRST)  # fmt: skip
        # the SLAM map (None) right after the slowest map: every plan needs it
        for m in [*learned[:1], None, *learned[1:]]:
            if m is None:
                self._submit("map", "slam", slam_map, poses, run.slam_angles, run.slam_x, max_range, self.grid,
                             self.config)  # fmt: skip
            else:
                self._submit("map", m.key, method_map, m, poses, angles, run.x, run.y, max_range, self.grid,
                             self.config)  # fmt: skip
        self._submit("evidence", "", coverage_evidence, run.faces, run.poses, run.y, self.lidar, self.grid,
                     self.config)  # fmt: skip

    def take(self, kind: str, name: Hashable, result) -> None:
        """The ``result`` of this run's task ``(kind, name)``."""
        if kind == "rasters":
            self.rasters, self.safe_lengths = result
        elif kind == "evidence":
            self.evidence = result
        elif kind == "map":
            self.maps[name] = result
            for key in list(self.maps) if name == "slam" else [name] if "slam" in self.maps else []:
                layer = None if key == "slam" else self.maps[key]
                self._submit("plan", key, _plan_task, self.maps["slam"], layer, self.config.costmap, self.grid,
                             self.world.goal_points, self.sequence)  # fmt: skip
        elif kind == "plan":
            self.costs[name], self.plans[name], self.plan_time[name] = result
            for path in found_plans(self.plans[name]).values():
                key = path_key(path)
                if key not in self.scores and key not in self._scoring:
                    self._scoring[key] = path
                    self._unscored.append(key)
        elif kind == "score":
            for key, score in zip(name, result, strict=True):
                self.scores[key] = score
                del self._scoring[key]
        else:  # a figure
            self.figures[name] = result
        self._next()

    def _next(self) -> None:
        """Submit what the results so far unblock; set :attr:`outcome` once everything is in."""
        maps_in = self.rasters is not None and len(self.maps) == len(self.methods)
        planned = len(self.plans) == len(self.methods)
        if self.with_figures and maps_in and "fig_maps" not in self._figures_asked:
            self._figures_asked.append("fig_maps")
            self._submit(
                "figure", "fig_maps", _figure_task, "maps_figure", self._maps_scenario(), self.methods
            )
        slam_plans = found_plans(self.plans.get("slam", {})).values()
        if (self.with_figures and maps_in and planned and "fig_paths" not in self._figures_asked
                and all(path_key(p) in self.scores for p in slam_plans)):  # fmt: skip
            self._figures_asked.append("fig_paths")  # the sample trips are picked on the SLAM map's results
            slam = {"slam": trip_results(self.sequence, self.plans["slam"], self.scores, self.safe_lengths)}
            plans = {m.key: found_plans(self.plans[m.key]) for m in self.methods}
            self._submit("figure", "fig_paths", _figure_task, "paths_figure", self._maps_scenario(), self.methods,
                         plans, slam)  # fmt: skip
        # the plans waiting to be scored, in chunks (the rest once all are planned), queued after the figures
        if self.rasters is not None:
            while len(self._unscored) >= SCORE_CHUNK or (planned and self._unscored):
                keys = tuple(self._unscored[:SCORE_CHUNK])
                del self._unscored[:SCORE_CHUNK]
                self._submit("score", keys, _score_task, self.world, self.config, self._scoring_scenario(),
                             [self._scoring[k] for k in keys])  # fmt: skip
        if self._result is None and maps_in and planned and not self._scoring and self.evidence is not None:
            self._result = self._results()
        if self._result is not None and all(name in self.figures for name in self._figures_asked):
            self.outcome = replace(self._result, figures=dict(self.figures))

    def _maps_scenario(self) -> Scenario:
        """The scenario with the maps, without costmaps: what the figures need."""
        return build_scenario(self.world, self.grid, self._all_maps(), {}, self.rasters, self.run.poses, None)

    def _scoring_scenario(self) -> Scenario:
        """The scenario without maps: what a scoring task needs (built once)."""
        if self._scenario is None:
            self._scenario = build_scenario(self.world, self.grid, {}, {}, self.rasters, None, None)
        return self._scenario

    def _all_maps(self) -> dict[str, RosMap]:
        """The maps in the methods' order, the SLAM map first (as the survey builds them)."""
        return {"slam": self.maps["slam"]} | {m.key: self.maps[m.key] for m in self.methods if m.estimator}

    def _results(self) -> RunOutcome:
        """The run's scenario, rows, plans and trips (every map planned and every plan scored)."""
        maps = self._all_maps()
        costs = {key: self.costs[key] for key in maps}
        coverage = mapping_coverage(self.run, self.evidence, self.grid, self.config, costs)
        scenario = build_scenario(self.world, self.grid, maps, costs, self.rasters, self.run.poses, coverage)
        trips = {m.key: trip_results(self.sequence, self.plans[m.key], self.scores, self.safe_lengths)
                 for m in self.methods}  # fmt: skip
        plans = {m.key: found_plans(self.plans[m.key]) for m in self.methods}
        rows = [
            {"seed": self.seed, **summarize(m, trips[m.key], self.plan_time[m.key])} for m in self.methods
        ]
        return RunOutcome(scenario, rows, plans, trips, {})


def _rasters_task(
    world: World,
    grid: GridSpec,
    robot: RobotConfig,
    lidar_height: float,
    config: BenchmarkConfig,
    pairs: list[tuple[int, int]],
) -> tuple[ScoringRasters, dict[tuple[int, int], float]]:
    """The world's :class:`ScoringRasters` and the safe path length of each pair of goals of ``pairs``."""
    rasters = scoring_rasters(world, grid, robot, lidar_height, config)
    scenario = build_scenario(world, grid, {}, {}, rasters, None, None)
    return rasters, Referee(scenario, config, None).safe_lengths_of(pairs)


def _plan_task(
    slam: RosMap,
    layer: RosMap | None,
    params: CostmapParams,
    grid: GridSpec,
    goals: np.ndarray,
    sequence: np.ndarray,
) -> tuple[np.ndarray, dict[tuple[int, int], np.ndarray | None], float]:
    """A method's costmap (the SLAM map and its ``layer``), the plans of its trips and their planning time [s]."""
    costs = layered_costs(slam, layer, params)
    return (costs, *plan_trips(costs, grid, goals, sequence))


def _score_task(
    world: World, config: BenchmarkConfig, scenario: Scenario, paths: list[np.ndarray]
) -> list[PathScore]:
    """The scores of ``paths`` on ``scenario`` (driven in ``world`` when ``config.drive``)."""
    robot = RobotConfig(radius=config.costmap.robot_radius)
    physics = Physics(world, robot, dt=DRIVE_DT) if config.drive else None
    referee = Referee(scenario, config, physics)
    return [referee.score_path(path) for path in paths]


def _figure_task(name: str, *args) -> bytes:
    """The PNG bytes of the figure function ``name`` of :mod:`~uncertnav_env.collision.figures` (matplotlib is
    imported only where a figure is drawn)."""
    from uncertnav_env.collision import figures

    return getattr(figures, name)(*args)
