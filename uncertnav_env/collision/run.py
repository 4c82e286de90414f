"""The whole benchmark, in simulator mode and on external maps, with stage timings."""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path

from tqdm import tqdm

from uncertnav_env.collision.config import BenchmarkConfig
from uncertnav_env.collision.mapping_run import simulator_scenario
from uncertnav_env.collision.outdir import ResultFolder
from uncertnav_env.collision.report import write_outputs
from uncertnav_env.collision.scenario import external_scenario
from uncertnav_env.collision.trips import evaluate, pool_seeds
from uncertnav_env.physics import Physics, RobotConfig
from uncertnav_env.reachability import (
    check_reachable,
    reachability,
    unreachable_places,
    without_unreachable_goals,
)
from uncertnav_env.world import World, load_world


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
    """The whole simulator-mode benchmark; returns the table rows and the written files.

    ``out_dir`` is locked for the whole run and replaced at once at its end (:class:`ResultFolder`)."""
    with ResultFolder(out_dir) as folder:
        t_start = time.perf_counter()
        rows: list[dict] = []
        stage_bar = tqdm(total=len(config.seeds), desc="seeds", unit="seed", leave=False)
        timer = StageTimer(stage_bar)
        per_seed = []
        world, excluded = _reachable_world(config)
        physics = (
            Physics(world, RobotConfig(radius=config.costmap.robot_radius), dt=0.1) if config.drive else None
        )
        for seed in config.seeds:
            scenario = simulator_scenario(world, config, seed, timer)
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
            "excluded_goals": excluded,
            "mapping_scans": int(len(scenario.mapping_poses)) if scenario.mapping_poses is not None else 0,
            "stage_seconds": timer.seconds,
            "wall_time_s": time.perf_counter() - t_start,
        }
        staged = write_outputs(folder.staging, rows, meta, scenario, config.methods, plans, trips)
        return rows, folder.publish(staged)


def _reachable_world(config: BenchmarkConfig) -> tuple[World, list[str]]:
    """The benchmark's world, with every goal reachable by the robot's disc: unreachable goals are an error
    (:class:`~uncertnav_env.reachability.UnreachableError`), or with ``config.allow_unreachable`` excluded with
    a warning; returns the world and the excluded places."""
    world = load_world(config.world, check_reachable=False)
    robot = RobotConfig(radius=config.costmap.robot_radius)
    if not config.allow_unreachable:
        check_reachable(world, robot.radius, robot.height)
        return world, []
    excluded = unreachable_places(world, reachability(world, robot.radius, robot_height=robot.height))
    return without_unreachable_goals(world, robot.radius, robot.height), excluded


def _jsonable(obj):
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    return obj


def run_external_benchmark(
    config: BenchmarkConfig,
    slam_map: Path,
    uncertainty_maps: dict[str, Path],
    ground_truth: Path,
    goals_file: Path,
    out_dir: Path,
) -> tuple[list[dict], dict[str, Path]]:
    """The benchmark on externally supplied maps; scores (a), (b), success and SPL (no driving). ``out_dir`` is
    locked and replaced at once, as in :func:`run_benchmark`."""
    with ResultFolder(out_dir) as folder:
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
            "excluded_goals": scenario.excluded_goals,
            "config": _jsonable(asdict(config)),
            "world": scenario.name,
            "wall_time_s": time.perf_counter() - t_start,
        }
        staged = write_outputs(folder.staging, rows, meta, scenario, methods, plans, trips, write_maps=False)
        return rows, folder.publish(staged)
