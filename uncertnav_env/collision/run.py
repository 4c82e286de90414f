"""The whole benchmark, in simulator mode and on external maps, with stage timings."""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
from tqdm import tqdm

from uncertnav_env.collision.config import PROCEDURAL, BenchmarkConfig, check_weights
from uncertnav_env.collision.outdir import ResultFolder
from uncertnav_env.collision.pool import TaskPool
from uncertnav_env.collision.report import write_outputs
from uncertnav_env.collision.scenario import external_scenario
from uncertnav_env.collision.stages import RunOutcome, SimulatorRun
from uncertnav_env.collision.trips import evaluate, obstacle_breakdown, pool_seeds
from uncertnav_env.models.registry import weights_files
from uncertnav_env.provenance import provenance
from uncertnav_env.robot import RobotConfig
from uncertnav_env.world.loader import load_world
from uncertnav_env.world.model import World
from uncertnav_env.world.reachability import (
    check_reachable,
    reachability,
    unreachable_places,
    without_unreachable_goals,
)


def run_benchmark(
    config: BenchmarkConfig, out_dir: Path, jobs: int | str = 1
) -> tuple[list[dict], dict[str, Path]]:
    """The whole simulator-mode benchmark; returns the table rows and the written files.

    One run (mapping run, maps, trips) per world and seed: ``config.world``, or ``config.floors`` generated floors
    (:func:`benchmark_worlds`); with several runs, rows pooled over all of them follow (``seed: "all"``).
    ``jobs``: worker processes for the maps, plans and scores of the runs (:mod:`~uncertnav_env.collision.stages`;
    1: everything in this process; ``"auto"``: one per available core); the results do not depend on it.
    ``out_dir`` is locked for the whole run and replaced at once at its end (:class:`ResultFolder`). A weights
    file the methods need but ``config.weights_dir`` lacks is an error before anything runs."""
    check_weights(config.methods, config.weights_dir)
    made_by = provenance(
        weights_files([m.estimator for m in config.methods], config.weights_dir)
    )  # at the start
    with ResultFolder(out_dir) as folder:
        t_start = time.perf_counter()
        worlds = benchmark_worlds(config)
        runs = [(w, seed) for w, _ in worlds for seed in config.seeds]
        learned = any(m.estimator not in (None, "oracle") for m in config.methods)
        with TaskPool(
            jobs, preload=("uncertnav_env.models",) if learned else ()
        ) as pool:  # torch: while mapping
            outcomes, seconds, cpu_seconds = _run_all(runs, config, pool)
            n_jobs = pool.jobs
        rows: list[dict] = []
        per_run, breakdown, coverage = [], [], {}
        for (world, seed), out in zip(runs, outcomes, strict=True):
            label = f"{world.name} seed {seed}" if len(worlds) > 1 else f"seed {seed}"
            rows += [{**r, "world": world.name, "run": label, "n_seeds": len(runs), "n_worlds": len(worlds)}
                     for r in out.rows]  # fmt: skip
            per_run.append(out.trips)
            breakdown += obstacle_breakdown(out.scenario, config.methods, out.trips, label)
            coverage[label] = out.scenario.coverage
        if len(runs) > 1:
            pooled = pool_seeds(config.methods, per_run, rows)
            rows += [{**r, "world": "all", "run": "all", "n_worlds": len(worlds)} for r in pooled]
        first = outcomes[0]  # the figures show the first run
        scenario = first.scenario
        meta = {
            "mode": "simulator",
            "config": _jsonable(asdict(config)),
            "world": scenario.name if len(worlds) == 1 else f"{len(worlds)} generated floors",
            "worlds": [w.name for w, _ in worlds],
            "grid": {
                "origin": scenario.grid.origin,
                "resolution": scenario.grid.resolution,
                "shape": scenario.grid.shape,
            },
            "goals": dict(zip(scenario.goal_names, scenario.goals.tolist(), strict=True)),
            "excluded_goals": [e for _, excluded in worlds for e in excluded],
            "mapping_scans": int(len(scenario.mapping_poses)) if scenario.mapping_poses is not None else 0,
            "coverage": coverage,
            "jobs": n_jobs,
            "stage_seconds": seconds,
            "stage_cpu_seconds": cpu_seconds,
            "wall_time_s": time.perf_counter() - t_start,
            "provenance": made_by,
        }
        staged = write_outputs(folder.staging, rows, meta, scenario, config.methods, first.plans, first.trips,
                               breakdown=breakdown, write_maps=len(runs) == 1, figures=first.figures)  # fmt: skip
        return rows, folder.publish(staged)


_STAGES = {
    "rasters": "costmaps",
    "evidence": "costmaps",
    "plan": "trips",
    "score": "trips",
    "figure": "figures",
}
"""The stage_seconds entry of each kind of task (maps: ``"SLAM map"`` and ``"<key> map"``)."""


def _run_all(
    runs: list[tuple[World, int]], config: BenchmarkConfig, pool: TaskPool
) -> tuple[list[RunOutcome], dict[str, float], dict[str, float]]:
    """Every run of ``runs`` (world, seed) on ``pool``, the next mapping run beside the tasks of the last; the
    outcomes in the order of ``runs`` and the wall and CPU seconds of work per stage (summed over the
    processes that did it: with several jobs, more than the run's wall time)."""
    seconds: dict[str, float] = {}
    cpu_seconds: dict[str, float] = {}
    started: list[SimulatorRun] = []
    with tqdm(total=len(runs), desc="runs", unit="run", leave=False) as bar:

        def show(key: tuple) -> None:  # the task just started, as the progress bar's postfix
            _, kind, name = key
            task = {"map": f"{name} map", "plan": f"plans on {name}", "score": "scoring", "figure": name}
            bar.set_postfix_str(f"{task.get(kind, kind)}; {pool.pending} tasks left")

        pool.on_start = show

        def collect(block: bool) -> None:
            while pool.pending:
                got = pool.next_result(None if block else 0.0)
                if got is None:
                    return
                (tag, kind, name), result = got
                started[tag].take(kind, name, result)
                if started[tag].outcome is not None:
                    bar.update(1)

        for tag, (world, seed) in enumerate(runs):
            bar.set_postfix_str(f"mapping run ({world.name} seed {seed})")
            run = SimulatorRun(world, config, seed, pool, tag, with_figures=tag == 0)
            started.append(run)
            run.start()
            for stage, (s, cpu) in run.seconds.items():
                seconds[stage] = seconds.get(stage, 0.0) + s
                cpu_seconds[stage] = cpu_seconds.get(stage, 0.0) + cpu
            collect(block=False)
        collect(block=True)
    for key, s in pool.seconds.items():
        _, kind, name = key
        stage = _STAGES.get(kind) or ("SLAM map" if name == "slam" else f"{name} map")
        seconds[stage] = seconds.get(stage, 0.0) + s
        cpu_seconds[stage] = cpu_seconds.get(stage, 0.0) + pool.cpu_seconds[key]
    return [run.outcome for run in started], seconds, cpu_seconds


def benchmark_worlds(config: BenchmarkConfig) -> list[tuple[World, list[str]]]:
    """The worlds of the benchmark, each with its excluded goals: ``config.world``, or for
    ``config.world == "procedural"`` the ``config.floors`` generated floors of ``config.floor_seed``
    (:func:`held_out_floor`)."""
    if config.world != PROCEDURAL:
        return [_reachable_world(config)]
    return [_reachable_world(config, held_out_floor(config.floor_seed, k)) for k in range(config.floors)]


def held_out_floor(floor_seed: int, index: int) -> World:
    """Generated floor ``index`` of procedural floor seed ``floor_seed``: :func:`~uncertnav_env.world.generate.generate_office`
    on ``default_rng([floor_seed, index])`` (the env's ``floor_seed`` convention). Floor seeds below the data
    collector's :data:`~uncertnav_env.world.generate.config.TRAIN_FLOOR_SEED_BASE` are never trained on."""
    from uncertnav_env.world.generate.config import TRAIN_FLOOR_SEED_BASE
    from uncertnav_env.world.generate.office import generate_office

    if not 0 <= floor_seed < TRAIN_FLOOR_SEED_BASE:
        raise ValueError(
            f"floor_seed {floor_seed}: held-out floors need 0 <= floor_seed < {TRAIN_FLOOR_SEED_BASE} "
            "(higher floor seeds are the training data's)"
        )
    return generate_office(np.random.default_rng([floor_seed, index]))


def _reachable_world(config: BenchmarkConfig, world: World | None = None) -> tuple[World, list[str]]:
    """The benchmark's world (``config.world`` unless ``world`` is given), with every goal reachable by the
    robot's disc: unreachable goals are an error (:class:`~uncertnav_env.world.reachability.UnreachableError`), or
    with ``config.allow_unreachable`` excluded with a warning; returns the world and the excluded places."""
    world = world or load_world(config.world, check_reachable=False)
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
        t_start, made_by = time.perf_counter(), provenance()
        scenario, methods = external_scenario(slam_map, uncertainty_maps, ground_truth, goals_file, config)
        rows: list[dict] = []
        per_seed, breakdown = [], []
        for seed in config.seeds:
            seed_rows, plans, trips = evaluate(scenario, methods, config, seed, physics=None)
            rows += [{**r, "world": scenario.name, "run": f"seed {seed}", "n_seeds": len(config.seeds)}
                     for r in seed_rows]  # fmt: skip
            per_seed.append(trips)
            breakdown += obstacle_breakdown(scenario, methods, trips, f"seed {seed}")
        if len(config.seeds) > 1:
            rows += [{**r, "world": "all", "run": "all"} for r in pool_seeds(methods, per_seed, rows)]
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
            "provenance": made_by,
        }
        staged = write_outputs(folder.staging, rows, meta, scenario, methods, plans, trips, breakdown=breakdown,
                               write_maps=False)  # fmt: skip
        return rows, folder.publish(staged)
