"""Throughput benchmark (targets: docs/design.md section 6): lidar rays/s against a naive per-beam Pymunk loop, side by side on the
same world and poses; how the lidar's cost grows with the number of segments; ``UncertNav-v0`` reset time and
env steps/s; a physics step with our lidar against one with the naive Pymunk lidar; and big map-derived worlds
(seeded synthetic SLAM maps of about 12k and 50k solids, converted by ``from_ros_map``): ``load_world`` time and
memory, scan time and env steps/s, also as rows of the scaling table.

    python benchmarks/throughput.py [--world university_floor] [--seed 0] [--load 0|1] [--out results.json]

Seeded (poses, actions, noise); prints one JSON document and also writes it to ``--out``. Rates are the median
over ``--repeats`` timed runs after a warm-up (the first numba call compiles or loads its cache); the machine
may be shared, so the best run is reported too. Targets (docs/design.md section 6): >= 2 M native rays/s; >= 5x the naive
Pymunk loop; >= 10,000 env steps/s; reset <= 20 ms; on the big worlds (best run): ``load_world`` <= 2 s (12k
solids) and <= 10 s (50k), a 256-ray scan <= 60 us, >= 12,000 env steps/s. The load averages at start and end
are recorded with the results; ``--load 1`` measures it all beside one other CPU-bound process.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pymunk
import shapely
from _load import cpu_load
from _out import locked_out

from uncertnav_env.atomic import atomic_write_text
from uncertnav_env.mapping.rosmap import write_ros_map
from uncertnav_env.physics import Physics
from uncertnav_env.robot import RobotConfig
from uncertnav_env.sensing.lidar import Lidar, LidarConfig
from uncertnav_env.sensing.raycast import OPAQUE, SPECULAR, build_segment_grid, merge_collinear
from uncertnav_env.world.fileformat import save_world
from uncertnav_env.world.from_map import from_ros_map, synthetic_slam_maps
from uncertnav_env.world.loader import available_worlds, load_world
from uncertnav_env.world.model import World, solid_footprints

TARGETS = {"lidar_rays_per_s": 2e6, "speedup_vs_naive_pymunk": 5.0, "env_steps_per_s": 1e4, "reset_ms": 20.0}
BIG_WORLDS = {"map_12k": (1216, 1760), "map_50k": (2432, 3520)}
"""Big worlds: synthetic SLAM maps of these many cells (0.05 m) converted by ``from_ros_map`` (about 12k and
50k block obstacles, one solid each)."""
BIG_TARGETS = {"load_s": {"map_12k": 2.0, "map_50k": 10.0}, "scan_us": 60.0, "env_steps_per_s": 12000.0}
"""Targets on the big worlds: ``load_world`` [s], a 256-ray scan [us] and env steps/s; ``met`` judges the best
wall-clock run, the best run over CPU time is reported beside it (the machine may be shared)."""


class NaivePymunkLidar:
    """The baseline: one ``pymunk.Space.segment_query_first`` per native beam over the lidar-visible segments
    (x only; an oblique glass hit re-queries from just behind it), min-pooled like :class:`Lidar`."""

    def __init__(self, lidar: Lidar):
        cfg = lidar.config
        self.space = pymunk.Space()
        for (x0, y0, x1, y1), flags in zip(lidar.segments.tolist(), lidar.flags.tolist(), strict=True):
            if flags & (OPAQUE | SPECULAR):
                shape = pymunk.Segment(self.space.static_body, (x0, y0), (x1, y1), 0.0)
                shape.specular = bool(flags & SPECULAR)
                self.space.add(shape)
        self.angles = cfg.native_angles.tolist()
        self.pool, self.max_range = cfg.native_beams // cfg.n_beams, cfg.max_range
        self.cos_glass = math.cos(cfg.glass_return_angle)
        self.filter = pymunk.ShapeFilter()

    def scan(self, pose: np.ndarray) -> np.ndarray:
        ox, oy, yaw = pose.tolist()
        query, max_range, out = self.space.segment_query_first, self.max_range, []
        for a in self.angles:
            dx, dy = math.cos(yaw + a), math.sin(yaw + a)
            end = (ox + max_range * dx, oy + max_range * dy)
            start, travelled, d = (ox, oy), 0.0, max_range
            while (hit := query(start, end, 0.0, self.filter)) is not None:
                here = travelled + hit.alpha * (max_range - travelled)
                n = hit.normal
                if not hit.shape.specular or abs(dx * n.x + dy * n.y) >= self.cos_glass:
                    d = here
                    break
                travelled = here + 1e-6
                start = (ox + travelled * dx, oy + travelled * dy)
            out.append(d)
        return np.array(out).reshape(-1, self.pool).min(axis=1)


def per_pose(scan: Callable[[np.ndarray], object], poses: np.ndarray, rays: int) -> Callable[[], int]:
    """A run for :func:`timed_rate`: one ``scan`` call per pose; returns the number of rays cast."""

    def run() -> int:
        for pose in poses:
            scan(pose)
        return len(poses) * rays

    return run


def timed_rate(run: Callable[[], int], repeats: int, min_seconds: float) -> dict:
    """Items per second of ``run`` (which returns how many items it processed): median and best of runs over
    wall-clock time, and the best over this process's CPU time (``best_cpu``: on a shared machine closer to what
    an idle one gives, as time spent waiting for the CPU is left out)."""
    run()  # warm-up
    rates, cpu_rates = [], []
    for _ in range(repeats):
        items, start, cpu_start = 0, time.perf_counter(), time.process_time()
        while (elapsed := time.perf_counter() - start) < min_seconds or items == 0:
            items += run()
        rates.append(items / elapsed)
        cpu_rates.append(items / max(time.process_time() - cpu_start, 1e-9))
    return {"median": statistics.median(rates), "best": max(rates), "best_cpu": max(cpu_rates)}


def free_poses(world: World, n: int, rng: np.random.Generator, clearance: float) -> np.ndarray:
    """``n`` poses uniformly in the world's bounds, at least ``clearance`` [m] from every collidable solid."""
    footprints = shapely.STRtree(solid_footprints(world.collidable_solids(1.2)))
    x0, y0, x1, y1 = world.bounds
    poses = []
    while len(poses) < n:
        xy = rng.uniform((x0, y0), (x1, y1))
        if not len(footprints.query(shapely.Point(xy), predicate="dwithin", distance=clearance)):
            poses.append((*xy, rng.uniform(-math.pi, math.pi)))
    return np.array(poses)


def tiled(world: World, k: int) -> World:
    """``world`` repeated on a ``k x k`` grid of its own extent (k^2 times the segments)."""
    x0, y0, x1, y1 = world.bounds
    w, h = x1 - x0 + 1.0, y1 - y0 + 1.0
    solids = tuple(
        dataclasses.replace(s, polygon=s.polygon + (i * w, j * h))
        for i in range(k)
        for j in range(k)
        for s in world.solids
    )
    return dataclasses.replace(world, name=f"{world.name}_x{k * k}", solids=solids)


def bench_lidar(world: World, lidar: Lidar, poses: np.ndarray, args: argparse.Namespace) -> dict:
    native = lidar.config.native_beams
    ours = timed_rate(per_pose(lidar.scan, poses, native), args.repeats, 0.5)
    batched = timed_rate(lambda: lidar.native_scan(poses)[0].size, args.repeats, 0.5)
    naive = NaivePymunkLidar(lidar)
    few = poses[: args.naive_poses]
    naive_rate = timed_rate(per_pose(naive.scan, few, native), args.repeats, 0.5)
    ours_x = lidar.scan(few)[0]
    naive_x = np.array([naive.scan(p) for p in few])
    return {
        "world": world.name,
        "segments": int(len(lidar.segments)),
        "lidar_visible_segments": int(np.count_nonzero(lidar.flags & (OPAQUE | SPECULAR))),
        "grid_cells": lidar.grid.n_cells,
        "grid_entries": int(len(lidar.grid.entries)),
        "n_beams": lidar.config.n_beams,
        "native_beams": native,
        "poses": len(poses),
        "ours_native_rays_per_s_per_pose_calls": ours,
        "ours_native_rays_per_s_batched": batched,
        "ours_scan_us_per_pose": 1e6 * native / ours["median"],
        "naive_pymunk_native_rays_per_s": naive_rate,
        "naive_pymunk_scan_us_per_pose": 1e6 * native / naive_rate["median"],
        "naive_pymunk_note": "x only (ours computes x and y per ray); same poses and beams",
        "speedup_per_pose_calls": ours["median"] / naive_rate["median"],
        "speedup_batched": batched["median"] / naive_rate["median"],
        "max_abs_x_difference_vs_naive_m": float(np.max(np.abs(ours_x - naive_x))),
    }


def scaling_row(world: World, lidar: Lidar, poses: np.ndarray, args: argparse.Namespace) -> dict:
    """One row of the scaling table: the world's size, its grid and the lidar's cost per ray (batched)."""
    rate = timed_rate(lambda: lidar.native_scan(poses)[0].size, args.repeats, 0.3)
    return {
        "world": world.name,
        "solids": len(world.solids),
        "segments": int(len(lidar.segments)),
        "grid_cell_m": float(lidar.grid.geometry[2]),
        "grid_entries": int(len(lidar.grid.entries)),
        "ns_per_ray": 1e9 / rate["median"],
        "ns_per_ray_best": 1e9 / rate["best"],
        "native_rays_per_s": rate,
    }


def bench_scaling(
    world: World, config: LidarConfig, args: argparse.Namespace, extra: list[dict]
) -> list[dict]:
    """Tiled copies of ``world`` (k x k), then the ``extra`` rows (the big worlds); ratios to the first row."""
    rows = []
    rng = np.random.default_rng(args.seed + 1)
    for k in args.tiles:
        big = tiled(world, k)
        lidar = Lidar(big, config)
        rows.append({"tiles": k * k, **scaling_row(big, lidar, free_poses(big, args.poses, rng, 0.25), args)})
    rows += extra
    for row in rows:
        row["segments_ratio"] = row["segments"] / rows[0]["segments"]
        row["cost_ratio"] = row["ns_per_ray"] / rows[0]["ns_per_ray"]
    return rows


def make_big_world(name: str, shape: tuple[int, int], seed: int, folder: Path) -> tuple[Path, float]:
    """Write the seeded synthetic SLAM and glass maps of ``shape`` cells, convert them with ``from_ros_map`` and
    save the world file; returns its path and the conversion time [s]."""
    slam, invisible = synthetic_slam_maps(np.random.default_rng(seed), shape)
    write_ros_map(folder / f"{name}_slam.yaml", slam)
    write_ros_map(folder / f"{name}_invisible.yaml", invisible)
    start = time.perf_counter()
    world = from_ros_map(folder / f"{name}_slam.yaml", folder / f"{name}_invisible.yaml", name=name)
    convert_s = time.perf_counter() - start
    save_world(world, folder / f"{name}.yaml")
    return folder / f"{name}.yaml", convert_s


def peak_rss_mb(code: str, *argv: str) -> float:
    """Peak resident memory [MB] of a fresh Python process running ``code`` (``sys.argv[1:]`` = ``argv``): its
    VmHWM (Linux; ``ru_maxrss`` would carry over the forking parent's peak)."""
    probe = f"{code}\nprint(open('/proc/self/status').read().split('VmHWM:')[1].split()[0])"  # kB
    out = subprocess.run([sys.executable, "-c", probe, *argv], check=True, capture_output=True, text=True)
    return int(out.stdout.split()[-1]) / 1024.0


def bench_big_world(
    name: str, shape: tuple[int, int], config: LidarConfig, args: argparse.Namespace, folder: Path
) -> tuple[dict, dict]:
    """A map-derived world: conversion, ``load_world`` (reachability check included) time and peak memory,
    lidar set-up, 256-ray scans from free poses (one call per pose), env steps/s; and its scaling row."""
    path, convert_s = make_big_world(name, shape, args.seed, folder)
    load_s, load_cpu_s = [], []
    for _ in range(args.load_repeats):
        start, cpu_start = time.perf_counter(), time.process_time()
        world = load_world(path)
        load_s.append(time.perf_counter() - start)
        load_cpu_s.append(time.process_time() - cpu_start)
    imports = "import sys; from uncertnav_env.world.loader import load_world"
    start = time.perf_counter()
    lidar = Lidar(world, config)
    lidar_s = time.perf_counter() - start
    poses = free_poses(world, args.poses, np.random.default_rng(args.seed + 2), 0.25)
    native = config.native_beams
    scans = timed_rate(per_pose(lidar.scan, poses, 1), args.repeats, 0.5)
    row = {
        "world": name,
        "map_cells": list(shape),
        "solids": len(world.solids),
        "file_mb": path.stat().st_size / 2**20,
        "convert_s": convert_s,
        "load_world_s": {
            "median": statistics.median(load_s),
            "best": min(load_s),
            "best_cpu": min(load_cpu_s),
        },
        "load_world_peak_rss_mb": peak_rss_mb(f"{imports}\nload_world(sys.argv[1])", str(path)),
        "imports_only_peak_rss_mb": peak_rss_mb(imports),
        "lidar_setup_s": lidar_s,
        "segments": int(len(lidar.segments)),
        "grid_cell_m": float(lidar.grid.geometry[2]),
        "grid_entries": int(len(lidar.grid.entries)),
        "scan_us_per_pose": _us(scans),
        "scan_note": f"{native} native rays pooled to {config.n_beams} bins, one call per pose, {len(poses)} poses",
    }
    row["grid_choice"] = bench_grid_choice(lidar, poses, args)
    row["physics_steps_per_s"] = bench_physics(world, args)
    if not args.skip_env:
        row["env"] = bench_env(str(path), args)
    return row, scaling_row(world, lidar, poses, args)


def bench_physics(world: World, args: argparse.Namespace) -> dict:
    """Physics steps/s alone (random commands, a reset after each contact) and the time to build the space."""
    start = time.perf_counter()
    physics = Physics(world, RobotConfig())
    build_s = time.perf_counter() - start
    speed = np.array([physics.robot.max_linear_speed, physics.robot.max_angular_speed])
    commands = np.random.default_rng(args.seed).uniform(-speed, speed, (args.variant_steps, 2)).tolist()

    def run() -> int:
        physics.reset(world.start)
        for v, w in commands:
            if physics.step(v, w) is not None:
                physics.reset(world.start)
        return len(commands)

    return {"build_s": build_s, **timed_rate(run, args.repeats, 0.5)}


def bench_grid_choice(lidar: Lidar, poses: np.ndarray, args: argparse.Namespace) -> list[dict]:
    """The same scans on other grids: the unmerged edges in 1 m cells (the grid before merging and sizing by
    density), and the merged edges at each cell size ``adaptive_cell_size`` could pick; us per 256-ray scan
    (one call per pose) and mean segments per non-empty cell."""
    merged = merge_collinear(lidar.segments, lidar.flags)
    grids = [("unmerged", 1.0, build_segment_grid(lidar.segments, lidar.flags, 1.0))]
    grids += [("merged", c, build_segment_grid(*merged, c)) for c in (1.0, 0.5**0.5, 0.5, 0.5**1.5, 0.25)]
    chosen = lidar.grid
    rows = []
    try:
        for edges, cell, grid in grids:
            lidar.use_grid(grid)
            rate = timed_rate(per_pose(lidar.scan, poses, 1), args.repeats, 0.3)
            counts = np.diff(grid.cell_start)
            rows.append(
                {
                    "edges": edges,
                    "cell_m": cell,
                    "segments_per_nonempty_cell": float(counts.sum() / max(1, np.count_nonzero(counts))),
                    "scan_us_per_pose": _us(rate),
                    "chosen": edges == "merged" and math.isclose(cell, float(chosen.geometry[2])),
                }
            )
    finally:
        lidar.use_grid(chosen)
    return rows


def bench_env(world_name: str, args: argparse.Namespace) -> dict:
    import gymnasium

    import uncertnav_env  # noqa: F401  (registers the ids)

    env = gymnasium.make("UncertNav-v0", world=world_name)
    env.reset(seed=args.seed)
    reset_ms = []
    for i in range(args.resets):
        start = time.perf_counter()
        env.reset(seed=args.seed + 1 + i)
        reset_ms.append(1e3 * (time.perf_counter() - start))
    box = env.action_space
    actions = (
        np.random.default_rng(args.seed).uniform(box.low, box.high, (args.env_steps, 2)).astype(np.float32)
    )
    rates, cpu_rates, episodes = [], [], 0
    for _ in range(args.repeats):
        env.reset(seed=args.seed)
        start, cpu_start = time.perf_counter(), time.process_time()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
                episodes += 1
        rates.append(len(actions) / (time.perf_counter() - start))
        cpu_rates.append(len(actions) / max(time.process_time() - cpu_start, 1e-9))
    env.close()
    return {
        "id": "UncertNav-v0",
        "world": world_name,
        "wrappers": "as gymnasium.make returns it (TimeLimit, OrderEnforcing, PassiveEnvChecker)",
        "reset_ms": {"median": statistics.median(reset_ms), "max": max(reset_ms)},
        "steps_per_s": {"median": statistics.median(rates), "best": max(rates), "best_cpu": max(cpu_rates)},
        "steps_per_s_note": f"random uniform actions, resets on episode end included ({episodes} episodes)",
    }


def bench_step_variants(world: World, lidar: Lidar, args: argparse.Namespace) -> dict:
    """A physics step followed by a scan: our lidar (with noise, as the env) vs the naive Pymunk lidar."""
    physics = Physics(world, RobotConfig())
    naive = NaivePymunkLidar(lidar)
    robot = physics.robot
    rng = np.random.default_rng(args.seed)
    n = args.variant_steps
    speed = np.array([robot.max_linear_speed, robot.max_angular_speed])
    commands = rng.uniform(-speed, speed, (n, 2))

    def run(scan: Callable[[np.ndarray], object], steps: int) -> int:
        physics.reset(world.start)
        for v, w in commands[:steps].tolist():
            if physics.step(v, w) is not None:
                physics.reset(world.start)
            scan(physics.pose)
        return steps

    ours = timed_rate(lambda: run(lambda p: lidar.scan(p, rng), n), args.repeats, 0.5)
    physics_only = timed_rate(lambda: run(lambda p: None, n), args.repeats, 0.5)
    naive_rate = timed_rate(lambda: run(naive.scan, n // 10), args.repeats, 0.5)
    return {
        "physics_step_plus_our_lidar_per_s": ours,
        "physics_step_only_per_s": physics_only,
        "physics_step_plus_naive_pymunk_lidar_per_s": naive_rate,
        "speedup": ours["median"] / naive_rate["median"],
    }


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--world", default="university_floor", help="built-in world name or world file")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    parser.add_argument("--poses", type=int, default=200, help="free-space poses for the lidar timings")
    parser.add_argument("--naive-poses", type=int, default=40, help="poses timed with the naive Pymunk loop")
    parser.add_argument("--tiles", type=int, nargs="+", default=[1, 2, 3, 4], help="k of the k x k tilings")
    parser.add_argument("--env-steps", type=int, default=20000)
    parser.add_argument("--variant-steps", type=int, default=5000)
    parser.add_argument("--resets", type=int, default=50)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--skip-env", action="store_true", help="lidar parts only")
    parser.add_argument("--big-worlds", nargs="*", choices=list(BIG_WORLDS), default=list(BIG_WORLDS))
    parser.add_argument("--load-repeats", type=int, default=3, help="timed load_world calls per big world")
    parser.add_argument("--load", type=int, choices=(0, 1), default=0,
                        help="0: idle; 1: beside one other CPU-bound process")  # fmt: skip
    args = parser.parse_args(argv)
    with locked_out(parser, args.out), cpu_load(args.load):
        world_name = args.world
        if world_name not in available_worlds() and not Path(world_name).exists():
            world_name = "teaching_room"
            print(f"world {args.world!r} not found; falling back to {world_name!r}", file=sys.stderr)
        world = load_world(world_name)
        config = LidarConfig()
        lidar = Lidar(world, config)
        poses = free_poses(world, args.poses, np.random.default_rng(args.seed), 0.25)
        result = {
            "benchmark": "throughput",
            "seed": args.seed,
            "machine": {
                "python": platform.python_version(),
                "processor": platform.machine(),
                "cpus": _cpus(),
            },
            "lidar_config": dataclasses.asdict(config),
            "load": args.load,
            "load_average_at_start": _loadavg(),
            "lidar": bench_lidar(world, lidar, poses, args),
        }
        big, big_rows = [], []
        with tempfile.TemporaryDirectory() as folder:
            for name in args.big_worlds:
                row, scaling = bench_big_world(name, BIG_WORLDS[name], config, args, Path(folder))
                big.append(row)
                big_rows.append(scaling)
        result["scaling"] = bench_scaling(world, config, args, big_rows)
        result["big_worlds"] = big
        if not args.skip_env:
            result["env"] = bench_env(world_name, args)
            result["step_variants"] = bench_step_variants(world, lidar, args)
        result["load_average_at_end"] = _loadavg()
        result["targets"] = _targets(result)
        text = json.dumps(result, indent=2)
        print(text)
        if args.out:
            atomic_write_text(args.out, text + "\n")
        return result


def _cpus() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 0


def _us(rate: dict) -> dict:
    """Microseconds per item of a :func:`timed_rate` result (same keys)."""
    return {key: 1e6 / value for key, value in rate.items()}


def _loadavg() -> list[float]:
    """The 1, 5 and 15 minute load averages (timings on a shared machine are only as good as these)."""
    return (
        [float(v) for v in Path("/proc/loadavg").read_text().split()[:3]]
        if Path("/proc/loadavg").exists()
        else []
    )


def _big_targets(big: list[dict]) -> dict:
    out = {}
    for row in big:
        name = row["world"]
        checks = [("load_s", row["load_world_s"]["best"], BIG_TARGETS["load_s"][name], False)]
        checks.append(("scan_us", row["scan_us_per_pose"]["best"], BIG_TARGETS["scan_us"], False))
        if "env" in row:
            checks.append(
                ("env_steps_per_s", row["env"]["steps_per_s"]["best"], BIG_TARGETS["env_steps_per_s"], True)
            )
        cpu = [row["load_world_s"]["best_cpu"], row["scan_us_per_pose"]["best_cpu"]]
        cpu += [row["env"]["steps_per_s"]["best_cpu"]] if "env" in row else []
        for (key, value, target, at_least), on_cpu in zip(checks, cpu, strict=True):
            met = value >= target if at_least else value <= target
            out[f"{name}_{key}"] = {"measured_best": value, "measured_best_cpu_time": on_cpu, "target": target,
                                    "met": bool(met)}  # fmt: skip
    return out


def _targets(result: dict) -> dict:
    lidar = result["lidar"]
    measured = {
        "lidar_rays_per_s": lidar["ours_native_rays_per_s_per_pose_calls"]["median"],
        "speedup_vs_naive_pymunk": lidar["speedup_per_pose_calls"],
    }
    if "env" in result:
        measured["env_steps_per_s"] = result["env"]["steps_per_s"]["median"]
        measured["reset_ms"] = result["env"]["reset_ms"]["median"]
    out = {}
    for name, value in measured.items():
        target = TARGETS[name]
        met = value <= target if name == "reset_ms" else value >= target
        out[name] = {"measured": value, "target": target, "met": bool(met)}
    return {**out, **_big_targets(result.get("big_worlds", []))}


if __name__ == "__main__":
    main()
